"""SINRs and achievable rates of CoMP-NOMA and CoMP-OMA (paper eqs. 5-9).

All functions broadcast over leading dimensions ``[...]`` (environments, candidate power splits).
Users are indexed centre users first (u = i for the centre user c_i of BS i), then the F edge
users (u = I + f). Gains are linear power gains |H|^2 of the effective channels.

CoMP-NOMA, edge user f of cluster S (eq. 5 generalised)::

    gamma_f = sum_{i in S} lam_i |H_if|^2
              / ( sum_{i in S} (1 - lam_i) |H_if|^2 + sum_{i not in S} |H_if|^2 + 1/rho )

centre user c_i after SIC (eq. 8), and its SIC SINR for decoding x_f (eq. 7)::

    gamma_ci     = (1 - lam_i) |H_ici|^2 / ( sum_{i' != i} |G_i'ci|^2 + 1/rho )
    gamma_ci->f  = lam_i |H_ici|^2 / ( (1 - lam_i) |H_ici|^2 + sum_{i' != i} |G_i'ci|^2 + 1/rho )

A BS outside every cluster has lam_i = 0 (all power to its centre user).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import torch


class ClusterWeights(NamedTuple):
    """The cluster structure as the float / bool masks the SINRs use (see
    :func:`cluster_weights`); a simulator computes them once instead of every slot.

    Attributes:
        member: ``[I, F]`` float, 1 where BS i belongs to cluster f.
        clustered: ``[I]`` float, 1 where BS i belongs to a cluster.
        outside: ``[I, F]`` float, ``1 - member``.
        not_member: ``[I, F]`` bool, BS i is not in cluster f.
    """

    member: torch.Tensor
    clustered: torch.Tensor
    outside: torch.Tensor
    not_member: torch.Tensor


def cluster_weights(membership: torch.Tensor, dtype: torch.dtype) -> ClusterWeights:
    """The :class:`ClusterWeights` of ``membership`` ``[F, I]`` bool, floats in ``dtype``."""
    member = membership.t().to(dtype)
    return ClusterWeights(member, membership.any(0).to(dtype), 1.0 - member, ~(member > 0))


class NomaTerms(NamedTuple):
    """The lambda-independent parts of the CoMP-NOMA SINRs (see :func:`noma_terms`).

    Attributes:
        own: ``[..., I]`` |H_ici|^2, centre user c_i's gain from its own BS.
        noise_int: ``[..., I]`` sum_{i' != i} |G_i'ci|^2 + 1/rho at c_i.
        g_edge: ``[..., I, F]`` |H_if|^2, every BS's gain at every edge user.
        weights: the cluster structure (:class:`ClusterWeights`).
        inv_rho: 1/rho.
    """

    own: torch.Tensor
    noise_int: torch.Tensor
    g_edge: torch.Tensor
    weights: ClusterWeights
    inv_rho: float


@functools.cache
def _off_diagonal(n: int, device: torch.device) -> torch.Tensor:
    """``[n, n]`` bool, True off the diagonal (cached per size and device: read-only)."""
    with torch.inference_mode(False), torch.no_grad():
        return ~torch.eye(n, dtype=torch.bool, device=device)


def _centre_terms(gain: torch.Tensor, gain_int: torch.Tensor, num_cells: int):
    """Own-BS gain ``[..., I]`` and inter-cell interference ``[..., I]`` at each centre user."""
    own = torch.diagonal(gain[..., :num_cells], dim1=-2, dim2=-1)
    off = _off_diagonal(num_cells, gain.device)
    interference = (gain_int[..., :num_cells] * off).sum(-2)
    return own, interference


def noma_terms(gain: torch.Tensor, gain_int: torch.Tensor, membership: torch.Tensor,
               inv_rho: float, weights: ClusterWeights | None = None) -> NomaTerms:
    """Split the gains into the parts of eqs. 5, 7, 8 that do not depend on lambda.

    Args:
        gain: ``[..., I, U]`` float, |H_iu|^2 of the effective channels.
        gain_int: ``[..., I, U]`` float, |G_iu|^2 of the links counted as inter-cell interference
            at centre users (the direct links, or H when ``interference_via_ris``).
        membership: ``[F, I]`` bool, BS i in cluster f.
        inv_rho: 1/rho, noise power over transmit power.
        weights: ``cluster_weights(membership, gain.dtype)`` if already at hand.
    """
    num_cells = gain.shape[-2]
    own, interference = _centre_terms(gain, gain_int, num_cells)
    if weights is None:
        weights = cluster_weights(membership, gain.dtype)
    return NomaTerms(own, interference + inv_rho, gain[..., num_cells:], weights, inv_rho)


def sinr_from_terms(terms: NomaTerms, lam: torch.Tensor):
    """SINRs of CoMP-NOMA for power splits ``lam`` ``[..., I]`` (paper eqs. 5, 7, 8).

    ``lam`` may carry extra leading dimensions (e.g. candidate splits) that broadcast against the
    terms. Returns ``gamma [..., U]``, ``gamma_sic [..., I]`` (0 for an unclustered BS) and
    ``sic_ok [..., F]`` bool, as :func:`noma_sinr`.
    """
    w = terms.weights
    lam = lam * w.clustered
    rest = torch.rsub(lam, 1.0)  # 1 - lam
    gamma_c = rest * terms.own / terms.noise_int
    gamma_sic = lam * terms.own / (rest * terms.own + terms.noise_int)
    weighted = terms.g_edge * w.member
    signal = (lam.unsqueeze(-1) * weighted).sum(-2)
    own_cluster_rest = (rest.unsqueeze(-1) * weighted).sum(-2)
    other_clusters = (terms.g_edge * w.outside).sum(-2)
    gamma_f = signal / (own_cluster_rest + other_clusters + terms.inv_rho)
    sic_ok = (w.not_member | (gamma_sic.unsqueeze(-1) >= gamma_f.unsqueeze(-2))).all(-2)
    return torch.cat([gamma_c, gamma_f], dim=-1), gamma_sic, sic_ok


def noma_sinr(
    gain: torch.Tensor,
    gain_int: torch.Tensor,
    lam: torch.Tensor,
    membership: torch.Tensor,
    inv_rho: float,
    weights: ClusterWeights | None = None,
):
    """SINRs of CoMP-NOMA (paper eqs. 5, 7, 8).

    Args:
        gain: ``[..., I, U]`` float, |H_iu|^2 of the effective channels.
        gain_int: ``[..., I, U]`` float, |G_iu|^2 of the links counted as inter-cell interference
            at centre users (the direct links, or H when ``interference_via_ris``).
        lam: ``[..., I]`` float, power fraction each BS gives its cluster's edge user.
        membership: ``[F, I]`` bool, BS i in cluster f.
        inv_rho: 1/rho, noise power over transmit power.
        weights: ``cluster_weights(membership, gain.dtype)`` if already at hand (same result).

    Returns:
        ``gamma`` ``[..., U]`` (SINR of every user), ``gamma_sic`` ``[..., I]`` (gamma_ci->f of
        each clustered BS, 0 for an unclustered one), ``sic_ok`` ``[..., F]`` bool
        (gamma_ci->f >= gamma_f at every centre user of the cluster).
    """
    return sinr_from_terms(noma_terms(gain, gain_int, membership, inv_rho, weights), lam)


def rates_from_sinr(gamma: torch.Tensor, gamma_sic: torch.Tensor, member: torch.Tensor,
                    enforce_sic: bool) -> torch.Tensor:
    """R_u = log2(1 + gamma_u) in bps/Hz (paper eq. 9); with ``enforce_sic`` the edge SINR is
    capped by min_{i in S} gamma_ci->f. ``member``: ``[I, F]`` float or bool."""
    if enforce_sic:
        num_cells = gamma_sic.shape[-1]
        inf = torch.full((), float("inf"), dtype=gamma.dtype, device=gamma.device)
        cap = torch.where(member > 0, gamma_sic.unsqueeze(-1), inf).amin(-2)  # [..., F]
        gamma = torch.cat([gamma[..., :num_cells], torch.minimum(gamma[..., num_cells:], cap)], -1)
    return torch.log2(1.0 + gamma)


def noma_rates(
    gain: torch.Tensor,
    gain_int: torch.Tensor,
    lam: torch.Tensor,
    membership: torch.Tensor,
    inv_rho: float,
    enforce_sic: bool = False,
    weights: ClusterWeights | None = None,
):
    """Rates R_u = log2(1 + gamma_u) of CoMP-NOMA in bps/Hz (paper eq. 9).

    With ``enforce_sic`` the edge rate is log2(1 + min(gamma_f, min_{i in S} gamma_ci->f)).
    Arguments as :func:`noma_sinr`. Returns ``rates`` ``[..., U]`` and ``sic_ok`` ``[..., F]``.
    """
    gamma, gamma_sic, sic_ok = noma_sinr(gain, gain_int, lam, membership, inv_rho, weights)
    return rates_from_sinr(gamma, gamma_sic, membership.t(), enforce_sic), sic_ok


def oma_rates(
    gain: torch.Tensor,
    gain_int: torch.Tensor,
    membership: torch.Tensor,
    inv_rho: float,
) -> torch.Tensor:
    """Rates of CoMP-OMA in bps/Hz: equal time sharing at full power.

    ``R_ci = share_i log2(1 + |H_ici|^2 / (sum |G|^2 + 1/rho))`` with share 1/2 for a clustered BS
    and 1 otherwise; ``R_f = 1/2 log2(1 + sum_{i in S} |H_if|^2 / (sum_{i not in S} |H_if|^2 +
    1/rho))``. Arguments as :func:`noma_sinr`; returns ``[..., U]``.
    """
    num_cells = gain.shape[-2]
    member_t = membership.t().to(gain.dtype)
    share = 1.0 - 0.5 * membership.any(0).to(gain.dtype)
    own, interference = _centre_terms(gain, gain_int, num_cells)
    r_c = share * torch.log2(1.0 + own / (interference + inv_rho))
    g_edge = gain[..., num_cells:]
    signal = (g_edge * member_t).sum(-2)
    other = (g_edge * (1.0 - member_t)).sum(-2)
    r_f = 0.5 * torch.log2(1.0 + signal / (other + inv_rho))
    return torch.cat([r_c, r_f], dim=-1)
