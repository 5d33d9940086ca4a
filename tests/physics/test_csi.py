"""Imperfect CSI (``channel.csi_nmse_db``): the estimate's statistics, that the true channels and
perfect CSI are untouched, and that CSI-aware methods lose on an estimate."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from reference_model import LAYOUT_A, LAYOUT_C, layout_overrides

from marl_aris.config import load_config
from marl_aris.evaluation import run_episodes
from marl_aris.physics.csi import (
    cascaded_channel,
    cascaded_power,
    estimate,
    nmse_linear,
    reflected_from_cascaded,
)
from marl_aris.physics.ris import cophase, cophase_cascaded, edge_cascaded, reflected_channel
from marl_aris.registry import make_baseline
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator

PAPER = Path(__file__).resolve().parents[2] / "configs" / "paper.yaml"


def make(overrides=None, n=4, seed=0, base=LAYOUT_A, **kwargs) -> BatchedSimulator:
    over = {**layout_overrides(base), "scenario.ris_elements": 6, "scenario.slots": 10}
    over.update(overrides or {})
    return BatchedSimulator(load_config(None, over), num_envs=n, seed=seed, **kwargs)


@pytest.mark.parametrize("nmse_db", [-20.0, -10.0, -5.0, 0.0])
def test_estimate_statistics(nmse_db):
    """h_hat = sqrt(1-e) h + sqrt(e P) w keeps the power, correlates sqrt(1-e) with h, and the
    LMMSE error h - sqrt(1-e) h_hat has normalised power e."""
    g = torch.Generator().manual_seed(1)
    n, P = 200_000, 3.7
    h = math.sqrt(P) * torch.randn(n, dtype=torch.complex128, generator=g)
    w = torch.randn(n, dtype=torch.complex128, generator=g)
    e = nmse_linear(nmse_db)
    h_hat = estimate(h, torch.tensor(P, dtype=torch.float64), e, w)
    power = h_hat.abs().square().mean().item()
    corr = ((h_hat * h.conj()).mean() / h.abs().square().mean()).item()
    err = (h - math.sqrt(1.0 - e) * h_hat).abs().square().mean().item() / P
    assert power == pytest.approx(P, rel=0.02)
    assert corr.real == pytest.approx(math.sqrt(1.0 - e), abs=0.01)
    assert abs(corr.imag) < 0.01  # unbiased in phase
    assert err == pytest.approx(e, rel=0.03, abs=1e-3)


def test_cascaded_channel_gives_the_reflected_channel_and_its_power():
    sim = make({"scenario.ris_elements": 8})
    ch = sim.advance(sim.hover())
    theta = torch.rand(sim.num_envs, sim.M, sim.K) * 6.0 - 3.0
    s = torch.polar(torch.ones_like(theta), theta)
    c = cascaded_channel(ch.g_br, ch.scale_br, ch.g_ru, ch.scale_ru)
    assert c.shape == (sim.num_envs, sim.M, sim.I, sim.U, sim.K)
    ref = reflected_channel(ch.g_br, ch.scale_br, ch.g_ru, ch.scale_ru, s)
    torch.testing.assert_close(reflected_from_cascaded(c, s), ref, rtol=1e-5, atol=1e-12)
    # co-phasing on the cascaded channels is the co-phasing of the two hops
    target = sim.target_cluster(ch.uav_xy)
    torch.testing.assert_close(
        cophase_cascaded(edge_cascaded(c, sim.members, sim.edge_user), sim.member_mask, target),
        cophase(
            ch.g_br, ch.scale_br, ch.g_ru, ch.scale_ru, sim.members, sim.member_mask, sim.edge_user, target
        ),
        rtol=0,
        atol=1e-4,
    )
    # E|c|^2 = beta_br beta_mu: the Monte Carlo mean over many slots
    big = make({"scenario.ris_elements": 4, "channel.kappa_db": 0.0}, n=4000)
    chb = big.advance(big.hover())
    cb = cascaded_channel(chb.g_br, chb.scale_br, chb.g_ru, chb.scale_ru)
    ratio = cb.abs().square() / cascaded_power(chb.scale_br, chb.scale_ru, big.kappa)
    assert ratio.mean().item() == pytest.approx(1.0, rel=0.05)


def test_the_simulator_estimate_has_the_configured_nmse():
    sim = make({"channel.csi_nmse_db": -10.0, "scenario.ris_elements": 4}, n=3000)
    ch = sim.advance(sim.hover())
    e = nmse_linear(-10.0)
    c = cascaded_channel(ch.g_br, ch.scale_br, ch.g_ru, ch.scale_ru)
    c_hat = ch.estimate.cascaded
    power = cascaded_power(ch.scale_br, ch.scale_ru, sim.kappa)
    err = (c - math.sqrt(1 - e) * c_hat).abs().square() / power
    assert err.mean().item() == pytest.approx(e, rel=0.05)
    open_ = sim._direct_open.expand_as(ch.h_direct)
    d_err = (
        (ch.h_direct - math.sqrt(1 - e) * ch.estimate.h_direct).abs().square()
        / sim._direct_scale.square().clamp_min(1e-30)
    )[open_]
    assert d_err.mean().item() == pytest.approx(e, rel=0.05)
    assert ch.csi() is ch.estimate and ch.estimate.csi() is ch.estimate


def test_true_channels_do_not_depend_on_the_csi_setting():
    """The estimate has its own stream: the true channels, and the outputs of actions that use no
    CSI, are bit for bit those of perfect CSI."""
    perfect, noisy = make(), make({"channel.csi_nmse_db": -5.0})
    assert perfect.csi_noise is None
    g = torch.Generator().manual_seed(3)
    for _ in range(5):
        move = torch.randint(0, 5, (4, 1), generator=g)
        theta = torch.rand(4, 1, 6, generator=g) * 6.0 - 3.0
        lam = 0.5 + 0.5 * torch.rand(4, 2, generator=g)
        a, b = perfect.step(Action(move, theta, lam)), noisy.step(Action(move, theta, lam))
        assert torch.equal(a.rates, b.rates) and torch.equal(a.reward, b.reward)
        assert torch.equal(a.channels.g_br, b.channels.g_br)
        assert a.channels.estimate is None and b.channels.estimate is not None


PERFECT_CLOSED_FORM = [689.373607635498, 704.9108457565308, 714.7283878326416, 693.9440288543701]
"""closed_form episode rewards on configs/paper.yaml with T = 40, 4 episodes, seed 3, computed
before imperfect CSI and moving users existed (main at 74fd91b); equal to float32 rounding since
the RIS sum and the co-phasing compute only the blocks the rates read"""


def test_perfect_csi_reproduces_the_numbers_of_before():
    cfg = load_config(PAPER, {"scenario.slots": 40})
    stats = run_episodes(cfg, make_baseline("closed_form"), 4, seed=3)
    assert stats.reward.tolist() == pytest.approx(PERFECT_CLOSED_FORM, rel=1e-7)


def test_closed_form_loses_on_an_estimate():
    """Same episodes (same seed, same true channels): optimising on an estimate with NMSE -5 dB
    earns less than with perfect CSI, and a tiny NMSE earns about the same."""
    policy, base = "closed_form", {"scenario.slots": 30}
    rewards = {}
    for nmse in (None, -60.0, -5.0):
        cfg = load_config(PAPER, {**base, "channel.csi_nmse_db": nmse})
        rewards[nmse] = run_episodes(cfg, make_baseline(policy), 6, seed=11).reward
    assert rewards[-5.0].mean() < rewards[None].mean()
    assert np.all(rewards[-5.0] <= rewards[None] + 1e-3)
    np.testing.assert_allclose(rewards[-60.0], rewards[None], rtol=1e-3)


@pytest.mark.parametrize("ris", [True, False])
def test_lambda_search_sees_the_estimated_gains_rates_the_true_ones(ris):
    """A callable lambda (no RIS's and closed form's search) gets the gains of the estimate."""
    sim = make({"channel.csi_nmse_db": -3.0, "system.ris": ris})
    seen = []

    def spy(gain, gain_int):
        seen.append((gain, gain_int))
        return torch.full((sim.num_envs, sim.I), 0.7)

    theta = torch.zeros(sim.num_envs, sim.M, sim.K)
    out = sim.step(Action(sim.hover(), theta, spy))
    est_gain, est_int = sim.gains(out.channels.estimate, out.theta)
    true_gain, _ = sim.gains(out.channels, out.theta)
    assert torch.equal(seen[0][0], est_gain) and torch.equal(seen[0][1], est_int)
    assert not torch.allclose(est_gain, true_gain)
    again = make({"system.ris": ris}).step(Action(sim.hover(), theta, torch.full((sim.num_envs, 2), 0.7)))
    assert torch.equal(out.rates, again.rates)  # rates on the true channel


def test_closed_form_phase_mode_cophases_on_the_estimate():
    sim = make({"channel.csi_nmse_db": -3.0, "agents.phase_mode": "closed_form"}, base=LAYOUT_C)
    out = sim.step(Action(sim.hover(), None, None))
    est = out.channels.estimate
    torch.testing.assert_close(out.theta, sim.cophase(est))
    assert not torch.allclose(out.theta, sim.cophase(out.channels))


def test_csi_rng_state_round_trip():
    sim = make({"channel.csi_nmse_db": -10.0}, per_env_rng=True)
    sim.step(Action(sim.hover(), sim.cophase, sim.lambda_search))
    state = sim.rng_state()
    a = sim.advance(sim.hover()).estimate.cascaded.clone()
    sim.set_rng_state(state)
    b = sim.advance(sim.hover()).estimate.cascaded
    assert torch.equal(a, b)


def test_per_env_csi_stream_env_j_equals_single_env_seeded_seed_plus_j():
    over = {"channel.csi_nmse_db": -10.0}
    batch = make(over, n=3, seed=7, per_env_rng=True)
    single = make(over, n=1, seed=9, per_env_rng=True)
    assert torch.equal(
        batch.advance(batch.hover()).estimate.cascaded[2], single.advance(single.hover()).estimate.cascaded[0]
    )


def test_bad_nmse_is_a_config_error():
    from marl_aris.errors import ConfigError

    for bad in (1.0, -200.0, float("nan")):
        with pytest.raises(ConfigError, match="channel.csi_nmse_db"):
            load_config(None, {"channel.csi_nmse_db": bad})
