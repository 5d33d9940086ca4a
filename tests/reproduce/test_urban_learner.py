"""``reproduce urban_learner``: its points are the shipped urban configs, a tiny end-to-end run
(train, evaluate on held-out cities, paired differences), resumability."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
import torch

from marl_aris.cli import main
from marl_aris.config import config_to_dict, load_config
from marl_aris.config.learner import URBAN_LEARNER
from marl_aris.reproduce import TARGET_BUDGETS, TARGETS, protocol
from marl_aris.reproduce import urban_learner as ul
from marl_aris.reproduce.urban_learner import (
    CSV_COLUMNS,
    HEX8_URBAN,
    HEX16_URBAN,
    PAPER_URBAN,
    Row,
    Training,
    UrbanBudget,
    paired,
    reproduce_urban_learner,
)

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper.yaml"


@pytest.mark.parametrize(
    "path,point",
    [
        ("urban.yaml", PAPER_URBAN),
        ("urban_hex8_uav3.yaml", HEX8_URBAN),
    ],
)
def test_the_points_are_the_shipped_urban_configs(path, point):
    paper = load_config(PAPER)
    assert config_to_dict(load_config(ROOT / "configs" / path)) == config_to_dict(
        load_config(paper, point.overrides(paper))
    )


def test_the_edge_user_move_prior_is_the_paper_points_alone():
    paper = load_config(PAPER)
    got = {
        p: load_config(paper, p.overrides(paper)).agents.move_prior
        for p in (PAPER_URBAN, HEX8_URBAN, HEX16_URBAN)
    }
    assert got == {PAPER_URBAN: "edge_users", HEX8_URBAN: "none", HEX16_URBAN: "none"}
    assert ul.EDGE_PATH in ul.FULL.baselines and ul.EDGE_PATH in ul.QUICK.baselines


def test_the_zero_shot_point_is_hex16_in_the_city():
    paper = load_config(PAPER)
    got = config_to_dict(load_config(paper, HEX16_URBAN.overrides(paper)))
    want = config_to_dict(load_config(ROOT / "configs" / "hex16_uav4.yaml", {**ul.URBAN, **URBAN_LEARNER}))
    assert got == want
    assert TARGETS["urban_learner"] is reproduce_urban_learner
    assert ul.FULL.seeds == 3
    assert {t.point for t in ul.FULL.trained} == {PAPER_URBAN, HEX8_URBAN}


def test_paired_differences_use_the_common_seeds_episode_by_episode():
    a = Row(
        "mo_ppo", PAPER_URBAN, PAPER_URBAN, {0: {"episode_reward": [3.0, 5.0]}, 1: {"episode_reward": [1.0]}}
    )
    b = Row("los_map", PAPER_URBAN, None, {0: {"episode_reward": [1.0, 2.0]}})
    mean, ci, n = paired(a, b)
    assert (mean, n) == (2.5, 2) and ci > 0  # seed 1 has no partner
    assert math.isnan(paired(a, None)[0])


TINY = UrbanBudget(
    "tiny",
    seeds=1,
    eval_episodes=2,
    points=(PAPER_URBAN,),
    trained=(Training(PAPER_URBAN, 1, 2),),
    baselines=("los", ul.EDGE_PATH, "los_map", "closed_form"),
)
"""the paper point in the city, two training episodes, two held-out cities"""
TINY_SET = {
    "scenario.slots": 10,
    "scenario.ris_elements": 4,
    "train.num_envs": 2,
    "train.rollout_slots": 10,
    "train.epochs": 1,
    "train.minibatch_size": 16,
    "baseline.los_search_episodes": 2,
    "baseline.grid_m": 10.0,
    "baseline.mc_samples": 2,
}


def test_reproduce_urban_learner_end_to_end_and_resumable(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(TARGET_BUDGETS["urban_learner"], "quick", TINY)
    out = tmp_path / "ul"
    sets = [a for k, v in TINY_SET.items() for a in ("--set", f"{k}={v}")]
    rc = main(["reproduce", "urban_learner", "--quick", "--out", str(out), "--device", "cpu", *sets])
    printed = capsys.readouterr().out
    assert rc == 0 and "urban_learner.md" in printed and "gap from `los` to `los_map`" in printed
    with open(out / "urban_learner.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert {r["method"] for r in rows} == {"mo_ppo", "los", "los_edge_users", "los_map", "closed_form"}
    for r in rows:
        assert 0.0 <= float(r["blocked_bs"]) <= 1.0 and 0.0 <= float(r["blocked_edge"]) <= 1.0
    by = {r["method"]: r for r in rows}
    assert float(by["los"]["moved_m"]) == 0.0  # los hovers
    assert float(by["los_edge_users"]["moved_m"]) > 0.0  # ... and along its edge-user path it flies
    assert "at or above the blind `los_edge_users`" in printed
    md = (out / "urban_learner.md").read_text()
    assert "### `paper_urban`" in md and "minus `los_map`, paired" in md
    assert (out / "runs" / "mo_ppo" / "paper_urban" / "seed0" / "summary.json").is_file()
    # the learner was trained in cities: its run's config is the point's
    run_cfg = load_config(out / "runs" / "mo_ppo" / "paper_urban" / "seed0" / "config.yaml")
    assert run_cfg.scenario.city == "urban" and run_cfg.scenario.resample_layout and run_cfg.channel.blockage
    assert (run_cfg.agents.obs_buildings, run_cfg.agents.phase_mode, run_cfg.train.episodes) == (8, "los", 2)
    # the paper point's learner starts on the edge-user path
    assert (run_cfg.agents.move_prior, run_cfg.agents.move_prior_logit) == ("edge_users", 6.0)
    # a second call recomputes nothing: no evaluation, no training
    monkeypatch.setattr(protocol, "run_episodes", lambda *a, **k: pytest.fail("re-evaluated"))
    report = reproduce_urban_learner(out, TINY, load_config(PAPER, TINY_SET), torch.device("cpu"))
    assert not report.failed and (out / "urban_learner.md").read_text().count("|") == md.count("|")
