"""Scale-out (issue 7): the scale configs, layout invariants at their sizes, the reduction to the
paper at I = 2, M = 1, UAV separation over whole episodes, ``interference_via_ris`` at scale, the
APIs at larger sizes, zero-shot transfer of a checkpoint across sizes, ``reproduce scale`` and the
scaling benchmark."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from pettingzoo.test import parallel_api_test
from test_simulator import recompute

import marl_aris
from marl_aris.cli import main
from marl_aris.config import config_to_dict, load_config
from marl_aris.config.learner import LEARNER, SCALE_LEARNER
from marl_aris.envs.vector import VectorEnv
from marl_aris.errors import CheckpointError
from marl_aris.physics.mobility import HOVER, MOVES
from marl_aris.reproduce import TARGET_BUDGETS, TARGETS, protocol
from marl_aris.reproduce import scale as scale_mod
from marl_aris.reproduce.scale import (
    CSV_COLUMNS,
    FULL,
    QUICK,
    TRANSFER,
    ScaleBudget,
    ScalePoint,
    reproduce_scale,
)
from marl_aris.run_dir import CHECKPOINT_NAME
from marl_aris.scenario import build_layout
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.train.policy import CheckpointPolicy
from marl_aris.train.trainer import train

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper.yaml"
HEX8, HEX16, LINE4 = (ROOT / "configs" / f"{n}.yaml" for n in ("hex8_uav3", "hex16_uav4", "line4_uav2"))
TINY_TRAIN = {
    "scenario.ris_elements": 4,
    "scenario.slots": 20,
    "train.rollout_slots": 10,
    "train.num_envs": 2,
    "train.episodes": 2,
    "train.epochs": 1,
    "train.minibatch_size": 16,
}
"""one round of two 20-slot episodes, two updates"""
TO_HEX16 = [
    "--set",
    "scenario.layout=hex",
    "--set",
    "scenario.num_cells=16",
    "--set",
    "scenario.num_uavs=4",
    "--set",
    "scenario.num_obstacles=12",
    "--set",
    "agents.mode=per_entity",
]
"""``--set`` arguments that put any run's config at configs/hex16_uav4.yaml's size"""


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def pairwise_min(xy: torch.Tensor) -> torch.Tensor:
    """``[N]`` smallest distance between two UAVs of each environment (``xy [N, M, 2]``)."""
    d = (xy.unsqueeze(1) - xy.unsqueeze(2)).norm(dim=-1)
    return (d + torch.diag_embed(torch.full(xy.shape[:2], math.inf, dtype=xy.dtype))).amin((1, 2))


# ---------------------------------------------------------------------------------------------
# the scale configs
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("path,point", [(HEX8, ScalePoint(8, 3)), (HEX16, ScalePoint(16, 4))])
def test_scale_configs_are_the_paper_config_at_their_size(path, point):
    paper = load_config(PAPER)
    assert config_to_dict(load_config(path)) == config_to_dict(load_config(paper, point.overrides(paper)))


def test_line_config_is_the_paper_config_on_a_line():
    over = {
        "scenario.layout": "line",
        "scenario.num_cells": 4,
        "scenario.num_uavs": 2,
        "scenario.num_obstacles": 7,
        "agents.mode": "per_entity",
        **LEARNER,
        **SCALE_LEARNER,
    }
    assert config_to_dict(load_config(LINE4)) == config_to_dict(load_config(PAPER, over))


@pytest.mark.parametrize(
    "path,cells,uavs,clusters,area",
    [(HEX8, 8, 3, 4, 360.0), (HEX16, 16, 4, 8, 360.0), (LINE4, 4, 2, 2, 290.0)],
)
def test_scale_configs_give_the_layouts_they_document(path, cells, uavs, clusters, area):
    lay = build_layout(load_config(path).scenario)
    assert (lay.num_cells, lay.num_uavs, lay.num_edge_users, lay.area_m) == (cells, uavs, clusters, area)
    assert lay.num_users == cells + clusters
    # the clusters partition every BS into adjacent pairs (a perfect matching at these sizes)
    assert sorted(i for c in lay.clusters for i in c) == list(range(cells))
    for c in lay.clusters:
        assert len(c) == 2 and np.isclose(np.linalg.norm(np.subtract(*lay.bs_xy[list(c)])), 70.0)
    # obstacles at the paper's density over the grown area: 2 per 150 x 150 m
    assert lay.num_obstacles == round(2 * (area / 150.0) ** 2)


@pytest.mark.parametrize("path", [HEX8, HEX16, LINE4])
@pytest.mark.parametrize("layout_seed", [0, 1, 2])
def test_layout_invariants_at_the_config_sizes(path, layout_seed):
    lay = build_layout(load_config(path, {"scenario.layout_seed": layout_seed}).scenario)
    half, r = lay.area_m / 2.0, lay.cell_radius_m
    for xy in (lay.bs_xy, lay.user_xy, lay.obstacles_xy, lay.uav_start_xy):
        assert np.all(np.abs(xy) <= half)
    assert np.all(np.linalg.norm(lay.center_xy - lay.bs_xy, axis=1) <= r)
    d_edge = np.linalg.norm(lay.edge_xy[:, None] - lay.bs_xy[None], axis=-1)  # [F, I]
    assert np.all(d_edge > r)  # every edge user outside every cell
    for f, c in enumerate(lay.clusters):  # ... and near its own cluster's boundary
        assert np.linalg.norm(lay.edge_xy[f] - lay.bs_xy[list(c)].mean(0)) <= r
    d_obs = np.linalg.norm(lay.uav_start_xy[:, None] - lay.obstacles_xy[None], axis=-1)
    assert np.all(d_obs >= lay.forbidden_radius_m)
    d_uav = np.linalg.norm(lay.uav_start_xy[:, None] - lay.uav_start_xy[None], axis=-1)
    assert d_uav[~np.eye(lay.num_uavs, dtype=bool)].min() >= 5.0
    # the obstacles are drawn over the whole grown area, not only the paper's 150 m square
    assert np.abs(lay.obstacles_xy).max() > 75.0


# ---------------------------------------------------------------------------------------------
# reduction to the paper at I = 2, M = 1
# ---------------------------------------------------------------------------------------------


def test_line_layout_with_the_papers_positions_is_the_paper_scenario():
    paper_cfg = load_config(PAPER, {"scenario.ris_elements": 8, "scenario.slots": 10})
    paper = build_layout(paper_cfg.scenario)
    line_cfg = load_config(
        paper_cfg,
        {
            "scenario.layout": "line",
            "scenario.isd_m": math.hypot(70.0, 70.0),
            "scenario.bs_positions": paper.bs_xy.tolist(),
            "scenario.uav_start": [[0.0, 35.0]],
            "scenario.center_users": paper.center_xy.tolist(),
            "scenario.edge_users": paper.edge_xy.tolist(),
            "scenario.obstacles": paper.obstacles_xy.tolist(),
        },
    )
    line = build_layout(line_cfg.scenario)
    assert line.area_m == paper.area_m == 150.0 and line.clusters == paper.clusters == ((0, 1),)
    for a, b in (
        (line.user_xy, paper.user_xy),
        (line.obstacles_xy, paper.obstacles_xy),
        (line.uav_start_xy, paper.uav_start_xy),
        (line.bs_xy, paper.bs_xy),
    ):
        assert np.array_equal(a, b)
    sims = [BatchedSimulator(c, 4, seed=3) for c in (paper_cfg, line_cfg)]
    g = torch.Generator().manual_seed(0)
    for _ in range(10):
        move = torch.randint(0, 5, (4, 1), generator=g)
        theta = (torch.rand(4, 1, 8, generator=g) * 2 - 1) * math.pi
        lam = 0.5 + 0.5 * torch.rand(4, 2, generator=g)
        a, b = (s.step(Action(move, theta, lam)) for s in sims)
        assert torch.equal(a.rates, b.rates) and torch.equal(a.reward, b.reward)
        assert torch.equal(a.uav_xy, b.uav_xy)
    for s in sims:
        s.close()


# ---------------------------------------------------------------------------------------------
# UAV-UAV separation and the other move constraints over whole episodes
# ---------------------------------------------------------------------------------------------


def toward_origin(xy: torch.Tensor) -> torch.Tensor:
    """``[N, M]`` the unit move that brings each UAV closer to (0, 0) (hover once there)."""
    x, y = xy[..., 0], xy[..., 1]
    horizontal = x.abs() >= y.abs()
    move = torch.where(horizontal, torch.where(x > 0, 0, 1), torch.where(y > 0, 2, 3))
    return torch.where((x.abs() < 1) & (y.abs() < 1), HOVER, move)


@pytest.mark.parametrize("path,separation_m", [(HEX16, 20.0), (HEX8, 5.0)])
def test_uavs_keep_their_separation_over_whole_episodes(path, separation_m):
    cfg = load_config(path, {"scenario.ris_elements": 4, "scenario.uav_separation_m": separation_m})
    sim = BatchedSimulator(cfg, 6, seed=0)
    half, d_min = sim.half_area_m, cfg.scenario.forbidden_radius_m
    table = torch.tensor(MOVES, dtype=sim.dtype)
    g = torch.Generator().manual_seed(1)
    separation_cancels = 0
    for t in range(sim.T):
        # envs 0-2 fly every UAV to the centre (they must meet), envs 3-5 move at random
        move = torch.cat([toward_origin(sim.uav_xy[:3]), torch.randint(0, 5, (3, sim.M), generator=g)])
        before = sim.uav_xy.clone()
        proposed = before + cfg.scenario.step_m * table[move]
        out = sim.step(Action(move, torch.zeros(6, sim.M, sim.K), torch.full((6, sim.I), 0.7)))
        assert torch.all(pairwise_min(out.uav_xy) >= separation_m - 1e-9), f"slot {t}"
        assert torch.all(out.uav_xy.abs() <= half)
        assert torch.all((out.uav_xy.unsqueeze(2) - sim.obstacles_xy.unsqueeze(1)).norm(dim=-1) >= d_min)
        # a cancelled move leaves the UAV where it was, and is flagged; hovering never is
        v = out.safety_violation
        assert torch.equal(out.uav_xy[v], before[v]) and not torch.any(v & (move == HOVER))
        moved = ~v & (move != HOVER)
        assert torch.equal(out.uav_xy[moved], proposed[moved])
        # cancellations the separation rule explains: too near another UAV's current or proposed
        # position
        self_inf = torch.diag_embed(torch.full((6, sim.M), math.inf, dtype=sim.dtype))
        near = [
            ((proposed.unsqueeze(2) - p.unsqueeze(1)).norm(dim=-1) + self_inf).amin(-1) < separation_m
            for p in (before, proposed)
        ]
        separation_cancels += int((v & (near[0] | near[1])).sum())
    assert separation_cancels > 0  # the rule was exercised, not only never needed
    sim.close()


# ---------------------------------------------------------------------------------------------
# interference through the RIS at scale
# ---------------------------------------------------------------------------------------------


def test_interference_via_ris_at_scale_matches_the_equations():
    over = {"scenario.ris_elements": 6, "channel.dtype": "complex128"}
    outs = {}
    for via in (False, True):
        cfg = load_config(HEX8, {**over, "system.interference_via_ris": via})
        sim = BatchedSimulator(cfg, 5, seed=2)
        lam = np.linspace(0.55, 0.95, sim.I)
        theta = (
            torch.rand(5, sim.M, sim.K, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
            * 2
            * math.pi
            - math.pi
        )
        out = sim.step(Action(sim.hover(), theta, torch.tensor(np.tile(lam, (5, 1)))))
        np.testing.assert_allclose(out.rates.numpy(), recompute(sim, out, lam, via), rtol=1e-9)
        outs[via] = out
        sim.close()
    # the same slot (same seed): the edge users' rates do not depend on the switch (to float64
    # rounding: without it the RIS sum contracts the edge users' block alone), every centre
    # user's does (its interferers now reach it through three ARIS as well)
    I = 8
    np.testing.assert_allclose(
        outs[False].rates[:, I:].numpy(), outs[True].rates[:, I:].numpy(), rtol=1e-12, atol=0
    )
    assert torch.all(outs[False].rates[:, :I] != outs[True].rates[:, :I])


# ---------------------------------------------------------------------------------------------
# the APIs at larger sizes
# ---------------------------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore:reset options:UserWarning")  # the API test passes options
def test_parallel_env_api_at_hex16_uav4():
    env = marl_aris.parallel_env(HEX16, {"scenario.ris_elements": 4, "scenario.slots": 6})
    parallel_api_test(env, num_cycles=8)  # through a truncation
    clustered = [f"power_{i}" for i in range(16)]
    assert env.possible_agents == clustered + [f"uav_{m}" for m in range(4)]
    obs, _ = env.reset(seed=0)
    assert {a: o.shape for a, o in obs.items()} == {
        **{a: (15,) for a in clustered},
        **{f"uav_{m}": (40,) for m in range(4)},
    }
    assert env.state().shape == (2 * 4 + 4 * 12 + 16 + 24,)
    obs, rewards, term, trunc, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    # power_credit: served -- each power agent its own BS's part, the UAV agents the team reward
    out = env._env.last
    assert len({rewards[f"uav_{m}"] for m in range(4)}) == 1
    assert rewards["uav_0"] == pytest.approx(float(out.reward[0]))
    own = env.sim.bs_rewards(out)[0]
    assert [rewards[a] for a in clustered] == pytest.approx(own.tolist())
    assert len(infos["uav_3"]["rates"]) == 24 and "prior_logits" in infos["uav_3"]


def test_vector_env_groups_at_hex16_uav4():
    venv = VectorEnv(load_config(HEX16, {"scenario.ris_elements": 4}), 3, seed=0)
    obs, state = venv.reset(seed=0)
    assert obs["power"].shape == (3, 16, 15) and obs["uav"].shape == (3, 4, 40)
    assert state.shape == (3, venv.state_dim) and venv.state_dim == 96
    assert torch.all(torch.isfinite(obs["power"])) and torch.all(torch.isfinite(obs["uav"]))
    venv.close()


# ---------------------------------------------------------------------------------------------
# zero-shot transfer of a checkpoint across sizes
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def hex8_run(tmp_path_factory):
    """A tiny per-entity run on configs/hex8_uav3.yaml."""
    out = tmp_path_factory.mktemp("hex8")
    torch.set_num_threads(1)
    train(load_config(HEX8, TINY_TRAIN), out, device="cpu", progress=False)
    return out


def test_a_paper_size_checkpoint_evaluates_at_hex16_uav4(tmp_path, capsys):
    run = tmp_path / "paper_pe"
    train(load_config(PAPER, {**TINY_TRAIN, "agents.mode": "per_entity"}), run, device="cpu", progress=False)
    rc = main(
        [
            "evaluate",
            str(run / CHECKPOINT_NAME),
            "--policy",
            "checkpoint",
            "--episodes",
            "2",
            "--json",
            *TO_HEX16,
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["episodes"] == 2
    assert set(out["mean_rates"]) == {f"c{i}" for i in range(16)} | {f"f{f}" for f in range(8)}
    assert math.isfinite(out["mean_reward"]) and out["mean_sum_rate"] > 0


def test_a_hex8_checkpoint_acts_for_every_agent_at_hex16(hex8_run, capsys):
    cfg16 = load_config(HEX16, {k: v for k, v in TINY_TRAIN.items() if k.startswith("scenario")})
    policy = CheckpointPolicy(hex8_run / CHECKPOINT_NAME, cfg16)
    sim = BatchedSimulator(cfg16, 3, seed=4)
    policy.reset(sim, 0)
    for _ in range(5):
        a, again = policy.act(sim), policy.act(sim)
        ch = sim.draw_channels(sim.uav_xy)  # los_residual phases depend on the slot's positions
        a, again = (x._replace(theta=sim.phases(ch, x.theta)) for x in (a, again))
        assert all(torch.equal(x, y) for x, y in zip(a, again))  # deterministic
        assert a.move.shape == (3, 4) and torch.all((a.move >= 0) & (a.move < 5))
        assert a.theta.shape == (3, 4, 4) and torch.all(a.theta.abs() <= math.pi)
        assert a.lam.shape == (3, 16) and torch.all((a.lam > 0.5) & (a.lam < 1.0))  # all 16 BSs
        sim.step(a)
    sim.close()
    # the same through the CLI, with the users the 16-cell layout implies
    rc = main(
        [
            "evaluate",
            str(hex8_run),
            "--policy",
            "checkpoint",
            "--episodes",
            "2",
            "--json",
            "--set",
            "scenario.num_cells=16",
            "--set",
            "scenario.num_uavs=4",
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and len(out["mean_rates"]) == 24


def test_agent_id_features_tie_a_checkpoint_to_its_size(tmp_path, capsys):
    run = tmp_path / "ids"
    train(
        load_config(HEX8, {**TINY_TRAIN, "agents.agent_id_features": True}), run, device="cpu", progress=False
    )
    with pytest.raises(CheckpointError, match="does not fit"):
        CheckpointPolicy(
            run / CHECKPOINT_NAME,
            load_config(run / "config.yaml", {"scenario.num_cells": 16, "scenario.num_uavs": 4}),
        )
    rc = main(["evaluate", str(run), "--policy", "checkpoint", "--episodes", "1", *TO_HEX16])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "does not fit" in err


# ---------------------------------------------------------------------------------------------
# reproduce scale
# ---------------------------------------------------------------------------------------------


def test_budgets_train_the_transfer_sizes():
    assert TARGETS["scale"] is reproduce_scale and TARGET_BUDGETS["scale"] == scale_mod.BUDGETS
    assert FULL.train_episodes == 750 and FULL.seeds >= 3  # the paper's N
    for b in (FULL, QUICK):
        assert set(TRANSFER) <= set(b.trained) <= set(b.points)
        assert b.headline() == TRANSFER and TRANSFER in b.transfers()
        assert all(a != c for a, c in b.transfers())
    assert ScalePoint(4, 2).overrides(load_config(PAPER))["scenario.num_obstacles"] == 4


TINY_SCALE = ScaleBudget(
    "tiny",
    seeds=1,
    train_episodes=2,
    eval_episodes=2,
    points=(ScalePoint(2, 1), ScalePoint(4, 2)),
    trained=(ScalePoint(2, 1), ScalePoint(4, 2)),
)
"""two small sizes, both trained for two episodes, each checkpoint also at the other size"""


def test_reproduce_scale_end_to_end_and_resumable(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(TARGET_BUDGETS["scale"], "quick", TINY_SCALE)
    out = tmp_path / "scale"
    rc = main(
        [
            "reproduce",
            "scale",
            "--quick",
            "--out",
            str(out),
            "--device",
            "cpu",
            "--set",
            "scenario.slots=10",
            "--set",
            "scenario.ris_elements=4",
        ]
    )
    assert rc == 0 and "scale.md" in capsys.readouterr().out
    with open(out / "scale.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS
    got = {(r["method"], r["num_cells"], r["num_uavs"], r["trained_num_cells"]) for r in rows}
    assert got == {
        ("closed_form", "2", "1", ""),
        ("no_ris", "2", "1", ""),
        ("closed_form", "4", "2", ""),
        ("no_ris", "4", "2", ""),
        ("los", "2", "1", ""),
        ("los", "4", "2", ""),
        ("los_edge_users", "2", "1", ""),
        ("los_edge_users", "4", "2", ""),
        ("los_superposed", "2", "1", ""),
        ("los_superposed", "4", "2", ""),
        ("closed_form_superposed", "2", "1", ""),
        ("closed_form_superposed", "4", "2", ""),
        ("mo_ppo", "2", "1", "2"),
        ("mo_ppo", "4", "2", "4"),
        ("mo_ppo_zero_shot", "4", "2", "2"),
        ("mo_ppo_zero_shot", "2", "1", "4"),
    }
    for r in rows:
        users = int(r["num_users"])
        assert users == (3 if r["num_cells"] == "2" else 6)
        assert math.isclose(float(r["sum_rate_per_user"]) * users, float(r["sum_rate"]), rel_tol=1e-9)
        assert 0.0 <= float(r["qos_satisfaction"]) <= 1.0
    assert (out / "scale.png").stat().st_size > 0
    md = (out / "scale.md").read_text()
    assert "Zero-shot transfer: trained at I = 2, M = 1, evaluated at I = 4, M = 2" in md
    # a second call recomputes nothing: no evaluation, no training
    monkeypatch.setattr(protocol, "run_episodes", lambda *a, **k: pytest.fail("re-evaluated"))
    report = reproduce_scale(
        out,
        TINY_SCALE,
        load_config(PAPER, {"scenario.slots": 10, "scenario.ris_elements": 4}),
        torch.device("cpu"),
    )
    assert not report.failed and (out / "scale.md").read_text().count("|") == md.count("|")


# ---------------------------------------------------------------------------------------------
# the scaling benchmark
# ---------------------------------------------------------------------------------------------


def test_scaling_benchmark_quick_writes_rows_and_exponents(tmp_path):
    """The scaling benchmark's smoke run: every job of the ``scale`` table in its own
    subprocess, the fitted exponents, the files (no figure is checked: benchmarks, not timed
    tests)."""
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "scaling.py"),
            "--quick",
            "--tables",
            "scale",
            "--json",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    result = json.loads(proc.stdout)
    assert [(r["I"], r["M"]) for r in result["rows"]] == [(2, 1), (4, 2)]
    for r in result["rows"]:
        assert not any(k.endswith("_error") for k in r), r
        for key in ("sim_us", "vector_us", "train_us", "startup_s", "startup_cached_s", "mem_per_env_mb"):
            assert r[key] >= 0, key
        assert r["sim_peak_rss_mb"] > 0 and r["train_peak_rss_mb"] > 0
    fit = result["exponents"]["scale"]
    assert fit["x"] == "I M" and all(math.isfinite(fit[k]) for k in ("sim_us", "vector_us", "train_us"))
    assert json.loads((tmp_path / "scaling.json").read_text())["rows"] == result["rows"]
    assert "**scale**" in (tmp_path / "scaling.md").read_text()
