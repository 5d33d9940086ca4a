"""One policy registry, one run-folder vocabulary, and a library that never imports its CLI."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from marl_aris import run_dir
from marl_aris.errors import UserError
from marl_aris.registry import POLICIES, TRAINED, make_baseline, policy_class
from marl_aris.reproduce.points import METHODS

ROOT = Path(__file__).resolve().parents[2]


def test_every_registered_policy_carries_its_registry_name():
    for name in POLICIES:
        assert policy_class(name).name == name
    with pytest.raises(UserError, match="--policy 'nope' is not known; choose one of checkpoint"):
        policy_class("nope")


def test_baselines_come_from_the_registry_with_their_seed():
    assert make_baseline("exhaustive", 3).plan_seed == 3
    assert type(make_baseline("no_ris", 3)).name == "no_ris"
    with pytest.raises(ValueError, match="checkpoint"):
        make_baseline(TRAINED)
    for m in METHODS.values():
        if m.trained:
            continue
        policy = m.policy(2)
        if m.name == "los_edge_users":  # the registry's los along baseline.los_path: edge_users
            assert policy.name == "los" and policy.overrides["baseline.los_path"] == "edge_users"
        elif m.name in ("los_superposed", "closed_form_superposed"):  # 2 co-phasing targets
            assert policy.name == m.name.removesuffix("_superposed")
            assert policy.overrides["system.cophase_targets"] == 2
        else:
            assert policy.name == m.name  # the figures' baselines are the registry's
        if m.name in ("los", "los_edge_users", "closed_form"):  # the nearest edge user, whatever
            assert policy.overrides["system.cophase_targets"] == 1  # the config's key


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def test_nothing_outside_the_cli_imports_it():
    offenders = []
    for path in [*(ROOT / "marl_aris").rglob("*.py"), *(ROOT / "baselines").rglob("*.py")]:
        rel = path.relative_to(ROOT).as_posix()
        if rel.startswith("marl_aris/cli/") or rel == "marl_aris/__main__.py":
            continue
        if any(m == "marl_aris.cli" or m.startswith("marl_aris.cli.") for m in _imports(path)):
            offenders.append(rel)
    assert offenders == []


def test_run_folder_file_names_are_written_once():
    """Every run-folder file name appears as a string literal only in marl_aris/run_dir.py."""
    names = {
        run_dir.CONFIG_NAME,
        run_dir.METRICS_NAME,
        run_dir.UPDATES_NAME,
        run_dir.CHECKPOINT_NAME,
        run_dir.SUMMARY_NAME,
        run_dir.JOB_INFO_NAME,
        run_dir.ERROR_NAME,
        run_dir.TRAINING_RRD_NAME,
    }
    found = []
    for path in [*(ROOT / "marl_aris").rglob("*.py"), *(ROOT / "baselines").rglob("*.py")]:
        if path.name == "run_dir.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and node.value in names:
                found.append(f"{path.relative_to(ROOT)}: {node.value}")
    assert found == []
