"""agents.phase_param: linear -- two phase actions per ARIS that span the line-of-sight co-phasing."""

import math

import torch

from marl_aris.config import load_config
from marl_aris.envs import VectorEnv
from marl_aris.physics.fading import steering_vector
from marl_aris.physics.ris import wrap_phase
from marl_aris.spec import GroupAction
from marl_aris.task.contract import PHASE_PARAMS


def phases_from_action(p, K, linear):
    return PHASE_PARAMS["linear" if linear else "elementwise"].to_phases(p, K)


def test_linear_phase_front():
    p = torch.tensor([[[0.3, -1.1]]])  # offset, increment
    theta = phases_from_action(p, 5, linear=True)
    expected = [(0.3 - 1.1 * k + math.pi) % (2 * math.pi) - math.pi for k in range(5)]
    torch.testing.assert_close(theta[0, 0], torch.tensor(expected))
    same = torch.rand(1, 1, 5)
    assert phases_from_action(same, 5, linear=False) is same


def test_group_specs_shrink_to_two_phase_actions_per_ris():
    for mode, group, expected in (("joint", "joint", 2 + 2), ("per_entity", "uav", 2)):
        cfg = load_config("configs/paper.yaml", {"agents.mode": mode, "agents.phase_param": "linear"})
        env = VectorEnv(cfg, 2)
        assert env.groups[group].cont_dim == expected and env.groups[group].num_angles == 2
        env.close()


def test_linear_front_reaches_line_of_sight_co_phasing():
    """The LoS cascade of BS i via the ARIS to user u is a(w_i)_k a(w_u)_k = exp(j k pi (sin w_i
    + sin w_u)): increment -pi (sin w_i + sin w_u) adds all K elements coherently (gain K^2),
    which elementwise random phases reach only on average (gain K)."""
    K = 64
    sin_b, sin_u = torch.tensor(0.31), torch.tensor(-0.52)
    cascade = steering_vector(sin_b, K) * steering_vector(sin_u, K)
    inc = -math.pi * (sin_b + sin_u)
    theta = phases_from_action(torch.stack([torch.tensor(0.0), inc]).view(1, 1, 2), K, linear=True)
    coherent = (cascade * torch.polar(torch.ones(K), theta[0, 0])).sum().abs() ** 2
    assert torch.isclose(coherent, torch.tensor(float(K * K)), rtol=1e-4)


def test_linear_phase_actions_drive_the_simulator():
    cfg = load_config("configs/paper.yaml", {"agents.phase_param": "linear", "scenario.slots": 10})
    env = VectorEnv(cfg, 3)
    env.reset(seed=0)
    g = env.groups["joint"]
    cont = torch.tensor([[[0.0, 0.5, 0.6, 0.6]]]).expand(3, 1, 4)
    st = env.step({"joint": GroupAction(torch.full((3, 1, 1), 4), cont)})
    expected = phases_from_action(torch.tensor([[[0.0, 0.5]]]), env.sim.K, linear=True)
    torch.testing.assert_close(st.out.theta, expected.expand(3, 1, -1))
    assert g.cont_dim == 4
    env.close()


def test_los_residual_zero_is_line_of_sight_co_phasing_after_the_move():
    """agents.phase_param: los_residual -- residual 0 applies the LOS co-phasing of the position
    the ARIS moved to in this slot (joint and per_entity), a residual adds to it."""
    for mode, group in (("joint", "joint"), ("per_entity", "uav")):
        cfg = load_config(
            "configs/paper.yaml",
            {"agents.mode": mode, "scenario.slots": 10, "agents.phase_param": "los_residual"},
        )
        env = VectorEnv(cfg, 2)
        env.reset(seed=0)
        g = env.groups[group]
        assert g.num_angles == env.sim.K
        K = env.sim.K
        for residual in (0.0, 0.4):
            acts = {
                n: GroupAction(
                    torch.zeros(2, s.num_agents, s.num_heads, dtype=torch.long),
                    torch.full((2, s.num_agents, s.cont_dim), 0.75),
                )
                for n, s in env.groups.items()
                if s.learns
            }
            acts[group].cont[..., :K] = residual
            acts[group].discrete[...] = 0  # left: the phases must follow the new position
            st = env.step(acts)
            los = env.sim.los_phases(st.out.uav_xy)
            torch.testing.assert_close(st.out.theta, wrap_phase(los + residual))
        assert float(st.out.uav_xy[0, 0, 0]) == -2.0
        env.close()


def test_actor_rates_off_hides_the_last_rates_from_the_actors_only():
    for mode in ("joint", "per_entity"):
        over = {"agents.mode": mode, "scenario.slots": 10}
        envs = [
            VectorEnv(load_config("configs/paper.yaml", {**over, "agents.actor_rates": flag}), 2)
            for flag in (True, False)
        ]
        for env in envs:
            env.reset(seed=0)
            acts = {
                n: GroupAction(
                    torch.full((2, s.num_agents, s.num_heads), 4),
                    torch.full((2, s.num_agents, s.cont_dim), 0.75),
                )
                for n, s in env.groups.items()
                if s.learns
            }
            st = env.step(acts)
        seen, hidden = (env.observations() for env in envs)
        torch.testing.assert_close(envs[0].state(), envs[1].state())  # the critic keeps them
        assert float(envs[0].state()[:, -3:].abs().min()) > 0
        for name in seen:
            differ = (seen[name] != hidden[name]).any((0, 1))
            assert differ.any()  # the rate columns, and only they, read 0
            assert (hidden[name][..., differ] == 0).all()
        assert st.out.rates.min() > 0
        for env in envs:
            env.close()


def test_actor_lambdas_off_hides_the_applied_lambdas_from_the_actors_only():
    from marl_aris.task.observations import ACTOR_LAMBDA

    for mode in ("joint", "per_entity"):
        over = {"agents.mode": mode, "scenario.slots": 10}
        envs = [
            VectorEnv(load_config("configs/paper.yaml", {**over, "agents.actor_lambdas": flag}), 2)
            for flag in (True, False)
        ]
        for env in envs:
            env.reset(seed=0)
            acts = {}
            for n, s in env.groups.items():
                cont = torch.zeros(2, s.num_agents, s.cont_dim)
                cont[..., s.num_angles :] = 0.9  # every lambda 0.9
                acts[n] = GroupAction(torch.full((2, s.num_agents, s.num_heads), 4), cont)
            env.step(acts)
        seen, hidden = (env.observations() for env in envs)
        torch.testing.assert_close(envs[0].state(), envs[1].state())  # the critic keeps them
        for name in seen:
            differ = (seen[name] != hidden[name]).any((0, 1))
            assert differ.any()  # the lambda columns, and only they, read ACTOR_LAMBDA
            assert torch.allclose(seen[name][..., differ], torch.tensor(0.9))
            assert (hidden[name][..., differ] == ACTOR_LAMBDA).all()
        for env in envs:
            env.close()


def test_los_residual_starts_at_the_superposed_co_phasing_with_cophase_targets():
    """system.cophase_targets: 2 -- residual 0 applies the superposed co-phasing toward each
    ARIS's two nearest edge users (the los baseline's under the same key), not the nearest's."""

    over = {
        "scenario.slots": 5,
        "scenario.ris_elements": 8,
        "system.cophase_targets": 2,
        "baseline.los_search_episodes": 2,
    }
    cfg = load_config("configs/hex8_uav3.yaml", over)
    env = VectorEnv(cfg, 2)
    env.reset(seed=0)
    acts = {
        n: GroupAction(
            torch.full((2, s.num_agents, s.num_heads), 4, dtype=torch.long),
            torch.full((2, s.num_agents, s.cont_dim), 0.75),
        )
        for n, s in env.groups.items()
        if s.learns
    }
    acts["uav"].cont.zero_()
    st = env.step(acts)
    two = env.sim.los_phases(st.out.uav_xy, targets=2)
    torch.testing.assert_close(st.out.theta, two)
    assert not torch.allclose(two, env.sim.los_phases(st.out.uav_xy))
    env.close()
