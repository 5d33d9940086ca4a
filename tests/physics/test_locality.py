"""``system.interference_radius_m``: interference from BSs beyond the radius is dropped, nothing
else changes; null (the default) is the exact model. The simulator computes the reflected part
only for each user's BSs within the radius (gathered, :meth:`BatchedSimulator.locality`): its
gains equal the exact model's masked with :meth:`beyond_radius` to float32 rounding."""

from __future__ import annotations

import pytest
import torch

from marl_aris.config import load_config
from marl_aris.errors import ConfigError
from marl_aris.physics.rates import noma_rates
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator

HEX8 = "configs/hex8_uav3.yaml"


def _slot(radius, via_ris=False, extra=None, num_envs=3):
    cfg = load_config(
        HEX8,
        {"system.interference_radius_m": radius, "system.interference_via_ris": via_ris, **(extra or {})},
    )
    sim = BatchedSimulator(cfg, num_envs, seed=2, prefetch=False)
    theta = torch.rand(num_envs, sim.M, sim.K, generator=torch.Generator().manual_seed(0)) * 6
    out = sim.step(Action(sim.hover(), theta, torch.full((num_envs, sim.I), 0.8)))
    return sim, out


def _close(a, b):
    """Equal to float32 rounding (the gathered sum adds in another order than the full one)."""
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-12)


@pytest.mark.parametrize("via_ris", [False, True])
def test_far_interferers_are_dropped_and_nothing_else(via_ris):
    exact_sim, exact = _slot(None, via_ris)
    sim, out = _slot(100.0, via_ris)
    far = sim.beyond_radius(100.0)
    assert far.any() and not (far & sim.served).any()
    gain, gain_int = exact_sim.gains(exact.channels, exact.theta)
    cut, cut_int = sim.gains(out.channels, out.theta)
    _close(cut, gain.masked_fill(far, 0.0))
    _close(cut_int, gain_int.masked_fill(far, 0.0))
    rates, _ = noma_rates(
        gain.masked_fill(far, 0.0), gain_int.masked_fill(far, 0.0), out.lam, sim.membership, sim.inv_rho
    )
    _close(out.rates, rates)
    assert (out.rates >= exact.rates - 1e-5).all()  # less interference, never less rate


@pytest.mark.parametrize("via_ris", [False, True])
@pytest.mark.parametrize(
    "extra",
    [
        {"scenario.num_cells": 16, "scenario.num_uavs": 4},
        {"scenario.resample_layout": True},  # every environment its own layout, its own Q
        {"scenario.user_mobility": "random_walk"},  # the users move: the neighbours change
        {"scenario.num_cells": 64, "scenario.num_uavs": 2, "scenario.ris_elements": 8},
    ],
    ids=["hex16", "resampled", "moving_users", "hex64"],
)
def test_gathered_gains_equal_the_masked_exact_gains(via_ris, extra):
    """The gathered reflected sum at each user's near BSs equals the full sum masked with
    :meth:`beyond_radius` (hex-16/4, layouts that differ per environment, moving users), slot
    after slot (the neighbour lists follow the positions)."""
    cfg = load_config(
        HEX8, {"system.interference_radius_m": 90.0, "system.interference_via_ris": via_ris, **extra}
    )
    sim = BatchedSimulator(cfg, 4, seed=2, prefetch=False)
    exact = BatchedSimulator(cfg, 4, seed=2, prefetch=False)
    exact.radius_m = None  # the same draws, the exact model
    theta = torch.rand(4, sim.M, sim.K, generator=torch.Generator().manual_seed(1)) * 6
    lam = torch.full((4, sim.I), 0.7)
    gen = torch.Generator().manual_seed(3)
    for _ in range(3):
        moves = torch.randint(0, 5, (4, sim.M), generator=gen)
        cut = sim.step(Action(moves, theta, lam))
        full = exact.step(Action(moves, theta, lam))
        far = sim.beyond_radius(90.0)
        assert torch.equal(far, exact.beyond_radius(90.0)) and far.any()
        gain, gain_int = exact.gains(full.channels, full.theta)
        cut_gain, cut_int = sim.gains(cut.channels, cut.theta)
        _close(cut_gain, gain.masked_fill(far, 0.0))
        _close(cut_int, gain_int.masked_fill(far, 0.0))


def test_a_radius_beyond_the_layout_is_the_exact_model():
    _, exact = _slot(None)
    _, wide = _slot(1e4)
    _close(exact.rates, wide.rates)


@pytest.mark.parametrize("bad", [0.0, -5.0, 1e9])
def test_interference_radius_is_validated(bad):
    with pytest.raises(ConfigError, match="interference_radius_m"):
        load_config(HEX8, {"system.interference_radius_m": bad})


@pytest.mark.parametrize("via_ris", [False, True])
def test_every_kept_link_is_listed_and_the_lists_are_short(via_ris):
    """Each group's BS list holds every BS within the radius of one of its users (or serving
    it), with no BS twice; at hex-128 with a radius of 2 inter-site distances a group lists
    fewer than half the 128 cells (the work per user is bounded by the radius, not by I)."""
    cfg = load_config(
        HEX8,
        {
            "scenario.num_cells": 128,
            "scenario.num_uavs": 2,
            "scenario.ris_elements": 8,
            "system.interference_radius_m": 140.0,
            "system.interference_via_ris": via_ris,
        },
    )
    sim = BatchedSimulator(cfg, 2, seed=0, prefetch=False)
    far, near = sim.locality()
    assert near.bss.shape[1] < sim.I / 2
    listed = torch.zeros(sim.I, sim.U, dtype=torch.bool)
    for p in range(near.bss.shape[0]):
        assert len(set(near.bss[p].tolist())) == near.bss.shape[1]
        users = near.users[p][near.user_valid[p]]
        listed[near.bss[p].unsqueeze(1), users.unsqueeze(0)] = True
    read = torch.ones(sim.I, sim.U, dtype=torch.bool)
    if not via_ris:
        read[:, : sim.I] = False  # the centre users read their own BS's reflected part alone
    assert ((~far).any(0) & read & ~listed).sum() == 0
    assert sorted(near.users[near.user_valid].tolist()) == sorted(read.any(0).nonzero().flatten().tolist())


@pytest.mark.parametrize("via_ris", [False, True])
@pytest.mark.parametrize("fraction", [0.0, 1e9], ids=["dense", "listed"])
def test_the_dense_and_the_grouped_sums_give_the_same_gains(monkeypatch, via_ris, fraction):
    """Where the neighbour lists hold more than NEAR_MAX_FRACTION of the pairs the dense RIS
    sum is used, then the same mask: both paths give the masked exact gains."""
    import marl_aris.sim.simulator as simulator

    monkeypatch.setattr(simulator, "NEAR_MAX_FRACTION", fraction)
    extra = {"scenario.num_cells": 16, "scenario.num_uavs": 4, "scenario.ris_elements": 8}
    sim, out = _slot(100.0, via_ris, extra)
    exact_sim, exact = _slot(None, via_ris, extra)
    assert (sim.locality()[1] is None) == (fraction == 0.0)
    far = sim.beyond_radius(100.0)
    gain, gain_int = exact_sim.gains(exact.channels, exact.theta)
    cut, cut_int = sim.gains(out.channels, out.theta)
    _close(cut, gain.masked_fill(far, 0.0))
    _close(cut_int, gain_int.masked_fill(far, 0.0))


def test_the_grouped_sum_is_used_only_where_its_lists_are_short():
    """At 2 inter-site distances the lists cover every BS at hex-8/3 (the dense sum is cheaper)
    and under half of them at hex-128 (the grouped sum)."""
    over = {"system.interference_radius_m": 140.0, "scenario.ris_elements": 8}
    small = BatchedSimulator(load_config(HEX8, over), 1, seed=0, prefetch=False)
    big = BatchedSimulator(
        load_config(HEX8, {**over, "scenario.num_cells": 128, "scenario.num_uavs": 2}),
        1,
        seed=0,
        prefetch=False,
    )
    assert small.locality()[1] is None and big.locality()[1] is not None
