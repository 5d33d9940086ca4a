"""agents.phase_param: linear -- two phase actions per ARIS that span the line-of-sight co-phasing."""

import math

import torch

from marl_aris.config import load_config
from marl_aris.contract import PHASE_PARAMS, GroupAction
from marl_aris.envs import VectorEnv
from marl_aris.physics.fading import steering_vector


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
