"""Imperfect CSI: the channel estimates CSI-aware methods optimise on (beyond the paper).

The paper assumes perfect CSI at the CPU and names imperfect CSI as future work. Here an estimate
with normalised mean-square error e (``channel.csi_nmse_db``) is the true channel plus an
independent error, scaled so the estimate keeps the channel's power:

.. math::

    \\hat h = \\sqrt{1 - e}\\, h + \\sqrt{e}\\, w, \\qquad w \\sim \\mathcal{CN}(0, \\mathbb{E}|h|^2)

so that ``E|h_hat|^2 = E|h|^2``, the correlation coefficient ``E[h_hat h^*] / E|h|^2`` is
``sqrt(1 - e)``, and the true channel is ``h = sqrt(1 - e) h_hat + z`` with z uncorrelated with
the estimate and ``E|z|^2 = e E|h|^2``: e is the normalised MSE of the (linear MMSE) estimate
``sqrt(1 - e) h_hat`` of h, the usual meaning of an estimation NMSE (e.g. T. Yoo, A. Goldsmith,
"Capacity and power allocation for fading MIMO channels with channel estimation error", IEEE
Trans. Inf. Theory 52(5), 2006: h = h_hat + error, error independent of the estimate). e = 1
(0 dB) is an estimate that carries no information.

A passive RIS cannot estimate its two hops separately; what pilots reveal is the cascaded
channel of every element, ``c_iu,mk = [h_mu]_k [h_im]_k`` (BS i -> element k of ARIS m -> user u).
Its estimation error is modelled on the cascaded channel itself, as in the RIS literature's
statistical CSI-error model (G. Zhou, C. Pan, H. Ren, K. Wang, A. Nallanathan, "A framework of
robust transmission design for IRS-aided MISO communications with imperfect cascaded channels",
IEEE Trans. Signal Process. 68, 2020, Sec. II; also Wang, Fang, Duan, Li, "Channel estimation for
RIS-assisted millimeter-wave MIMO systems", and the NMSE of the cascaded-channel LS / MMSE
estimators there): ``c_hat = sqrt(1 - e) c + sqrt(e) w``, w ~ CN(0, E|c|^2) independent over
i, m, u, k, with ``E|c|^2 = beta_im beta_mu`` (each Rician hop has mean power beta = rho0 d^-alpha).
One e serves the direct and the cascaded links (one config key; the paper's edge users have no
direct link, so the cascaded error is the one that matters).

Shapes: N environments, I BSs, M ARIS, U users, K elements. All functions are pure and batch-first.
"""

from __future__ import annotations

import math

import torch


def nmse_linear(nmse_db: float) -> float:
    """e = 10^(NMSE_dB / 10), in (0, 1]."""
    return 10.0 ** (nmse_db / 10.0)


def estimate(h: torch.Tensor, power: torch.Tensor, e: float, w: torch.Tensor) -> torch.Tensor:
    """``h_hat = sqrt(1 - e) h + sqrt(e power) w``, the power-normalised estimate.

    Args:
        h: ``[...]`` complex, the true channel.
        power: ``[...]`` float (broadcast against h), its mean power E|h|^2 (linear).
        e: normalised MSE in (0, 1].
        w: ``[...]`` complex standard normals CN(0, 1), independent of h (not modified).

    Returns:
        ``[...]`` complex, the estimate.
    """
    return math.sqrt(1.0 - e) * h + (e * power).sqrt() * w


def cascaded_channel(
    g_br: torch.Tensor, scale_br: torch.Tensor, g_ru: torch.Tensor, scale_ru: torch.Tensor
) -> torch.Tensor:
    """The cascaded channels ``c_iu,mk = [h_mu]_k [h_im]_k`` of every element (paper eq. 4).

    Args:
        g_br: ``[N, I, M, K]`` complex, normalised BS -> ARIS channels; scale_br: ``[N, I, M]``.
        g_ru: ``[N, M, U, K]`` complex, normalised ARIS -> user channels; scale_ru: ``[N, M, U]``.

    Returns:
        ``[N, M, I, U, K]`` complex (``sum_k c_iu,mk exp(j theta_mk)`` is ARIS m's reflected
        part of H_iu).
    """
    h_br = (g_br * scale_br.unsqueeze(-1)).permute(0, 2, 1, 3)  # [N, M, I, K]
    h_ru = g_ru * scale_ru.unsqueeze(-1)  # [N, M, U, K]
    return h_br.unsqueeze(3) * h_ru.unsqueeze(2)


def cascaded_power(
    scale_br: torch.Tensor,
    scale_ru: torch.Tensor,
    kappa: float | torch.Tensor,
    kappa_ru: float | torch.Tensor | None = None,
) -> torch.Tensor:
    """Mean power ``E|c_iu,mk|^2 = beta_im beta_mu`` of the cascaded channels, ``[N, M, I, U, 1]``.

    A Rician hop ``h = scale (sqrt(kappa) a + g)`` has ``E|h_k|^2 = scale^2 (1 + kappa) = beta``
    (eq. 2), and the two hops are independent. ``kappa`` is the Rician factor of the BS -> ARIS
    hops (a float, or ``[N, I, M]`` per hop: 0 where a building blocks it,
    :mod:`marl_aris.physics.blockage`), ``kappa_ru`` that of the ARIS -> user hops (a float or
    ``[N, M, U]``; default ``kappa``).
    """
    kappa_ru = kappa if kappa_ru is None else kappa_ru
    beta_br = (scale_br.square() * (1.0 + kappa)).permute(0, 2, 1)  # [N, M, I]
    beta_ru = scale_ru.square() * (1.0 + kappa_ru)  # [N, M, U]
    return (beta_br.unsqueeze(-1) * beta_ru.unsqueeze(2)).unsqueeze(-1)


def reflected_from_cascaded(cascaded: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """``sum_m sum_k c_iu,mk s_mk``: the reflected part of H_iu from cascaded channels (eq. 4).

    Args:
        cascaded: ``[N, M, I, U, K]`` complex; s: ``[N, M, K]`` complex reflection coefficients.

    Returns:
        ``[N, I, U]`` complex.
    """
    N, M, I, U, K = cascaded.shape
    per_ris = torch.bmm(cascaded.reshape(N * M, I * U, K), s.reshape(N * M, K, 1))
    return per_ris.view(N, M, I, U).sum(1)
