"""The two policies of MO-PPO and the map from their samples to bounded physical actions.

Discrete policy pi_theta_d (paper Sec. III-B): for each of H decisions of an agent (its moves:
M UAVs in joint mode, 1 per UAV agent) a softmax over that decision's n logits (n = 5 moves,
:data:`marl_aris.physics.mobility.NUM_MOVES`); the decisions are independent, so
``log pi_d(a|s) = sum_h log softmax(z_h)[a_h]``.

Continuous policy pi_theta_c: a diagonal Gaussian over C unbounded pre-actions ``u`` (the angles
first -- the phases --, then the bounded values -- the lambdas) with state-dependent means and
state-independent log-stds,
``log pi_c(u|s) = sum_c [-(u_c - mu_c)^2 / (2 sigma_c^2) - log sigma_c - log sqrt(2 pi)]``.

Bounded actions (mapped, not silently clipped;
:meth:`marl_aris.spec.GroupSpec.to_bounds`):

* an angle (phase) ``theta = wrap(u) = ((u + pi) mod 2 pi) - pi`` in [-pi, pi). The reflection
  ``exp(j theta)`` is 2 pi-periodic, so wrapping changes nothing physically, never saturates
  (a tanh squashing would flatten the gradient near +-pi, where -pi and pi are the same phase)
  and leaves the Gaussian density of u unchanged;
* a bounded value (power split) ``lambda = low + (high - low) sigmoid(u)``, for lambda
  0.5 + 0.5 sigmoid(u) in (0.5, 1), a smooth bijection onto the open interval of the paper's
  constraint. In float32 it reaches the end points only for |u| > 17 (about 17 standard
  deviations at the initial log-std).

The PPO ratios use the log-density of the pre-action ``u`` actually sampled. Because the maps do
not depend on the network parameters, the Jacobian of the map cancels in every importance ratio
``pi_new(a)/pi_old(a)``, so the ratio of the bounded actions equals the ratio of the u's; only the
entropy is that of u (a bonus on the spread of the pre-actions).
"""

from __future__ import annotations

import math

import torch

LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
"""log sqrt(2 pi), the Gaussian normalising constant"""


def categorical_log_prob(logits: torch.Tensor, moves: torch.Tensor) -> torch.Tensor:
    """``log pi_d(a|s)``: logits ``[..., H, n]``, choices ``[..., H]`` long -> ``[...]``."""
    logp = logits.log_softmax(-1)
    return logp.gather(-1, moves.unsqueeze(-1)).squeeze(-1).sum(-1)


def categorical_log_prob_entropy(
    logits: torch.Tensor, moves: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``log pi_d(a|s)`` and the entropy of pi_d summed over the H heads (nats), both ``[...]``,
    from one log-softmax of logits ``[..., H, n]``; choices ``[..., H]`` long."""
    logp = logits.log_softmax(-1)
    return (logp.gather(-1, moves.unsqueeze(-1)).squeeze(-1).sum(-1), -(logp.exp() * logp).sum((-1, -2)))


def sample_categorical(logits: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """One choice per head drawn from softmax(logits ``[..., H, n]``) -> ``[..., H]`` long."""
    probs = logits.softmax(-1)
    flat = probs.reshape(-1, probs.shape[-1])
    return torch.multinomial(flat, 1, generator=gen).view(probs.shape[:-1])


def gaussian_log_prob(u: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """``log pi_c(u|s)``: u, mean ``[..., C]``, log_std ``[C]`` -> ``[...]``."""
    z = (u - mean) * torch.exp(-log_std)
    return -0.5 * z.square().sum(-1) - log_std.sum() - LOG_SQRT_2PI * u.shape[-1]


def gaussian_log_prob_values(u: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """The terms of ``log pi_c(u|s)``, one per value: u, mean ``[..., C]``, log_std ``[C]`` ->
    ``[..., C]`` (their sum is :func:`gaussian_log_prob`)."""
    z = (u - mean) * torch.exp(-log_std)
    return -0.5 * z.square() - log_std - LOG_SQRT_2PI


def gaussian_entropy(log_std: torch.Tensor) -> torch.Tensor:
    """Entropy of pi_c, ``sum_c (log sigma_c + 1/2 + log sqrt(2 pi))`` nats (a scalar)."""
    return log_std.sum() + (0.5 + LOG_SQRT_2PI) * log_std.numel()


def sample_gaussian(
    mean: torch.Tensor, log_std: torch.Tensor, gen: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """``u = mu + sigma eps``, eps ~ N(0, I), and its log-density ``log pi_c(u|s)``
    ``= -|eps|^2 / 2 - sum log sigma - C log sqrt(2 pi)``: mean ``[..., C]``, log_std ``[C]`` ->
    u ``[..., C]`` and ``[...]``."""
    eps = torch.randn(mean.shape, generator=gen, dtype=mean.dtype, device=mean.device)
    logp = eps.square().sum(-1).mul_(-0.5).sub_(log_std.sum() + LOG_SQRT_2PI * mean.shape[-1])
    return torch.addcmul(mean, log_std.exp(), eps), logp
