"""A frozen copy of the simulator's RIS sum, co-phasing, SINRs and lambda search as they were
before the gathered (cluster-member) implementations, for the equality tests of
``tests/physics/test_exact_work.py``: the new code must give the same results to rounding.

Do not edit: this is the reference the optimised code is compared with.
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import NamedTuple

import torch

from marl_aris.physics.fading import steering_vector, unit_phasor


def wrap_phase(theta):
    return torch.remainder(theta + math.pi, 2.0 * math.pi) - math.pi


def reflection(theta):
    return unit_phasor(theta)


def qos_violations(rates, rate_min):
    return rates <= rate_min


def reflected_channel(
    g_br: torch.Tensor,
    scale_br: torch.Tensor,
    g_ru: torch.Tensor,
    scale_ru: torch.Tensor,
    s: torch.Tensor,
) -> torch.Tensor:
    """Cascaded channel through every ARIS, ``sum_m h_mu^T Theta_m h_im`` (paper eq. 4, 6).

    Args:
        g_br: ``[N, I, M, K]`` complex, normalised BS i -> ARIS m channels.
        scale_br: ``[N, I, M]`` float, their real scales (h = scale * g).
        g_ru: ``[N, M, U, K]`` complex, normalised ARIS m -> user u channels.
        scale_ru: ``[N, M, U]`` float, their real scales.
        s: ``[N, M, K]`` complex, reflection coefficients exp(j theta_mk).

    Returns:
        ``[N, I, U]`` complex, the reflected part of the effective channel H_iu.
    """
    N, I, M, K = g_br.shape
    U = g_ru.shape[2]
    lhs = (g_br * s.unsqueeze(1)).permute(0, 2, 1, 3).reshape(N * M, I, K)
    rhs = g_ru.reshape(N * M, U, K).transpose(1, 2)
    per_ris = torch.bmm(lhs, rhs).view(N, M, I, U)  # sum over k
    weight = scale_br.permute(0, 2, 1).unsqueeze(-1) * scale_ru.unsqueeze(2)  # [N, M, I, U]
    return (per_ris * weight).sum(1)


def cophase(
    g_br: torch.Tensor,
    scale_br: torch.Tensor,
    g_ru: torch.Tensor,
    scale_ru: torch.Tensor,
    members: torch.Tensor,
    member_mask: torch.Tensor,
    edge_user: torch.Tensor,
    target: torch.Tensor,
) -> torch.Tensor:
    """CSI-aware co-phasing: each ARIS steers its reflection toward one edge user.

    For edge user f served by cluster S, stack the cascaded channels of every ARIS that targets f,
    ``c_i = h_if^R (.) h_iR`` for i in S (length M'K), and maximise the non-coherent JT signal
    ``sum_{i in S} |c_i^T s|^2 = ||C s||^2`` over unit-modulus s. With one BS the optimum is exact,
    ``s_k = exp(-j arg c_k)``; with several BSs s is the unit-modulus projection of the principal
    eigenvector ``v = C^H w`` of ``C^H C``, where w is the principal eigenvector of the small
    ``|S| x |S|`` Gram matrix ``C C^H``.

    Args:
        g_br, scale_br, g_ru, scale_ru: normalised channels and scales as in
            :func:`reflected_channel`.
        members: ``[F, S]`` long, the BS indices of each cluster, padded with 0.
        member_mask: ``[F, S]`` bool, True for real members.
        edge_user: ``[F]`` long, user index of each cluster's edge user.
        target: ``[N, M]`` long, the cluster (edge user) each ARIS serves, or ``[N, M, J]``,
            the J clusters each ARIS serves (:func:`cophase_cascaded`: superposed).

    Returns:
        ``[N, M, K]`` float, phases theta in [-pi, pi).
    """
    h_br = g_br * scale_br.unsqueeze(-1)  # [N, I, M, K]
    h_rf = g_ru[:, :, edge_user] * scale_ru[:, :, edge_user].unsqueeze(-1)  # [N, M, F, K]
    cascaded = h_br[:, members] * h_rf.permute(0, 2, 1, 3).unsqueeze(2)  # [N, F, S, M, K]
    return cophase_cascaded(cascaded, member_mask, target)


def edge_cascaded(cascaded: torch.Tensor, members: torch.Tensor, edge_user: torch.Tensor) -> torch.Tensor:
    """The cascaded channels of every cluster's members to its edge user, ``[N, F, S, M, K]``.

    Args:
        cascaded: ``[N, M, I, U, K]`` complex (:func:`marl_aris.physics.csi.cascaded_channel`).
        members, edge_user: the clusters, as in :func:`cophase`.
    """
    picked = cascaded[:, :, members, edge_user.unsqueeze(-1).expand_as(members)]  # [N, M, F, S, K]
    return picked.permute(0, 2, 3, 1, 4)


def cophase_cascaded(cascaded: torch.Tensor, member_mask: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """:func:`cophase` from the cascaded channels ``c_i = h_if^R (.) h_iR`` of every cluster
    (what a passive RIS's channel estimation delivers, :mod:`marl_aris.physics.csi`).

    Args:
        cascaded: ``[N, F, S, M, K]`` complex, member i of cluster f via ARIS m to edge user f
            (:func:`edge_cascaded`).
        member_mask: ``[F, S]`` bool, True for real members.
        target: ``[N, M]`` long, the cluster (edge user) each ARIS serves, or ``[N, M, J]``,
            the J clusters each ARIS serves: it co-phases toward each of them as if it served
            that one alone and reflects the superposition of the J phase fronts
            (:func:`superpose_phases`), so each of its edge users keeps a coherent part of the
            surface's gain (about a 1/J share of its amplitude) instead of an incoherent sum.

    Returns:
        ``[N, M, K]`` float, phases theta in [-pi, pi).
    """
    if target.dim() == 3:  # J targets: J copies of every ARIS, one per target, superposed
        N, M, J = target.shape
        theta = cophase_cascaded(cascaded.repeat_interleave(J, 3), member_mask, target.reshape(N, M * J))
        return superpose_phases(theta.view(N, M, J, cascaded.shape[-1]))
    N, F, _, M, K = cascaded.shape
    assigned = target.unsqueeze(-1) == torch.arange(F, device=target.device)  # [N, M, F]
    weight = assigned.permute(0, 2, 1).unsqueeze(2).unsqueeze(-1) * member_mask.view(1, F, -1, 1, 1)
    C = (cascaded * weight).flatten(-2)  # [N, F, S, M*K]
    # only directions matter: rescale so the Gram matrix is O(1) whatever the path gains
    tiny = torch.finfo(cascaded.real.dtype).tiny
    C = C / C.abs().amax(dim=(-2, -1), keepdim=True).clamp_min(tiny)
    gram = C @ C.conj().transpose(-1, -2)  # [N, F, S, S]
    _, vecs = torch.linalg.eigh(gram)
    w = vecs[..., -1]  # principal eigenvector, [N, F, S]
    v = (C.conj() * w.unsqueeze(-1)).sum(2).sum(1)  # disjoint ARIS supports: sum over f, [N, M*K]
    return torch.angle(v).view(N, M, K)


def los_cophase(
    sin_br: torch.Tensor,
    d_br: torch.Tensor,
    sin_ru: torch.Tensor,
    d_ru: torch.Tensor,
    K: int,
    alpha: float,
    members: torch.Tensor,
    member_mask: torch.Tensor,
    edge_user: torch.Tensor,
    target: torch.Tensor,
) -> torch.Tensor:
    """Co-phasing of the line-of-sight cascaded paths, from positions only (no CSI).

    The deterministic part of eq. 2 (the channel as kappa -> infinity) is known from the
    geometry: ``h_im ~ sqrt(beta_im) a(w_im)`` and ``h_mu ~ sqrt(beta_mu) a(w_mu)`` with the ULA
    steering vector a (:func:`~marl_aris.physics.fading.steering_vector`) and the mean gain
    ``beta = rho_0 d^-alpha`` (rho_0 is a common factor and drops out). :func:`cophase` on these
    LOS channels gives the phases: exact co-phasing ``theta_k = -k pi (sin w_im + sin w_mf)``
    (up to a common phase) for a one-BS cluster, the principal-eigenvector projection for a CoMP
    cluster. They co-phase a pure-LOS channel exactly and are what the ``los`` baseline and the
    ``los_residual`` phase parametrisation use.

    With ``target [N, M, J]`` (J target clusters per ARIS) every ARIS reflects the superposition
    of its co-phasings toward its J edge users (:func:`cophase_cascaded`).

    Args:
        sin_br: ``[N, I, M]`` steering sines of the BS -> ARIS links; d_br: ``[N, I, M]`` their
            3-D lengths, metres.
        sin_ru: ``[N, M, U]`` steering sines of the ARIS -> user links; d_ru: ``[N, M, U]``
            their lengths, metres.
        K: elements per ARIS. alpha: path-loss exponent of the RIS links (``alpha_ris``).
        members, member_mask, edge_user: the clusters, as in :func:`cophase`.
        target: ``[N, M]`` long, the cluster each ARIS serves (:func:`cophase`), or ``[N, M, J]``,
            the J clusters each ARIS serves.

    Returns:
        ``[N, M, K]`` float, phases in [-pi, pi).
    """
    a_br = steering_vector(sin_br, K)  # [N, I, M, K]
    a_ru = steering_vector(sin_ru, K)  # [N, M, U, K]
    half = -0.5 * alpha
    return cophase(a_br, d_br.pow(half), a_ru, d_ru.pow(half), members, member_mask, edge_user, target)


def superpose_phases(theta: torch.Tensor) -> torch.Tensor:
    """The unit-modulus projection of the sum of J phase fronts, ``arg sum_j exp(i theta_jk)``
    per element, ``[..., J, K]`` -> ``[..., K]`` rad in [-pi, pi) (J = 1: the phases)."""
    return wrap_phase(torch.angle(unit_phasor(theta).sum(-2)))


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


def noma_terms(
    gain: torch.Tensor,
    gain_int: torch.Tensor,
    membership: torch.Tensor,
    inv_rho: float,
    weights: ClusterWeights | None = None,
) -> NomaTerms:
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


def rates_from_sinr(
    gamma: torch.Tensor, gamma_sic: torch.Tensor, member: torch.Tensor, enforce_sic: bool
) -> torch.Tensor:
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
    """Rates of CoMP-OMA in bps/Hz (SPEC.md section 1): equal time sharing at full power.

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


MAX_JOINT_BS = 2
"""clusters up to this size search every BS's lambda jointly; larger ones share one lambda"""
COARSE_SPACING = 0.05
"""lambda spacing of the coarse stage"""
EXACT_BUDGET = 2**22
"""candidate evaluations (rows x grid combinations) per chunk of the exact search"""
CONSTANT_ROUNDS = 4
"""rounds of coordinate ascent of :meth:`LambdaSearch.best_constant`"""


class LambdaSearch:
    """Reusable grid search for one cluster structure.

    Args:
        membership: ``[F, I]`` bool, BS i in cluster f.
        rate_min: ``[U]`` float, QoS rates of the users.
        step: fine grid step of lambda.
        inv_rho: 1/rho. enforce_sic: as :func:`~marl_aris.physics.rates.noma_rates`.
    """

    def __init__(
        self,
        membership: torch.Tensor,
        rate_min: torch.Tensor,
        step: float,
        inv_rho: float,
        enforce_sic: bool = False,
    ):
        device = membership.device
        F, I = membership.shape
        self.membership = membership
        self.rate_min = rate_min
        self.inv_rho = inv_rho
        self.enforce_sic = enforce_sic
        self.step = step
        self.J = int(round(0.5 / step))
        largest = int(membership.sum(1).max()) if F else 1
        self.slots = 1 if largest > MAX_JOINT_BS else max(largest, 1)
        # (cluster, slot) of every BS; slot = rank of the BS within its cluster (or 0 if shared)
        cluster = torch.full((I,), -1, dtype=torch.long, device=device)
        slot = torch.zeros(I, dtype=torch.long, device=device)
        for f in range(F):
            idx = torch.nonzero(membership[f]).flatten()
            cluster[idx] = f
            if self.slots > 1:
                slot[idx] = torch.arange(len(idx), device=device)
        self.bs_cluster = cluster.clamp_min(0)
        self.bs_slot = slot
        self.clustered = cluster >= 0
        # user -> cluster incidence [U, F]: centre users of member BSs, and the edge user
        centre = membership.t().to(rate_min.dtype)  # [I, F]
        edge = torch.eye(F, dtype=rate_min.dtype, device=device)
        self.incidence = torch.cat([centre, edge], 0)
        self.stride = max(int(round(COARSE_SPACING / step)), 1)
        coarse = torch.arange(max(self.stride // 2, 1), self.J, self.stride, device=device)
        self.coarse = torch.tensor(
            list(itertools.product(coarse.tolist(), repeat=self.slots)), device=device
        )  # [C1, slots] grid indices
        offs = range(-(self.stride // 2), self.stride // 2 + 1)  # the coarse optimum's own cell
        self.offsets = torch.tensor(list(itertools.product(offs, repeat=self.slots)), device=device)
        full = range(1, self.J)
        self.full = torch.tensor(list(itertools.product(full, repeat=self.slots)), device=device)

    def _lam(self, j: torch.Tensor) -> torch.Tensor:
        """Grid indices ``[..., F, slots]`` -> lambdas ``[..., I]`` (0 for unclustered BSs)."""
        per_bs = j[..., self.bs_cluster, self.bs_slot]
        return (0.5 + per_bs.to(self.rate_min.dtype) * self.step) * self.clustered

    def _objective(self, terms: NomaTerms, lam: torch.Tensor) -> torch.Tensor:
        """J_f for candidate lambdas ``lam [N, C, I]`` -> ``[N, C, F]``."""
        gamma, gamma_sic, _ = sinr_from_terms(terms, lam)
        rates = rates_from_sinr(gamma, gamma_sic, terms.weights.member, self.enforce_sic)
        zeta = qos_violations(rates, self.rate_min).to(rates.dtype)
        r_sum = rates @ self.incidence
        share_ok = 1.0 - (zeta @ self.incidence) / self.incidence.sum(0)
        return r_sum * share_ok

    def __call__(self, gain: torch.Tensor, gain_int: torch.Tensor, exact: bool = True) -> torch.Tensor:
        """Best lambdas for one slot's gains.

        Args:
            gain, gain_int: ``[N, I, U]`` float, as :func:`~marl_aris.physics.rates.noma_sinr`.
            exact: evaluate every grid combination (default), or search coarse-to-fine.

        Returns:
            ``[N, I]`` float lambdas on the grid (0 for BSs outside every cluster).
        """
        if self.membership.shape[0] == 0:  # no cluster: no lambda to choose
            return gain.new_zeros(gain.shape[:2])
        if not exact:
            return self._coarse_to_fine(gain, gain_int)
        rows = max(EXACT_BUDGET // len(self.full), 1)
        return torch.cat(
            [
                self._best_of(gain[a : a + rows], gain_int[a : a + rows], self.full)
                for a in range(0, gain.shape[0], rows)
            ]
        )

    def best_constant(self, gain: torch.Tensor, gain_int: torch.Tensor) -> torch.Tensor:
        """The grid lambdas, one per BS and the same in every row, that maximise the mean of J_f
        over the rows (e.g. the gains of many slots): the constant power split of a policy
        without CSI (the ``los`` baseline).

        Every cluster at once: the best of the coarse joint grid (spacing ``COARSE_SPACING``),
        then coordinate ascent over the full 1-D grid of each of the cluster's lambdas in turn
        until no lambda changes (at most ``CONSTANT_ROUNDS`` rounds).

        Args:
            gain, gain_int: ``[R, I, U]`` float, as :meth:`__call__`, one row per sampled slot.

        Returns:
            ``[I]`` float lambdas on the grid (0 for BSs outside every cluster).
        """
        F = self.membership.shape[0]
        if F == 0:
            return gain.new_zeros(gain.shape[1])
        cols = torch.arange(F, device=gain.device)
        coarse = self.coarse.unsqueeze(1).expand(-1, F, -1)  # [C1, F, S]
        j = self.coarse[self._mean_objective(gain, gain_int, coarse).argmax(0)]  # [F, S]
        grid = torch.arange(1, self.J, device=gain.device)
        for _ in range(CONSTANT_ROUNDS):
            before = j.clone()
            for s in range(self.slots):
                cand = j.unsqueeze(0).repeat(len(grid), 1, 1)  # [C, F, S]
                cand[:, :, s] = grid.unsqueeze(1)
                j = cand[self._mean_objective(gain, gain_int, cand).argmax(0), cols]
            if torch.equal(j, before):
                break
        return self._lam(j)

    def _mean_objective(
        self, gain: torch.Tensor, gain_int: torch.Tensor, candidates: torch.Tensor
    ) -> torch.Tensor:
        """Mean over the rows of J_f for grid-index candidates ``[C, F, S]`` -> ``[C, F]``."""
        C = candidates.shape[0]
        lam = self._lam(candidates).unsqueeze(0)  # [1, C, I]
        rows = max(EXACT_BUDGET // C, 1)
        total = 0.0
        for a in range(0, gain.shape[0], rows):
            terms = self._terms(gain[a : a + rows], gain_int[a : a + rows])
            total = total + self._objective(terms, lam).sum(0)
        return total / gain.shape[0]

    def _terms(self, gain: torch.Tensor, gain_int: torch.Tensor) -> NomaTerms:
        terms = noma_terms(gain, gain_int, self.membership, self.inv_rho)
        return NomaTerms(*(t.unsqueeze(1) for t in terms[:3]), *terms[3:])  # candidate dim

    def _best_of(self, gain, gain_int, candidates: torch.Tensor) -> torch.Tensor:
        """The best of grid-index combinations ``candidates [C, S]`` shared by every row."""
        N, F = gain.shape[0], self.membership.shape[0]
        cand = candidates.view(1, -1, 1, self.slots).expand(N, -1, F, -1)  # [N, C, F, S]
        best = self._objective(self._terms(gain, gain_int), self._lam(cand)).argmax(1)  # [N, F]
        return self._lam(candidates[best])

    def _coarse_to_fine(self, gain: torch.Tensor, gain_int: torch.Tensor) -> torch.Tensor:
        N, F = gain.shape[0], self.membership.shape[0]
        terms = self._terms(gain, gain_int)
        coarse = self.coarse.view(1, -1, 1, self.slots).expand(N, -1, F, -1)  # [N, C1, F, S]
        best = self._objective(terms, self._lam(coarse)).argmax(1)  # [N, F]
        j0 = self.coarse[best]  # [N, F, S]
        fine = (j0.unsqueeze(1) + self.offsets.view(1, -1, 1, self.slots)).clamp(1, self.J - 1)
        best = self._objective(terms, self._lam(fine)).argmax(1)  # [N, F]
        j = torch.gather(fine, 1, best.view(N, 1, F, 1).expand(-1, 1, -1, self.slots)).squeeze(1)
        return self._lam(j)
