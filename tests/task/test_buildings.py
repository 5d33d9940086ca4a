"""What the agents see of the city (``agents.obs_buildings``, ``agents.state_city_grid``):
hand-built cities with the features worked out by hand, padding, the observations without them
unchanged, a brute-force check on drawn cities, the spaces and PettingZoo's API test."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from pettingzoo.test import parallel_api_test

import marl_aris
from marl_aris.config import load_config
from marl_aris.errors import ConfigError
from marl_aris.sim import BatchedSimulator
from marl_aris.sim.observations import LocalSizes, joint_state, uav_observations
from marl_aris.spec import GroupAction
from marl_aris.task import Task
from marl_aris.task.buildings import CityView

FAST = {"scenario.slots": 4, "scenario.ris_elements": 8, "baseline.los_search_episodes": 2}
S, H = 75.0, 50.0  # LOCAL_SCALE_M and the paper's flight altitude H_R, metres

# The paper's layout (BSs (-35, -35), (35, 35); users (-32, -59), (29, 34), (7, 65); the UAV
# starts at (0, 35)) with five buildings clear of every user and BS. Footprint distances from
# the UAV start, worked out by hand:
#   C x in [-12, -8], y in [38, 42]: gaps (8, 3) -> sqrt(73) = 8.54 m
#   A x in [15, 25], y in [32, 38]: gaps (15, 0) -> 15 m
#   B x in [-4, 4], y in [-10, 10]: gaps (0, 25) -> 25 m (its centre is 35 m away, as D's)
#   D x in [-1, 1], y in [69, 71]: gaps (0, 34) -> 34 m
#   E x in [20, 30], y in [-55, -45]: gaps (20, 80) -> 82.5 m
A, B, C, D, E = (
    [20.0, 35.0, 10.0, 6.0, 30.0],
    [0.0, 0.0, 8.0, 20.0, 60.0],  # above the flight altitude: a no-fly footprint
    [-10.0, 40.0, 4.0, 4.0, 12.0],
    [0.0, 70.0, 2.0, 2.0, 5.0],
    [25.0, -50.0, 10.0, 10.0, 40.0],
)
CITY = {"scenario.buildings": [A, B, C, D, E]}


def _seen(b: list[float], uav: tuple[float, float]) -> list[float]:
    """One building's features as the docs give them: centre offset, sides, height above H_R
    (all / s), present."""
    x, y, w, d, h = b
    return [(x - uav[0]) / S, (y - uav[1]) / S, w / S, d / S, (h - H) / S, 1.0]


EXPECTED = np.array([_seen(b, (0.0, 35.0)) for b in (C, A, B, D, E)] + [[0.0] * 6])
"""six slots from the start: the five buildings nearest footprint first, then padding"""


def test_each_uav_agent_sees_its_nearest_buildings_nearest_footprint_first():
    cfg = load_config("configs/paper.yaml", {**FAST, **CITY, "agents.obs_buildings": 6})
    sim = BatchedSimulator(cfg, 1, seed=0)
    np.testing.assert_allclose(CityView(sim).nearest()[0, 0].numpy(), EXPECTED, atol=1e-6)
    # the joint agent reads them after the paper's 9 values
    task = Task(cfg, sim)
    obs = task.observations()["joint"][0, 0]
    assert obs.shape == (9 + 36,) == (task.groups["joint"].obs_dim,)
    np.testing.assert_allclose(obs[9:].view(6, 6).numpy(), EXPECTED, atol=1e-6)
    torch.testing.assert_close(task.state()[0], obs, rtol=0, atol=0)  # paper inputs: state = obs
    # a UAV agent after the local view; they follow the UAV (one step right: x = 1 m)
    per = load_config(
        "configs/paper.yaml", {**FAST, **CITY, "agents.obs_buildings": 6, "agents.mode": "per_entity"}
    )
    sim = BatchedSimulator(per, 1, seed=0)
    task = Task(per, sim)
    local = LocalSizes.from_config(per.agents).uav_dim
    np.testing.assert_allclose(
        task.observations()["uav"][0, 0, local:].view(6, 6).numpy(), EXPECTED, atol=1e-6
    )
    right = GroupAction(torch.tensor([[[1]]]), torch.zeros(1, 1, 8))  # move 1: +1 m along x
    sim.step(task.decode({"uav": right, "power": _random(task.groups["power"], 1)}))
    moved = np.array([_seen(b, (1.0, 35.0)) for b in (C, A, B, D, E)] + [[0.0] * 6])
    np.testing.assert_allclose(task.observations()["uav"][0, 0, local:].view(6, 6).numpy(), moved, atol=1e-6)


def test_the_city_grid_holds_the_built_volume_per_cell_by_hand():
    # G = 3 over the 150 m area: cells of 50 m, edges -75, -25, 25, 75 (row r along y, column c
    # along x, index 3 r + c). B lies in cell (1, 1); A, C, D in (2, 1); E straddles x = 25 m,
    # 5 m of it in column 1 and 5 m in column 2 of row 0.
    cfg = load_config("configs/paper.yaml", {**FAST, **CITY, "agents.state_city_grid": 3})
    sim = BatchedSimulator(cfg, 1, seed=0)
    cell = 50.0**2
    want = np.zeros(9)
    want[3 * 1 + 1] = 8 * 20 * 60 / cell
    want[3 * 2 + 1] = (10 * 6 * 30 + 4 * 4 * 12 + 2 * 2 * 5) / cell
    want[3 * 0 + 1] = want[3 * 0 + 2] = 5 * 10 * 40 / cell
    np.testing.assert_allclose(CityView(sim).grid()[0].numpy(), want / S, atol=1e-6)
    task = Task(cfg, sim)
    assert task.state_dim == 9 + 9
    np.testing.assert_allclose(task.state()[0, 9:].numpy(), want / S, atol=1e-6)


def test_without_a_city_every_slot_is_padding_and_the_grid_open_ground():
    cfg = load_config(
        "configs/hex8_uav3.yaml", {**FAST, "agents.obs_buildings": 3, "agents.state_city_grid": 4}
    )
    sim = BatchedSimulator(cfg, 2, seed=0)
    task = Task(cfg, sim)
    local = LocalSizes.from_config(cfg.agents).uav_dim
    uav = task.observations()["uav"]
    assert uav.shape == (2, 3, local + 18) and task.groups["uav"].obs_dim == local + 18
    assert not uav[..., local:].any()
    state = task.state()
    base = joint_state(sim).shape[1]
    assert task.state_dim == base + 3 * 18 + 16 and not state[:, base:].any()


@pytest.mark.parametrize("name", ["paper.yaml", "hex8_uav3.yaml", "urban.yaml"])
def test_without_obs_buildings_the_observations_are_those_of_the_local_views(name):
    """``obs_buildings: 0`` and ``state_city_grid: 0`` (the defaults): the observations and the
    state are the views of :mod:`marl_aris.sim.observations` value for value, and their sizes
    the formulas of before, city or not."""
    cfg = load_config(f"configs/{name}", {**FAST, "agents.obs_buildings": 0, "agents.state_city_grid": 0})
    sim = BatchedSimulator(cfg, 2, seed=3)
    task = Task(cfg, sim)
    sim.step(task.decode({n: _random(g, 2) for n, g in task.learning_groups.items()}))
    obs, a = task.observations(), cfg.agents
    rates = None if a.actor_rates else torch.zeros_like(sim.rates)
    torch.testing.assert_close(task.state(), joint_state(sim), rtol=0, atol=0)
    assert task.state_dim == joint_state(sim).shape[1]
    if "joint" in obs:
        torch.testing.assert_close(obs["joint"][:, 0], joint_state(sim, rates), rtol=0, atol=0)
    else:
        sizes = LocalSizes.from_config(a)
        torch.testing.assert_close(obs["uav"], uav_observations(sim, sizes, rates), rtol=0, atol=0)
        assert task.groups["uav"].obs_dim == sizes.uav_dim


def _random(g, N: int, gen: torch.Generator | None = None) -> GroupAction:
    gen = gen or torch.Generator().manual_seed(0)
    move = (
        torch.randint(0, g.num_choices, (N, g.num_agents, g.num_heads), generator=gen)
        if g.num_heads
        else None
    )
    cont = None
    if g.cont_dim:
        low, high = g.bounds(torch.float32, torch.device("cpu"))
        cont = low + (high - low) * torch.rand(N, g.num_agents, g.cont_dim, generator=gen) * 0.999
    return GroupAction(move, cont)


def test_drawn_cities_agree_with_a_brute_force_reading_env_for_env():
    """Resampled urban cities (a new one per env and episode): the nearest buildings are those of
    a plain numpy reading of each env's own boxes, and they change with the city."""
    cfg = load_config("configs/urban_hex8_uav3.yaml", FAST)
    sim = BatchedSimulator(cfg, 3, seed=5)
    k, view = cfg.agents.obs_buildings, CityView(sim)
    first = view.nearest().numpy()
    for n in range(3):
        boxes = sim.boxes[n].numpy()
        real = boxes[boxes[:, 3] > boxes[:, 0]]
        for m, (x, y) in enumerate(sim.uav_xy[n].numpy()):
            gap = np.maximum(real[:, [0, 1]] - [x, y], 0) + np.maximum([x, y] - real[:, [3, 4]], 0)
            order = np.argsort(np.hypot(*gap.T), kind="stable")[:k]
            b = real[order]
            want = np.stack(
                [
                    (b[:, 0] + b[:, 3]) / 2 - x,
                    (b[:, 1] + b[:, 4]) / 2 - y,
                    b[:, 3] - b[:, 0],
                    b[:, 4] - b[:, 1],
                    b[:, 5] - H,
                ],
                -1,
            )
            np.testing.assert_allclose(first[n, m, :, :5], want / S, atol=1e-5)
            assert (first[n, m, :, 5] == 1).all()
    assert not np.array_equal(first[0], first[1])  # every env its own city
    sim.reset(seed=6)
    assert not np.array_equal(view.nearest().numpy(), first)  # and every episode (seen anew)
    # the kept views follow the moves and the new city: equal to views built afresh
    task = Task(cfg, sim)
    for seed in (7, 8):
        for _ in range(3):
            sim.step(task.decode({n: _random(g, 3) for n, g in task.learning_groups.items()}))
            fresh = CityView(sim)
            torch.testing.assert_close(view.nearest(), fresh.nearest(), rtol=0, atol=0)
            torch.testing.assert_close(view.grid(), fresh.grid(), rtol=0, atol=0)
        sim.reset(seed=seed)


def _urban_envs():
    return [
        ("configs/urban_hex8_uav3.yaml", {}),
        ("configs/urban.yaml", {}),
        ("configs/paper.yaml", {**CITY, "agents.obs_buildings": 6, "agents.state_city_grid": 5}),
    ]


@pytest.mark.parametrize("path, over", _urban_envs())
def test_the_spaces_contain_every_observation_and_state(path, over):
    env = marl_aris.parallel_env(path, {**FAST, **over, "scenario.slots": 6})
    rng = np.random.default_rng(0)
    try:
        obs, _ = env.reset(seed=1)
        for step in range(12):  # through a reset: a new city
            for agent, x in obs.items():
                assert env.observation_space(agent).contains(x), (agent, step)
            assert env.state_space.contains(env.state())
            actions = {a: env.action_space(a).sample() for a in env.agents}
            for a in actions:
                env.action_space(a).seed(int(rng.integers(1 << 30)))
            obs, _, _, trunc, _ = env.step(actions)
            if all(trunc.values()):
                obs, _ = env.reset()
    finally:
        env.close()


@pytest.mark.filterwarnings("ignore:reset options:UserWarning")  # the API test passes options
def test_parallel_api_in_an_urban_city():
    env = marl_aris.parallel_env("configs/urban_hex8_uav3.yaml", {**FAST, "scenario.slots": 5})
    parallel_api_test(env, num_cycles=12)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("agents.obs_buildings", -1, "agents.obs_buildings: must be >= 0, got -1"),
        ("agents.state_city_grid", -2, "agents.state_city_grid: must be >= 0, got -2"),
        ("agents.state_city_grid", 65, "agents.state_city_grid: must be at most 64"),
    ],
)
def test_bad_city_view_sizes_are_one_line_config_errors(key, value, message):
    with pytest.raises(ConfigError, match=message) as err:
        load_config("configs/urban.yaml", {key: value})
    assert "\n" not in str(err.value)
