"""The gathered implementations (cluster members only, the RIS sum's used blocks) give the
results of the dense ones they replaced, to rounding, on the hex-16/4 scale-out config.

The reference is a frozen copy of the replaced functions (``tests/legacy_model.py``); every
input is a fixed draw of the simulator (seeded channels, positions and phases).
"""

from __future__ import annotations

import legacy_model as legacy
import pytest
import torch

from marl_aris.config import load_config
from marl_aris.physics.csi import cascaded_channel
from marl_aris.physics.power import LambdaSearch
from marl_aris.physics.rates import noma_rates, noma_sinr
from marl_aris.physics.ris import cophase_cascaded, edge_cascaded, reflection
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator

HEX16 = "configs/hex16_uav4.yaml"


@pytest.fixture(scope="module")
def slot():
    """A hex-16/4 simulator (4 environments) one slot after random moves, its channels and
    random phases."""
    sim = BatchedSimulator(load_config(HEX16), 4, seed=7, prefetch=False)
    gen = torch.Generator().manual_seed(7)
    moves = torch.randint(0, 5, (4, sim.M), generator=gen)
    theta = (torch.rand(4, sim.M, sim.K, generator=gen) * 2 - 1) * torch.pi
    for _ in range(3):
        out = sim.step(Action(moves, theta, torch.full((4, sim.I), 0.8)))
    yield sim, out.channels, theta
    sim.close()


def _legacy_gains(sim, ch, theta):
    H = ch.h_direct + legacy.reflected_channel(ch.g_br, ch.scale_br, ch.g_ru, ch.scale_ru, reflection(theta))
    return H.abs().square(), ch.h_direct.abs().square()


def _phasors_close(a, b, atol):
    torch.testing.assert_close(
        torch.polar(torch.ones_like(a), a), torch.polar(torch.ones_like(b), b), atol=atol, rtol=0
    )


def test_reflected_blocks_the_rates_read_equal_the_dense_ris_sum(slot):
    sim, ch, theta = slot
    gain, gain_int = sim.gains(ch, theta)
    ref, ref_int = _legacy_gains(sim, ch, theta)
    I = sim.I
    torch.testing.assert_close(
        torch.diagonal(gain[..., :I], dim1=-2, dim2=-1),
        torch.diagonal(ref[..., :I], dim1=-2, dim2=-1),
        rtol=1e-4,
        atol=0,
    )
    torch.testing.assert_close(gain[..., I:], ref[..., I:], rtol=1e-4, atol=1e-30)
    torch.testing.assert_close(gain_int, ref_int, rtol=1e-6, atol=0)
    # with interference via the RIS every block is the dense sum
    via = BatchedSimulator(
        load_config(HEX16, {"system.interference_via_ris": True}), 4, seed=7, prefetch=False
    )
    g_via, g_via_int = via.gains(ch, theta)
    torch.testing.assert_close(g_via, ref, rtol=1e-4, atol=1e-30)
    assert g_via_int is g_via
    via.close()


@pytest.mark.parametrize("enforce_sic", [False, True])
def test_gathered_sinrs_and_rates_equal_the_dense_masks(slot, enforce_sic):
    sim, ch, theta = slot
    gain, gain_int = _legacy_gains(sim, ch, theta)
    lam = 0.5 + 0.5 * torch.rand(4, sim.I, generator=torch.Generator().manual_seed(1))
    got = noma_sinr(gain, gain_int, lam, sim.membership, sim.inv_rho)
    ref = legacy.noma_sinr(gain, gain_int, lam, sim.membership, sim.inv_rho)
    for a, b in zip(got, ref):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=0)
    rates, ok = noma_rates(gain, gain_int, lam, sim.membership, sim.inv_rho, enforce_sic)
    ref_rates, ref_ok = legacy.noma_rates(gain, gain_int, lam, sim.membership, sim.inv_rho, enforce_sic)
    torch.testing.assert_close(rates, ref_rates, rtol=1e-5, atol=1e-7)
    assert torch.equal(ok, ref_ok)


@pytest.mark.parametrize("targets", [1, 2])
def test_gathered_cophasing_equals_the_dense_gram_matrices(slot, targets):
    sim, ch, _ = slot
    target = sim.phase_targets(ch.uav_xy, targets)
    ref = legacy.cophase(
        ch.g_br, ch.scale_br, ch.g_ru, ch.scale_ru, sim.members, sim.member_mask, sim.edge_user, target
    )
    _phasors_close(sim.cophase(ch, targets), ref, atol=1e-4)
    # from the cascaded channels (an estimate's path)
    c = edge_cascaded(
        cascaded_channel(ch.g_br, ch.scale_br, ch.g_ru, ch.scale_ru), sim.members, sim.edge_user
    )
    _phasors_close(
        cophase_cascaded(c, sim.member_mask, target),
        legacy.cophase_cascaded(c, sim.member_mask, target),
        atol=1e-4,
    )
    # line of sight, from the positions
    sin_w, d = ch.link_geometry
    I = sim.I
    ref_los = legacy.los_cophase(
        sin_w[..., :I].transpose(1, 2),
        d[..., :I].transpose(1, 2),
        sin_w[..., I:],
        d[..., I:],
        sim.K,
        sim.cfg.channel.alpha_ris,
        sim.members,
        sim.member_mask,
        sim.edge_user,
        target,
    )
    _phasors_close(sim.los_phases(ch.uav_xy, ch.link_geometry, targets), ref_los, atol=1e-4)


def test_lambda_search_finds_the_dense_searchs_lambdas(slot):
    sim, ch, theta = slot
    gain, gain_int = _legacy_gains(sim, ch, theta)
    args = (sim.membership, sim.rate_min, sim.cfg.baseline.lam_grid_step, sim.inv_rho)
    new, old = LambdaSearch(*args), legacy.LambdaSearch(*args)
    assert torch.equal(new(gain, gain_int), old(gain, gain_int))
    assert torch.equal(new(gain, gain_int, exact=False), old(gain, gain_int, exact=False))
    # the constant lambdas of many rows (the los search), other phases give other rows
    rows = [_legacy_gains(sim, ch, theta + k) for k in range(3)]
    g, gi = torch.cat([r[0] for r in rows]), torch.cat([r[1] for r in rows])
    assert torch.equal(new.best_constant(g, gi), old.best_constant(g, gi))
    cand = torch.randint(1, new.J, (6, sim.F, new.slots), generator=torch.Generator().manual_seed(2))
    torch.testing.assert_close(
        new.mean_objective(g, gi, cand), old._mean_objective(g, gi, cand), rtol=1e-5, atol=1e-6
    )
