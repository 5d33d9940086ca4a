"""agents.move_prior, agents.mask_illegal_moves and agents.lam_prior: prior logits on the moves
and prior means of the lambdas, handed to the actors by the environment."""

from pathlib import Path

import pytest
import torch

from marl_aris.algo.networks import ActorCritic
from marl_aris.config import load_config
from marl_aris.errors import ConfigError
from marl_aris.physics.mobility import HOVER, NUM_MOVES, apply_moves
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.task import Task
from marl_aris.task.los import search_lambdas
from marl_aris.task.observations import MASK_LOGIT, prior_logits
from marl_aris.train.policy import NetworkPolicy
from marl_aris.train.trainer import Trainer

ROOT = Path(__file__).resolve().parents[2]
HEX8, PAPER = ROOT / "configs" / "hex8_uav3.yaml", ROOT / "configs" / "paper.yaml"
NO_MASK = {"agents.mask_illegal_moves": False}
"""the hex-8/3 config masks illegal moves (SCALE_LEARNER): these tests switch the mask on where
they test it"""
MASK = {"agents.mask_illegal_moves": True, "scenario.ris_elements": 4, "scenario.slots": 20}
PRIOR = {"agents.move_prior": "edge_users", "agents.move_prior_logit": 3.0, **MASK}


def test_only_the_moves_of_a_config_with_a_prior_get_prior_logits():
    for over, expected in ((NO_MASK, False), (MASK, True), ({**MASK, "agents.trajectory": "hover"}, False)):
        sim = BatchedSimulator(load_config(HEX8, over), 1)
        groups = Task(sim.cfg, sim).contract.groups
        assert groups["uav"].prior_logits is expected and not groups["power"].prior_logits
        assert sorted(prior_logits(sim, groups)) == (["uav"] if expected else [])
    sim = BatchedSimulator(load_config(HEX8, {**PRIOR, **NO_MASK}), 1)
    assert Task(sim.cfg, sim).contract.groups["uav"].prior_logits  # the move prior alone
    for bad in (-1.0, 101.0):
        with pytest.raises(ConfigError, match="agents.move_prior_logit"):
            load_config(HEX8, {"agents.move_prior_logit": bad})


def test_edge_users_prior_is_the_logit_on_the_move_toward_the_assigned_edge_user():
    sim = BatchedSimulator(load_config(HEX8, {**PRIOR, **NO_MASK}), 3, seed=0)
    sim.reset(seed=0)
    prior = prior_logits(sim, Task(sim.cfg, sim).contract.groups)["uav"]  # [N, M, 1, 5]
    assert prior.shape == (3, 3, 1, NUM_MOVES)
    toward = sim.moves_toward(sim.edge_targets())  # [N, M]
    assert torch.equal(prior[..., 0, :].argmax(-1), toward)
    assert torch.equal(prior.sum(-1), torch.full((3, 3, 1), 3.0))
    # the UAVs start tens of metres from their edge users: the prior moves them, not hover
    assert (toward != HOVER).all()


def test_an_untrained_policy_with_the_prior_flies_the_edge_users_path():
    """The network's own logits start near 0 (output gain 0.01): its deterministic moves are the
    prior's, the los baseline's edge_users path, slot after slot."""
    sim = BatchedSimulator(load_config(HEX8, PRIOR), 2, seed=0)
    sim.reset(seed=0)
    groups = Task(sim.cfg, sim).contract.learning_groups
    policy = NetworkPolicy(ActorCritic(groups, 10, 8, 0.0).actors, None)
    policy.reset(sim, 0)
    start = sim.uav_xy.clone()
    for _ in range(10):
        expected = sim.moves_toward(sim.edge_targets())
        action = policy.act(sim)
        assert torch.equal(action.move, expected)
        sim.step(action)
    target = sim.edge_targets()
    assert ((sim.uav_xy - target).norm(dim=-1) < (start - target).norm(dim=-1)).all()


def test_hover_prior_puts_its_logit_on_hovering_and_the_mask_still_applies():
    over = {**PRIOR, **NO_MASK, "agents.move_prior": "hover"}
    sim = BatchedSimulator(load_config(HEX8, over), 2, seed=0)
    sim.reset(seed=0)
    prior = prior_logits(sim, Task(sim.cfg, sim).contract.groups)["uav"][..., 0, :]  # [N, M, 5]
    expected = torch.zeros_like(prior)
    expected[..., HOVER] = 3.0
    assert torch.equal(prior, expected)
    sim = BatchedSimulator(load_config(HEX8, {**over, "agents.mask_illegal_moves": True}), 2, seed=0)
    sim.reset(seed=0)
    sim.uav_xy[:, 0] = sim.half_area_m  # a corner: two moves leave the area
    prior = prior_logits(sim, Task(sim.cfg, sim).contract.groups)["uav"][..., 0, :]
    assert (prior[:, 0] == MASK_LOGIT).sum(-1).eq(2).all() and (prior[..., HOVER] == 3.0).all()


def test_the_rollout_stores_the_prior_the_moves_were_sampled_with(tmp_path):
    over = {
        **MASK,
        "train.rollout_slots": 5,
        "train.num_envs": 2,
        "train.episodes": 2,
        "train.lam_init": "none",
        "agents.lam_prior": "none",
    }
    trainer = Trainer(load_config(HEX8, over), tmp_path / "run", progress=False)
    try:
        slots, _ = trainer.collect()
        st = trainer.storage.groups["uav"]
        prior = st.prior[:slots]  # [T, N, M, 1, 5]
        assert ((prior == 0) | (prior == MASK_LOGIT)).all() and (prior == 0).any()
        # no move the mask forbids is ever sampled (probability below 1e-8)
        assert (prior.gather(-1, st.discrete[:slots].unsqueeze(-1)) == 0).all()
    finally:
        trainer.close()


@pytest.mark.parametrize("mode,group", [("joint", "joint"), ("per_entity", "power")])
def test_an_untrained_policy_with_the_lambda_prior_acts_the_los_constants_per_bs(mode, group):
    """agents.lam_prior: los: each lambda's mean starts at the los baseline's constant for its
    own BS, also where one policy is shared by every power agent."""
    cfg = load_config(
        PAPER,
        {
            "agents.mode": mode,
            "agents.lam_prior": "los",
            "scenario.slots": 20,
            "baseline.los_search_episodes": 2,
            "scenario.ris_elements": 4,
        },
    )
    sim = BatchedSimulator(cfg, 2, seed=0)
    sim.reset(seed=0)
    groups = Task(sim.cfg, sim).contract.learning_groups
    assert groups[group].prior_means and not any(g.prior_means for n, g in groups.items() if n != group)
    lam = search_lambdas(cfg).float()  # [I], the los baseline's constants
    assert lam[0] != lam[1]  # the paper's two BSs have different optima (0.505 and about 0.9)
    mean = Task(sim.cfg, sim).prior_means()[group]  # [N, A, C]
    spec = groups[group]
    torch.testing.assert_close(spec.to_bounds(mean)[..., spec.num_angles :].reshape(2, -1), lam.expand(2, -1))
    assert (mean[..., : spec.num_angles] == 0).all()
    policy = NetworkPolicy(ActorCritic(groups, 10, 8, 0.0).actors, None)
    policy.reset(sim, 0)
    torch.testing.assert_close(policy.act(sim).lam, lam.expand(2, -1).to(sim.dtype), atol=0.01, rtol=0)


def test_mask_illegal_moves_masks_the_moves_that_would_be_cancelled():
    cfg = load_config(HEX8, {"agents.mask_illegal_moves": True, "scenario.ris_elements": 4})
    sim = BatchedSimulator(cfg, 2, seed=0)
    sim.reset(seed=0)
    half = sim.half_area_m
    sim.uav_xy = sim.uav_xy.clone()
    sim.uav_xy[0, 0] = torch.tensor([half, 0.0], dtype=sim.uav_xy.dtype)  # on the right edge
    prior = prior_logits(sim, Task(sim.cfg, sim).contract.groups)["uav"][..., 0, :]  # [N, M, 5]
    assert torch.equal(prior[0, 0], torch.tensor([0.0, MASK_LOGIT, 0.0, 0.0, 0.0]))  # right
    assert (prior[1] == 0).all()  # the UAVs at their starts may go anywhere
    ok = sim.legal_moves()
    assert torch.equal(prior == 0, ok)
    # a move the mask leaves is one apply_moves does not cancel (one UAV moving at a time)
    for m in range(5):
        move = torch.full((2, sim.M), 4, dtype=torch.long)
        move[0, 0] = m
        _, violated = apply_moves(
            sim.uav_xy,
            move,
            cfg.scenario.step_m,
            half,
            sim.obstacles_xy,
            cfg.scenario.forbidden_radius_m,
            cfg.scenario.uav_separation_m,
        )
        assert bool(violated[0, 0]) == (not bool(ok[0, 0, m]))
