"""RIS reflection, effective channels, CSI-aware and line-of-sight co-phasing (paper eqs. 2-4, 6).

Shapes use N environments, I BSs, M ARIS, U users, K elements. Channels are kept as a unit-free
"normalised" part and a real scale per link (see :mod:`marl_aris.physics.fading`); the cascaded
sum folds the scales into its two operands and contracts over (m, k) at once.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from marl_aris.physics.fading import steering_vector, unit_phasor


def wrap_phase(theta: torch.Tensor) -> torch.Tensor:
    """Any phase (rad) -> [-pi, pi): ``((theta + pi) mod 2 pi) - pi``. The reflection
    exp(j theta) is 2 pi-periodic (paper eq. 3), so this changes nothing physically."""
    return torch.remainder(theta + math.pi, 2.0 * math.pi) - math.pi


def quantize_phase(theta: torch.Tensor, bits: int) -> torch.Tensor:
    """Round phases to the 2^b uniform levels ``-pi + 2 pi q / 2^b`` (practical RIS)."""
    levels = 2**bits
    step = 2.0 * math.pi / levels
    q = torch.round((wrap_phase(theta) + math.pi) / step).remainder(levels)
    return q * step - math.pi


def reflection(theta: torch.Tensor) -> torch.Tensor:
    """Diagonal of Theta = diag(exp(j theta_k)) with unit amplitude (paper eq. 3).

    Args:
        theta: ``[..., K]`` float, phases in radians.

    Returns:
        ``[..., K]`` complex.
    """
    return unit_phasor(theta)


def reflected_channel(
    g_br: torch.Tensor,
    scale_br: torch.Tensor,
    g_ru: torch.Tensor,
    scale_ru: torch.Tensor,
    s: torch.Tensor,
) -> torch.Tensor:
    """Cascaded channel through every ARIS, ``sum_m h_mu^T Theta_m h_im`` (paper eq. 4, 6).

    One contraction over (m, k) per environment: the separable scales and the reflection are
    folded into the operands, ``A[i, (m, k)] = scale_im g_imk s_mk`` (the draw's own memory
    order) and ``B[u, (m, k)] = scale_mu g_muk``, and ``A B^T`` is one batched matrix product
    (no ``[N, M, I, U]`` intermediate).

    Args:
        g_br: ``[N, I, M, K]`` complex, normalised BS i -> ARIS m channels.
        scale_br: ``[N, I, M]`` float, their real scales (h = scale * g).
        g_ru: ``[N, M, U, K]`` complex, normalised ARIS m -> user u channels.
        scale_ru: ``[N, M, U]`` float, their real scales.
        s: ``[N, M, K]`` complex, reflection coefficients exp(j theta_mk).

    Returns:
        ``[N, I, U]`` complex, the reflected part of the effective channel H_iu.
    """
    return torch.bmm(_bs_operand(g_br, scale_br, s), _user_operand(g_ru, scale_ru).mT)


class NearPairs(NamedTuple):
    """The (BS, user) pairs whose reflected channel a cut-off interference radius keeps, in
    groups of nearby users that share one list of BSs (so that each group is one small matrix
    product, and the work grows with the number of users, not with I times it).

    Attributes:
        users: ``[P, G]`` long, the users of each of P groups (indices among U), padded with 0.
        user_valid: ``[P, G]`` bool, True for real users.
        bss: ``[P, Q]`` long, the BSs of each group: every BS within the radius of one of its
            users (in one environment or another), padded with other BSs, distinct per group.
    """

    users: torch.Tensor
    user_valid: torch.Tensor
    bss: torch.Tensor


def near_pairs(keep: torch.Tensor, users: torch.Tensor, group: int) -> NearPairs:
    """The :class:`NearPairs` of the links ``keep`` ``[N, I, U]`` bool, for the users ``users``
    ``[V]`` long taken ``group`` at a time in the given order (e.g. along a space-filling curve,
    so that a group's users are near one another)."""
    V = users.shape[0]
    P = max(-(-V // group), 1)
    padded = torch.zeros(P * group, dtype=torch.long, device=keep.device)
    valid = torch.zeros(P * group, dtype=torch.bool, device=keep.device)
    padded[:V], valid[:V] = users, True
    padded, valid = padded.view(P, group), valid.view(P, group)
    hit = keep.any(0)[:, padded] & valid  # [I, P, G]: BS i near a user of group p somewhere
    hit = hit.any(-1).T  # [P, I]
    Q = max(int(hit.sum(1).max()), 1)
    # the near BSs first, in index order (a stable sort of the flags): distinct per group
    bss = torch.sort((~hit).to(torch.uint8), dim=1, stable=True).indices[:, :Q]
    return NearPairs(padded, valid, bss.contiguous())


def reflected_rate_blocks(
    g_br: torch.Tensor,
    scale_br: torch.Tensor,
    g_ru: torch.Tensor,
    scale_ru: torch.Tensor,
    s: torch.Tensor,
    near: NearPairs | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The blocks of :func:`reflected_channel` the rates read when the centre users'
    interference comes over the direct links only: every BS to its own centre user (user
    u = i) and every BS to every edge user (u >= I), in O((I + F) M K) per environment instead
    of O(I U M K); with ``near`` (edge users only) the listed pairs of the edge block alone,
    O((I + F Q) M K). Arguments as :func:`reflected_channel` (users: the I centre users first).

    Returns:
        ``[N, I]`` complex, the reflected channel of BS i to centre user c_i, and ``[N, I, F]``
        complex, of BS i to edge user f (F = U - I), or with ``near`` ``[N, P, Q, G]``, of BS
        ``near.bss[p, q]`` to user ``near.users[p, g]`` (:func:`reflected_near`).
    """
    I = g_br.shape[1]
    A = _bs_operand(g_br, scale_br, s)  # [N, I, M K]
    B = _user_operand(g_ru, scale_ru)  # [N, U, M K]
    own = (A * B.narrow(1, 0, I)).sum(-1)
    if near is not None:
        return own, _listed_pairs(A, B, near)
    return own, torch.bmm(A, B.narrow(1, I, B.shape[1] - I).mT)


def reflected_near(
    g_br: torch.Tensor,
    scale_br: torch.Tensor,
    g_ru: torch.Tensor,
    scale_ru: torch.Tensor,
    s: torch.Tensor,
    near: NearPairs,
) -> torch.Tensor:
    """The entries of :func:`reflected_channel` of the :class:`NearPairs` ``near`` only:
    ``[N, P, Q, G]`` complex, ``sum_m h_mu^T Theta_m h_im`` at ``i = near.bss[p, q]``,
    ``u = near.users[p, g]`` (0 at padded users), in O(P Q G M K) per environment instead of
    O(I U M K): one ``[Q, M K] x [M K, G]`` product per group. Arguments as
    :func:`reflected_channel`."""
    return _listed_pairs(_bs_operand(g_br, scale_br, s), _user_operand(g_ru, scale_ru), near)


def add_near(H: torch.Tensor, values: torch.Tensor, near: NearPairs) -> None:
    """``H[n, bss[p, q], users[p, g]] += values[n, p, q, g]`` in place, for ``H`` ``[N, I, U]``
    contiguous (the padded users' values are 0)."""
    N, I, U = H.shape
    lin = (near.bss.unsqueeze(-1) * U + near.users.unsqueeze(1)).flatten()  # [P Q G]
    H.view(N, I * U).index_add_(1, lin, values.reshape(N, -1))


def _listed_pairs(A: torch.Tensor, B: torch.Tensor, near: NearPairs) -> torch.Tensor:
    """``[N, P, Q, G]``: ``A[n, bss[p, q]] . B[n, users[p, g]]`` over (m, k), from the operands
    ``A [N, I, M K]`` and ``B [N, U, M K]``: each group's BS rows and user rows gathered (row
    copies), then one batched matrix product."""
    N, I, MK = A.shape
    P, Q = near.bss.shape
    G = near.users.shape[1]
    A_near = A.index_select(1, near.bss.flatten()).view(N * P, Q, MK)
    B_near = B.index_select(1, near.users.flatten()).view(N * P, G, MK)
    out = torch.bmm(A_near, B_near.mT).view(N, P, Q, G)
    return out.masked_fill_(~near.user_valid.unsqueeze(1), 0.0)


def _bs_operand(g_br: torch.Tensor, scale_br: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """``[N, I, M K]`` complex: ``scale_im g_imk s_mk`` (the BS side of the RIS sum)."""
    N, I, M, K = g_br.shape
    return (g_br * (s.unsqueeze(1) * scale_br.unsqueeze(-1))).view(N, I, M * K)


def _user_operand(g_ru: torch.Tensor, scale_ru: torch.Tensor) -> torch.Tensor:
    """``[N, U, M K]`` complex: ``scale_mu g_muk``, written user-major by the scaling itself
    (no separate transpose copy)."""
    N, M, U, K = g_ru.shape
    out = torch.empty(N, U, M, K, dtype=g_ru.dtype, device=g_ru.device)
    torch.mul(g_ru, scale_ru.unsqueeze(-1), out=out.transpose(1, 2))
    return out.view(N, U, M * K)


class Pairs(NamedTuple):
    """The (ARIS, target cluster) pairs of a co-phasing: P = M with one target per ARIS, P = M J
    with J targets (ARIS-major: pair p = m J + j).

    Attributes:
        aris: ``[P]`` long, the ARIS m of each pair.
        cluster: ``[N, P]`` long, its target cluster f.
    """

    aris: torch.Tensor
    cluster: torch.Tensor


def _pairs(target: torch.Tensor) -> Pairs:
    """The :class:`Pairs` of ``target`` ``[N, M]`` or ``[N, M, J]`` long."""
    N, M = target.shape[:2]
    J = target.shape[2] if target.dim() == 3 else 1
    aris = torch.arange(M, device=target.device).repeat_interleave(J)
    return Pairs(aris, target.reshape(N, M * J))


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
    ``|S| x |S|`` Gram matrix ``C C^H``. Only the cascaded channels of each (ARIS, target)
    pair's cluster members are formed (``[N, P, S, K]``, :func:`cophase_members`).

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
    pairs = _pairs(target)
    N = target.shape[0]
    n = torch.arange(N, device=target.device).view(N, 1, 1)
    bs = members[pairs.cluster]  # [N, P, S]
    m = pairs.aris.view(1, -1, 1)
    h_br = g_br[n, bs, m] * scale_br[n, bs, m].unsqueeze(-1)  # [N, P, S, K]
    f = edge_user[pairs.cluster]  # [N, P]
    h_rf = g_ru[n[..., 0], m[..., 0], f] * scale_ru[n[..., 0], m[..., 0], f].unsqueeze(-1)
    return cophase_members(h_br * h_rf.unsqueeze(2), member_mask[pairs.cluster], target)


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
    pairs = _pairs(target)
    n = torch.arange(target.shape[0], device=target.device).view(-1, 1)
    picked = cascaded.transpose(2, 3)[n, pairs.cluster, pairs.aris.view(1, -1)]  # [N, P, S, K]
    return cophase_members(picked, member_mask[pairs.cluster], target)


def cophase_members(C: torch.Tensor, mask: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """:func:`cophase_cascaded` on the gathered cascaded channels of each (ARIS, target) pair.

    The pairs that target the same cluster f share one problem: its Gram matrix is the sum of
    theirs, ``C_f C_f^H = sum_{p -> f} C_p C_p^H`` (``[S, S]``), whose principal eigenvector w
    gives each pair's phases ``arg C_p^H w``.

    Args:
        C: ``[N, P, S, K]`` complex, member s of pair p's target cluster via pair p's ARIS to that
            cluster's edge user (pairs as :class:`Pairs`).
        mask: ``[N, P, S]`` bool, True for real members.
        target: ``[N, M]`` or ``[N, M, J]`` long, the targets the pairs come from.

    Returns:
        ``[N, M, K]`` float, phases theta in [-pi, pi) (J targets: superposed).
    """
    N, P, _, K = C.shape
    cluster = target.reshape(N, P)
    C = C * mask.unsqueeze(-1)
    same = cluster.unsqueeze(-1) == cluster.unsqueeze(-2)  # [N, P, P], pairs of one problem
    # only directions matter: rescale so the Gram matrix is O(1) whatever the path gains (one
    # scale per problem, the largest entry of its pairs)
    tiny = torch.finfo(C.real.dtype).tiny
    peak = C.abs().amax(dim=(-2, -1))  # [N, P]
    peak = torch.where(same, peak.unsqueeze(1), 0.0).amax(-1)
    C = C / peak.clamp_min(tiny).view(N, P, 1, 1)
    gram = C @ C.conj().mT  # [N, P, S, S], per pair
    gram = torch.einsum("npq,nqab->npab", same.to(C.dtype), gram)  # summed over each problem
    _, vecs = torch.linalg.eigh(gram)
    w = vecs[..., -1]  # principal eigenvector, [N, P, S]
    theta = torch.angle((C.conj() * w.unsqueeze(-1)).sum(2))  # [N, P, K]
    if target.dim() == 3:
        return superpose_phases(theta.view(N, target.shape[1], target.shape[2], K))
    return theta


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
    clear: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> torch.Tensor:
    """Co-phasing of the line-of-sight cascaded paths, from positions only (no CSI).

    The deterministic part of eq. 2 (the channel as kappa -> infinity) is known from the
    geometry: ``h_im ~ sqrt(beta_im) a(w_im)`` and ``h_mu ~ sqrt(beta_mu) a(w_mu)`` with the ULA
    steering vector a (:func:`~marl_aris.physics.fading.steering_vector`) and the mean gain
    ``beta = rho_0 d^-alpha`` (rho_0 is a common factor and drops out). :func:`cophase` on these
    LOS channels gives the phases: exact co-phasing ``theta_k = -k pi (sin w_im + sin w_mf)``
    (up to a common phase) for a one-BS cluster, the principal-eigenvector projection for a CoMP
    cluster. They co-phase a pure-LOS channel exactly and are what the ``los`` baseline and the
    ``los_residual`` phase parametrisation use. The steering vectors are formed for the links of
    each (ARIS, target) pair's cluster members only (``[N, P, S, K]``).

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
        clear: ``(clear_br [N, I, M], clear_ru [N, M, U])`` bool, the hops in line of sight
            (not blocked by a building, :mod:`marl_aris.physics.blockage`): only the cascaded
            paths whose two hops are both clear are co-phased (a blocked hop has no
            line-of-sight part to co-phase, so it is left out of the problem); None: every
            path (free space).

    Returns:
        ``[N, M, K]`` float, phases in [-pi, pi) (0 for a pair without a clear path).
    """
    pairs = _pairs(target)
    N = target.shape[0]
    n = torch.arange(N, device=target.device).view(N, 1, 1)
    bs = members[pairs.cluster]  # [N, P, S]
    m = pairs.aris.view(1, -1, 1)
    half = -0.5 * alpha
    h_br = steering_vector(sin_br[n, bs, m], K) * d_br[n, bs, m].pow(half).unsqueeze(-1)
    f = edge_user[pairs.cluster]  # [N, P]
    n, m = n[..., 0], m[..., 0]
    h_rf = steering_vector(sin_ru[n, m, f], K) * d_ru[n, m, f].pow(half).unsqueeze(-1)
    mask = member_mask[pairs.cluster]  # [N, P, S]
    if clear is not None:
        clear_br, clear_ru = clear
        mask = mask & clear_br[n.unsqueeze(-1), bs, m.unsqueeze(-1)] & clear_ru[n, m, f].unsqueeze(-1)
    return cophase_members(h_br * h_rf.unsqueeze(2), mask, target)


def superpose_phases(theta: torch.Tensor) -> torch.Tensor:
    """The unit-modulus projection of the sum of J phase fronts, ``arg sum_j exp(i theta_jk)``
    per element, ``[..., J, K]`` -> ``[..., K]`` rad in [-pi, pi) (J = 1: the phases)."""
    return wrap_phase(torch.angle(unit_phasor(theta).sum(-2)))
