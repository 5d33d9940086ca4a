"""Path gain, steering vector and fading statistics (paper eqs. 1-2).

Closed forms on chosen inputs, and statistics of the simulator's own channel draws checked within
a few standard errors derived from the sample size (Sionna-style).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from reference_model import LAYOUT_A, LAYOUT_C, layout_overrides

from marl_aris.config import load_config
from marl_aris.physics.fading import (
    rician_channel,
    rician_normalized_,
    rician_scale,
    sin_aoa,
    steering_vector,
)
from marl_aris.physics.pathloss import path_gain
from marl_aris.physics.units import db_to_linear, noise_power_dbm, transmit_snr
from marl_aris.sim.simulator import BatchedSimulator

F64 = torch.float64


# ---------------------------------------------------------------------------------------------
# units and path gain
# ---------------------------------------------------------------------------------------------


def test_units_of_paper_table():
    assert db_to_linear(-30.0) == pytest.approx(1e-3)
    assert db_to_linear(3.0) == pytest.approx(1.99526, rel=1e-5)
    # sigma^2 = -174 dBm/Hz + 10 log10(10 MHz) = -104 dBm; rho = 20 dBm - (-104 dBm) = 124 dB
    assert noise_power_dbm(-174.0, 10e6) == pytest.approx(-104.0)
    assert transmit_snr(20.0, -104.0) == pytest.approx(10**12.4, rel=1e-12)


def test_path_gain_closed_form():
    d = torch.tensor([1.0, 10.0, 100.0], dtype=F64)
    torch.testing.assert_close(path_gain(d, 2.0, 1e-3), torch.tensor([1e-3, 1e-5, 1e-7], dtype=F64))
    torch.testing.assert_close(
        path_gain(torch.tensor([10.0], dtype=F64), 3.5, 1e-3), torch.tensor([1e-3 / 10**3.5], dtype=F64)
    )
    alpha = torch.tensor([3.0, 3.5], dtype=F64)
    torch.testing.assert_close(
        path_gain(torch.tensor([2.0, 2.0], dtype=F64), alpha, 1.0), torch.tensor([1 / 8, 2**-3.5], dtype=F64)
    )


# ---------------------------------------------------------------------------------------------
# steering vector a(w)_k = exp(j k pi sin w), k = 0..K-1
# ---------------------------------------------------------------------------------------------


def test_steering_vector_hand_values():
    one = steering_vector(torch.tensor(0.3, dtype=F64), 1)
    torch.testing.assert_close(one, torch.tensor([1.0 + 0j], dtype=torch.complex128))
    # sin w = 1/2, K = 2: [1, exp(j pi/2)] = [1, j]
    two = steering_vector(torch.tensor(0.5, dtype=F64), 2)
    torch.testing.assert_close(two, torch.tensor([1, 1j], dtype=torch.complex128))
    # endfire sin w = 1: alternating signs; sin w = -1/2, K = 4: [1, -j, -1, j]
    torch.testing.assert_close(
        steering_vector(torch.tensor(1.0, dtype=F64), 4), torch.tensor([1, -1, 1, -1], dtype=torch.complex128)
    )
    torch.testing.assert_close(
        steering_vector(torch.tensor(-0.5, dtype=F64), 4),
        torch.tensor([1, -1j, -1, 1j], dtype=torch.complex128),
    )
    # broadside sin w = 0: all ones
    torch.testing.assert_close(
        steering_vector(torch.tensor(0.0, dtype=F64), 6), torch.ones(6, dtype=torch.complex128)
    )


@pytest.mark.parametrize("K", [1, 2, 3, 4, 5, 7, 12, 13, 64, 120, 121, 127])
def test_steering_vector_matches_direct_formula_for_every_K(K):
    sin_w = torch.tensor([[-0.93, -0.2], [0.0, 0.61]], dtype=F64)
    a = steering_vector(sin_w, K)
    assert a.shape == (2, 2, K) and a.dtype == torch.complex128
    k = np.arange(K)
    expected = np.exp(1j * np.pi * sin_w.numpy()[..., None] * k)
    np.testing.assert_allclose(a.numpy(), expected, rtol=0, atol=1e-9)


def test_steering_vector_float32_gives_complex64_unit_modulus():
    a = steering_vector(torch.tensor([0.77, -0.31]), 120)
    assert a.dtype == torch.complex64
    torch.testing.assert_close(a.abs(), torch.ones(2, 120), atol=1e-5, rtol=0)
    expected = np.exp(1j * np.pi * np.array([0.77, -0.31], dtype=np.float32)[:, None] * np.arange(120))
    np.testing.assert_allclose(a.numpy(), expected, atol=2e-4)


def test_sin_aoa_is_offset_along_x_over_3d_distance():
    ris = torch.tensor([[0.0, 0.0, 50.0]], dtype=F64)
    other = torch.tensor([[30.0, 40.0, 25.0]], dtype=F64)
    d = torch.tensor([math.sqrt(30**2 + 40**2 + 25**2)], dtype=F64)
    assert sin_aoa(ris, other, d).item() == pytest.approx(30 / math.sqrt(3125))
    # the far end on the other side of the array gives the opposite sign
    other2 = torch.tensor([[-30.0, 40.0, 25.0]], dtype=F64)
    assert sin_aoa(ris, other2, d).item() == pytest.approx(-30 / math.sqrt(3125))


# ---------------------------------------------------------------------------------------------
# Rician link, eq. 2
# ---------------------------------------------------------------------------------------------


def test_rician_channel_without_scatter_is_los_vector():
    # g = 0: h = sqrt(beta kappa / (1 + kappa)) a(w)
    beta, kappa, K = torch.tensor([4.0], dtype=F64), 3.0, 3
    g = torch.zeros(1, K, dtype=torch.complex128)
    h = rician_channel(beta, torch.tensor([0.5], dtype=F64), kappa, g)
    torch.testing.assert_close(h, math.sqrt(4 * 3 / 4) * torch.tensor([[1, 1j, -1]], dtype=torch.complex128))
    assert g.abs().sum() == 0  # rician_channel does not touch its input
    # in-place variant plus scale gives the same channel
    g2 = torch.full((1, K), 1 - 2j, dtype=torch.complex128)
    h2 = rician_channel(beta, torch.tensor([0.5], dtype=F64), kappa, g2)
    expected = math.sqrt(4 / 4) * (math.sqrt(3) * torch.tensor([1, 1j, -1]) + (1 - 2j))
    torch.testing.assert_close(h2[0], expected.to(torch.complex128))
    scaled = rician_scale(beta, kappa).unsqueeze(-1) * rician_normalized_(
        g2, torch.tensor([0.5], dtype=F64), kappa
    )
    torch.testing.assert_close(scaled, h2)


def test_rician_statistics_mean_gain_and_k_factor():
    n, K, beta, kappa = 40000, 4, 2.5e-4, db_to_linear(3.0)
    gen = torch.Generator().manual_seed(0)
    g = torch.randn(n, K, generator=gen, dtype=torch.complex128)  # CN(0, 1), unit total variance
    sin_w = torch.full((n,), -0.4, dtype=F64)
    h = rician_channel(torch.full((n,), beta, dtype=F64), sin_w, kappa, g).numpy()
    los = math.sqrt(beta * kappa / (1 + kappa)) * np.exp(1j * np.pi * -0.4 * np.arange(K))
    s2 = beta / (1 + kappa)  # NLoS power per element
    # mean = LoS component, within 4 standard errors per real component
    se_mean = math.sqrt(s2 / 2 / n)
    assert np.all(np.abs(h.mean(0).real - los.real) < 4 * se_mean)
    assert np.all(np.abs(h.mean(0).imag - los.imag) < 4 * se_mean)
    # E|h_k|^2 = beta; Var|h|^2 = s2^2 + 2 |mu|^2 s2 for h = mu + CN(0, s2)
    power = np.abs(h) ** 2
    se_power = math.sqrt((s2**2 + 2 * abs(los[0]) ** 2 * s2) / n)
    assert np.all(np.abs(power.mean(0) - beta) < 4 * se_power)
    # Rician K factor: |E h|^2 / Var h = kappa (relative SE ~ sqrt(2 / (n K)) of the variance)
    k_hat = np.mean(np.abs(h.mean(0)) ** 2) / np.mean(np.var(h, axis=0))
    assert k_hat == pytest.approx(kappa, rel=4 * math.sqrt(2 / (n * K)) + 4 * se_mean / abs(los[0]))


# ---------------------------------------------------------------------------------------------
# the simulator's channel draws
# ---------------------------------------------------------------------------------------------


def _sim(layout: dict, n: int, K: int, **extra) -> BatchedSimulator:
    overrides = {
        **layout_overrides(layout),
        "scenario.ris_elements": K,
        "channel.dtype": "complex128",
        **extra,
    }
    return BatchedSimulator(load_config(None, overrides), num_envs=n, seed=7, prefetch=False)


def _geometry(layout: dict):
    """3-D distances computed here from the layout: direct [I, U], BS-ARIS [I, M], ARIS-user
    [M, U], and the steering sines (x_far - x_ris) / d_3D."""
    bs = np.asarray(layout["bs_positions"])
    users = np.concatenate([layout["center_users"], layout["edge_users"]])
    uav = np.asarray(layout["uav_start"])
    d_dir = np.sqrt(((bs[:, None] - users[None]) ** 2).sum(-1) + 25.0**2)
    d_br = np.sqrt(((bs[:, None] - uav[None]) ** 2).sum(-1) + 25.0**2)
    d_ru = np.sqrt(((uav[:, None] - users[None]) ** 2).sum(-1) + 50.0**2)
    sin_br = (bs[:, None, 0] - uav[None, :, 0]) / d_br
    sin_ru = (users[None, :, 0] - uav[:, None, 0]) / d_ru
    return d_dir, d_br, d_ru, sin_br, sin_ru


def test_direct_links_rayleigh_mean_gain_and_exponents():
    n = 6000
    sim = _sim(LAYOUT_C, n, 2, **{"channel.edge_direct_blocked": False})
    ch = sim.advance(sim.hover())
    h = ch.h_direct.numpy()  # [n, I, U]
    d_dir = _geometry(LAYOUT_C)[0]
    I, U = d_dir.shape
    alpha = np.full((I, U), 3.5)  # interference links and (unblocked) edge links
    alpha[np.arange(I), np.arange(I)] = 3.0  # BS i -> its own centre user
    beta = 1e-3 / d_dir**alpha
    power = np.abs(h) ** 2
    # |h|^2 ~ Exp(beta): SE of the mean = beta / sqrt(n)
    assert np.all(np.abs(power.mean(0) / beta - 1) < 4 / math.sqrt(n))
    # Rayleigh: P(|h|^2 > beta) = exp(-1); zero mean
    frac = (power > beta).mean(0)
    assert np.all(np.abs(frac - math.exp(-1)) < 4 * math.sqrt(math.exp(-1) * (1 - math.exp(-1)) / n))
    assert np.all(np.abs(h.mean(0)) < 4 * np.sqrt(beta / n))


def test_edge_direct_links_blocked_by_default():
    sim = _sim(LAYOUT_A, 50, 2)
    ch = sim.advance(sim.hover())
    assert torch.all(ch.h_direct[:, :, 2] == 0)
    assert torch.all(ch.h_direct[:, :, :2] != 0)


def test_ris_links_rician_mean_gain_los_and_k_factor():
    n, K = 3000, 8
    sim = _sim(LAYOUT_C, n, K)
    ch = sim.advance(sim.hover())
    h_br = (ch.g_br * ch.scale_br.unsqueeze(-1)).numpy()  # [n, I, M, K]
    h_ru = (ch.g_ru * ch.scale_ru.unsqueeze(-1)).numpy()  # [n, M, U, K]
    _, d_br, d_ru, sin_br, sin_ru = _geometry(LAYOUT_C)
    kappa = db_to_linear(3.0)
    k = np.arange(K)
    for h, d, sin_w in ((h_br, d_br, sin_br), (h_ru, d_ru, sin_ru)):
        beta = 1e-3 / d**2.2  # [A, B]
        los = np.sqrt(beta * kappa / (1 + kappa))[..., None] * np.exp(1j * np.pi * sin_w[..., None] * k)
        s2 = (beta / (1 + kappa))[..., None]
        se = np.sqrt(s2 / 2 / n)
        assert np.all(np.abs(h.mean(0).real - los.real) < 4.5 * se)
        assert np.all(np.abs(h.mean(0).imag - los.imag) < 4.5 * se)
        power = (np.abs(h) ** 2).mean(0)  # [A, B, K]
        se_p = np.sqrt((s2**2 + 2 * np.abs(los) ** 2 * s2) / n)
        assert np.all(np.abs(power - beta[..., None]) < 4.5 * se_p)
        # K factor per link, pooled over elements
        k_hat = (np.abs(h.mean(0)) ** 2).mean(-1) / h.var(0).mean(-1)
        assert np.all(np.abs(k_hat / kappa - 1) < 0.1)


def test_fading_is_redrawn_every_slot_and_independent_across_envs():
    n = 4000
    sim = _sim(LAYOUT_A, n, 4)
    a = sim.advance(sim.hover()).h_direct[:, 0, 0].numpy()
    b = sim.advance(sim.hover()).h_direct[:, 0, 0].numpy()
    a, b = a / np.sqrt(np.mean(np.abs(a) ** 2)), b / np.sqrt(np.mean(np.abs(b) ** 2))
    # complex correlation between slots and between neighbouring envs ~ CN(0, 1/n)
    assert abs(np.mean(a * np.conj(b))) < 4 / math.sqrt(n)
    assert abs(np.mean(a[1:] * np.conj(a[:-1]))) < 4 / math.sqrt(n)
    assert not np.allclose(a, b)
