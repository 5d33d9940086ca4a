"""The shared reward of paper eq. 12 and its QoS / safety indicators."""

from __future__ import annotations

import torch


def qos_violations(rates: torch.Tensor, rate_min: torch.Tensor) -> torch.Tensor:
    """zeta_u = 1{R_u <= R_u^min} (paper eq. 12), ``[..., U]`` bool.

    Args:
        rates: ``[..., U]`` bps/Hz. rate_min: ``[U]`` bps/Hz (R_c^min for centre users, R_f^min
            for edge users).
    """
    return rates <= rate_min


def reward(
    rates: torch.Tensor,
    rate_min: torch.Tensor,
    safety_violations: torch.Tensor,
    k_viol: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """r = R_sum (1 - sum_u zeta_u / |U|) - K_viol sum_m xi_m (paper eq. 12, one term per UAV).

    Args:
        rates: ``[..., U]`` bps/Hz.
        rate_min: ``[U]`` bps/Hz.
        safety_violations: ``[..., M]`` bool, xi_m (a cancelled move).
        k_viol: K_viol, penalty per violation.

    Returns:
        ``reward`` ``[...]`` and ``zeta`` ``[..., U]`` bool.
    """
    zeta = qos_violations(rates, rate_min)
    qos_factor = torch.rsub(zeta.to(rates.dtype).mean(-1), 1.0)  # 1 - mean zeta
    r = rates.sum(-1) * qos_factor - k_viol * safety_violations.to(rates.dtype).sum(-1)
    return r, zeta


def user_shares(rates: torch.Tensor, zeta: torch.Tensor) -> torch.Tensor:
    """Each user's share of eq. 12's rate term: ``w_u = R_u - R_sum zeta_u / |U|``, so that
    ``sum_u w_u = R_sum (1 - sum_u zeta_u / |U|)`` (a user counts its own rate and the part of
    the sum rate its QoS violation removes), ``[..., U]`` bps/Hz.

    Args:
        rates: ``[..., U]`` bps/Hz, R_u.
        zeta: ``[..., U]`` bool, QoS violations (:func:`qos_violations`).
    """
    return rates - rates.sum(-1, keepdim=True) * zeta.to(rates.dtype) / rates.shape[-1]
