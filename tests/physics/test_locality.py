"""``system.interference_radius_m``: interference from BSs beyond the radius is dropped, nothing
else changes; null (the default) is the exact model."""

from __future__ import annotations

import pytest
import torch

from marl_aris.config import load_config
from marl_aris.errors import ConfigError
from marl_aris.physics.rates import noma_rates
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator

HEX8 = "configs/hex8_uav3.yaml"


def _slot(radius, via_ris=False):
    cfg = load_config(HEX8, {"system.interference_radius_m": radius, "system.interference_via_ris": via_ris})
    sim = BatchedSimulator(cfg, 3, seed=2, prefetch=False)
    theta = torch.rand(3, sim.M, sim.K, generator=torch.Generator().manual_seed(0)) * 6
    out = sim.step(Action(sim.hover(), theta, torch.full((3, sim.I), 0.8)))
    return sim, out


@pytest.mark.parametrize("via_ris", [False, True])
def test_far_interferers_are_dropped_and_nothing_else(via_ris):
    exact_sim, exact = _slot(None, via_ris)
    sim, out = _slot(100.0, via_ris)
    far = sim.beyond_radius(100.0)
    assert far.any() and not (far & sim.served).any()
    gain, gain_int = exact_sim.gains(exact.channels, exact.theta)
    cut, cut_int = sim.gains(out.channels, out.theta)
    assert torch.equal(cut, gain.masked_fill(far, 0.0))
    assert torch.equal(cut_int, gain_int.masked_fill(far, 0.0))
    rates, _ = noma_rates(cut, cut_int, out.lam, sim.membership, sim.inv_rho)
    torch.testing.assert_close(out.rates, rates)
    assert (out.rates >= exact.rates - 1e-5).all()  # less interference, never less rate


def test_a_radius_beyond_the_layout_is_the_exact_model():
    _, exact = _slot(None)
    _, wide = _slot(1e4)
    assert torch.equal(exact.rates, wide.rates)


@pytest.mark.parametrize("bad", [0.0, -5.0, 1e9])
def test_interference_radius_is_validated(bad):
    with pytest.raises(ConfigError, match="interference_radius_m"):
        load_config(HEX8, {"system.interference_radius_m": bad})
