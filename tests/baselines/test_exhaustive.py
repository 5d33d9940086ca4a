"""Exhaustive search: DP optimality on hand-made maps, legality, plan consistency, cache."""

import itertools

import pytest
import torch

from baselines.exhaustive import ExhaustivePolicy, best_path, plan
from marl_aris.config import load_config
from marl_aris.evaluation import run_episodes
from marl_aris.physics.mobility import MOVES

NEG = float("-inf")


def _walk(moves, start):
    i, j = start
    cells = []
    for m in moves:
        dx, dy = MOVES[m]
        i, j = i + int(dy), j + int(dx)
        cells.append((i, j))
    return cells


def test_dp_matches_brute_force_on_a_small_map():
    g = torch.Generator().manual_seed(3)
    r = torch.rand(3, 4, generator=g, dtype=torch.float64)
    r[1, 2] = NEG  # an illegal cell
    T, start = 4, (0, 0)
    moves, value = best_path(r, start, T)
    best = NEG
    for seq in itertools.product(range(5), repeat=T):
        total = 0.0
        for i, j in _walk(seq, start):
            if not (0 <= i < 3 and 0 <= j < 4) or r[i, j] == NEG:
                total = NEG
                break
            total += float(r[i, j])
        best = max(best, total)
    assert value == pytest.approx(best)
    assert sum(float(r[c]) for c in _walk(moves.tolist(), start)) == pytest.approx(best)


def test_dp_walks_to_the_best_cell_and_stays_around_walls():
    r = torch.zeros(5, 5, dtype=torch.float64)
    r[4, 4] = 10.0
    r[:4, 2] = NEG  # a wall with a gap in the bottom row
    moves, value = best_path(r, (0, 0), 20)
    cells = _walk(moves.tolist(), (0, 0))
    assert all(r[c] != NEG for c in cells)
    assert cells[-1] == (4, 4)
    assert value == pytest.approx(10.0 * (20 - 8 + 1))  # at (4, 4) after slot 8 of 20, then hover


@pytest.fixture
def small_cfg():
    return load_config(
        "configs/paper.yaml",
        {
            "baseline.grid_m": 10.0,
            "baseline.mc_samples": 8,
            "scenario.slots": 30,
        },
    )


def test_plan_path_is_legal_and_consistent(small_cfg, tmp_path, monkeypatch):
    monkeypatch.setenv("MARL_ARIS_CACHE", str(tmp_path))
    p = plan(small_cfg)
    half = 75.0
    assert p.moves.shape == (30,) and p.path.shape == (30, 2)
    assert torch.all(p.path.abs() <= half)
    step = torch.diff(torch.cat([torch.tensor([[0.0, 35.0]], dtype=torch.float64), p.path]), dim=0)
    assert torch.all(step.abs().sum(1) <= 1.0 + 1e-9)  # unit moves or hover
    # the summed map along the path is the reported expected return
    ix = torch.searchsorted(p.xs, p.path[:, 0].contiguous())
    iy = torch.searchsorted(p.ys, p.path[:, 1].contiguous())
    assert float(p.reward_map[iy, ix].sum()) == pytest.approx(p.expected_return)
    assert list((tmp_path / "exhaustive").glob("*.pt"))  # cached
    again = plan(small_cfg)
    assert torch.equal(again.moves, p.moves)


def test_exhaustive_policy_beats_hover_closed_form(small_cfg, tmp_path, monkeypatch):
    monkeypatch.setenv("MARL_ARIS_CACHE", str(tmp_path))
    from baselines import ClosedFormPolicy

    ex = run_episodes(small_cfg, ExhaustivePolicy(), 32, seed=5).reward.mean()
    cf = run_episodes(small_cfg, ClosedFormPolicy(), 32, seed=5).reward.mean()
    assert ex >= cf - 1.0  # moving optimally can only help (hover is one of its paths)


def test_multi_uav_plan_is_per_uav_coordinate_descent(tmp_path, monkeypatch, caplog):
    """M = 2: one plan per UAV, each the best path on its own map (the other UAV hovering where
    its path ends), cached and checked like a one-UAV plan, and the policy labelled approximate."""
    import logging

    from baselines.exhaustive import (
        MULTI_LABEL,
        MultiUavPlan,
        cache_path,
        plan_digest,
        uav_grid,
        uav_reward_maps,
    )
    from marl_aris.scenario.build import build_layout

    monkeypatch.setenv("MARL_ARIS_CACHE", str(tmp_path))
    cfg = load_config(
        None,
        {
            "scenario.layout": "line",
            "scenario.num_cells": 2,
            "scenario.num_uavs": 2,
            "scenario.slots": 12,
            "baseline.grid_m": 10.0,
            "baseline.mc_samples": 4,
        },
    )
    p = plan(cfg)
    assert isinstance(p, MultiUavPlan) and len(p.plans) == 2 and p.path.shape == (12, 2, 2)
    torch.testing.assert_close(p.hover_xy, p.path[-1])
    layout = build_layout(cfg.scenario)
    for m, one in enumerate(p.plans):
        moves, value = best_path(one.reward_map, uav_grid(cfg, layout, m).start_ij, 12)
        assert torch.equal(moves, one.moves) and value == one.expected_return
    # the last UAV's map was computed with the other hovering where its final path ends
    again = uav_reward_maps(
        load_config(cfg, {"agents.phase_mode": "learned", "agents.trajectory": "learned"}),
        layout,
        0,
        p.hover_xy,
        [1],
    )[0]
    torch.testing.assert_close(again.reward_map, p.plans[1].reward_map)
    # cached: read back whole, a damaged file recomputed
    digest = plan_digest(
        load_config(cfg, {"agents.phase_mode": "learned", "agents.trajectory": "learned"}), layout, 0
    )
    file = cache_path(digest)
    assert file.exists()
    assert torch.equal(plan(cfg).path, p.path)
    data = torch.load(file, weights_only=True)
    data["hover_xy"] = data["hover_xy"] + 1.0
    torch.save(data, file)
    with caplog.at_level(logging.WARNING, logger="marl_aris.exhaustive"):
        assert torch.equal(plan(cfg).path, p.path)
    assert "hover_xy is not where the paths end" in caplog.text
    policy = ExhaustivePolicy()
    stats = run_episodes(cfg, policy, 2, seed=1)
    assert policy.variant == MULTI_LABEL and stats.reward.shape == (2,)


def test_coarse_map_is_interpolated_at_the_true_coordinates():
    # a 10 m grid from x = 0 ends at +-70 m while the 1 m move grid ends at +-75 m: a linear map
    # must come back exactly inside the coarse extent and be held at its edge outside
    from baselines.exhaustive import _axis, bilinear

    cx, cy = _axis(0.0, 75.0, 10.0), _axis(35.0, 75.0, 10.0)
    xs, ys = _axis(0.0, 75.0, 1.0), _axis(35.0, 75.0, 1.0)
    coarse = (cx.view(1, -1) + 2.0 * cy.view(-1, 1)).double()
    fine = bilinear(coarse, cx, cy, xs, ys)
    inside_x, inside_y = xs.abs() <= 70.0, (ys >= cy[0]) & (ys <= cy[-1])
    expect = xs.view(1, -1) + 2.0 * ys.view(-1, 1)
    assert torch.allclose(fine[inside_y][:, inside_x], expect[inside_y][:, inside_x])
    assert torch.allclose(
        fine[:, xs > 70.0],
        70.0 + 2.0 * ys.clamp(cy[0], cy[-1]).view(-1, 1).expand(-1, int((xs > 70.0).sum())),
    )


def test_with_moving_users_it_is_the_per_slot_best_move(small_cfg, tmp_path, monkeypatch):
    """Moving users: no plan (nothing cached); every slot the legal move whose expected reward
    at the users' current positions is highest; it moves toward better positions and so earns
    at least what hovering earns."""
    from baselines import ClosedFormPolicy
    from baselines.exhaustive import GreedyPlanner
    from marl_aris.sim.simulator import BatchedSimulator

    monkeypatch.setenv("MARL_ARIS_CACHE", str(tmp_path))
    cfg = load_config(small_cfg, {"scenario.user_mobility": "random_walk", "scenario.user_speed_mps": 1.0})
    policy = ExhaustivePolicy()
    ex = run_episodes(cfg, policy, 16, seed=5)
    assert policy.variant == "per-slot best move"
    cf = run_episodes(cfg, ClosedFormPolicy(), 16, seed=5)
    assert not list(tmp_path.glob("exhaustive/*.pt"))
    assert ex.safety_violations.sum() == 0  # illegal moves are never chosen
    assert ex.reward.mean() >= cf.reward.mean() - 1.0
    # the choice is the argmax of the planner's expected rewards: from a corner next to the
    # area's edge it never picks the move out of the area
    sim = BatchedSimulator(load_config(cfg, {"scenario.uav_start": [[75.0, 75.0]]}), 2)
    moves = GreedyPlanner(sim, 0).moves()
    assert moves.shape == (2, 1) and not set(moves.flatten().tolist()) & {1, 3}  # right, up
