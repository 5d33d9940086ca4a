"""RIS reflection, effective channels, CSI-aware and line-of-sight co-phasing (paper eqs. 2-4, 6).

Shapes use N environments, I BSs, M ARIS, U users, K elements. Channels are kept as a unit-free
"normalised" part and a real scale per link (see :mod:`marl_aris.physics.fading`), so that the
cascaded sum over K runs once on the normalised draws and the scales are applied to the small
``[N, I, M, U]`` result.
"""

from __future__ import annotations

import math

import torch

from marl_aris.physics.fading import steering_vector, unit_phasor


def wrap_phase(theta: torch.Tensor) -> torch.Tensor:
    """Any phase (rad) -> [-pi, pi): ``((theta + pi) mod 2 pi) - pi``. The reflection
    exp(j theta) is 2 pi-periodic (paper eq. 3), so this changes nothing physically."""
    return torch.remainder(theta + math.pi, 2.0 * math.pi) - math.pi


def quantize_phase(theta: torch.Tensor, bits: int) -> torch.Tensor:
    """Round phases to the 2^b uniform levels ``-pi + 2 pi q / 2^b`` (practical RIS)."""
    levels = 2 ** bits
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


def edge_cascaded(cascaded: torch.Tensor, members: torch.Tensor,
                  edge_user: torch.Tensor) -> torch.Tensor:
    """The cascaded channels of every cluster's members to its edge user, ``[N, F, S, M, K]``.

    Args:
        cascaded: ``[N, M, I, U, K]`` complex (:func:`marl_aris.physics.csi.cascaded_channel`).
        members, edge_user: the clusters, as in :func:`cophase`.
    """
    picked = cascaded[:, :, members, edge_user.unsqueeze(-1).expand_as(members)]  # [N, M, F, S, K]
    return picked.permute(0, 2, 3, 1, 4)


def cophase_cascaded(cascaded: torch.Tensor, member_mask: torch.Tensor,
                     target: torch.Tensor) -> torch.Tensor:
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
        theta = cophase_cascaded(cascaded.repeat_interleave(J, 3), member_mask,
                                 target.reshape(N, M * J))
        return superpose_phases(theta.view(N, M, J, cascaded.shape[-1]))
    N, F, _, M, K = cascaded.shape
    assigned = (target.unsqueeze(-1) == torch.arange(F, device=target.device))  # [N, M, F]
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
    return cophase(a_br, d_br.pow(half), a_ru, d_ru.pow(half), members, member_mask, edge_user,
                   target)


def superpose_phases(theta: torch.Tensor) -> torch.Tensor:
    """The unit-modulus projection of the sum of J phase fronts, ``arg sum_j exp(i theta_jk)``
    per element, ``[..., J, K]`` -> ``[..., K]`` rad in [-pi, pi) (J = 1: the phases)."""
    return wrap_phase(torch.angle(unit_phasor(theta).sum(-2)))
