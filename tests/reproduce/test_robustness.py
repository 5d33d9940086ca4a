"""``reproduce robustness``: settings, budgets, a tiny end-to-end run, resumability, bad input."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import torch

from marl_aris.cli import main
from marl_aris.config import load_config
from marl_aris.config.learner import LEARNER
from marl_aris.reproduce import TARGET_BUDGETS, TARGETS, protocol
from marl_aris.reproduce import robustness as rob
from marl_aris.reproduce.robustness import (
    CSV_COLUMNS,
    FULL,
    QUICK,
    SIZES,
    RobustnessBudget,
    Setting,
    reproduce_robustness,
)

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper.yaml"


def test_settings_and_budgets():
    assert TARGETS["robustness"] is reproduce_robustness
    assert TARGET_BUDGETS["robustness"] == rob.BUDGETS
    for b in (FULL, QUICK):
        assert b.csi_nmse_db[0] is None and b.csi_nmse_db[-1] == -5.0  # perfect to -5 dB
        assert b.speeds_mps[0] == 0.0 and b.speeds_mps[-1] >= 2.0  # to a few m/s
        assert set(b.sizes) == {"paper", "hex8_uav3"}
        # one axis at a time, the paper's setting once
        settings = b.settings()
        assert len(settings) == len(set(settings)) == len(b.csi_nmse_db) + len(b.speeds_mps) - 1
    assert Setting(None, 0.0).overrides == {"channel.csi_nmse_db": None, "scenario.user_mobility": "none"}
    assert Setting(-10.0, 2.0).overrides == {
        "channel.csi_nmse_db": -10.0,
        "scenario.user_mobility": "random_walk",
        "scenario.user_speed_mps": 2.0,
    }
    base = load_config(PAPER)
    paper = rob.robustness_config(base, SIZES["paper"], Setting(None, 0.0), QUICK)
    assert all(
        getattr(getattr(paper, k.split(".")[0]), k.split(".")[1]) == v for k, v in LEARNER.items()
    )  # the learner of configs/default.yaml
    hex8 = rob.robustness_config(base, SIZES["hex8_uav3"], Setting(-5.0, 0.0), QUICK)
    assert (hex8.scenario.num_cells, hex8.scenario.num_uavs, hex8.agents.mode) == (8, 3, "per_entity")
    assert hex8.channel.csi_nmse_db == -5.0


TINY = RobustnessBudget(
    "tiny",
    seeds=1,
    train_episodes=2,
    eval_episodes=2,
    sizes=("paper",),
    csi_nmse_db=(None, -5.0),
    speeds_mps=(0.0, 2.0),
)
"""the paper size, two CSI qualities and two speeds, two training episodes"""
TINY_SET = [
    "--set",
    "scenario.slots=10",
    "--set",
    "scenario.ris_elements=4",
    "--set",
    "train.num_envs=2",
    "--set",
    "train.rollout_slots=10",
    "--set",
    "train.epochs=1",
    "--set",
    "train.minibatch_size=16",
    "--set",
    "baseline.los_search_episodes=2",
]


def test_reproduce_robustness_end_to_end_and_resumable(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(TARGET_BUDGETS["robustness"], "quick", TINY)
    out = tmp_path / "rob"
    rc = main(["reproduce", "robustness", "--quick", "--out", str(out), "--device", "cpu", *TINY_SET])
    printed = capsys.readouterr().out
    assert rc == 0 and "robustness.md" in printed and "overtakes" in printed
    with open(out / "robustness.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS
    got = {(r["method"], r["csi_nmse_db"], r["user_speed_mps"]) for r in rows}
    assert got == {
        (m, e, v)
        for m in ("mo_ppo", "los", "closed_form", "no_ris")
        for e, v in (("", "0.0"), ("-5.0", "0.0"), ("", "2.0"))
    }
    by = {(r["method"], r["csi_nmse_db"], r["user_speed_mps"]): float(r["reward"]) for r in rows}
    # the learner and LOS see no CSI: the same policy on the same episodes at every NMSE
    for m in ("mo_ppo", "los"):
        assert by[(m, "", "0.0")] == by[(m, "-5.0", "0.0")]
    assert by[("closed_form", "-5.0", "0.0")] < by[("closed_form", "", "0.0")]
    assert (out / "robustness.png").stat().st_size > 0
    md = (out / "robustness.md").read_text()
    assert "Where learning overtakes CSI-based optimisation" in md
    assert (out / "runs" / "mo_ppo" / "paper" / "v2" / "seed0" / "summary.json").is_file()
    # a second call recomputes nothing: no evaluation, no training
    monkeypatch.setattr(protocol, "run_episodes", lambda *a, **k: pytest.fail("re-evaluated"))
    base = load_config(
        PAPER,
        {
            a.split("=")[0]: float(a.split("=")[1]) if "." in a.split("=")[1] else int(a.split("=")[1])
            for a in TINY_SET[1::2]
        },
    )
    report = reproduce_robustness(out, TINY, base, torch.device("cpu"))
    assert not report.failed and (out / "robustness.md").read_text().count("|") == md.count("|")


def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "x"
    rc = main(["reproduce", "robustness", "--quick", "--out", str(out), "--set", "channel.csi_nmse_db=3"])
    assert rc == 2 and not out.exists()
    assert "channel.csi_nmse_db" in capsys.readouterr().err
