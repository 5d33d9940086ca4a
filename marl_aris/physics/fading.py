"""Small-scale fading: Rayleigh direct links and Rician RIS links (paper eqs. 1-2).

The simulator draws standard complex Gaussians ``g ~ CN(0, 1)`` in one block per slot and turns
them into channels here, so the same functions serve the simulator, the baselines and the tests.

Rician link of mean gain ``beta = rho_0 / d^alpha`` (paper eq. 2):

.. math::

    \\mathbf{h} = \\sqrt{\\beta}\\left(\\sqrt{\\tfrac{\\kappa}{1+\\kappa}}\\,\\mathbf{a}(\\omega)
        + \\sqrt{\\tfrac{1}{1+\\kappa}}\\,\\mathbf{g}\\right)
      = \\underbrace{\\sqrt{\\tfrac{\\beta}{1+\\kappa}}}_{\\text{rician_scale}}
        \\underbrace{\\left(\\sqrt{\\kappa}\\,\\mathbf{a}(\\omega) + \\mathbf{g}\\right)}_{
        \\text{rician_normalized_}}

with the half-wavelength ULA steering vector ``a(w)_k = exp(j k pi sin w)``, k = 0..K-1.
"""

from __future__ import annotations

import functools
import math

import torch


@functools.cache
def _split(K: int) -> tuple[int, int]:
    """K = P * Q with Q the divisor of K nearest sqrt(K) (P * Q >= K when K is prime)."""
    q = max(d for d in range(1, math.isqrt(K) + 1) if K % d == 0)
    if q == 1 and K > 3:  # prime K: pad and slice
        q = math.isqrt(K)
        return -(-K // q), q
    return K // q, q


def unit_phasor(x: torch.Tensor) -> torch.Tensor:
    """``exp(j x)`` as a complex tensor (cos and sin written side by side; faster than
    ``torch.polar`` on the CPU).

    Args:
        x: ``[...]`` float, radians. Returns: ``[...]`` complex.
    """
    out = torch.empty(*x.shape, 2, dtype=x.dtype, device=x.device)
    torch.cos(x, out=out.select(-1, 0))
    torch.sin(x, out=out.select(-1, 1))
    return torch.view_as_complex(out)


def steering_vector(sin_w: torch.Tensor, K: int) -> torch.Tensor:
    """ULA response ``a(w)_k = exp(j k pi sin w)``, k = 0..K-1 (paper eq. 2, g^LoS).

    Computed as an outer product ``exp(j pi sin w Q p) exp(j pi sin w q)`` with k = Q p + q, which
    needs P + Q complex exponentials per link instead of K.

    Args:
        sin_w: ``[...]`` float, sine of the angle of arrival/departure along the array axis.
        K: number of elements.

    Returns:
        ``[..., K]`` complex, dtype matching ``sin_w`` (float32 -> complex64).
    """
    P, Q = _split(K)
    phase = math.pi * sin_w.unsqueeze(-1)
    q, p = _ula_indices(P, Q, sin_w.dtype, sin_w.device)
    inner = unit_phasor(phase * q)  # [..., Q]
    outer = unit_phasor(phase * p)  # [..., P]
    a = (outer.unsqueeze(-1) * inner.unsqueeze(-2)).flatten(-2)
    return a if P * Q == K else a.narrow(-1, 0, K)


@functools.cache
def _ula_indices(P: int, Q: int, dtype: torch.dtype, device: torch.device) -> tuple:
    """``q = 0..Q-1`` and ``p = Q * (0..P-1)`` of :func:`steering_vector` (cached per shape,
    dtype and device: read-only)."""
    with torch.inference_mode(False), torch.no_grad():
        q = torch.arange(Q, device=device, dtype=dtype)
        p = torch.arange(P, device=device, dtype=dtype) * Q
    return q, p


def rician_normalized_(g: torch.Tensor, sin_w: torch.Tensor, kappa: float) -> torch.Tensor:
    """In place ``g <- sqrt(kappa) a(w) + g``: the bracket of eq. 2 times sqrt(1 + kappa).

    Args:
        g: ``[..., K]`` complex, standard CN(0, 1) draws; overwritten and returned.
        sin_w: ``[...]`` float, steering angle of each link.
        kappa: linear Rician factor.
    """
    return g.add_(steering_vector(sin_w, g.shape[-1]), alpha=math.sqrt(kappa))


def rician_scale(gain: torch.Tensor, kappa: float) -> torch.Tensor:
    """``sqrt(beta / (1 + kappa))``: the factor that turns :func:`rician_normalized_` into h."""
    return (gain / (1.0 + kappa)).sqrt()


def rician_channel(gain: torch.Tensor, sin_w: torch.Tensor, kappa: float, g: torch.Tensor) -> torch.Tensor:
    """The Rician channel of eq. 2, ``[..., K]`` complex (not in place; for tests and tools)."""
    scale = rician_scale(gain, kappa).unsqueeze(-1)
    return scale * rician_normalized_(g.clone(), sin_w, kappa)


def sin_aoa(ris_xyz: torch.Tensor, other_xyz: torch.Tensor, distance_m: torch.Tensor) -> torch.Tensor:
    """``sin w = (x_other - x_m) / d_3D``: the far end's offset along the array (x) axis.

    Args:
        ris_xyz: ``[..., 3]`` ARIS positions; other_xyz: ``[..., 3]`` BS or user positions.
        distance_m: ``[...]`` their 3-D distance.
    """
    return (other_xyz[..., 0] - ris_xyz[..., 0]) / distance_m


def ris_link_geometry(
    uav_xy: torch.Tensor, far_xy: torch.Tensor, far_dz2: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Steering sines and 3-D lengths of the links of every ARIS to every far end (eq. 2).

    Args:
        uav_xy: ``[N, M, 2]`` ARIS positions, metres.
        far_xy: ``[N, E, 2]`` far ends (BSs, users), metres.
        far_dz2: ``[E]`` squared height difference ARIS - far end, m^2.

    Returns:
        ``sin_w [N, M, E]`` (:func:`sin_aoa`: the offset along the array axis x over the 3-D
        distance) and ``d [N, M, E]`` metres.
    """
    rel = far_xy.unsqueeze(1) - uav_xy.unsqueeze(2)  # [N, M, E, 2]
    d = (rel.square().sum(-1) + far_dz2).sqrt()
    return rel.select(-1, 0) / d, d
