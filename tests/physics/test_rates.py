"""SINRs and rates of CoMP-NOMA / CoMP-OMA on hand-built gains (paper eqs. 5-9).

Expected values are worked out by hand from the paper's formulas and written as the arithmetic
they come from; nothing here calls the function under test to get an expected value.
Users are c0..c<I-1>, then the edge users f0..; gains are |H_iu|^2 ``[I, U]``.
"""

from __future__ import annotations

import math

import pytest
import torch

from marl_aris.physics.rates import noma_rates, noma_sinr, oma_rates

F64 = torch.float64


def t(x) -> torch.Tensor:
    return torch.tensor(x, dtype=F64)


def membership(clusters: list[list[int]], I: int) -> torch.Tensor:
    out = torch.zeros(len(clusters), I, dtype=torch.bool)
    for f, members in enumerate(clusters):
        out[f, members] = True
    return out


# ---------------------------------------------------------------------------------------------
# the paper's two-cell case, I = 2, one cluster {0, 1}, one edge user
# ---------------------------------------------------------------------------------------------

# effective gains |H_iu|^2, columns c0, c1, f. Row i = BS i. The cross entries of the effective
# channel (H_1c0, H_0c1) are large on purpose: eq. 8 uses the *direct* interference links only.
GAIN_2 = [[4.0, 50.0, 1.0], [100.0, 2.0, 3.0]]
GAIN_INT_2 = [
    [9.9, 0.25, 7.7],  # |h_0c1|^2 = 0.25 (the entries at c0 and f are never used)
    [0.5, 9.9, 7.7],
]  # |h_1c0|^2 = 0.5
LAM_2 = [0.7, 0.9]
INV_RHO = 0.1


def test_two_cell_sinrs_equal_paper_eqs_5_7_8_by_hand():
    gamma, gamma_sic, sic_ok = noma_sinr(t(GAIN_2), t(GAIN_INT_2), t(LAM_2), membership([[0, 1]], 2), INV_RHO)
    # eq. 5: (l0 |H0f|^2 + l1 |H1f|^2) / ((1-l0)|H0f|^2 + (1-l1)|H1f|^2 + 1/rho)
    gamma_f = (0.7 * 1.0 + 0.9 * 3.0) / (0.3 * 1.0 + 0.1 * 3.0 + 0.1)  # = 3.4 / 0.7
    # eq. 8: (1-l_i)|H_ici|^2 / (|h_i'ci|^2 + 1/rho)
    gamma_c0 = 0.3 * 4.0 / (0.5 + 0.1)  # = 2
    gamma_c1 = 0.1 * 2.0 / (0.25 + 0.1)  # = 4/7
    # eq. 7: l_i |H_ici|^2 / ((1-l_i)|H_ici|^2 + |h_i'ci|^2 + 1/rho)
    sic_c0 = 0.7 * 4.0 / (0.3 * 4.0 + 0.5 + 0.1)  # = 14/9
    sic_c1 = 0.9 * 2.0 / (0.1 * 2.0 + 0.25 + 0.1)  # = 36/11
    torch.testing.assert_close(gamma, t([gamma_c0, gamma_c1, gamma_f]))
    torch.testing.assert_close(gamma_sic, t([sic_c0, sic_c1]))
    assert gamma_f == pytest.approx(34 / 7) and gamma_c1 == pytest.approx(4 / 7)
    # SIC needs gamma_ci->f >= gamma_f at both centre users; 14/9 < 34/7
    assert sic_ok.tolist() == [False]


def test_two_cell_rates_are_log2_one_plus_sinr_eq_9():
    rates, sic_ok = noma_rates(t(GAIN_2), t(GAIN_INT_2), t(LAM_2), membership([[0, 1]], 2), INV_RHO)
    expected = [math.log2(1 + 2.0), math.log2(1 + 4 / 7), math.log2(1 + 34 / 7)]
    torch.testing.assert_close(rates, t(expected))
    assert sic_ok.tolist() == [False]


def test_enforce_sic_caps_edge_rate_by_worst_centre_sic_sinr():
    rates, _ = noma_rates(
        t(GAIN_2), t(GAIN_INT_2), t(LAM_2), membership([[0, 1]], 2), INV_RHO, enforce_sic=True
    )
    # R_f = log2(1 + min(gamma_f, gamma_c0->f, gamma_c1->f)) = log2(1 + min(34/7, 14/9, 36/11))
    expected = [math.log2(3.0), math.log2(1 + 4 / 7), math.log2(1 + 14 / 9)]
    torch.testing.assert_close(rates, t(expected))


def test_sic_ok_true_when_centre_users_decode_edge_signal():
    # strong centre users, weak edge user: gamma_ci->f is large at both
    gain = [[10.0, 0.0, 0.2], [0.0, 20.0, 0.1]]
    gain_int = [[0.0, 0.1, 0.0], [0.1, 0.0, 0.0]]
    gamma, gamma_sic, sic_ok = noma_sinr(t(gain), t(gain_int), t([0.8, 0.8]), membership([[0, 1]], 2), 0.01)
    gamma_f = (0.8 * 0.2 + 0.8 * 0.1) / (0.2 * 0.2 + 0.2 * 0.1 + 0.01)  # 0.24 / 0.07
    sic_c0 = 0.8 * 10 / (0.2 * 10 + 0.1 + 0.01)
    sic_c1 = 0.8 * 20 / (0.2 * 20 + 0.1 + 0.01)
    assert gamma[2].item() == pytest.approx(gamma_f)
    torch.testing.assert_close(gamma_sic, t([sic_c0, sic_c1]))
    assert min(sic_c0, sic_c1) >= gamma_f
    assert sic_ok.tolist() == [True]
    # enforce_sic changes nothing when SIC already holds
    r_free, _ = noma_rates(t(gain), t(gain_int), t([0.8, 0.8]), membership([[0, 1]], 2), 0.01)
    r_sic, _ = noma_rates(t(gain), t(gain_int), t([0.8, 0.8]), membership([[0, 1]], 2), 0.01, True)
    torch.testing.assert_close(r_free, r_sic)


def paper_two_cell(gain, gain_int, lam, inv_rho):
    """Eqs. 5, 7, 8 written literally for I = 2 (no loops, no clusters)."""
    H0c0, H1c1 = gain[..., 0, 0], gain[..., 1, 1]
    H0f, H1f = gain[..., 0, 2], gain[..., 1, 2]
    h1c0, h0c1 = gain_int[..., 1, 0], gain_int[..., 0, 1]
    l0, l1 = lam[..., 0], lam[..., 1]
    g_f = (l0 * H0f + l1 * H1f) / ((1 - l0) * H0f + (1 - l1) * H1f + inv_rho)
    g_c0 = (1 - l0) * H0c0 / (h1c0 + inv_rho)
    g_c1 = (1 - l1) * H1c1 / (h0c1 + inv_rho)
    s_c0 = l0 * H0c0 / ((1 - l0) * H0c0 + h1c0 + inv_rho)
    s_c1 = l1 * H1c1 / ((1 - l1) * H1c1 + h0c1 + inv_rho)
    return torch.stack([g_c0, g_c1, g_f], -1), torch.stack([s_c0, s_c1], -1)


def test_general_formula_reduces_to_paper_two_cell_equations_on_random_gains():
    gen = torch.Generator().manual_seed(3)
    gain = torch.rand(64, 2, 3, generator=gen, dtype=F64).pow(3) * 10
    gain_int = torch.rand(64, 2, 3, generator=gen, dtype=F64).pow(3)
    lam = 0.5 + 0.5 * torch.rand(64, 2, generator=gen, dtype=F64)
    gamma, gamma_sic, sic_ok = noma_sinr(gain, gain_int, lam, membership([[0, 1]], 2), 0.03)
    exp_gamma, exp_sic = paper_two_cell(gain, gain_int, lam, 0.03)
    torch.testing.assert_close(gamma, exp_gamma)
    torch.testing.assert_close(gamma_sic, exp_sic)
    torch.testing.assert_close(sic_ok[..., 0], (exp_sic >= exp_gamma[..., 2:]).all(-1))
    assert 0 < sic_ok.sum() < 64  # both outcomes exercised


# ---------------------------------------------------------------------------------------------
# the general I-cell formula
# ---------------------------------------------------------------------------------------------

# I = 3, cluster S = {0, 2} serves f0; BS 1 is outside every cluster
#          c0    c1    c2    f0
GAIN_3 = [[4.0, 0.0, 0.0, 1.0], [0.0, 2.0, 0.0, 0.6], [0.0, 0.0, 5.0, 2.0]]
GAIN_INT_3 = [[0.0, 0.1, 0.05, 0.0], [0.5, 0.0, 0.15, 0.0], [0.2, 0.3, 0.0, 0.0]]


def test_three_cells_cluster_0_2_and_unclustered_bs_by_hand():
    # I = 3, cluster S = {0, 2} serves f0; BS 1 is outside every cluster (all power to c1).
    lam = [0.7, 0.99, 0.8]  # BS 1's entry must be ignored
    gamma, gamma_sic, sic_ok = noma_sinr(t(GAIN_3), t(GAIN_INT_3), t(lam), membership([[0, 2]], 3), 0.1)
    gamma_c0 = 0.3 * 4.0 / (0.5 + 0.2 + 0.1)  # interference from BS1 and BS2 = 1.5
    gamma_c1 = 1.0 * 2.0 / (0.1 + 0.3 + 0.1)  # lambda_1 = 0: full power = 4
    gamma_c2 = 0.2 * 5.0 / (0.05 + 0.15 + 0.1)  # = 10/3
    # edge user: JT signal from S = {0, 2}; BS 1 (not in S) interferes with its full power
    gamma_f = (0.7 * 1.0 + 0.8 * 2.0) / (0.3 * 1.0 + 0.2 * 2.0 + 0.6 + 0.1)  # = 2.3 / 1.4
    sic_c0 = 0.7 * 4.0 / (0.3 * 4.0 + 0.7 + 0.1)  # = 1.4
    sic_c2 = 0.8 * 5.0 / (0.2 * 5.0 + 0.2 + 0.1)  # = 4 / 1.3
    torch.testing.assert_close(gamma, t([gamma_c0, gamma_c1, gamma_c2, gamma_f]))
    torch.testing.assert_close(gamma_sic, t([sic_c0, 0.0, sic_c2]))
    assert sic_ok.tolist() == [False]  # 1.4 < 2.3/1.4 at c0


def reference_sinr(gain, gain_int, lam, clusters, inv_rho):
    """User-by-user loops over the formulas of paper eqs. 5-9, one slot (lists of floats)."""
    I = len(gain)
    cluster_of = {i: f for f, S in enumerate(clusters) for i in S}
    lam = [lam[i] if i in cluster_of else 0.0 for i in range(I)]
    out = []
    for i in range(I):
        interference = sum(gain_int[j][i] for j in range(I) if j != i)
        out.append((1 - lam[i]) * gain[i][i] / (interference + inv_rho))
    for f, S in enumerate(clusters):
        u = I + f
        num = sum(lam[i] * gain[i][u] for i in S)
        den = (
            sum((1 - lam[i]) * gain[i][u] for i in S)
            + sum(gain[j][u] for j in range(I) if j not in S)
            + inv_rho
        )
        out.append(num / den)
    return out


def test_five_cells_three_clusters_against_user_by_user_loops():
    clusters = [[0, 3], [1], [4]]  # BS 2 unclustered; cluster sizes 2, 1, 1
    I, U = 5, 8
    gen = torch.Generator().manual_seed(11)
    gain = torch.rand(6, I, U, generator=gen, dtype=F64) * 3
    gain_int = torch.rand(6, I, U, generator=gen, dtype=F64)
    lam = 0.5 + 0.5 * torch.rand(6, I, generator=gen, dtype=F64)
    gamma, _, _ = noma_sinr(gain, gain_int, lam, membership(clusters, I), 0.2)
    for n in range(6):
        expected = reference_sinr(gain[n].tolist(), gain_int[n].tolist(), lam[n].tolist(), clusters, 0.2)
        torch.testing.assert_close(gamma[n], t(expected))


def test_rates_broadcast_over_candidate_dimension():
    # LambdaSearch evaluates [N, C, I] candidate lambdas against [N, 1, I, U] gains
    gain = t(GAIN_2).expand(4, 1, 2, 3)
    gain_int = t(GAIN_INT_2).expand(4, 1, 2, 3)
    lam = t([[0.6, 0.6], [0.7, 0.9], [0.95, 0.55]]).expand(4, 3, 2)
    rates, sic_ok = noma_rates(gain, gain_int, lam, membership([[0, 1]], 2), INV_RHO)
    assert rates.shape == (4, 3, 3) and sic_ok.shape == (4, 3, 1)
    torch.testing.assert_close(rates[2, 1, 2], t(math.log2(1 + 34 / 7)))


# ---------------------------------------------------------------------------------------------
# CoMP-OMA
# ---------------------------------------------------------------------------------------------


def test_oma_two_cells_by_hand():
    rates = oma_rates(t(GAIN_2), t(GAIN_INT_2), membership([[0, 1]], 2), INV_RHO)
    expected = [
        0.5 * math.log2(1 + 4.0 / (0.5 + 0.1)),  # half slot, full power, direct interference
        0.5 * math.log2(1 + 2.0 / (0.25 + 0.1)),
        0.5 * math.log2(1 + (1.0 + 3.0) / 0.1),  # non-coherent JT of both BSs
    ]
    torch.testing.assert_close(rates, t(expected))


def test_oma_unclustered_bs_gets_whole_slot_and_interferes_at_edge_user():
    rates = oma_rates(t(GAIN_3), t(GAIN_INT_3), membership([[0, 2]], 3), 0.1)
    expected = [
        0.5 * math.log2(1 + 4.0 / 0.8),
        1.0 * math.log2(1 + 2.0 / 0.5),  # BS 1 serves only c1: the whole slot
        0.5 * math.log2(1 + 5.0 / 0.3),
        0.5 * math.log2(1 + (1.0 + 2.0) / (0.6 + 0.1)),
    ]
    torch.testing.assert_close(rates, t(expected))


def test_no_edge_signal_gives_zero_edge_rate():
    # no-RIS with blocked direct edge links: |H_if|^2 = 0 -> R_f = 0 in NOMA and OMA
    gain = [[4.0, 0.0, 0.0], [0.0, 2.0, 0.0]]
    gain_int = [[0.0, 0.25, 0.0], [0.5, 0.0, 0.0]]
    r_noma, _ = noma_rates(t(gain), t(gain_int), t(LAM_2), membership([[0, 1]], 2), INV_RHO)
    r_oma = oma_rates(t(gain), t(gain_int), membership([[0, 1]], 2), INV_RHO)
    assert r_noma[2].item() == 0.0 and r_oma[2].item() == 0.0
    assert r_noma[0].item() == pytest.approx(math.log2(1 + 0.3 * 4 / 0.6))
