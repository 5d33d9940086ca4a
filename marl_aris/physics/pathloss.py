"""Large-scale path gain (paper eq. 1)."""

from __future__ import annotations

import torch


def path_gain(distance_m: torch.Tensor, alpha: torch.Tensor | float, rho0: float) -> torch.Tensor:
    """rho_0 / d^alpha: mean power gain of a link of length ``distance_m`` (paper eq. 1).

    Args:
        distance_m: ``[...]`` float, link length in metres (3-D Euclidean).
        alpha: path-loss exponent, a float or a tensor broadcastable to ``distance_m``.
        rho0: linear path gain at the 1 m reference distance (paper: -30 dB = 1e-3).

    Returns:
        ``[...]`` float, linear mean power gain E|h|^2.
    """
    return rho0 * distance_m.pow(-alpha)
