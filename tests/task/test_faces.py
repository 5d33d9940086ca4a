"""One task behind every face: driven with the same actions from the same config and seed, the
PettingZoo ParallelEnv, the Gymnasium env (joint mode), the training ``VectorEnv``, the TorchRL
env and a trained policy's view see equal observations, priors and per-agent rewards
(docs/environments.md, "One task, every face")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import marl_aris
from marl_aris.config import load_config
from marl_aris.envs.vector import VectorEnv
from marl_aris.spec import GroupAction
from marl_aris.task import Task

pytest.importorskip("torchrl")
from marl_aris.envs.torchrl_env import ArisTorchRLEnv  # noqa: E402

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
FAST = {"scenario.slots": 4, "scenario.ris_elements": 8, "baseline.los_search_episodes": 2}
"""few slots, a small RIS and a short lambda search keep it fast (the task does not depend on
them)"""
CASES = {
    "hex8_uav3": ("hex8_uav3.yaml", {}),  # as shipped: power_credit served, priors, los_residual
    "hex8_uav3_team": ("hex8_uav3.yaml", {"agents.power_credit": "team"}),
    "paper": ("paper.yaml", {}),
    # in a city the UAV agents see their nearest buildings and the state holds the city grid
    "urban_hex8_uav3": ("urban_hex8_uav3.yaml", {}),
    "urban": ("urban.yaml", {"agents.actor_rates": True}),  # the paper's actor inputs: gym obs = state
}
SEED, STEPS = 7, 3


def _cfg(case):
    name, over = CASES[case]
    return load_config(CONFIGS / name, {**FAST, **over})


def _actions(task: Task, N: int, gen: torch.Generator) -> dict[str, GroupAction]:
    """Random group actions in the groups' bounds (float32, as a policy emits them)."""
    out = {}
    for name, g in task.learning_groups.items():
        A = g.num_agents
        move = torch.randint(0, g.num_choices, (N, A, g.num_heads), generator=gen) if g.num_heads else None
        cont = None
        if g.cont_dim:
            low, high = g.bounds(torch.float32, torch.device("cpu"))
            cont = low + (high - low) * torch.rand(N, A, g.cont_dim, generator=gen)
            cont[..., : g.num_angles] = cont[..., : g.num_angles].clamp(max=np.float32(np.pi) * 0.999)
        out[name] = GroupAction(move, cont)
    return out


def _agent_actions(task: Task, actions: dict[str, GroupAction]) -> dict:
    """Environment 0 of group actions -> the ParallelEnv's ``{agent: action}``."""
    c, M, K, out = task.contract, task.sim.M, task.sim.K, {}
    unused = np.zeros((M, K), np.float32)  # the env always takes K phases; phase_mode los ignores them
    if "joint" in task.groups:
        g, a = task.groups["joint"], actions["joint"]
        phase = a.cont[0, 0, : g.num_angles].numpy().reshape(M, -1) if g.num_angles else unused
        out["joint"] = {
            "move": a.discrete[0, 0].numpy() if M > 1 else int(a.discrete[0, 0, 0]),
            "phase": phase[0] if M == 1 else phase,
            "power": a.cont[0, 0, g.num_angles :].numpy(),
        }
        return out
    for m, agent in enumerate(c.uav_agents):
        out[agent] = {
            "move": int(actions["uav"].discrete[0, m, 0]),
            "phase": actions["uav"].cont[0, m].numpy() if actions["uav"].cont is not None else unused[m],
        }
    for p, agent in enumerate(c.power_agents):
        out[agent] = actions["power"].cont[0, p].numpy()
    return out


def _flat(task: Task, actions: dict[str, GroupAction]) -> dict[str, torch.Tensor]:
    """Group actions -> the TorchRL env's flat actions (a move m as the value m + 0.5)."""
    out = {}
    for name, a in actions.items():
        parts = [] if a.discrete is None else [a.discrete.float() + 0.5]
        out[name] = torch.cat(parts + ([] if a.cont is None else [a.cont]), -1)
    return out


def _with_actions(td, task: Task, actions: dict[str, GroupAction]):
    return td.update({name: {"action": a} for name, a in _flat(task, actions).items()})


def _team_or_own(venv: VectorEnv, step) -> dict[str, torch.Tensor]:
    """group -> ``[N, A]`` the VectorEnv's reward of every agent: its own where its group has
    one, else the team reward."""
    return {
        name: step.agent_rewards.get(name, step.reward.unsqueeze(1).expand(-1, g.num_agents))
        for name, g in venv.task.learning_groups.items()
    }


@pytest.mark.parametrize("case", sorted(CASES))
def test_one_env_the_parallel_env_vector_env_and_torchrl_env_agree(case):
    cfg = _cfg(case)
    if case.startswith("urban"):  # the city views are on (configs/urban*.yaml)
        assert cfg.agents.obs_buildings and cfg.agents.state_city_grid
    venv = VectorEnv(cfg, 1, seed=SEED)
    penv = marl_aris.parallel_env(cfg)
    tenv = ArisTorchRLEnv(cfg, num_envs=1, seed=SEED)
    gen = torch.Generator().manual_seed(0)
    try:
        task = venv.task
        obs, _ = venv.reset(seed=SEED)
        pobs, pinfo = penv.reset(seed=SEED)
        td = tenv.reset()
        groups = task.learning_groups
        for step_index in range(STEPS + 1):
            logits, means = venv.prior_logits(), venv.prior_means()
            for name, g in groups.items():
                for a, agent in enumerate(g.agents):
                    np.testing.assert_array_equal(pobs[agent], obs[name][0, a].float().numpy())
                    for key, prior in (("prior_logits", logits), ("prior_means", means)):
                        if name in prior:
                            np.testing.assert_array_equal(pinfo[agent][key], prior[name][0, a].numpy())
                        else:
                            assert key not in pinfo[agent]
                torch.testing.assert_close(td[name, "observation"], obs[name].float(), rtol=0, atol=0)
                for key, prior in (("prior_logits", logits), ("prior_means", means)):
                    assert (key in td[name].keys()) == (name in prior), (name, key)
                    if name in prior:
                        torch.testing.assert_close(td[name, key], prior[name].float(), rtol=0, atol=0)
            np.testing.assert_array_equal(penv.state(), venv.state()[0].float().numpy())
            torch.testing.assert_close(td["state"], venv.state().float(), rtol=0, atol=0)
            if step_index == STEPS:
                break
            actions = _actions(task, 1, gen)
            step = venv.step(actions)
            pobs, prew, _, _, pinfo = penv.step(_agent_actions(task, actions))
            td = tenv.step(_with_actions(td, task, actions))["next"]
            obs = step.obs
            rewards = _team_or_own(venv, step)
            for name, g in groups.items():
                r = rewards[name][0].tolist()
                assert [prew[agent] for agent in g.agents] == pytest.approx(r, rel=1e-6, abs=1e-6)
                torch.testing.assert_close(td[name, "reward"][..., 0], rewards[name].float())
            if "hex8" in case and case != "hex8_uav3_team":
                assert "power" in step.agent_rewards  # the served credit reaches every face
    finally:
        venv.close()
        penv.close()
        tenv.close()


@pytest.mark.parametrize("case", ["hex8_uav3", "paper", "urban_hex8_uav3"])
def test_several_envs_the_vector_env_and_torchrl_env_agree_env_for_env(case):
    cfg = _cfg(case)
    N = 3
    venv = VectorEnv(cfg, N, seed=SEED)
    tenv = ArisTorchRLEnv(cfg, num_envs=N, seed=SEED)
    gen = torch.Generator().manual_seed(1)
    try:
        obs, state = venv.reset(seed=SEED)
        td = tenv.reset()
        for _ in range(STEPS):
            for name in venv.task.learning_groups:
                torch.testing.assert_close(td[name, "observation"], obs[name].float(), rtol=0, atol=0)
            torch.testing.assert_close(td["state"], state.float(), rtol=0, atol=0)
            actions = _actions(venv.task, N, gen)
            step = venv.step(actions)
            td = tenv.step(_with_actions(td, venv.task, actions))["next"]
            obs, state = step.obs, step.state
            for name, r in _team_or_own(venv, step).items():
                torch.testing.assert_close(td[name, "reward"][..., 0], r.float())
    finally:
        venv.close()
        tenv.close()


@pytest.mark.parametrize("case", ["paper", "urban"])
def test_the_gym_env_is_the_joint_task_of_the_paper(case):
    cfg = _cfg(case)
    venv = VectorEnv(cfg, 1, seed=SEED)
    genv = marl_aris.gym_env(cfg)
    gen = torch.Generator().manual_seed(2)
    try:
        obs, _ = venv.reset(seed=SEED)
        gobs, _ = genv.reset(seed=SEED)
        for _ in range(STEPS):
            np.testing.assert_array_equal(gobs, obs["joint"][0, 0].float().numpy())
            actions = _actions(venv.task, 1, gen)
            step = venv.step(actions)
            gobs, reward, *_ = genv.step(_agent_actions(venv.task, actions)["joint"])
            assert reward == pytest.approx(float(step.reward[0]), rel=1e-6)
            obs = step.obs
    finally:
        venv.close()
        genv.close()


def test_an_action_means_the_same_everywhere_phase_param_decides():
    """Under ``los_residual`` the ParallelEnv reads its phase values as residuals on the LOS
    co-phasing, as the VectorEnv does: residual 0 applies the LOS phases, not phase 0."""
    cfg = _cfg("hex8_uav3")
    penv = marl_aris.parallel_env(cfg)
    try:
        penv.reset(seed=SEED)
        sim = penv.sim
        actions = {a: {"move": 4, "phase": np.zeros(8, np.float32)} for a in penv._env.uav_agents}
        actions.update({a: np.array([0.75], np.float32) for a in penv._env.power_agents})
        penv.step(actions)
        out = penv._env.last
        los = sim.los_phases(out.uav_xy, out.channels.link_geometry, cfg.system.cophase_targets)
        torch.testing.assert_close(out.theta, los.to(out.theta.dtype))
        assert out.theta.abs().max() > 0.1
    finally:
        penv.close()


def test_a_trained_policy_reads_the_task_it_was_trained_on():
    """NetworkPolicy holds the simulator's Task: its observations and priors are the
    VectorEnv's."""
    from marl_aris.algo.networks import ActorCritic
    from marl_aris.train.policy import NetworkPolicy

    cfg = _cfg("hex8_uav3")
    venv = VectorEnv(cfg, 2, seed=SEED)
    try:
        model = ActorCritic(venv.task.learning_groups, venv.state_dim, cfg.train.hidden, 0.0, 0.0)
        policy = NetworkPolicy(model.actors, None)
        policy.reset(venv.sim, SEED)
        for name, x in venv.prior_means().items():
            torch.testing.assert_close(policy.task.prior_means()[name], x, rtol=0, atol=0)
        for name, x in venv.observations().items():
            torch.testing.assert_close(policy.task.observations()[name], x, rtol=0, atol=0)
        assert policy.task.contract == venv.task.contract
    finally:
        venv.close()
