"""The agent contract: built once per simulator, the one codec of the envs and the policies."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from env_scenarios import SCALE_OUT, SHORT

import marl_aris
from marl_aris.config import load_config
from marl_aris.envs.vector import VectorEnv
from marl_aris.physics.mobility import HOVER, MOVES, NUM_MOVES
from marl_aris.physics.power import LAM_HIGH, LAM_LOW
from marl_aris.physics.ris import wrap_phase
from marl_aris.scenario.build import build_layout
from marl_aris.sim.action import Action
from marl_aris.spec import GroupAction, GroupSpec
from marl_aris.task.contract import PHASE_PARAMS, AgentContract


def _contract(over):
    cfg = load_config(None, over)
    return AgentContract.from_config(cfg, build_layout(cfg.scenario))


def test_constants_are_the_papers_and_the_physics_use_them():
    assert NUM_MOVES == len(MOVES) == 5 and MOVES[HOVER] == (0.0, 0.0)
    assert (LAM_LOW, LAM_HIGH) == (0.5, 1.0)
    x = torch.tensor([-3 * math.pi, -math.pi, math.pi, 7.0])
    torch.testing.assert_close(wrap_phase(x), torch.tensor([-math.pi, -math.pi, -math.pi, 7.0 - 2 * math.pi]))
    assert sorted(PHASE_PARAMS) == ["elementwise", "linear", "los_residual"]


def test_one_task_per_face_its_contract_shared_by_the_env_and_its_codec():
    venv = VectorEnv(load_config(None, SHORT), 2)
    assert venv.contract is venv.task.contract and venv.groups is venv.contract.groups
    env = marl_aris.parallel_env(None, {**SHORT, "agents.mode": "per_entity"})
    c = env._env.task.contract
    assert env._env.mapper.contract is c
    assert env.possible_agents == c.power_agents + c.uav_agents
    venv.close()
    env.close()


def test_sim_action_scatters_lambdas_into_bs_order_and_drops_inactive_parts():
    c = _contract({**SCALE_OUT, "scenario.num_cells": 5})  # line of 5: BS 4 left out of clusters
    assert c.clustered_bs == (0, 1, 2, 3)
    move = torch.tensor([[0, 3]])
    theta = torch.zeros(1, 2, c.ris_elements)
    lam = torch.tensor([[0.6, 0.7, 0.8, 0.9]])
    a = c.sim_action(move, theta, lam, 1, torch.device("cpu"))
    assert isinstance(a, Action) and a.move is move and a.theta is theta
    torch.testing.assert_close(a.lam, torch.tensor([[0.6, 0.7, 0.8, 0.9, 0.0]]))
    off = _contract(
        {**SCALE_OUT, "agents.trajectory": "hover", "agents.phase_mode": "random", "system.access": "oma"}
    )
    b = off.sim_action(move, theta, torch.tensor([[0.6, 0.7]]), 1, torch.device("cpu"))
    assert b.move.tolist() == [[HOVER, HOVER]] and b.theta is None and b.lam is None


def test_group_specs_follow_the_config_switches():
    joint = _contract({})
    g = joint.groups["joint"]
    assert (g.num_heads, g.num_choices, g.num_angles, g.num_bounded) == (1, 5, 120, 2)
    linear = _contract({"agents.mode": "per_entity", "agents.phase_param": "linear"})
    assert linear.groups["uav"].num_angles == 2 and linear.groups["power"].num_bounded == 1
    assert set(linear.learning_groups) == {"uav", "power"}
    nothing = _contract(
        {"agents.trajectory": "hover", "agents.phase_mode": "closed_form", "system.access": "oma"}
    )
    assert nothing.learning_groups == {}


def test_decode_checks_bounds_once_and_maps_linear_phase_parameters():
    c = _contract({"agents.phase_param": "linear"})
    K = c.ris_elements
    cont = torch.tensor([[[0.3, -1.1, 0.6, 0.9]]])
    a = c.decode({"joint": GroupAction(torch.tensor([[[2]]]), cont)}, 1, torch.device("cpu"))
    k = torch.arange(K, dtype=torch.float32)
    torch.testing.assert_close(a.theta[0, 0], wrap_phase(0.3 - 1.1 * k))
    torch.testing.assert_close(a.lam, torch.tensor([[0.6, 0.9]]))
    assert a.move.tolist() == [[2]]
    with pytest.raises(ValueError, match="agent group 'joint': a continuous action outside"):
        c.decode({"joint": GroupAction(torch.tensor([[[2]]]), cont * 4)}, 1, torch.device("cpu"))
    with pytest.raises(ValueError, match="must provide its 'cont' action"):
        c.decode({"joint": GroupAction(torch.tensor([[[2]]]))}, 1, torch.device("cpu"))


def test_to_bounds_is_generic_over_any_interval():
    spec = GroupSpec("g", ("a",), 1, 0, 2, num_angles=1, num_bounded=2, low=-3.0, high=5.0)
    u = torch.tensor([[4.0, 0.0, -50.0]])
    out = spec.to_bounds(u)
    assert out[0, 0] == pytest.approx(4.0 - 2 * math.pi) and out[0, 1] == pytest.approx(1.0)
    assert -3.0 <= float(out[0, 2]) < -2.99
    low, high = spec.bounds(torch.float64, torch.device("cpu"))
    np.testing.assert_allclose(low.numpy(), [-math.pi, -3.0, -3.0])
    np.testing.assert_allclose(high.numpy(), [math.pi, 5.0, 5.0])


def test_los_phase_mode_leaves_the_learner_moves_and_lambdas_and_cophases_like_residual_zero():
    from marl_aris.sim.action import LosResidual
    from marl_aris.sim.simulator import BatchedSimulator

    c = _contract({"agents.phase_mode": "los"})
    g = c.groups["joint"]
    assert (g.num_heads, g.num_angles, g.num_bounded) == (1, 0, 2) and not c.phases
    over = {"scenario.ris_elements": 8, "scenario.city": "urban", "channel.blockage": True}
    outs = []
    for mode, theta in (("los", None), ("learned", LosResidual(torch.zeros(2, 1, 8)))):
        sim = BatchedSimulator(load_config(None, {**over, "agents.phase_mode": mode}), 2, seed=3)
        outs.append(sim.step(Action(torch.tensor([[0], [3]]), theta, torch.full((2, 2), 0.8))))
    torch.testing.assert_close(outs[0].theta, outs[1].theta)
    torch.testing.assert_close(outs[0].reward, outs[1].reward)
