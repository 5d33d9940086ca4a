"""``reproduce paper``: budgets and points, stored results, findings, and a tiny end-to-end run."""

import csv
import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest
import torch

from baselines import ClosedFormPolicy, ExhaustivePolicy, HoverRandomPhasePolicy
from marl_aris.cli import main
from marl_aris.config import load_config
from marl_aris.evaluation import run_episodes
from marl_aris.reproduce import FULL, QUICK, Budget, protocol, reproduce_paper
from marl_aris.reproduce.diagnosis import Ablated
from marl_aris.reproduce.jobs import job_resources, training_jobs
from marl_aris.reproduce.points import FIG2_METHODS, METHODS, PAPER_POINT, Point
from marl_aris.reproduce.results import TrajectoryRecorder, evaluate_cell, result_path
from marl_aris.reproduce.tables import (
    Cell,
    convergence_episode,
    findings,
    smoothed,
    summary_markdown,
)

CONFIG = "configs/paper.yaml"


def tiny_budget(**changes) -> Budget:
    """A budget that runs in seconds: 1 seed, 2 training episodes, a 15 m exhaustive grid."""
    base = Budget(
        name="tiny",
        seeds=1,
        train_episodes=2,
        eval_episodes=2,
        tx_powers_dbm=(0.0, 20.0),
        trained_tx_powers_dbm=(),
        ris_elements=(30, 120),
        trained_ris_elements=(),
        exhaustive_grid_m=15.0,
        exhaustive_mc_samples=2,
    )
    return dataclasses.replace(base, **changes)


@pytest.fixture
def short_cfg():
    return load_config(CONFIG, {"scenario.slots": 20})


# ------------------------------------------------------------------------------------------
# budgets and points
# ------------------------------------------------------------------------------------------


def test_full_budget_is_the_papers():
    assert FULL.seeds >= 3
    assert FULL.train_episodes == 750  # N of Table I
    assert FULL.exhaustive_grid_m == 1.0
    assert set(FULL.trained_tx_powers_dbm) == set(FULL.tx_powers_dbm)
    assert set(FULL.trained_ris_elements) == set(FULL.ris_elements)
    assert PAPER_POINT in FULL.fig3_points()


@pytest.mark.parametrize("budget", [FULL, QUICK])
def test_cells_are_unique_and_trained_only_where_the_budget_says(budget):
    cells = budget.cells()
    assert len(cells) == len(set(cells))
    for m in FIG2_METHODS:
        assert (m, PAPER_POINT) in cells
    assert ("exhaustive", PAPER_POINT) in cells
    for method, point in cells:
        if METHODS[method].trained and point != PAPER_POINT:
            assert (
                point.tx_power_dbm in budget.trained_tx_powers_dbm
                or point.ris_elements in budget.trained_ris_elements
            )
    # every baseline runs at every point of both figures
    for p in budget.fig3_points() + budget.fig4_points():
        for m in ("exhaustive", "closed_form", "no_ris"):
            assert (m, p) in cells


def test_quick_trains_the_methods_compared_at_its_highest_power():
    top = Point(max(QUICK.tx_powers_dbm), PAPER_POINT.ris_elements)
    for m in ("mo_ppo", "h_ppo", "comp_oma"):
        assert QUICK.runs(m, top)


def test_point_keys_name_distinct_folders():
    keys = {p.key for b in (FULL, QUICK) for p in b.fig3_points() + b.fig4_points()}
    assert "pt20_k120" in keys and "pt10_k240" in keys


def test_training_jobs_cover_the_trained_cells_and_take_one_core(tmp_path):
    base = load_config(CONFIG)
    budget = tiny_budget(seeds=2, trained_tx_powers_dbm=(20.0,))
    jobs = training_jobs(base, budget, tmp_path, "cpu")
    trained = [(m, p) for m, p in budget.cells() if METHODS[m].trained]
    assert len(jobs) == 2 * len(trained) == 10  # Fig. 2's four methods and H-PPO, 2 seeds
    job = next(j for j in jobs if j.name == "h_ppo_pt20_k120_seed1")
    assert job.config.agents.trajectory == "hover" and job.config.train.seed == 1
    assert job.config.train.episodes == budget.train_episodes
    assert job.run_dir == tmp_path / "runs" / "h_ppo" / "pt20_k120" / "seed1"
    assert job_resources(jobs).num_cpus == 1.0  # 25 environments: no noise thread
    big = [dataclasses.replace(jobs[0], config=load_config(base, {"train.num_envs": 1024}))]
    assert job_resources(big) is None


# ------------------------------------------------------------------------------------------
# evaluation results: trajectories, storage, reuse
# ------------------------------------------------------------------------------------------


def test_trajectory_of_a_hover_policy_is_its_start(short_cfg):
    rec = TrajectoryRecorder(3, short_cfg.scenario.slots)
    run_episodes(short_cfg, ClosedFormPolicy(), 4, seed=1, hook=rec)
    traj = rec.summary(5)
    assert traj["slot"] == [0, 5, 10, 15, 20]
    assert traj["x"] == pytest.approx([0.0] * 5) and traj["y"] == pytest.approx([35.0] * 5)
    assert traj["max_deviation_m"] == 0.0


def test_trajectory_of_exhaustive_search_is_its_plan(short_cfg, tmp_path, monkeypatch):
    monkeypatch.setenv("MARL_ARIS_CACHE", str(tmp_path))
    cfg = load_config(short_cfg, {"baseline.grid_m": 10.0, "baseline.mc_samples": 2})
    policy = ExhaustivePolicy()
    rec = TrajectoryRecorder(2, cfg.scenario.slots)
    run_episodes(cfg, policy, 2, seed=0, hook=rec)
    traj = rec.summary(1)
    path = policy.plan.path.numpy()
    assert np.allclose(traj["x"][1:], path[:, 0]) and np.allclose(traj["y"][1:], path[:, 1])
    assert traj["max_deviation_m"] == 0.0  # a fixed plan: every episode flies the same path


def test_a_stored_result_is_reused_and_a_changed_budget_recomputes(short_cfg, tmp_path, monkeypatch):
    budget = tiny_budget()
    point = Point(20.0, 120)
    first = evaluate_cell(short_cfg, "closed_form", point, 0, budget, tmp_path)
    path = result_path(tmp_path, "closed_form", point, 0)
    assert json.loads(path.read_text()) == first
    assert first["episodes"] == budget.eval_episodes and first["settings"]["eval_seed"] == 1000

    def fail(*args, **kwargs):
        raise AssertionError("a stored result was recomputed")

    monkeypatch.setattr(protocol, "run_episodes", fail)  # the one evaluation path
    assert evaluate_cell(short_cfg, "closed_form", point, 0, budget, tmp_path) == first
    monkeypatch.undo()
    more = evaluate_cell(short_cfg, "closed_form", point, 0, tiny_budget(eval_episodes=3), tmp_path)
    assert more["episodes"] == 3
    assert json.loads(path.read_text())["episodes"] == 3


def test_an_unfinished_training_run_gives_no_result(short_cfg, tmp_path):
    assert evaluate_cell(short_cfg, "mo_ppo", PAPER_POINT, 0, tiny_budget(), tmp_path) is None


def test_ablation_with_csi_phases_and_best_lambda_of_a_hover_policy_is_closed_form(short_cfg):
    closed = run_episodes(short_cfg, ClosedFormPolicy(), 3, seed=4)
    ablated = run_episodes(short_cfg, Ablated(HoverRandomPhasePolicy(), "csi", "best"), 3, seed=4)
    assert np.array_equal(ablated.reward, closed.reward)


def test_line_of_sight_phases_lie_between_random_and_csi_phases(short_cfg):
    rewards = {}
    for name, policy in [
        ("random", HoverRandomPhasePolicy()),
        ("los", Ablated(HoverRandomPhasePolicy(), "los", "policy")),
        ("csi", Ablated(HoverRandomPhasePolicy(), "csi", "policy")),
    ]:
        rewards[name] = run_episodes(short_cfg, policy, 8, seed=2).sum_rate.mean()
    assert rewards["random"] < rewards["los"] < rewards["csi"]


def test_los_phases_are_the_csi_phases_without_scattering():
    cfg = load_config(CONFIG, {"scenario.slots": 20, "channel.kappa_db": 80.0})  # LoS only
    los = run_episodes(cfg, Ablated(HoverRandomPhasePolicy(), "los", "best"), 2, seed=3)
    csi = run_episodes(cfg, Ablated(HoverRandomPhasePolicy(), "csi", "best"), 2, seed=3)
    assert los.sum_rate == pytest.approx(csi.sum_rate, rel=1e-3)


# ------------------------------------------------------------------------------------------
# statistics and findings
# ------------------------------------------------------------------------------------------


def _cell(method, point, sum_rates, rewards=None):
    rewards = rewards or [100.0 * s for s in sum_rates]
    return Cell(
        method,
        point,
        [
            {"mean_sum_rate": s, "mean_reward": r, "settings": {"seed": i}}
            for i, (s, r) in enumerate(zip(sum_rates, rewards))
        ],
    )


def test_cell_statistics_use_the_student_t_interval():
    c = _cell("mo_ppo", PAPER_POINT, [1.0, 2.0, 3.0])
    mean, ci = c.stat("mean_sum_rate")
    assert mean == pytest.approx(2.0)
    assert ci == pytest.approx(4.303 * 1.0 / math.sqrt(3), rel=1e-3)  # t_{0.975, 2} s / sqrt(n)
    assert math.isnan(_cell("mo_ppo", PAPER_POINT, [1.0]).stat("mean_sum_rate")[1])


def test_smoothed_is_a_trailing_mean():
    x = np.arange(10.0)
    assert smoothed(x, 3) == pytest.approx([np.mean(x[max(0, i - 2) : i + 1]) for i in range(10)])


def test_convergence_episode_finds_the_plateau():
    curve = np.concatenate([np.full(50, 100.0), np.full(150, 200.0)])
    assert convergence_episode([curve, curve], window=1) == 51
    assert convergence_episode([], window=1) is None


def _paper_like_cells(budget, mo_ppo_top, h_ppo_top):
    cells = {}
    for i, p in enumerate(budget.fig3_points()):
        for m, base in (("exhaustive", 17.0), ("closed_form", 16.9), ("no_ris", 15.0)):
            cells[(m, p)] = _cell(m, p, [base + i, base + i])
    for i, p in enumerate(budget.fig4_points()):
        for m, base in (("exhaustive", 16.0), ("closed_form", 15.9), ("no_ris", 15.0)):
            cells[(m, p)] = _cell(m, p, [base + 0.1 * i] * 2)
    top = max(budget.fig3_points(), key=lambda p: p.tx_power_dbm)
    cells[("mo_ppo", top)] = _cell("mo_ppo", top, [mo_ppo_top] * 2)
    cells[("h_ppo", top)] = _cell("h_ppo", top, [h_ppo_top] * 2)
    cells[("comp_oma", top)] = _cell("comp_oma", top, [14.0] * 2)
    return cells


def test_findings_hold_on_data_shaped_like_the_papers():
    budget = tiny_budget(trained_tx_powers_dbm=(20.0,))
    cells = _paper_like_cells(budget, mo_ppo_top=17.5, h_ppo_top=17.0)
    found = {f.claim: f for f in findings(cells, budget, {}, 25)}
    for claim, f in found.items():
        if "rises" in claim or "highest P_t" in claim or "no-RIS" in claim:
            assert f.holds is True, (claim, f.detail)
    near = next(f for c, f in found.items() if "near-optimal" in c)
    assert near.holds is True and near.detail == f"{17.5 / 18.0:.1%}"


def test_findings_say_when_the_data_contradict_the_paper():
    budget = tiny_budget(trained_tx_powers_dbm=(20.0,))
    cells = _paper_like_cells(budget, mo_ppo_top=16.0, h_ppo_top=16.5)
    cells[("closed_form", Point(20.0, 120))] = _cell("closed_form", Point(20.0, 120), [10.0, 10.0])
    found = {f.claim: f for f in findings(cells, budget, {}, 25)}
    assert next(f for c, f in found.items() if "H-PPO" in c).holds is False
    assert next(f for c, f in found.items() if "Closed form" in c and "P_t" in c).holds is False
    ris = next(f for c, f in found.items() if "no-RIS" in c)
    assert ris.holds is False and "closed_form@pt20_k120" in ris.detail
    assert next(f for c, f in found.items() if "near-optimal" in c).holds is False
    text = summary_markdown(
        cells,
        budget,
        list(found.values()),
        {},
        None,
        [],
        {"finished": "now", "wall_s": 1.0, "trained": 0, "skipped": 0, "failed": 0},
    )
    assert "**does not hold**: MO-PPO > H-PPO" in text
    assert "| MO-PPO / exhaustive |" in text


# ------------------------------------------------------------------------------------------
# end to end (tiny budget) and the command line
# ------------------------------------------------------------------------------------------


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_reproduce_paper_end_to_end_and_resume(tmp_path, monkeypatch):
    monkeypatch.setenv("MARL_ARIS_CACHE", str(tmp_path / "cache"))
    base = load_config(CONFIG, {"scenario.slots": 20})
    budget = tiny_budget()
    out = tmp_path / "out"
    report = reproduce_paper(out, budget, base, torch.device("cpu"), workers=2)
    assert report.failed == []
    for name in ("fig2_reward", "fig3_rate_vs_pt", "fig4_rate_vs_k", "fig5_trajectory"):
        assert (out / f"{name}.csv").is_file()
        png = (out / f"{name}.png").read_bytes()
        assert png.startswith(b"\x89PNG")
    fig2 = _rows(out / "fig2_reward.csv")
    assert list(fig2[0]) == ["method", "seed", "episode", "reward"]
    assert {r["method"] for r in fig2} == {*FIG2_METHODS, "exhaustive"}
    assert sum(r["method"] == "mo_ppo" for r in fig2) == budget.train_episodes
    fig3 = _rows(out / "fig3_rate_vs_pt.csv")
    assert list(fig3[0])[:3] == ["method", "tx_power_dbm", "sum_rate"]
    assert {float(r["tx_power_dbm"]) for r in fig3 if r["method"] == "exhaustive"} == {0.0, 20.0}
    fig4 = _rows(out / "fig4_rate_vs_k.csv")
    assert {int(r["ris_elements"]) for r in fig4 if r["method"] == "closed_form"} == {30, 120}
    fig5 = _rows(out / "fig5_trajectory.csv")
    assert list(fig5[0]) == ["slot", "x", "y"] and [int(r["slot"]) for r in fig5] == [0]
    summary = (out / "summary.md").read_text()
    assert "MO-PPO / exhaustive" in summary and "## The paper's findings" in summary
    assert json.loads((out / "results.json").read_text())["budget"]["name"] == "tiny"

    stored = {p: p.stat().st_mtime_ns for p in (out / "points").rglob("*.json")}
    again = reproduce_paper(out, budget, base, torch.device("cpu"), workers=2)
    assert again.failed == []
    assert {p: p.stat().st_mtime_ns for p in (out / "points").rglob("*.json")} == stored
    assert "0 training runs trained now, 4 found finished" in (out / "summary.md").read_text()


def test_cli_rejects_a_missing_config(tmp_path, capsys):
    assert (
        main(["reproduce", "paper", "--config", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "out")])
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "nope.yaml" in err
    assert not (tmp_path / "out").exists()


def test_cli_rejects_a_misspelt_override(tmp_path, capsys):
    assert (
        main(["reproduce", "paper", "--set", "channel.tx_power_dmb=10", "--out", str(tmp_path / "out")]) == 2
    )
    assert "tx_power_dbm" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_cli_names_every_target_without_loading_the_training_stack():
    code = (
        "import sys, marl_aris.cli as c; c.build_parser(); "
        "assert 'torch' not in sys.modules, 'the CLI parser imported torch'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    from marl_aris.cli.reproduce import TARGET_NAMES
    from marl_aris.reproduce import TARGETS

    assert set(TARGET_NAMES) == set(TARGETS)


def test_reproduce_paper_over_layouts(tmp_path, monkeypatch, capsys):
    """``--layouts 2``: one whole reproduction per layout seed, every method over layouts x
    seeds, each finding as 'holds on X of 2 layouts'; bad values exit 2."""
    from marl_aris.reproduce import TARGET_BUDGETS
    from marl_aris.reproduce import layouts as lay_mod

    monkeypatch.setenv("MARL_ARIS_CACHE", str(tmp_path / "cache"))
    monkeypatch.setitem(TARGET_BUDGETS["paper"], "quick", tiny_budget())
    out = tmp_path / "out"
    rc = main(
        [
            "reproduce",
            "paper",
            "--quick",
            "--layouts",
            "2",
            "--out",
            str(out),
            "--device",
            "cpu",
            "--set",
            "scenario.slots=20",
            "--set",
            "scenario.layout_seed=3",
        ]
    )
    assert rc == 0 and "layouts.md" in capsys.readouterr().out
    assert (out / "layout3" / "summary.md").is_file() and (out / "layout4" / "summary.md").is_file()
    with open(out / "layouts.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == lay_mod.CSV_COLUMNS
    assert {r["layout_seed"] for r in rows} == {"3", "4"}
    # each layout's own reproduction holds the same numbers
    one = json.loads((out / "layout4" / "points" / "closed_form" / "pt20_k120" / "seed0.json").read_text())
    assert any(
        r["method"] == "closed_form"
        and r["layout_seed"] == "4"
        and r["tx_power_dbm"] == "20.0"
        and float(r["reward"]) == one["mean_reward"]
        for r in rows
    )
    md = (out / "layouts.md").read_text()
    assert "of 2 layouts" in md and "| Closed form (hover) | 20 | 120 | 2 |" in md
    for target, n in (("paper", "0"), ("scale", "2")):
        assert main(["reproduce", target, "--layouts", n, "--out", str(tmp_path / "bad")]) == 2
        assert "--layouts" in capsys.readouterr().err and not (tmp_path / "bad").exists()


def test_layout_findings_are_counted():
    from pathlib import Path

    from marl_aris.reproduce.layouts import count_findings
    from marl_aris.reproduce.paper import Report
    from marl_aris.reproduce.tables import Finding

    reports = {
        s: Report(Path("."), [Finding("a", h, ""), Finding("b", None, "")], [], 0.0)
        for s, h in ((0, True), (1, False), (2, True))
    }
    a, b = count_findings(reports, [0, 1, 2])
    assert (a.holds, a.detail) == (False, "holds on 2 of 3 layouts; not on layout seed 1")
    assert b.holds is None and "not measured" in b.detail
