"""agents.power_credit: served: each power agent's lambda is credited with its own BS's part of
eq. 12 (the shares of the users it serves), as a one-slot advantage against a leave-one-out
mean, in both gradient paths."""

from dataclasses import replace
from pathlib import Path

import pytest
import torch

from marl_aris.algo.advantages import own_advantages
from marl_aris.algo.losses import moppo_backward, moppo_loss
from marl_aris.algo.networks import flatten_parameters
from marl_aris.config import load_config
from marl_aris.errors import ConfigError
from marl_aris.physics.reward import reward, user_shares
from marl_aris.scenario.build import build_layout
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.task import AgentContract
from marl_aris.train.options import loss_options
from marl_aris.train.trainer import Trainer
from tests.algo.test_algo import PER_ENTITY, _tiny_batch

ROOT = Path(__file__).resolve().parents[2]
HEX8 = ROOT / "configs" / "hex8_uav3.yaml"
SMALL = {"scenario.ris_elements": 4, "scenario.slots": 20, "agents.power_credit": "served"}


def test_user_shares_add_up_to_the_rate_term_of_eq12():
    rates = torch.tensor([[4.0, 3.0, 0.1, 1.0], [2.0, 2.0, 2.0, 2.0]])  # [2, U]
    rate_min = torch.tensor([0.5, 0.5, 0.2, 0.2])
    r, zeta = reward(rates, rate_min, torch.zeros(2, 1, dtype=torch.bool), 7.0)
    w = user_shares(rates, zeta)
    # by hand: R_sum = 8.1, one violation of four users costs 8.1 / 4 at the violating user
    torch.testing.assert_close(w[0], torch.tensor([4.0, 3.0, 0.1 - 8.1 / 4, 1.0]))
    torch.testing.assert_close(w[1], rates[1])  # no violation: the shares are the rates
    torch.testing.assert_close(w.sum(-1), r)


def test_bs_rewards_are_the_shares_of_the_centre_user_and_the_cluster_edge_user():
    sim = BatchedSimulator(load_config(HEX8, SMALL), 2, seed=0)
    sim.reset(seed=0)
    lam = torch.linspace(0.55, 0.95, sim.I).expand(2, -1)
    out = sim.step(Action(sim.hover(), torch.zeros(2, sim.M, 4), lam))
    shares = user_shares(out.rates, out.qos_violation)  # [N, U]
    bs = sim.bs_rewards(out)  # [N, I]
    assert bs.shape == (2, sim.I)
    for i in range(sim.I):
        clusters = torch.nonzero(sim.membership[:, i]).flatten()
        expected = shares[:, i] + shares[:, sim.I + clusters].sum(-1)
        torch.testing.assert_close(bs[:, i], expected)
    # every edge user is served by the two BSs of its cluster, every centre user by its own
    assert torch.equal(sim.served.sum(0), torch.tensor([1] * sim.I + [2] * sim.F))


def test_own_advantages_subtract_the_leave_one_out_mean_per_agent():
    r = torch.tensor([[[1.0, 10.0], [2.0, 20.0]], [[3.0, 30.0], [6.0, 60.0]]])  # [T=2, N=2, A=2]
    adv = own_advantages(r)
    # agent 0: the others of r = 1 are 2, 3, 6 (mean 11/3)
    assert float(adv[0, 0, 0]) == pytest.approx(1.0 - 11.0 / 3.0)
    torch.testing.assert_close(adv[..., 1], 10.0 * adv[..., 0])  # agents apart
    # a constant shift of an agent's rewards (its level) does not change its advantages
    torch.testing.assert_close(own_advantages(r + torch.tensor([5.0, -7.0])), adv)
    assert torch.equal(own_advantages(r[:1, :1]), torch.zeros(1, 1, 2))


def test_the_continuous_surrogate_reads_the_agents_own_advantages_in_both_gradient_paths():
    model, mb = _tiny_batch(PER_ENTITY)
    model.double()
    mb = mb.map(lambda v: v.double() if v.is_floating_point() else v)
    opts = loss_options()
    plain = moppo_loss(model, mb, opts)[1]
    B, A = mb.groups["power"].obs.shape[:2]
    same = replace(
        mb, groups={**mb.groups, "power": replace(mb.groups["power"], adv=mb.adv[:, None].expand(B, A))}
    )
    for k, v in moppo_loss(model, same, opts)[1].items():
        torch.testing.assert_close(v, plain[k])  # the team advantage per agent: nothing changes
    own_adv = torch.randn(B, A, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    own = replace(mb, groups={**mb.groups, "power": replace(mb.groups["power"], adv=own_adv)})
    terms = moppo_loss(model, own, opts)[1]
    assert not torch.isclose(terms["pg_loss_continuous"], plain["pg_loss_continuous"])
    torch.testing.assert_close(terms["pg_loss_discrete"], plain["pg_loss_discrete"])
    flat = flatten_parameters(model)
    moppo_backward(model, own, opts)
    manual = flat.grad.clone()
    flat.grad.zero_()
    moppo_loss(model, own, opts)[0].backward()
    assert torch.allclose(manual, flat.grad, atol=1e-12, rtol=1e-9)


def test_training_credits_each_power_agent_with_its_own_bs_reward(tmp_path):
    over = {
        **SMALL,
        "train.rollout_slots": 5,
        "train.num_envs": 2,
        "train.episodes": 2,
        "train.lam_init": "none",
    }
    trainer = Trainer(load_config(HEX8, over), tmp_path / "run", progress=False)
    try:
        assert sorted(trainer.storage.own_reward) == ["power"]
        slots, _ = trainer.collect()
        own = trainer.storage.own_reward["power"][:slots]  # [T, N, P]
        assert own.shape == (slots, 2, trainer.env.sim.I)
        # the BSs' parts differ (their users' rates do)
        assert float(own.std(-1).min()) > 0
        row = trainer.update(slots, 2)
        assert all(torch.isfinite(torch.tensor(v)) for v in row.values())
    finally:
        trainer.close()


def test_power_credit_needs_per_entity_agents():
    with pytest.raises(ConfigError, match="agents.power_credit"):
        load_config(ROOT / "configs" / "paper.yaml", {"agents.power_credit": "served"})
    cfg = load_config(HEX8, {**SMALL, "agents.power_credit": "team"})
    assert not AgentContract.from_config(cfg, build_layout(cfg.scenario)).groups["power"].own_rewards
