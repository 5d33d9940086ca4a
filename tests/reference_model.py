"""An independent numpy model of the paper's system (paper eqs. 1-9).

Written from the equations, not from ``marl_aris.physics``: nothing here imports the package. It
draws i.i.d. fading slots for a fixed geometry (UAVs hovering) with uniformly random RIS phases
and a fixed NOMA power split, the ``hover_random_ps`` baseline, and returns per-slot rates, so a
test can compare mean per-user rates with the simulator's.

Conventions (docs/design.md): users are the I centre users (c_i of cell i) then the F edge
users (f of cluster f); BSs at height H_B, users at 0, ARIS at H_R; every ARIS is a K-element
half-wavelength ULA along x, ``a(w)_k = exp(j k pi sin w)`` with ``sin w = (x_far - x_ris) /
d_3D``; ``CN(0, 1)`` has unit total variance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def db_to_lin(x_db: float) -> float:
    return 10.0 ** (x_db / 10.0)


@dataclass
class Scenario:
    """Geometry and radio parameters (defaults: paper Sec. IV-A, Table I)."""

    bs: np.ndarray  # [I, 2]
    centre: np.ndarray  # [I, 2]
    edge: np.ndarray  # [F, 2]
    clusters: list  # F lists of BS indices
    uav: np.ndarray  # [M, 2]
    K: int = 120
    tx_power_dbm: float = 20.0
    bandwidth_hz: float = 10e6
    noise_psd_dbm_hz: float = -174.0
    rho0_db: float = -30.0
    kappa_db: float = 3.0
    alpha_own: float = 3.0
    alpha_inter: float = 3.5
    alpha_ris: float = 2.2
    alpha_edge: float = 3.5
    edge_blocked: bool = True
    h_bs: float = 25.0
    h_uav: float = 50.0
    lam: float = 0.8
    access: str = "noma"
    ris: bool = True
    extra: dict = field(default_factory=dict)

    @property
    def rho(self) -> float:
        """Transmit SNR P_t / sigma^2, sigma^2 = N0 + 10 log10(BW) dBm."""
        noise_dbm = self.noise_psd_dbm_hz + 10.0 * np.log10(self.bandwidth_hz)
        return db_to_lin(self.tx_power_dbm - noise_dbm)


def _cn(rng: np.random.Generator, shape) -> np.ndarray:
    """Standard circularly-symmetric complex Gaussians, E|z|^2 = 1 (complex64: the reference
    averages rates over many slots, single precision is ample and twice as fast)."""
    pairs = rng.standard_normal((*shape, 2), dtype=np.float32) * np.float32(np.sqrt(0.5))
    return pairs.view(np.complex64)[..., 0]


def _dist(a_xy, a_h, b_xy, b_h) -> np.ndarray:
    """3-D distances ``[A, B]`` between ground points at heights a_h and b_h."""
    d2 = ((a_xy[:, None, :] - b_xy[None, :, :]) ** 2).sum(-1) + (a_h - b_h) ** 2
    return np.sqrt(d2)


def steering(sin_w: np.ndarray, K: int) -> np.ndarray:
    """``[..., K]``: a_k = exp(j k pi sin w), k = 0..K-1 (paper eq. 2, g^LoS)."""
    k = np.arange(K)
    return np.exp(1j * np.pi * np.asarray(sin_w)[..., None] * k)


def mean_gains(sc: Scenario):
    """Mean power gains rho0 / d^alpha: direct ``[I, U]``, BS -> ARIS ``[I, M]``, ARIS -> user
    ``[M, U]``, and the steering sines ``[I, M]`` and ``[M, U]``."""
    rho0 = db_to_lin(sc.rho0_db)
    users = np.concatenate([sc.centre, sc.edge], 0)
    I, U = len(sc.bs), len(users)
    d_direct = _dist(sc.bs, sc.h_bs, users, 0.0)
    alpha = np.full((I, U), sc.alpha_inter)
    alpha[np.arange(I), np.arange(I)] = sc.alpha_own
    alpha[:, I:] = sc.alpha_edge
    beta_direct = rho0 / d_direct**alpha
    if sc.edge_blocked:
        beta_direct[:, I:] = 0.0
    d_br = _dist(sc.bs, sc.h_bs, sc.uav, sc.h_uav)  # [I, M]
    d_ru = _dist(sc.uav, sc.h_uav, users, 0.0)  # [M, U]
    sin_br = (sc.bs[:, None, 0] - sc.uav[None, :, 0]) / d_br
    sin_ru = (users[None, :, 0] - sc.uav[:, None, 0]) / d_ru
    return beta_direct, rho0 / d_br**sc.alpha_ris, rho0 / d_ru**sc.alpha_ris, sin_br, sin_ru


def effective_channels(sc: Scenario, n: int, rng: np.random.Generator):
    """``n`` slots of effective channels H ``[n, I, U]`` and direct channels h ``[n, I, U]``.

    h_iu = sqrt(beta) v (eq. 1); h_im, h_mu Rician (eq. 2); random phases theta uniform in
    [-pi, pi); H_iu = h_iu + sum_m sum_k h_mu[k] e^{j theta_mk} h_im[k] (eqs. 4, 6).
    """
    beta_d, beta_br, beta_ru, sin_br, sin_ru = mean_gains(sc)
    I, U = beta_d.shape
    M, K = len(sc.uav), sc.K
    h = np.sqrt(beta_d) * _cn(rng, (n, I, U))
    if not sc.ris:
        return h, h
    kap = db_to_lin(sc.kappa_db)
    los, nlos = np.sqrt(kap / (1 + kap)), np.sqrt(1 / (1 + kap))
    f32, c64 = np.float32, np.complex64  # the K-element arrays in single precision
    H = h.copy()
    for m in range(M):
        h_im = np.sqrt(beta_br[:, m]).astype(f32)[None, :, None] * (
            (los * steering(sin_br[:, m], K)).astype(c64)[None] + f32(nlos) * _cn(rng, (n, I, K))
        )
        h_mu = np.sqrt(beta_ru[m]).astype(f32)[None, :, None] * (
            (los * steering(sin_ru[m], K)).astype(c64)[None] + f32(nlos) * _cn(rng, (n, U, K))
        )
        theta = rng.uniform(-np.pi, np.pi, (n, 1, K)).astype(f32)
        # sum_k h_im[k] e^{j theta_k} h_mu[k], no conjugation (h^T Theta h)
        H = H + (h_im * np.exp(1j * theta)) @ h_mu.transpose(0, 2, 1)
    return H, h


def rates_from_channels(sc: Scenario, H: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Per-slot rates ``[n, U]`` in bps/Hz (paper eqs. 5, 8, 9; OMA: equal time sharing at full power).

    Written user by user from the formulas: interference at a centre user goes through the
    direct links only (paper eq. 8: |h_i'c_i|^2).
    """
    g = np.abs(H) ** 2
    g_dir = np.abs(h) ** 2
    I = len(sc.bs)
    inv_rho = 1.0 / sc.rho
    cluster_of = {i: f for f, S in enumerate(sc.clusters) for i in S}
    out = []
    for i in range(I):
        interference = sum(g_dir[:, j, i] for j in range(I) if j != i)
        if sc.access == "noma":
            lam_i = sc.lam if i in cluster_of else 0.0
            out.append(np.log2(1 + (1 - lam_i) * g[:, i, i] / (interference + inv_rho)))
        else:
            share = 0.5 if i in cluster_of else 1.0
            out.append(share * np.log2(1 + g[:, i, i] / (interference + inv_rho)))
    for f, S in enumerate(sc.clusters):
        u = I + f
        others = sum((g[:, j, u] for j in range(I) if j not in S), np.zeros(len(g)))
        if sc.access == "noma":
            num = sum(sc.lam * g[:, i, u] for i in S)
            den = sum((1 - sc.lam) * g[:, i, u] for i in S) + others + inv_rho
            out.append(np.log2(1 + num / den))
        else:
            num = sum(g[:, i, u] for i in S)
            out.append(0.5 * np.log2(1 + num / (others + inv_rho)))
    return np.stack(out, -1)


def sample_rates(sc: Scenario, n: int, seed: int, chunk: int = 4000) -> np.ndarray:
    """``[n, U]`` per-slot rates of ``hover_random_ps``, drawn in chunks of ``chunk`` slots."""
    rng = np.random.default_rng(seed)
    parts = []
    for start in range(0, n, chunk):
        H, h = effective_channels(sc, min(chunk, n - start), rng)
        parts.append(rates_from_channels(sc, H, h))
    return np.concatenate(parts, 0)


# ---------------------------------------------------------------------------------------------
# explicit layouts shared by the tests (config overrides, plain data)
# ---------------------------------------------------------------------------------------------

LAYOUT_A = {  # the paper's two cells, edge user in the lower-right corner region
    "bs_positions": [[-35.0, -35.0], [35.0, 35.0]],
    "center_users": [[-40.0, -20.0], [30.0, 50.0]],
    "edge_users": [[40.0, -40.0]],
    "obstacles": [[-10.0, 10.0], [20.0, 0.0]],
    "uav_start": [[0.0, 35.0]],
}
LAYOUT_B = {  # asymmetric cells, the UAV close to the edge user
    "bs_positions": [[-50.0, 20.0], [40.0, -30.0]],
    "center_users": [[-45.0, 0.0], [60.0, -20.0]],
    "edge_users": [[-5.0, -60.0]],
    "obstacles": [[0.0, 0.0]],
    "uav_start": [[-10.0, -50.0]],
}
LAYOUT_C = {  # three cells, cluster {0, 1} (explicit default), BS 2 unclustered, two UAVs
    "bs_positions": [[-45.0, -45.0], [45.0, 45.0], [45.0, -45.0]],
    "center_users": [[-30.0, -50.0], [50.0, 30.0], [40.0, -30.0]],
    "edge_users": [[-45.0, 40.0]],
    "obstacles": [[0.0, 0.0], [-60.0, 60.0]],
    "uav_start": [[-20.0, 30.0], [10.0, -10.0]],
}


def layout_overrides(layout: dict) -> dict:
    """``--set``-style overrides selecting the explicit layout ``layout``."""
    out = {
        "scenario.layout": "explicit",
        "scenario.num_cells": len(layout["bs_positions"]),
        "scenario.num_uavs": len(layout["uav_start"]),
    }
    out.update({f"scenario.{k}": v for k, v in layout.items()})
    return out


def scenario_of(layout: dict, clusters: list | None = None, **kwargs) -> Scenario:
    """The reference :class:`Scenario` of an explicit layout (clusters default to BS pairs)."""
    bs = np.asarray(layout["bs_positions"], float)
    edge = np.asarray(layout["edge_users"], float)
    if clusters is None:
        clusters = [[2 * f, 2 * f + 1] for f in range(len(edge))]
    return Scenario(
        bs=bs,
        centre=np.asarray(layout["center_users"], float),
        edge=edge,
        clusters=clusters,
        uav=np.asarray(layout["uav_start"], float),
        **kwargs,
    )
