"""Lambda search against a brute force written here (objective: eq. 12 share of each cluster).

The brute force computes the SINRs of eqs. 5 and 8 itself (numpy, user by user), evaluates
J_f = (sum of the cluster's rates) (1 - violations / cluster users) on the whole grid
``0.5 + j step``, j = 1..J-1, and takes the maximum.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from marl_aris.physics.power import LambdaSearch

RATE_MIN_C, RATE_MIN_F = 0.5, 0.2


def cluster_objective(gain, gain_int, lam, clusters, inv_rho, f):
    """J_f for one slot: ``gain``/``gain_int`` [I, U] numpy, ``lam`` [I] (unclustered ignored)."""
    I = gain.shape[0]
    cluster_of = {i: c for c, S in enumerate(clusters) for i in S}
    lam = [lam[i] if i in cluster_of else 0.0 for i in range(I)]
    S = clusters[f]
    rates, zeta = [], []
    for i in S:
        interference = sum(gain_int[j, i] for j in range(I) if j != i)
        r = np.log2(1 + (1 - lam[i]) * gain[i, i] / (interference + inv_rho))
        rates.append(r)
        zeta.append(r <= RATE_MIN_C)
    u = I + f
    num = sum(lam[i] * gain[i, u] for i in S)
    den = (
        sum((1 - lam[i]) * gain[i, u] for i in S) + sum(gain[j, u] for j in range(I) if j not in S) + inv_rho
    )
    r = np.log2(1 + num / den)
    rates.append(r)
    zeta.append(r <= RATE_MIN_F)
    return sum(rates) * (1 - sum(zeta) / len(zeta))


def brute_force(gain, gain_int, clusters, inv_rho, step, shared=False):
    """Best J_f of every cluster over the whole grid (jointly over its BSs, or one shared lambda)."""
    grid = 0.5 + step * np.arange(1, int(round(0.5 / step)))
    I = gain.shape[0]
    best = []
    for f, S in enumerate(clusters):
        top = -np.inf
        combos = ((v,) * len(S) for v in grid) if shared else itertools.product(grid, repeat=len(S))
        for combo in combos:
            lam = np.zeros(I)
            lam[list(S)] = combo
            top = max(top, cluster_objective(gain, gain_int, lam, clusters, inv_rho, f))
        best.append(top)
    return best


def make_search(clusters, I, step, inv_rho):
    membership = torch.zeros(len(clusters), I, dtype=torch.bool)
    for f, S in enumerate(clusters):
        membership[f, S] = True
    F = len(clusters)
    rate_min = torch.tensor([RATE_MIN_C] * I + [RATE_MIN_F] * F, dtype=torch.float64)
    return LambdaSearch(membership, rate_min, step, inv_rho)


def random_gains(rng, n, I, U, scale_choices=(0.1, 1.0, 10.0)):
    # exponential fading times a per-slot scale, so that QoS limits bite in some slots
    gain = rng.exponential(size=(n, I, U)) * rng.choice(scale_choices, size=(n, 1, 1))
    gain[:, np.arange(I), np.arange(I)] *= 10
    gain_int = rng.exponential(size=(n, I, U)) * 0.5
    return gain, gain_int


def test_two_bs_cluster_returns_grid_optimum_when_grid_is_coarse():
    # step 0.05: the coarse stage is the whole grid (9 x 9 values), so the result is exact
    rng = np.random.default_rng(0)
    gain, gain_int = random_gains(rng, 150, 2, 3)
    search = make_search([[0, 1]], 2, 0.05, 0.1)
    lam = search(torch.tensor(gain), torch.tensor(gain_int)).numpy()
    grid_idx = (lam - 0.5) / 0.05
    np.testing.assert_allclose(grid_idx, np.round(grid_idx), atol=1e-9)
    assert np.all((lam > 0.5) & (lam < 1.0))
    off_corner = 0
    for n in range(len(gain)):
        (best,) = brute_force(gain[n], gain_int[n], [[0, 1]], 0.1, 0.05)
        got = cluster_objective(gain[n], gain_int[n], lam[n], [[0, 1]], 0.1, 0)
        assert got == pytest.approx(best, rel=1e-12, abs=1e-12), n
        corner = cluster_objective(gain[n], gain_int[n], [0.55, 0.55], [[0, 1]], 0.1, 0)
        off_corner += best > corner + 1e-9
    assert off_corner >= 10  # QoS limits move the optimum away from the sum-rate corner


def two_cell_grid_rates(gain, gain_int, inv_rho, grid):
    """Rates of c0, c1, f on the whole grid ``[J, J, 3]`` (eqs. 5 and 8 for I = 2)."""
    l0, l1 = np.meshgrid(grid, grid, indexing="ij")
    g_c0 = (1 - l0) * gain[0, 0] / (gain_int[1, 0] + inv_rho)
    g_c1 = (1 - l1) * gain[1, 1] / (gain_int[0, 1] + inv_rho)
    g_f = (l0 * gain[0, 2] + l1 * gain[1, 2]) / ((1 - l0) * gain[0, 2] + (1 - l1) * gain[1, 2] + inv_rho)
    return np.log2(1 + np.stack([g_c0, g_c1, g_f], -1))


def test_two_bs_cluster_default_step_exact_when_qos_never_binds():
    # strong links: every user meets its QoS rate on the whole grid, so J = sum rate (smooth)
    rng = np.random.default_rng(1)
    gain, gain_int = random_gains(rng, 200, 2, 3, scale_choices=(10.0,))
    search = make_search([[0, 1]], 2, 0.005, 0.1)
    lam = search(torch.tensor(gain), torch.tensor(gain_int)).numpy()
    grid = 0.5 + 0.005 * np.arange(1, 100)
    checked = 0
    for n in range(len(gain)):
        rates = two_cell_grid_rates(gain[n], gain_int[n], 0.1, grid)
        if np.any(rates <= np.array([RATE_MIN_C, RATE_MIN_C, RATE_MIN_F])):
            continue
        got = cluster_objective(gain[n], gain_int[n], lam[n], [[0, 1]], 0.1, 0)
        assert got == pytest.approx(rates.sum(-1).max(), rel=1e-12), n
        checked += 1
    assert checked >= 20


def qos_cliff_case():
    """c1's rate crosses R_c^min = 0.5 between lambda_1 = 0.760 and 0.765 while the edge rate
    still grows with lambda_1: the grid optimum sits at the cliff, (0.505, 0.760)."""
    x = (np.sqrt(2) - 1) / 0.2375  # (1 - lam) x = sqrt(2) - 1 <=> log2(1 + (1 - lam) x) = 0.5
    gain = np.array([[10.0, 0.0, 0.01], [0.0, 0.1 * x, 5.0]])
    gain_int = np.zeros((2, 3))
    return gain, gain_int


def test_qos_cliff_case_brute_force_is_at_the_cliff():
    gain, gain_int = qos_cliff_case()
    (best,) = brute_force(gain, gain_int, [[0, 1]], 0.1, 0.005)
    assert best == pytest.approx(cluster_objective(gain, gain_int, [0.505, 0.76], [[0, 1]], 0.1, 0))
    assert cluster_objective(gain, gain_int, [0.505, 0.765], [[0, 1]], 0.1, 0) < best * 0.7


def test_two_bs_cluster_default_step_finds_optimum_next_to_qos_cliff():
    gain, gain_int = qos_cliff_case()
    search = make_search([[0, 1]], 2, 0.005, 0.1)
    lam = search(torch.tensor(gain)[None], torch.tensor(gain_int)[None]).numpy()[0]
    (best,) = brute_force(gain, gain_int, [[0, 1]], 0.1, 0.005)
    assert cluster_objective(gain, gain_int, lam, [[0, 1]], 0.1, 0) == pytest.approx(best, rel=1e-12)


def test_two_clusters_searched_independently_and_unclustered_bs_gets_zero():
    # I = 5: clusters {0, 1} and {3, 4}; BS 2 outside every cluster
    clusters = [[0, 1], [3, 4]]
    rng = np.random.default_rng(2)
    gain, gain_int = random_gains(rng, 30, 5, 7)
    search = make_search(clusters, 5, 0.05, 0.2)
    lam = search(torch.tensor(gain), torch.tensor(gain_int)).numpy()
    assert np.all(lam[:, 2] == 0.0)
    for n in range(len(gain)):
        best = brute_force(gain[n], gain_int[n], clusters, 0.2, 0.05)
        for f in range(2):
            got = cluster_objective(gain[n], gain_int[n], lam[n], clusters, 0.2, f)
            assert got == pytest.approx(best[f], rel=1e-12, abs=1e-12), (n, f)


def test_three_bs_cluster_shares_one_lambda_at_its_grid_optimum():
    clusters = [[0, 1, 2]]
    rng = np.random.default_rng(3)
    gain, gain_int = random_gains(rng, 30, 3, 4)
    search = make_search(clusters, 3, 0.01, 0.1)
    lam = search(torch.tensor(gain), torch.tensor(gain_int)).numpy()
    np.testing.assert_allclose(lam[:, 0], lam[:, 1])
    np.testing.assert_allclose(lam[:, 0], lam[:, 2])
    misses = 0
    for n in range(len(gain)):
        (best,) = brute_force(gain[n], gain_int[n], clusters, 0.1, 0.01, shared=True)
        got = cluster_objective(gain[n], gain_int[n], lam[n], clusters, 0.1, 0)
        assert got <= best + 1e-12
        misses += got < best - 1e-12
    # a 1-D search over a shared lambda: exact unless a QoS cliff splits a coarse cell
    assert misses <= 2


def test_coarse_to_fine_search_is_near_optimal_and_never_beats_the_grid():
    # the fast mode used by the exhaustive baseline's reward map
    rng = np.random.default_rng(7)
    gain, gain_int = random_gains(rng, 40, 2, 3)
    search = make_search([[0, 1]], 2, 0.01, 0.1)
    fast = search(torch.tensor(gain), torch.tensor(gain_int), exact=False).numpy()
    ratios = []
    for n in range(len(gain)):
        (best,) = brute_force(gain[n], gain_int[n], [[0, 1]], 0.1, 0.01)
        got = cluster_objective(gain[n], gain_int[n], fast[n], [[0, 1]], 0.1, 0)
        assert got <= best + 1e-12
        ratios.append(got / best)
    assert np.mean(ratios) >= 0.99


def test_no_cluster_means_no_lambda_to_choose():
    """A layout without CoMP clusters (``scenario.clusters: []``, or one cell): every BS serves
    only its centre user, and the search returns lambda = 0 everywhere (both search modes)."""
    search = make_search([], 3, 0.05, 0.2)
    gain, gain_int = random_gains(np.random.default_rng(0), 4, 3, 3)
    for exact in (True, False):
        lam = search(torch.tensor(gain), torch.tensor(gain_int), exact=exact)
        assert lam.shape == (4, 3) and torch.all(lam == 0.0)
