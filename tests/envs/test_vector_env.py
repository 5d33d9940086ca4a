"""The training vector env: group specs, tensors in and out, truncation with final observations,
and equality with N single environments stepped with the same seeds and actions."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from env_scenarios import SCALE_OUT, SHORT

import marl_aris
from marl_aris.config import load_config
from marl_aris.envs.vector import VectorEnv
from marl_aris.spec import GroupAction


def random_group_actions(venv: VectorEnv, gen: torch.Generator) -> dict[str, GroupAction]:
    """Actions in physical units for every group: moves in 0..4, phases in [-pi, pi),
    lambdas in (0.5, 1)."""
    N = venv.num_envs
    out = {}
    for name, spec in venv.groups.items():
        A = spec.num_agents
        move = torch.randint(0, 5, (N, A, spec.num_heads), generator=gen) if spec.num_heads else None
        u = torch.rand(N, A, spec.cont_dim, generator=gen, dtype=venv.sim.dtype)
        low, high = spec.bounds(venv.sim.dtype, venv.device)
        cont = low + (high - low) * u if spec.cont_dim else None
        out[name] = GroupAction(move, cont)
    return out


def to_agent_actions(venv: VectorEnv, actions: dict[str, GroupAction], j: int) -> dict:
    """Environment j's part of the group actions, as the ParallelEnv's per-agent actions."""
    s = venv.sim
    if "joint" in actions:  # parts the variant does not use are not in the group action
        act, n_phase = actions["joint"], venv.groups["joint"].num_angles
        move = act.discrete[j, 0].numpy()
        shape = (s.K,) if s.M == 1 else (s.M, s.K)  # joint_action_space's phase shape
        phase = act.cont[j, 0, :n_phase].numpy().reshape(shape) if n_phase else np.zeros(shape)
        return {
            "joint": {
                "move": int(move[0]) if s.M == 1 else move,
                "phase": phase,
                "power": act.cont[j, 0, n_phase:].numpy(),
            }
        }
    uav, power = actions["uav"], actions["power"]
    out = {
        name: {"move": int(uav.discrete[j, m, 0]), "phase": uav.cont[j, m].numpy()}
        for m, name in enumerate(venv.groups["uav"].agents)
    }
    out.update({name: power.cont[j, p].numpy() for p, name in enumerate(venv.groups["power"].agents)})
    return out


def group_rows(venv: VectorEnv, obs: dict[str, torch.Tensor], j: int) -> dict[str, np.ndarray]:
    """Environment j's observations, by agent name."""
    return {
        agent: obs[name][j, a].numpy()
        for name, spec in venv.groups.items()
        for a, agent in enumerate(spec.agents)
    }


def assert_obs_equal(vec_obs: dict[str, np.ndarray], env_obs: dict[str, np.ndarray]) -> None:
    """Equal up to float32 rounding: bitwise at the paper's size; in larger layouts torch's
    vectorised and scalar loops (batch of N vs of 1) may round the last bit differently."""
    assert vec_obs.keys() == env_obs.keys()
    for agent, o in env_obs.items():
        np.testing.assert_allclose(vec_obs[agent], o, rtol=1e-5, atol=1e-6, err_msg=agent)


# ---------------------------------------------------------------------------------------------
# equality with N single environments
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "overrides",
    [
        {"agents.mode": "joint"},
        {"agents.mode": "per_entity"},
        {**SCALE_OUT, "agents.mode": "per_entity"},
        {**SCALE_OUT, "agents.mode": "joint", "agents.phase_mode": "random"},
    ],
)
def test_vector_env_equals_n_single_envs_with_the_same_seeds(overrides):
    """Environment j of a per-env-RNG batch seeded s is the single env reset with seed s + j,
    through two truncations and the auto-resets that follow them."""
    N, seed = 3, 100
    cfg = load_config(None, {**SHORT, **overrides})
    venv = VectorEnv(cfg, N, seed=seed, per_env_rng=True)
    envs = [marl_aris.parallel_env(cfg) for _ in range(N)]
    obs, state = venv.reset(seed=seed)
    single = [env.reset(seed=seed + j)[0] for j, env in enumerate(envs)]
    for j, env in enumerate(envs):
        assert_obs_equal(group_rows(venv, obs, j), single[j])
        np.testing.assert_allclose(state[j].numpy(), env.state(), rtol=1e-6)
    gen = torch.Generator().manual_seed(0)
    for t in range(2 * cfg.scenario.slots + 1):
        actions = random_group_actions(venv, gen)
        step = venv.step(actions)
        for j, env in enumerate(envs):
            obs_j, rew_j, _, trunc_j, info_j = env.step(to_agent_actions(venv, actions, j))
            assert float(step.reward[j]) == pytest.approx(next(iter(rew_j.values())), rel=1e-5)
            assert bool(step.truncated[j]) == all(trunc_j.values())
            np.testing.assert_allclose(
                step.out.rates[j].numpy(),
                list(next(iter(info_j.values()))["rates"].values()),
                rtol=1e-5,
                atol=1e-6,
            )
            if step.truncated[j]:
                # final observations and state for bootstrapping, then the new episode's
                assert_obs_equal(group_rows(venv, step.final_obs, j), obs_j)
                np.testing.assert_allclose(step.final_state[j].numpy(), env.state(), rtol=1e-5, atol=1e-6)
                obs_j, _ = env.reset()
            assert_obs_equal(group_rows(venv, step.obs, j), obs_j)
            np.testing.assert_allclose(step.state[j].numpy(), env.state(), rtol=1e-5, atol=1e-6)
        assert step.truncated.all() == ((t + 1) % cfg.scenario.slots == 0)


def test_different_seeds_give_different_environments():
    cfg = load_config(None, SHORT)
    venv = VectorEnv(cfg, 2, seed=0, per_env_rng=True)
    venv.reset(seed=0)
    gen = torch.Generator().manual_seed(0)
    step = venv.step(random_group_actions(venv, gen))
    assert step.reward[0] != step.reward[1]
    again = VectorEnv(cfg, 2, seed=0, per_env_rng=True)
    again.reset(seed=0)
    step2 = again.step(random_group_actions(again, torch.Generator().manual_seed(0)))
    torch.testing.assert_close(step.reward, step2.reward, rtol=0, atol=0)


# ---------------------------------------------------------------------------------------------
# groups, shapes and truncation
# ---------------------------------------------------------------------------------------------


def test_group_specs_of_the_paper_and_of_the_variants():
    def groups(over):
        return VectorEnv(load_config(None, over), 2).groups

    joint = groups({})["joint"]
    assert (joint.agents, joint.obs_dim, joint.num_heads, joint.cont_dim, joint.num_angles) == (
        ("joint",),
        9,
        1,
        122,
        120,
    )
    low, _ = joint.bounds(torch.float64, torch.device("cpu"))
    torch.testing.assert_close(
        low[[0, 119, 120, 121]], torch.tensor([-math.pi, -math.pi, 0.5, 0.5], dtype=torch.float64)
    )
    per = groups({"agents.mode": "per_entity"})
    assert (per["uav"].agents, per["uav"].obs_dim, per["uav"].num_heads, per["uav"].cont_dim) == (
        ("uav_0",),
        40,
        1,
        120,
    )
    assert (per["power"].agents, per["power"].obs_dim, per["power"].cont_dim) == (
        ("power_0", "power_1"),
        15,
        1,
    )
    # variants drop the parts they do not use
    hover = groups(
        {
            "agents.mode": "per_entity",
            "agents.trajectory": "hover",
            "agents.phase_mode": "closed_form",
            "system.access": "oma",
        }
    )
    assert hover["uav"].num_heads == 0 and hover["uav"].cont_dim == 0 and not hover["uav"].learns
    assert hover["power"].cont_dim == 0
    assert groups({"system.ris": False})["joint"].cont_dim == 2


def test_tensors_in_and_out_and_truncation_keeps_final_observations():
    cfg = load_config(None, {**SHORT, **SCALE_OUT, "agents.mode": "per_entity"})
    N = 4
    venv = VectorEnv(cfg, N, seed=1)
    obs, state = venv.reset(seed=1)
    assert obs["uav"].shape == (N, 2, 40) and obs["power"].shape == (N, 4, 15)
    assert state.shape == (N, 22)
    gen = torch.Generator().manual_seed(3)
    rewards = torch.zeros(N, dtype=torch.float64)
    for t in range(cfg.scenario.slots):
        step = venv.step(random_group_actions(venv, gen))
        rewards += step.reward
        assert step.reward.shape == (N,) and step.truncated.dtype == torch.bool
        if t < cfg.scenario.slots - 1:
            assert not step.truncated.any() and step.final_obs is None and step.episodes == []
    assert step.truncated.all()
    # final observations: the UAVs where the episode ended, the slot fraction t/T = 1
    final_uav = step.final_obs["uav"]
    torch.testing.assert_close(final_uav[..., :2] * 75.0, step.out.uav_xy, rtol=1e-5, atol=1e-4)
    assert torch.all(final_uav[..., 2] == 1.0)
    torch.testing.assert_close(step.final_state[:, -7:], step.out.rates)
    # observations of the new episodes: UAVs back at the start, t = 0, no rates yet
    torch.testing.assert_close(step.obs["uav"][..., :2] * 75.0, venv.sim.uav_start_xy, rtol=1e-5, atol=1e-4)
    assert torch.all(step.obs["uav"][..., 2] == 0.0) and torch.all(step.state[:, -7:] == 0)
    # one metrics row per finished episode, with the episode's summed reward
    assert [row["episode"] for row in step.episodes] == [1, 2, 3, 4]
    np.testing.assert_allclose([row["reward"] for row in step.episodes], rewards.numpy(), rtol=1e-5)


def test_nan_actions_name_the_group():
    venv = VectorEnv(load_config(None, SHORT), 2)
    venv.reset(seed=0)
    actions = random_group_actions(venv, torch.Generator().manual_seed(0))
    actions["joint"].cont[1, 0, 5] = float("nan")
    with pytest.raises(ValueError, match="agent group 'joint'"):
        venv.step(actions)


@pytest.mark.parametrize(
    "part, index, value",
    [
        ("cont", 5, math.inf),
        ("cont", 16, 1.7),
        ("cont", 17, 0.2),
        ("cont", 3, -4.0),
        ("discrete", 0, 7),
        ("discrete", 0, -1),
    ],
)
def test_actions_outside_their_bounds_name_the_group_before_the_slot(part, index, value):
    """An infinite phase or a lambda of 1.7 used to give NaN rewards, a lambda of 0.2 to be
    applied, a move of 7 to raise an IndexError inside the simulator."""
    venv = VectorEnv(load_config(None, SHORT), 2)
    venv.reset(seed=0)
    actions = random_group_actions(venv, torch.Generator().manual_seed(0))
    getattr(actions["joint"], part)[1, 0, index] = value
    what = "move" if part == "discrete" else "continuous"
    with pytest.raises(ValueError, match=f"agent group 'joint': a {what}"):
        venv.step(actions)
    assert venv.sim.t.tolist() == [0, 0]  # nothing was applied


@pytest.mark.parametrize(
    "extra",
    [
        {},
        {
            "scenario.user_mobility": "random_walk",
            "scenario.user_speed_mps": 2.0,
            "channel.csi_nmse_db": -10.0,
            "agents.phase_mode": "closed_form",
        },
    ],
)
@pytest.mark.parametrize("resample", [False, True])
def test_state_dict_at_an_episode_boundary_resumes_the_same_episodes(resample, extra):
    """The trainer's resume goes through VectorEnv.state_dict / load_state_dict only: a fresh env
    loaded with the state taken after an automatic reset replays that reset and the episode
    after it exactly (layouts resampled from the same generator state included; with moving
    users and imperfect CSI their streams too)."""
    cfg = load_config(None, {**SHORT, "scenario.resample_layout": resample, **extra})
    gen = torch.Generator().manual_seed(0)
    venv = VectorEnv(cfg, 3, seed=5)
    venv.reset(seed=5)
    for _ in range(cfg.scenario.slots):
        actions = random_group_actions(venv, gen)
        step = venv.step(actions)
    assert bool(step.truncated.all()) and venv.slot == 0
    state = venv.state_dict()
    later = [venv.step(actions) for _ in range(3)]
    other = VectorEnv(cfg, 3, seed=99)
    obs, st = other.load_state_dict(state)
    torch.testing.assert_close(obs["joint"], step.obs["joint"], rtol=0, atol=0)
    torch.testing.assert_close(st, step.state, rtol=0, atol=0)
    for want in later:
        got = other.step(actions)
        torch.testing.assert_close(got.out.rates, want.out.rates, rtol=0, atol=0)
        torch.testing.assert_close(got.obs["joint"], want.obs["joint"], rtol=0, atol=0)
    assert other.slot == venv.slot == 3
    venv.close()
    other.close()
