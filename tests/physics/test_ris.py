"""RIS reflection, cascaded channel and co-phasing (paper eqs. 3, 4, 6) on hand-built channels."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from marl_aris.physics.ris import cophase, quantize_phase, reflected_channel, reflection, wrap_phase

C128 = torch.complex128
F64 = torch.float64
PI = math.pi


def test_wrap_phase_into_minus_pi_pi():
    theta = torch.tensor([0.0, PI, -PI, 3 * PI, -3 * PI + 0.25, 7.0], dtype=F64)
    expected = torch.tensor([0.0, -PI, -PI, -PI, -PI + 0.25, 7.0 - 2 * PI], dtype=F64)
    torch.testing.assert_close(wrap_phase(theta), expected)


def test_quantize_phase_one_bit_levels():
    # b = 1: levels -pi + 2 pi q / 2 = {-pi, 0}
    theta = torch.tensor([0.1, -0.1, 1.5, -1.5, 1.6, 2.0, -3.0, 3.1], dtype=F64)
    expected = torch.tensor([0.0, 0.0, 0.0, 0.0, -PI, -PI, -PI, -PI], dtype=F64)
    torch.testing.assert_close(quantize_phase(theta, 1), expected)


def test_quantize_phase_two_bits_levels_and_wraparound():
    # b = 2: levels {-pi, -pi/2, 0, pi/2}; values near +pi round to -pi (the same phase)
    # 2.2 is 0.63 from pi/2 and 0.94 from pi; 2.5 is 0.93 from pi/2 and 0.64 from pi
    theta = torch.tensor([PI / 2 - 0.1, -PI / 2 + 0.2, 0.7, 0.8, 3.0, -3.0, 2.2, 2.5], dtype=F64)
    expected = torch.tensor([PI / 2, -PI / 2, 0.0, PI / 2, -PI, -PI, PI / 2, -PI], dtype=F64)
    torch.testing.assert_close(quantize_phase(theta, 2), expected)


@pytest.mark.parametrize("bits", [1, 2, 3, 5])
def test_quantize_phase_properties(bits):
    gen = torch.Generator().manual_seed(bits)
    theta = (torch.rand(5000, generator=gen, dtype=F64) * 2 - 1) * 3 * PI
    q = quantize_phase(theta, bits)
    step = 2 * PI / 2**bits
    assert torch.all(q >= -PI) and torch.all(q < PI)
    levels = (q + PI) / step
    torch.testing.assert_close(levels, levels.round())  # on the grid -pi + step * q
    # the error, measured on the circle, is at most half a step
    err = torch.angle(torch.exp(1j * (q - theta)))
    assert err.abs().max() <= step / 2 + 1e-9
    torch.testing.assert_close(quantize_phase(q, bits), q)  # idempotent
    assert len(torch.unique(q)) == 2**bits


def test_reflection_is_unit_amplitude_exp_j_theta():
    theta = torch.tensor([0.0, PI / 2, -PI, -PI / 4], dtype=F64)
    s = reflection(theta)
    r = 1 / math.sqrt(2)
    torch.testing.assert_close(s, torch.tensor([1, 1j, -1, r - 1j * r], dtype=C128))


def test_reflected_channel_hand_built_k2():
    # h_iR = 0.5 [1, j], h_Ru = 3 [2, 1 - j], Theta = diag(1, -1):
    # h_Ru^T Theta h_iR = 1.5 (2 * 1 * 1 + (1 - j)(-1)(j)) = 1.5 (2 - j - 1) = 1.5 - 1.5j
    g_br = torch.tensor([1, 1j], dtype=C128).view(1, 1, 1, 2)
    g_ru = torch.tensor([2, 1 - 1j], dtype=C128).view(1, 1, 1, 2)
    s = torch.tensor([1, -1], dtype=C128).view(1, 1, 2)
    out = reflected_channel(
        g_br, torch.tensor([[[0.5]]], dtype=F64), g_ru, torch.tensor([[[3.0]]], dtype=F64), s
    )
    torch.testing.assert_close(out, torch.tensor([[[1.5 - 1.5j]]], dtype=C128))


def test_reflected_channel_sums_over_every_aris():
    # two ARIS, K = 1: H = a0 b0 s0 + a1 b1 s1 (with scales)
    g_br = torch.tensor([2.0, 1j], dtype=C128).view(1, 1, 2, 1)  # [N, I, M, K]
    g_ru = torch.tensor([1j, 3.0], dtype=C128).view(1, 2, 1, 1)  # [N, M, U, K]
    s = torch.tensor([1j, -1], dtype=C128).view(1, 2, 1)
    scale_br = torch.tensor([[[1.0, 2.0]]], dtype=F64)  # [N, I, M]
    scale_ru = torch.tensor([[[0.5], [0.25]]], dtype=F64)  # [N, M, U]
    out = reflected_channel(g_br, scale_br, g_ru, scale_ru, s)
    expected = (1.0 * 0.5) * (2.0 * 1j * 1j) + (2.0 * 0.25) * (1j * -1 * 3.0)  # -1 - 1.5j
    torch.testing.assert_close(out, torch.tensor([[[expected]]], dtype=C128))


def test_reflected_channel_random_against_explicit_loops():
    N, I, M, U, K = 2, 3, 2, 4, 5
    gen = torch.Generator().manual_seed(0)
    g_br = torch.randn(N, I, M, K, generator=gen, dtype=C128)
    g_ru = torch.randn(N, M, U, K, generator=gen, dtype=C128)
    scale_br = torch.rand(N, I, M, generator=gen, dtype=F64)
    scale_ru = torch.rand(N, M, U, generator=gen, dtype=F64)
    theta = torch.rand(N, M, K, generator=gen, dtype=F64) * 2 * PI - PI
    out = reflected_channel(g_br, scale_br, g_ru, scale_ru, reflection(theta)).numpy()
    gb, gr, sb, sr, th = (x.numpy() for x in (g_br, g_ru, scale_br, scale_ru, theta))
    for n in range(N):
        for i in range(I):
            for u in range(U):
                total = 0j
                for m in range(M):
                    h_im = sb[n, i, m] * gb[n, i, m]
                    h_mu = sr[n, m, u] * gr[n, m, u]
                    total += np.sum(h_mu * np.exp(1j * th[n, m]) * h_im)  # h^T Theta h
                assert out[n, i, u] == pytest.approx(total, rel=1e-10)


def _one_cluster_args(S: int):
    members = torch.arange(S).view(1, S)
    return members, torch.ones(1, S, dtype=torch.bool)


def test_cophase_single_bs_is_exact_coherent_sum():
    # one BS, one edge user (user index 1 of 2), one ARIS: |sum_k c_k s_k| = sum_k |c_k|
    N, K = 16, 12
    gen = torch.Generator().manual_seed(1)
    g_br = torch.randn(N, 1, 1, K, generator=gen, dtype=C128)
    g_ru = torch.randn(N, 1, 2, K, generator=gen, dtype=C128)
    scale_br = torch.full((N, 1, 1), 1e-3, dtype=F64)
    scale_ru = torch.full((N, 1, 2), 2e-3, dtype=F64)
    members, mask = _one_cluster_args(1)
    theta = cophase(
        g_br, scale_br, g_ru, scale_ru, members, mask, torch.tensor([1]), torch.zeros(N, 1, dtype=torch.long)
    )
    assert theta.shape == (N, 1, K)
    assert torch.all(theta >= -PI) and torch.all(theta <= PI)
    H = reflected_channel(g_br, scale_br, g_ru, scale_ru, reflection(theta))[:, 0, 1]
    coherent = (1e-3 * 2e-3) * (g_br[:, 0, 0].abs() * g_ru[:, 0, 1].abs()).sum(-1)
    torch.testing.assert_close(H.abs(), coherent)


def test_cophase_two_bs_cluster_beats_random_phases_and_single_bs_steering():
    N, K = 8, 16
    gen = torch.Generator().manual_seed(2)
    g_br = torch.randn(N, 2, 1, K, generator=gen, dtype=C128)
    g_ru = torch.randn(N, 1, 3, K, generator=gen, dtype=C128)
    scale_br = torch.ones(N, 2, 1, dtype=F64)
    scale_ru = torch.ones(N, 1, 3, dtype=F64)
    members, mask = _one_cluster_args(2)
    theta = cophase(
        g_br, scale_br, g_ru, scale_ru, members, mask, torch.tensor([2]), torch.zeros(N, 1, dtype=torch.long)
    )

    def jt_signal(th):  # non-coherent JT objective sum_{i in S} |H_if|^2
        return (reflected_channel(g_br, scale_br, g_ru, scale_ru, reflection(th))[:, :, 2].abs() ** 2).sum(-1)

    best = jt_signal(theta)
    rand = torch.stack(
        [jt_signal(torch.rand(N, 1, K, generator=gen, dtype=F64) * 2 * PI - PI) for _ in range(200)]
    )
    assert torch.all(best >= rand.max(0).values)
    # at least as good as co-phasing for either BS alone (the projection of a principal
    # eigenvector is not always optimal; allow 5 %)
    for i in range(2):
        c = g_br[:, i, 0] * g_ru[:, 0, 2]
        assert torch.all(best >= 0.95 * jt_signal(-torch.angle(c).unsqueeze(1)))


def test_cophase_identical_bs_channels_is_exact():
    # both BSs see the same cascaded channel up to a common factor: the optimum is co-phasing it
    N, K = 4, 10
    gen = torch.Generator().manual_seed(3)
    base = torch.randn(N, 1, 1, K, generator=gen, dtype=C128)
    g_br = torch.cat([base, (0.5 - 0.5j) * base], 1)
    g_ru = torch.randn(N, 1, 2, K, generator=gen, dtype=C128)
    ones = torch.ones(N, 2, 1, dtype=F64)
    members, mask = _one_cluster_args(2)
    theta = cophase(
        g_br,
        ones,
        g_ru,
        torch.ones(N, 1, 2, dtype=F64),
        members,
        mask,
        torch.tensor([1]),
        torch.zeros(N, 1, dtype=torch.long),
    )
    H = reflected_channel(g_br, ones, g_ru, torch.ones(N, 1, 2, dtype=F64), reflection(theta))
    coherent = (base[:, 0, 0].abs() * g_ru[:, 0, 1].abs()).sum(-1)
    torch.testing.assert_close(H[:, 0, 1].abs(), coherent)
    torch.testing.assert_close(H[:, 1, 1].abs(), coherent * abs(0.5 - 0.5j))
