"""The ``los_map`` baseline: LOS co-phasing of the clear paths, a map of the city, legal paths;
and exhaustive search's map with blockage."""

from __future__ import annotations

import math

import pytest
import torch

from baselines.exhaustive import ExhaustivePolicy, legal_mask, map_phases, plan, reward_map, uav_grid
from baselines.los import LosPolicy
from baselines.los_map import LosMapPolicy
from marl_aris.config import load_config
from marl_aris.evaluation import run_episodes
from marl_aris.physics.fading import steering_vector
from marl_aris.physics.ris import reflection
from marl_aris.scenario.build import build_layout
from marl_aris.sim.simulator import BatchedSimulator

PAPER = "configs/paper.yaml"
F64 = torch.float64
SMALL = {"baseline.grid_m": 5.0, "baseline.mc_samples": 4, "baseline.los_search_episodes": 2}
"""a coarse map and a short lambda search (the tests' budget)"""
SCREEN = [3.0, 50.0, 8.0, 8.0, 40.0]
"""a 40 m building (below the 50 m flight altitude) across the hop from the paper's UAV start
(0, 35, 50) to its edge user f0 (6.5, 65.3, 0): that hop is blocked at the start"""
CITY = {"channel.blockage": True, "channel.nlos_excess_db": 20.0}


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MARL_ARIS_CACHE", str(tmp_path))


def _paper(extra: dict | None = None):
    return load_config(PAPER, {**SMALL, "channel.dtype": "complex128", **(extra or {})})


def _pure_los(sim: BatchedSimulator):
    """The slot's channels at the UAVs' positions with every fading draw zero (pure LOS)."""
    return sim.draw_channels(sim.uav_xy, torch.zeros(sim.num_envs, sim.noise.width, dtype=sim.cdtype))


def test_without_a_city_or_blockage_the_phases_are_los():
    for extra in ({}, {"scenario.buildings": [SCREEN]}):  # no city; a city without blockage
        sim = BatchedSimulator(_paper(extra), 3, seed=2, prefetch=False)
        sim.uav_xy = torch.tensor([[[0.0, 35.0]], [[-20.0, 10.0]], [[30.0, -40.0]]], dtype=F64)
        ch = sim.draw_channels(sim.uav_xy)
        assert ch.blocked_br is None
        torch.testing.assert_close(map_phases(sim, "los_map")(ch), sim.los_phases(sim.uav_xy), rtol=0, atol=0)
    # with every hop clear the unblocked-path rule is the free-space one
    sim = BatchedSimulator(_paper(), 2, prefetch=False)
    clear = (torch.zeros(2, sim.I, sim.M, dtype=torch.bool), torch.zeros(2, sim.M, sim.U, dtype=torch.bool))
    torch.testing.assert_close(sim.los_phases(sim.uav_xy, None, 1, clear), sim.los_phases(sim.uav_xy))


def test_a_blocked_bs_hop_leaves_the_other_members_path_co_phased():
    """The paper's CoMP cluster (BSs 0 and 1 to f0) with BS 0's hop blocked: the phases co-phase
    BS 1's line-of-sight path exactly (every term of its sum in phase, |sum| = K), which the
    free-space rule (the eigenvector of both paths) does not."""
    sim = BatchedSimulator(_paper(), 1, prefetch=False)
    sim.uav_xy = torch.tensor([[[-20.0, 10.0]]], dtype=F64)
    blocked_br = torch.tensor([[[True], [False]]])
    blocked_ru = torch.zeros(1, 1, sim.U, dtype=torch.bool)
    theta = sim.los_phases(sim.uav_xy, None, 1, (blocked_br, blocked_ru))
    sin_w, _ = _pure_los(sim).link_geometry  # [1, M, I + U]
    path = steering_vector(sin_w[0, 0, 1], sim.K) * steering_vector(
        sin_w[0, 0, 2 * sim.I], sim.K
    )  # f0: user I
    assert (path * reflection(theta[0, 0])).sum().abs().item() == pytest.approx(sim.K, rel=1e-9)
    blind = sim.los_phases(sim.uav_xy)
    assert (path * reflection(blind[0, 0])).sum().abs().item() < 0.99 * sim.K


def test_targets_skip_edge_users_that_no_clear_path_reaches():
    sim = BatchedSimulator(load_config("configs/hex8_uav3.yaml"), 1, prefetch=False)
    I, M, F = sim.I, sim.M, sim.F
    nearest = sim.target_clusters(sim.uav_xy, F)  # [1, M, F], nearest first
    none_br = torch.zeros(1, I, M, dtype=torch.bool)
    ru = torch.zeros(1, M, sim.U, dtype=torch.bool)
    assert torch.equal(sim.open_targets(sim.uav_xy, 2, none_br, ru), nearest[..., :2])
    ru[0, 0, I + nearest[0, 0, 0]] = True  # ARIS 0's hop to its nearest edge user is blocked
    got = sim.open_targets(sim.uav_xy, 2, none_br, ru)
    assert got[0, 0].tolist() == nearest[0, 0, 1:3].tolist()
    assert torch.equal(got[0, 1:], nearest[0, 1:, :2])
    # every BS hop of ARIS 1 blocked: it reaches no edge user; keeps the nearest two
    br = none_br.clone()
    br[0, :, 1] = True
    assert sim.open_targets(sim.uav_xy, 2, br, ru)[0, 1].tolist() == nearest[0, 1, :2].tolist()
    # only one reachable: its phase front fills both places
    ru[0, 2, I:] = True
    ru[0, 2, I + nearest[0, 2, 3]] = False
    assert sim.open_targets(sim.uav_xy, 2, none_br, ru)[0, 2].tolist() == [int(nearest[0, 2, 3])] * 2


SHADE = [8.5, 50.0, 6.0, 6.0, 40.0]
"""a 40 m building across the hop from (10, 35, 50), the point where the paper's exhaustive search
hovers in free space (with this test's budget), to edge user f0 (6.5, 65.3, 0); the hop from the
start (0, 35) passes beside it"""


def test_exhaustive_map_and_plan_hold_the_blockage():
    """The building blocks f0's hop at exhaustive search's free-space hover point: the map there
    drops (a Rayleigh hop with 20 dB NLoS loss; far more under the LOS rule, which has nothing
    left to co-phase), the start, whose hops it does not cross, keeps its value, and the plan
    (M = 1, a fixed layout) hovers elsewhere."""
    free = _paper({"scenario.slots": 40})
    city = _paper({"scenario.slots": 40, "scenario.buildings": [SHADE], **CITY})
    p_free, p_city = plan(free), plan(city)
    assert p_free.path[-1].tolist() == [10.0, 35.0]
    assert (p_city.path[-1] - p_free.path[-1]).norm() >= 5.0
    sim = BatchedSimulator(city, 2, prefetch=False)
    hops = sim.blocked_hops(torch.tensor([[[10.0, 35.0]], [[0.0, 35.0]]], dtype=sim.dtype))
    assert hops[0, 0].tolist() == [False] * 4 + [True] and not hops[1].any()
    xs, ys = torch.tensor([10.0, 0.0], dtype=F64), torch.tensor([35.0], dtype=F64)
    r_free, r_city = reward_map(free, xs, ys, 0), reward_map(city, xs, ys, 0)
    assert r_city[0, 0] < r_free[0, 0] - 0.2
    assert r_city[0, 1] == pytest.approx(float(r_free[0, 1]), rel=1e-6)
    los_free = reward_map(free, xs, ys, 0, phases="los_map")
    los_city = reward_map(city, xs, ys, 0, phases="los_map")
    assert los_city[0, 0] < los_free[0, 0] - 3.0
    assert los_city[0, 1] == pytest.approx(float(los_free[0, 1]), rel=1e-6)


def _episode(cfg, policy, episodes=2, seed=5):
    """Per-episode rewards, and every slot's positions and f0 hop states ``[T, N, ...]``."""
    xy, blocked, safety = [], [], []

    def hook(sim, out, start):
        xy.append(out.uav_xy.clone())
        blocked.append(out.blocked_ru[:, :, -1].clone())
        safety.append(out.safety_violation.clone())

    stats = run_episodes(cfg, policy, episodes, seed=seed, hook=hook)
    return stats, torch.stack(xy), torch.stack(blocked), torch.stack(safety)


def test_los_map_leaves_the_blocked_spot_that_los_hovers_in():
    cfg = _paper({"scenario.slots": 80, "scenario.buildings": [SCREEN], **CITY})
    los, xy_los, blocked_los, _ = _episode(cfg, LosPolicy())
    mapped, xy, blocked, safety = _episode(cfg, LosMapPolicy())
    assert blocked_los.all()  # los hovers at the start, behind the screen
    assert not blocked[-40:].any() and not safety.any()  # los_map ends in the clear
    assert (xy[-1] - xy_los[-1]).norm(dim=-1).min() > 5.0
    assert mapped.reward.mean() > los.reward.mean() + 100.0


def test_paths_keep_clear_of_buildings_at_the_flight_altitude():
    """In free space the plan flies from the start (0, 35) east along y = 35 to (30, 35); a
    no-fly building (60 m, above the 50 m altitude; without blockage, so it only forbids flight)
    on that line: the plan's cells are legal (d_min from its footprint, outside the forbidden
    disks), the UAV flies around it and the episode cancels no move."""
    tall = [15.0, 35.0, 4.0, 4.0, 60.0]  # footprint [13, 17] x [33, 37]
    cfg = _paper({"scenario.slots": 80, "scenario.buildings": [tall]})
    layout = build_layout(cfg.scenario)
    grid = uav_grid(cfg, layout, 0)
    gx, gy = torch.meshgrid(grid.xs, grid.ys, indexing="xy")
    gap2 = ((gx - 15.0).abs() - 2.0).clamp_min(0) ** 2 + ((gy - 35.0).abs() - 2.0).clamp_min(0) ** 2
    assert not legal_mask(cfg, layout, grid.xs, grid.ys)[gap2 < 10.0**2].any()
    _, xy, _, safety = _episode(cfg, LosMapPolicy(), episodes=1)
    assert not safety.any()
    x, y = xy[:, 0, 0, 0], xy[:, 0, 0, 1]
    gap2 = ((x - 15.0).abs() - 2.0).clamp_min(0) ** 2 + ((y - 35.0).abs() - 2.0).clamp_min(0) ** 2
    assert gap2.min() >= 10.0**2 - 1e-6
    assert x[-1] > 17.0 and (y - 35.0).abs().max() >= 12.0  # past the building, around it


def test_resampled_cities_plan_per_environment_and_repeat():
    cfg = load_config(
        "configs/urban.yaml",
        {**SMALL, "baseline.grid_m": 10.0, "baseline.mc_samples": 2, "scenario.slots": 20},
    )
    policy = LosMapPolicy()
    first = run_episodes(cfg, policy, 3, seed=7)
    assert policy.path.shape == (20, 3, 1, 2)  # one plan per environment's city
    assert len({tuple(p.path[-1].tolist()) for p in policy.plans}) > 1
    again = run_episodes(cfg, LosMapPolicy(), 3, seed=7)
    assert first.reward.tolist() == again.reward.tolist()
    exhaustive = ExhaustivePolicy()
    run_episodes(cfg, exhaustive, 2, seed=7)
    assert exhaustive.moves.shape == (20, 2)


def test_several_uavs_plan_in_turn():
    cfg = load_config(
        "configs/line4_uav2.yaml",
        {
            **SMALL,
            "baseline.grid_m": 10.0,
            "baseline.mc_samples": 2,
            "scenario.slots": 15,
            "scenario.city": "urban",
            "channel.blockage": True,
        },
    )
    policy = LosMapPolicy()
    stats = run_episodes(cfg, policy, 1, seed=3)
    assert policy.path.shape == (15, 1, 2, 2)
    assert policy.plans[0].rounds >= 1 and math.isfinite(float(stats.reward[0]))
    for p in policy.plans[0].plans:  # each UAV's path through legal cells of its own map
        ix = torch.searchsorted(p.xs, p.path[:, 0].contiguous())
        iy = torch.searchsorted(p.ys, p.path[:, 1].contiguous())
        assert torch.isfinite(p.reward_map[iy, ix]).all()
        assert float(p.reward_map[iy, ix].sum()) == pytest.approx(p.expected_return)
