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
from collections.abc import Callable
from typing import NamedTuple

import torch


class ClusterWeights(NamedTuple):
    """The cluster structure as the masks and member lists the SINRs use (see
    :func:`cluster_weights`); a simulator computes them once instead of every slot.

    Attributes:
        member: ``[I, F]`` float, 1 where BS i belongs to cluster f.
        clustered: ``[I]`` float, 1 where BS i belongs to a cluster.
        outside: ``[I, F]`` float, ``1 - member``.
        not_member: ``[I, F]`` bool, BS i is not in cluster f.
        members: ``[F, S]`` long, the BSs of each cluster in index order, padded with 0
            (S = the largest cluster).
        member_mask: ``[F, S]`` bool, True for real members.
        member_users: ``[F, S]`` long, the user index ``I + f`` of cluster f's edge user in
            every slot of its row (with :attr:`members`, the ``[i, u]`` index of each member's
            gain at its edge user).
    """

    member: torch.Tensor
    clustered: torch.Tensor
    outside: torch.Tensor
    not_member: torch.Tensor
    members: torch.Tensor
    member_mask: torch.Tensor
    member_users: torch.Tensor


def cluster_weights(membership: torch.Tensor, dtype: torch.dtype) -> ClusterWeights:
    """The :class:`ClusterWeights` of ``membership`` ``[F, I]`` bool, floats in ``dtype``."""
    member = membership.t().to(dtype)
    count = membership.sum(1)  # [F]
    S = max(int(count.max()), 1) if membership.shape[0] else 1
    # the members first, in index order (a stable sort of the non-members' flags)
    order = torch.sort((~membership).to(torch.uint8), dim=1, stable=True).indices[:, :S]
    mask = torch.arange(S, device=membership.device) < count.unsqueeze(1)
    F, I = membership.shape
    users = (I + torch.arange(F, device=membership.device)).unsqueeze(1).expand(F, S).contiguous()
    return ClusterWeights(
        member,
        membership.any(0).to(dtype),
        1.0 - member,
        ~(member > 0),
        torch.where(mask, order, 0),
        mask,
        users,
    )


class NomaTerms(NamedTuple):
    """The lambda-independent parts of the CoMP-NOMA SINRs (see :func:`noma_terms`).

    Attributes:
        own: ``[..., I]`` |H_ici|^2, centre user c_i's gain from its own BS.
        noise_int: ``[..., I]`` sum_{i' != i} |G_i'ci|^2 + 1/rho at c_i.
        g_members: ``[..., F, S]`` |H_if|^2 of cluster f's members i at its edge user f
            (:attr:`ClusterWeights.members`; 0 at padding).
        noise_other: ``[..., F]`` sum_{i not in S_f} |H_if|^2 + 1/rho, the interference of the
            other clusters' BSs plus noise at edge user f.
        weights: the cluster structure (:class:`ClusterWeights`).
        inv_rho: 1/rho.
    """

    own: torch.Tensor
    noise_int: torch.Tensor
    g_members: torch.Tensor
    noise_other: torch.Tensor
    weights: ClusterWeights
    inv_rho: float

    def map_rows(self, fn: Callable[[torch.Tensor], torch.Tensor]) -> NomaTerms:
        """The same terms with ``fn`` applied to each per-row tensor (``own``, ``noise_int``,
        ``g_members``, ``noise_other``); the cluster structure and 1/rho are kept."""
        return self._replace(
            own=fn(self.own),
            noise_int=fn(self.noise_int),
            g_members=fn(self.g_members),
            noise_other=fn(self.noise_other),
        )


def cat_terms(parts: list[NomaTerms]) -> NomaTerms:
    """The :class:`NomaTerms` of several batches of rows (same cluster structure), concatenated
    along the first dimension."""
    return parts[0]._replace(
        own=torch.cat([p.own for p in parts]),
        noise_int=torch.cat([p.noise_int for p in parts]),
        g_members=torch.cat([p.g_members for p in parts]),
        noise_other=torch.cat([p.noise_other for p in parts]),
    )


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


def per_member(x: torch.Tensor, members: torch.Tensor) -> torch.Tensor:
    """``[..., I]`` -> ``[..., F, S]``: the entries of every cluster's members (one indexing
    call: a single-environment step is bound by the number of calls)."""
    return x[..., members]


def noma_terms(
    gain: torch.Tensor,
    gain_int: torch.Tensor,
    membership: torch.Tensor,
    inv_rho: float,
    weights: ClusterWeights | None = None,
) -> NomaTerms:
    """Split the gains into the parts of eqs. 5, 7, 8 that do not depend on lambda.

    Args:
        gain: ``[..., I, U]`` float, |H_iu|^2 of the effective channels (the entries the SINRs
            read: each centre user's own BS ``[i, i]`` and every BS at every edge user
            ``[:, I:]``).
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
    g_edge = gain[..., num_cells:]  # [..., I, F]
    g_members = gain[..., weights.members, weights.member_users] * weights.member_mask  # [..., F, S]
    noise_other = (g_edge * weights.outside).sum(-2) + inv_rho
    return NomaTerms(own, interference + inv_rho, g_members, noise_other, weights, inv_rho)


def sinr_from_terms(terms: NomaTerms, lam: torch.Tensor):
    """SINRs of CoMP-NOMA for power splits ``lam`` ``[..., I]`` (paper eqs. 5, 7, 8).

    ``lam`` may carry extra leading dimensions (e.g. candidate splits) that broadcast against the
    terms. The edge users' terms are gathered per cluster member (``[..., F, S]``). Returns
    ``gamma [..., U]``, ``gamma_sic [..., I]`` (0 for an unclustered BS) and ``sic_ok [..., F]``
    bool, as :func:`noma_sinr`.
    """
    w = terms.weights
    lam = lam * w.clustered
    rest = torch.rsub(lam, 1.0)  # 1 - lam
    gamma_c = rest * terms.own / terms.noise_int
    gamma_sic = lam * terms.own / (rest * terms.own + terms.noise_int)
    lam_m = per_member(lam, w.members)  # [..., F, S]
    signal = (lam_m * terms.g_members).sum(-1)
    own_cluster_rest = (torch.rsub(lam_m, 1.0) * terms.g_members).sum(-1)
    gamma_f = signal / (own_cluster_rest + terms.noise_other)
    sic_m = per_member(gamma_sic, w.members)
    sic_ok = (~w.member_mask | (sic_m >= gamma_f.unsqueeze(-1))).all(-1)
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


def rates_from_sinr(
    gamma: torch.Tensor, gamma_sic: torch.Tensor, weights: ClusterWeights, enforce_sic: bool
) -> torch.Tensor:
    """R_u = log2(1 + gamma_u) in bps/Hz (paper eq. 9); with ``enforce_sic`` the edge SINR is
    capped by min_{i in S} gamma_ci->f (over each cluster's members, :class:`ClusterWeights`)."""
    if enforce_sic:
        num_cells = gamma_sic.shape[-1]
        inf = torch.full((), float("inf"), dtype=gamma.dtype, device=gamma.device)
        sic_m = per_member(gamma_sic, weights.members)  # [..., F, S]
        cap = torch.where(weights.member_mask, sic_m, inf).amin(-1)  # [..., F]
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
    if weights is None:
        weights = cluster_weights(membership, gain.dtype)
    gamma, gamma_sic, sic_ok = noma_sinr(gain, gain_int, lam, membership, inv_rho, weights)
    return rates_from_sinr(gamma, gamma_sic, weights, enforce_sic), sic_ok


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
