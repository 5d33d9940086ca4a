"""The PettingZoo ParallelEnv: API conformance, agents and spaces, seeding, the paper's state,
action checking, truncation, and supersuit's vector wrappers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import supersuit as ss
from env_scenarios import SCALE_OUT, SHORT
from pettingzoo.test import parallel_api_test, parallel_seed_test

import marl_aris
from marl_aris.envs.parallel_env import ENV_NAME, ArisCompNomaParallelEnv
from marl_aris.envs.spaces import ActionMapper

KNOWN = {
    "scenario.layout": "explicit",
    "scenario.bs_positions": [[-35, -35], [35, 35]],
    "scenario.center_users": [[-30, -30], [30, 40]],
    "scenario.edge_users": [[40, -40]],
    "scenario.obstacles": [[10, 10], [-50, 50]],
    "scenario.uav_start": [[0, 35]],
}
"""the paper's sizes (I = 2, M = 1, O = 2, one edge user) at positions fixed by hand"""


def make(overrides: dict | None = None, **kwargs) -> ArisCompNomaParallelEnv:
    return marl_aris.parallel_env(None, {**SHORT, **(overrides or {})}, **kwargs)


def random_actions(env, rng: np.random.Generator) -> dict:
    """One random action per live agent, drawn from ``rng`` (not from the spaces' own RNGs)."""
    out = {}
    for agent in env.agents:
        space = env.action_space(agent)
        if agent.startswith("power"):
            out[agent] = rng.uniform(0.5, 1.0, size=1).astype(np.float32)
            continue
        K = space["phase"].shape[-1]
        if agent == "joint":
            M = env.sim.M
            move = int(rng.integers(5)) if M == 1 else rng.integers(5, size=M)
            out[agent] = {
                "move": move,
                "phase": rng.uniform(-4, 4, space["phase"].shape),
                "power": rng.uniform(0.5, 1.0, space["power"].shape),
            }
        else:
            out[agent] = {"move": int(rng.integers(5)), "phase": rng.uniform(-4, 4, K)}
    return out


def _joint(move=4, phase=None, power=(0.8, 0.8), K=16) -> dict:
    return {
        "joint": {"move": move, "phase": np.zeros(K) if phase is None else phase, "power": np.asarray(power)}
    }


def rollout(env, seed: int, steps: int, action_seed: int = 0):
    """Observations, rewards and infos of ``steps`` slots of random actions."""
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    traj = [obs]
    for _ in range(steps):
        obs, rew, _, trunc, info = env.step(random_actions(env, rng))
        traj.append((obs, rew, info))
        if all(trunc.values()):
            obs, _ = env.reset()
            traj.append(obs)
    return traj


# ---------------------------------------------------------------------------------------------
# PettingZoo conformance
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["joint", "per_entity"])
@pytest.mark.filterwarnings("ignore:reset options:UserWarning")  # the API test passes options
def test_parallel_api_at_the_paper_size(mode):
    env = make({"agents.mode": mode})
    parallel_api_test(env, num_cycles=30)  # more than T = 10: runs through truncation


@pytest.mark.parametrize("mode", ["joint", "per_entity"])
@pytest.mark.filterwarnings("ignore:reset options:UserWarning")  # the API test passes options
def test_parallel_api_at_a_scale_out_size(mode):
    env = make({**SCALE_OUT, "agents.mode": mode})
    parallel_api_test(env, num_cycles=30)


def test_parallel_seed_test():
    parallel_seed_test(lambda: make({"agents.mode": "per_entity"}), num_cycles=20)


def test_metadata_and_render_modes():
    env = make(render_mode="ansi")
    assert env.metadata["name"] == ENV_NAME == "aris_comp_noma_v0"
    env.reset(seed=0)
    first = env.render()
    assert first.startswith("slot 0/10") and "uav_0 at (0.0, 35.0) m" in first
    env.step(random_actions(env, np.random.default_rng(0)))
    text = env.render()
    assert text.startswith("slot 1/10") and "reward" in text and "f0" in text
    with pytest.raises(ValueError, match="render_mode"):
        make(render_mode="rgb")


# ---------------------------------------------------------------------------------------------
# agents and spaces
# ---------------------------------------------------------------------------------------------


def test_joint_mode_agent_and_spaces_are_the_papers():
    env = make({"scenario.ris_elements": 120})
    assert env.possible_agents == ["joint"]
    obs_space = env.observation_space("joint")
    assert obs_space.shape == (9,)  # 2 + O + I + sum C_i + F (paper Sec. III-A)
    act = env.action_space("joint")
    assert act["move"].n == 5
    assert act["phase"].shape == (120,)
    np.testing.assert_allclose(
        [act["phase"].low.min(), act["phase"].high.max()], [-math.pi, math.pi], rtol=1e-6
    )
    assert act["power"].shape == (2,)
    np.testing.assert_array_equal(act["power"].low, 0.5)
    np.testing.assert_array_equal(act["power"].high, 1.0)
    assert env.state_space.shape == (9,)
    assert np.isinf(obs_space.high[-3:]).all()  # rates: no finite upper bound


def test_joint_mode_with_several_uavs_uses_multidiscrete_moves():
    env = make(SCALE_OUT)
    act = env.action_space("joint")
    np.testing.assert_array_equal(act["move"].nvec, [5, 5])
    assert act["phase"].shape == (2, 16)
    assert act["power"].shape == (4,)  # the clustered BSs 0..3; BS 4 has no lambda
    # 2M + M*O + I + U = 4 + 6 + 5 + 7
    assert env.observation_space("joint").shape == (22,)


def test_per_entity_agents_and_spaces():
    env = make({"agents.mode": "per_entity"})
    assert env.possible_agents == ["power_0", "power_1", "uav_0"]
    assert env.action_space("power_0").shape == (1,)
    uav = env.action_space("uav_0")
    assert set(uav.spaces) == {"move", "phase"} and uav["move"].n == 5
    assert uav["phase"].shape == (16,)
    assert env.observation_space("power_0").shape == (15,)
    assert env.observation_space("uav_0").shape == (40,)
    # the spaces are built once: the same object on every call
    assert env.observation_space("uav_0") is env.observation_space("uav_0")
    assert env.action_space("power_1") is env.action_space("power_1")


def test_per_entity_observation_size_does_not_depend_on_the_layout():
    small = make({"agents.mode": "per_entity"})
    big = make({**SCALE_OUT, "agents.mode": "per_entity"})
    assert big.possible_agents == ["power_0", "power_1", "power_2", "power_3", "uav_0", "uav_1"]
    for kind, agent in (("power", "power_0"), ("uav", "uav_0")):
        assert small.observation_space(agent).shape == big.observation_space(f"{kind}_1").shape
    assert big.state_space.shape == (22,)
    obs, _ = big.reset(seed=0)
    assert {a: o.shape for a, o in obs.items()} == {
        **{f"power_{i}": (15,) for i in range(4)},
        "uav_0": (40,),
        "uav_1": (40,),
    }


@pytest.mark.parametrize(
    "overrides",
    [
        {"agents.mode": "joint"},
        {"agents.mode": "per_entity"},
        {**SCALE_OUT, "agents.mode": "per_entity"},
        {**SCALE_OUT, "agents.mode": "per_entity", "agents.agent_id_features": True},
        {"agents.mode": "per_entity", "system.access": "oma", "scenario.step_m": 5.0},
    ],
)
def test_observations_and_state_stay_inside_their_spaces(overrides):
    # 5 m steps for 40 slots reach the walls and obstacles: clearances and offsets at their limits
    env = make({**overrides, "scenario.slots": 40, "scenario.step_m": 5.0})
    for item in rollout(env, seed=3, steps=45):
        obs = item if isinstance(item, dict) else item[0]
        for agent, o in obs.items():
            space = env.observation_space(agent)
            assert o.dtype == np.float32 and space.contains(o), (agent, o, space)
        assert env.state_space.contains(env.state())


def test_observations_at_the_edge_of_the_area_stay_inside_their_spaces():
    # 5 m steps straight up from (0, 35) reach the wall y = L/2 = 75 m after 8 slots
    for mode in ("joint", "per_entity"):
        env = make({"agents.mode": mode, "scenario.step_m": 5.0})
        env.reset(seed=0)
        for _ in range(10):
            acts = {a: {"move": 3, "phase": np.zeros(16)} for a in env.agents if "uav" in a}
            acts.update({a: np.array([0.7]) for a in env.agents if "power" in a})
            if mode == "joint":
                acts = _joint(move=3)
            obs, *_ = env.step(acts)
            for agent, o in obs.items():
                assert env.observation_space(agent).contains(o), (agent, o)
        assert env.sim.uav_xy[0, 0].tolist() == [0.0, 75.0]


# ---------------------------------------------------------------------------------------------
# seeding
# ---------------------------------------------------------------------------------------------


def _flat(traj) -> np.ndarray:
    parts = []
    for item in traj:
        obs = item if isinstance(item, dict) else item[0]
        parts += [o.ravel() for o in obs.values()]
        if not isinstance(item, dict):
            parts.append(np.asarray(list(item[1].values()), dtype=np.float32))
    return np.concatenate(parts)


@pytest.mark.parametrize("mode", ["joint", "per_entity"])
def test_same_seed_same_actions_give_identical_trajectories(mode):
    a = rollout(make({"agents.mode": mode}), seed=11, steps=20)
    b = rollout(make({"agents.mode": mode}), seed=11, steps=20)
    np.testing.assert_array_equal(_flat(a), _flat(b))
    assert [x[2] for x in a if isinstance(x, tuple)] == [x[2] for x in b if isinstance(x, tuple)]


def test_different_seeds_give_different_trajectories():
    a, b = _flat(rollout(make(), 11, 5)), _flat(rollout(make(), 12, 5))
    assert a.shape == b.shape and not np.array_equal(a, b)


def test_reset_with_the_same_seed_replays_the_episode():
    env = make({"agents.mode": "per_entity"})
    first, second = rollout(env, 5, 8), rollout(env, 5, 8)
    np.testing.assert_array_equal(_flat(first), _flat(second))


def test_resampled_layouts_follow_the_seed():
    over = {"scenario.resample_layout": True}
    env_a, env_b = make(over), make(over)
    env_a.reset(seed=1)
    env_b.reset(seed=1)
    np.testing.assert_array_equal(env_a.sim.user_xy.numpy(), env_b.sim.user_xy.numpy())
    env_b.reset(seed=2)
    assert not np.array_equal(env_a.sim.user_xy.numpy(), env_b.sim.user_xy.numpy())


# ---------------------------------------------------------------------------------------------
# the paper's state, rewards and infos
# ---------------------------------------------------------------------------------------------


def test_joint_observation_is_the_papers_state_element_by_element():
    env = make(KNOWN)
    obs, infos = env.reset(seed=0)
    L = 150.0
    d = lambda p, q: math.dist(p, q) / L  # noqa: E731
    expected0 = [0 / 75, 35 / 75, d((0, 35), (10, 10)), d((0, 35), (-50, 50)), 0.75, 0.75, 0, 0, 0]
    np.testing.assert_allclose(obs["joint"], expected0, rtol=1e-6)
    assert infos["joint"]["t"] == 0 and infos["joint"]["sum_rate"] == 0.0  # reset infos: step's keys
    assert infos["joint"]["lambdas"] == {"power_0": 0.75, "power_1": 0.75}
    action = {"joint": {"move": 1, "phase": np.zeros(16), "power": np.array([0.6, 0.9])}}
    obs, rew, term, trunc, infos = env.step(action)  # move right by step_m = 1 m
    info = infos["joint"]
    rates = [info["rates"][u] for u in ("c0", "c1", "f0")]
    expected1 = [1 / 75, 35 / 75, d((1, 35), (10, 10)), d((1, 35), (-50, 50)), 0.6, 0.9, *rates]
    np.testing.assert_allclose(obs["joint"], expected1, rtol=1e-6)
    np.testing.assert_array_equal(env.state(), obs["joint"])
    # eq. 12 from the infos: R_sum (1 - violations / |U|) - K_viol xi
    zeta = sum(info["qos_violation"].values())
    assert info["sum_rate"] == pytest.approx(sum(rates), rel=1e-6)
    assert rew["joint"] == pytest.approx(sum(rates) * (1 - zeta / 3), rel=1e-5)
    assert info["qos_violation"] == {u: r <= (0.2 if u == "f0" else 0.5) for u, r in info["rates"].items()}
    assert info["safety_violation"] == {"uav_0": False}
    assert set(info["sic_ok"]) == {"f0"} and info["t"] == 1
    assert info["lambdas"] == pytest.approx({"power_0": 0.6, "power_1": 0.9})
    assert term == {"joint": False} and trunc == {"joint": False}


def test_an_unsafe_move_is_cancelled_flagged_and_penalised():
    # the UAV starts 10.5 m right of an obstacle (d_min = 10 m): moving left enters its disk
    env = make({**KNOWN, "scenario.uav_start": [[20.5, 10]], "system.k_viol": 7.0})
    env.reset(seed=0)
    act = {"joint": {"move": 0, "phase": np.zeros(16), "power": np.array([0.8, 0.8])}}
    obs, rew, _, _, infos = env.step(act)
    info = infos["joint"]
    assert info["safety_violation"] == {"uav_0": True}
    np.testing.assert_allclose(obs["joint"][:2], [20.5 / 75, 10 / 75], rtol=1e-6)
    zeta = sum(info["qos_violation"].values())
    assert rew["joint"] == pytest.approx(info["sum_rate"] * (1 - zeta / 3) - 7.0, rel=1e-5)


def test_per_entity_agents_share_the_team_reward_and_global_state():
    env = make({"agents.mode": "per_entity"})
    env.reset(seed=0)
    _, rew, _, _, infos = env.step(random_actions(env, np.random.default_rng(1)))
    assert len(set(rew.values())) == 1
    assert infos["power_0"] == infos["uav_0"] and infos["power_0"] is not infos["uav_0"]
    state = env.state()
    assert state.shape == (9,)
    np.testing.assert_allclose(state[-3:], list(infos["uav_0"]["rates"].values()), rtol=1e-6)


def test_truncation_after_T_slots_without_termination():
    env = make()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for t in range(10):
        _, _, term, trunc, infos = env.step(random_actions(env, rng))
        assert term == {"joint": False}
        assert trunc == {"joint": t == 9}
    assert env.agents == [] and infos["joint"]["t"] == 10
    with pytest.raises(RuntimeError, match="reset"):
        env.step(_joint())
    env.reset()
    assert env.agents == ["joint"]


# ---------------------------------------------------------------------------------------------
# actions: checking, wrapping, variants
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "action, message",
    [
        (_joint(phase=np.full(16, np.nan)), "agent 'joint': NaN in 'phase'"),
        (_joint(phase=np.full(16, np.inf)), "agent 'joint': an infinite value in 'phase'"),
        (_joint(power=(0.8, np.nan)), "agent 'joint': NaN in 'power'"),
        (_joint(power=(0.8, 0.4)), r"agent 'joint': 'power' must lie in \[0.5, 1\]"),
        (_joint(power=(0.8, 1.2)), r"agent 'joint': 'power' must lie in \[0.5, 1\]"),
        (_joint(move=5), "agent 'joint': 'move' must be an integer in 0..4"),
        (_joint(move=float("nan")), "agent 'joint': NaN in 'move'"),
        (_joint(phase=np.zeros(15)), r"agent 'joint': 'phase' needs shape \(16,\), got \(15,\)"),
        ({"joint": [0, 1]}, "agent 'joint': the action must be a dict"),
        ({"joint": {"move": 0, "phase": np.zeros(16)}}, "agent 'joint': the action misses power"),
        ({}, "missing agents"),
    ],
)
def test_bad_joint_actions_raise_value_errors_naming_the_agent(action, message):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_bad_per_entity_actions_name_the_agent():
    env = make({"agents.mode": "per_entity"})
    env.reset(seed=0)
    good = {
        "power_0": np.array([0.7]),
        "power_1": np.array([0.7]),
        "uav_0": {"move": 4, "phase": np.zeros(16)},
    }
    for agent, bad, message in [
        ("power_1", np.array([np.nan]), "agent 'power_1': NaN in the power split"),
        ("power_0", np.array([0.45]), r"agent 'power_0': the power split must lie in \[0.5, 1\]"),
        ("uav_0", {"move": 4, "phase": np.full(16, np.nan)}, "agent 'uav_0': NaN in 'phase'"),
        ("uav_0", {"move": -1, "phase": np.zeros(16)}, "agent 'uav_0': 'move' must be an integer in 0..4"),
    ]:
        with pytest.raises(ValueError, match=message):
            env.step({**good, agent: bad})
    with pytest.raises(ValueError, match=r"unknown agents \['uav_7'\]"):
        env.step({**good, "uav_7": good["uav_0"]})
    env.step(good)  # the rejected actions did not advance the slot
    assert env.sim.t.tolist() == [1]


def test_finite_phases_are_wrapped_into_minus_pi_pi():
    rng = np.random.default_rng(0)
    phase = rng.uniform(-math.pi, math.pi, 16)
    shifted = phase + 2 * math.pi * rng.integers(-3, 4, 16)
    a, b = make(), make()
    a.reset(seed=4)
    b.reset(seed=4)
    _, ra, *_ = a.step(_joint(phase=phase))
    _, rb, *_ = b.step(_joint(phase=shifted))
    assert ra["joint"] == pytest.approx(rb["joint"], rel=1e-5)
    wrapped = ActionMapper(b._env.task).phases(["joint"], [shifted], (16,))[0]
    assert wrapped.dtype == np.float32
    assert ((wrapped >= -math.pi - 1e-6) & (wrapped <= math.pi + 1e-6)).all()
    np.testing.assert_allclose(wrapped, phase, atol=1e-5)


def test_variants_ignore_the_parts_they_do_not_use():
    # hover: the UAV never moves; oma: the lambdas in the state stay at system.initial_lam
    env = make({"agents.trajectory": "hover", "system.access": "oma"})
    env.reset(seed=0)
    for move in range(5):
        obs, *_ = env.step(_joint(move=move, power=(0.55, 0.95)))
        np.testing.assert_allclose(obs["joint"][:2], [0.0, 35 / 75], rtol=1e-6)
        np.testing.assert_allclose(obs["joint"][4:6], [0.75, 0.75])
    # random phases: the phase part of the action does not change the outcome
    over = {"agents.phase_mode": "random"}
    a, b = make(over), make(over)
    a.reset(seed=9)
    b.reset(seed=9)
    _, ra, *_ = a.step(_joint(phase=np.zeros(16)))
    _, rb, *_ = b.step(_joint(phase=np.full(16, 2.0)))
    assert ra == rb


# ---------------------------------------------------------------------------------------------
# supersuit
# ---------------------------------------------------------------------------------------------


def test_supersuit_vector_wrappers_on_the_joint_env():
    """The joint env (one agent: a homogeneous agent set) goes through supersuit's vector
    wrappers, autoreset and terminal observations included."""
    env = make()
    venv = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=0, base_class="gymnasium")
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (2, 9) and venv.num_envs == 2
    action = {
        "move": np.array([1, 4]),
        "phase": np.zeros((2, 16), np.float32),
        "power": np.full((2, 2), 0.8, np.float32),
    }
    for _ in range(10):
        obs, rew, term, trunc, infos = venv.step(action)
        assert obs.shape == (2, 9) and rew.shape == (2,) and not term.any()
    assert trunc.all() and "terminal_observation" in infos[0]
    np.testing.assert_allclose(infos[0]["terminal_observation"][:2], [10 / 75, 35 / 75], rtol=1e-6)
    np.testing.assert_allclose(obs[:, :2], [[0, 35 / 75]] * 2, rtol=1e-6)  # reset after T
    # the two copies were seeded 0 and 1 by concat_vec_envs: different fading
    assert rew[0] != rew[1]


def test_supersuit_cannot_vectorise_per_entity_agents_with_different_spaces():
    env = make({"agents.mode": "per_entity"})
    with pytest.raises(AssertionError, match="observation spaces not consistent"):
        ss.pettingzoo_env_to_vec_env_v1(env)


def test_step_before_reset_is_refused_like_after_truncation():
    env = make()
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(_joint())
    assert env.sim.t.tolist() == [0]
    raw = marl_aris.gym_env(None, SHORT)  # the env itself, without gymnasium.make's wrappers
    with pytest.raises(RuntimeError, match="call reset"):
        raw.step(_joint()["joint"])


@pytest.mark.parametrize("seed", [-1, 2**64 + 5, "3", 3.0, True])
def test_reset_seeds_must_be_non_negative_64_bit_integers(seed):
    with pytest.raises(ValueError, match="seed must be None or an integer"):
        make().reset(seed=seed)


@pytest.mark.parametrize(
    "action, message",
    [
        (_joint(phase=np.zeros((4, 4))), r"'phase' needs shape \(16,\), got \(4, 4\)"),
        (_joint(power=[[0.7], [0.7]]), r"'power' needs shape \(2,\), got \(2, 1\)"),
        (_joint(phase=np.ones(16) * 1j), "'phase' must be real numbers of shape \\(16,\\), got complex"),
        (_joint(phase=[[0, 1], [2]]), "agent 'joint': 'phase' must be real numbers of shape"),
        (_joint(move=2.0), r"'move' must be an integer in 0..4 .*got 2.0"),
    ],
)
def test_actions_must_have_their_space_shape_and_real_numbers(action, message):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="agent 'joint': " + message.replace("agent 'joint': ", "")):
        env.step(action)


def test_two_uav_phases_are_checked_by_shape_not_by_size():
    """With M = 2 the joint phase is (M, K): a transposed (K, M) array or a flat (M K,) one has the
    right size but would send phases to the wrong elements."""
    env = make(SCALE_OUT)
    env.reset(seed=0)
    K = env.sim.K
    good = {"move": np.array([4, 4]), "phase": np.zeros((2, K)), "power": np.full(4, 0.7)}
    env.step({"joint": good})
    for phase in (np.zeros((K, 2)), np.zeros(2 * K)):
        with pytest.raises(ValueError, match=rf"'phase' needs shape \(2, {K}\)"):
            env.step({"joint": {**good, "phase": phase}})


def test_per_entity_actions_mix_scalars_and_arrays_and_name_the_agent_at_fault():
    env = make({**SCALE_OUT, "agents.mode": "per_entity"})
    env.reset(seed=0)
    K = env.sim.K
    good = {
        "power_0": 0.7,
        "power_1": np.array([0.7]),
        "power_2": [0.6],
        "power_3": np.float32(0.9),
        "uav_0": {"move": 1, "phase": np.zeros(K)},
        "uav_1": {"move": np.int64(2), "phase": np.zeros(K)},
    }
    env.step(good)  # a plain number, a (1,) array and a list all stand for Box(1)
    for agent, bad, message in [
        ("power_2", np.array([0.3]), r"agent 'power_2': the power split must lie in \[0.5, 1\]"),
        ("power_1", np.array([0.7, 0.7]), r"agent 'power_1': the power split needs shape \(1,\)"),
        ("uav_1", {"move": 2.0, "phase": np.zeros(K)}, "agent 'uav_1': 'move' must be an integer"),
        ("uav_1", {"move": 7, "phase": np.zeros(K)}, "agent 'uav_1': 'move' must be an integer"),
    ]:
        with pytest.raises(ValueError, match=message):
            env.step({**good, agent: bad})


@pytest.mark.parametrize(
    "over", [{"scenario.clusters": []}, {"scenario.layout": "line", "scenario.num_cells": 1}]
)
@pytest.mark.parametrize("mode", ["joint", "per_entity"])
def test_a_layout_without_clusters_has_no_power_agents_and_steps(over, mode):
    env = make({**over, "agents.mode": mode})
    env.reset(seed=0)
    assert not any(a.startswith("power_") for a in env.agents)
    for _ in range(3):
        env.step({a: env.action_space(a).sample() for a in env.agents})
    env.close()


# ---------------------------------------------------------------------------------------------
# API edge cases refused, the same in the ParallelEnv and the Gymnasium env (one codec)
# ---------------------------------------------------------------------------------------------

BAD_JOINT = [
    (_joint(move=True), r"'move' must be real numbers of shape \(1,\), got booleans"),
    (_joint(move=np.bool_(False)), "'move' must be real numbers .*got booleans"),
    (_joint(power=(True, 0.7)), None),  # a bool inside a tuple: read as 1.0, a valid lambda
    (_joint(power=np.array([True, True])), "'power' must be real numbers .*got booleans"),
    (_joint(phase=np.zeros(16, dtype=bool)), "'phase' must be real numbers .*got booleans"),
    (
        _joint(phase=np.ma.masked_array(np.zeros(16), mask=[True] + [False] * 15)),
        "'phase' is a numpy masked array",
    ),
    (
        {"joint": {**_joint()["joint"], "power": np.ma.masked_array([0.7, 0.7])}},
        "'power' is a numpy masked array",
    ),
    ({"joint": {**_joint()["joint"], "speed": 3}}, "unknown action keys 'speed'"),
]


@pytest.mark.parametrize("action, message", [b for b in BAD_JOINT if b[1] is not None])
@pytest.mark.parametrize("api", ["pettingzoo", "gymnasium"])
def test_booleans_masked_arrays_and_extra_keys_are_refused_naming_the_agent(api, action, message):
    env = make() if api == "pettingzoo" else marl_aris.gym_env(None, SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="agent 'joint': " + message):
        env.step(action if api == "pettingzoo" else action["joint"])
    assert env.sim.t.tolist() == [0]  # nothing was applied


def test_per_entity_booleans_and_extra_keys_name_the_agent():
    env = make({"agents.mode": "per_entity"})
    env.reset(seed=0)
    good = {"power_0": np.array([0.7]), "power_1": 0.7, "uav_0": {"move": 4, "phase": np.zeros(16)}}
    for agent, bad, message in [
        ("power_1", True, "agent 'power_1': the power split must be real numbers .*got booleans"),
        ("uav_0", {"move": True, "phase": np.zeros(16)}, "agent 'uav_0': 'move' .*got booleans"),
        (
            "uav_0",
            {"move": 4, "phase": np.zeros(16), "power": 0.7},
            "agent 'uav_0': unknown action keys 'power'",
        ),
    ]:
        with pytest.raises(ValueError, match=message):
            env.step({**good, agent: bad})
    env.step(good)


@pytest.mark.parametrize("api", ["pettingzoo", "gymnasium"])
def test_reset_options_and_numpy_integer_seeds_in_both_envs(api):
    env = make() if api == "pettingzoo" else marl_aris.gym_env(None, SHORT)
    first = env.reset(seed=np.int64(3))[0]
    again = env.reset(seed=3, options={})[0]
    if api == "pettingzoo":
        first, again = first["joint"], again["joint"]
    np.testing.assert_array_equal(first, again)
    with pytest.warns(UserWarning, match="reset options 'layout' ignored"):
        env.reset(seed=0, options={"layout": "hex"})
    with pytest.raises(ValueError, match="reset options must be None or a dict"):
        env.reset(seed=0, options=["x"])
    with pytest.raises(ValueError, match="seed must be None or an integer"):
        env.reset(seed=np.bool_(True))
