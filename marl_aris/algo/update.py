"""One PPO update (paper Algorithm 1, lines 12-15): E epochs over a batch in shuffled minibatches
of B, one Adam step per minibatch after global gradient-norm clipping; with a ``target_kl``, the
epochs stop early once a policy has moved that far (KL early stopping, CleanRL).

The gradient of each step is autograd's of :func:`~marl_aris.algo.losses.moppo_loss` (the
default) or, opted into with ``gradient="fused"`` and for the plain loss only, the equal and
faster closed form :func:`~marl_aris.algo.losses.moppo_backward` (used only where
:func:`~marl_aris.algo.losses.fused_supports` says it computes the same gradient, else autograd).
Nothing here knows what the actions mean: it reads :class:`~marl_aris.spec.GroupSpec` s
through the model.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from marl_aris.algo.losses import LossOptions, fused_supports, moppo_backward, moppo_loss
from marl_aris.algo.networks import ActorCritic, Critic, HybridActor, clip_grad_norm_
from marl_aris.algo.storage import Batch, PackedBatch

LossFn = Callable[[ActorCritic, Batch, LossOptions], tuple[torch.Tensor, dict[str, torch.Tensor]]]


@dataclass(frozen=True)
class UpdateOptions:
    """The update's schedule: the values of the ``train.*`` keys of the same names (documented,
    with their defaults, in :class:`marl_aris.config.train.TrainConfig`)."""

    epochs: int
    """E, passes over the batch"""
    minibatch_size: int
    """B, samples per Adam step"""
    max_grad_norm: float
    """global L2 norm the gradient is clipped to"""
    gradient: str
    """``autograd``; or ``fused``: the closed-form gradient where it applies (else autograd)"""
    target_kl: float | None
    """stop after the epoch at which approx_kl of a policy on the whole batch exceeds this
    (KL early stopping, CleanRL); None: all epochs"""


def uses_fused(
    loss_fn: LossFn, loss: LossOptions, opts: UpdateOptions, model: ActorCritic | None = None
) -> bool:
    """Whether :func:`ppo_update` takes the closed-form gradient: asked for, the plain
    :func:`~marl_aris.algo.losses.moppo_loss`, options it implements and (given ``model``) the
    plain actors and critic it differentiates (a subclass, e.g. another distribution, falls back
    to autograd)."""
    plain = model is None or (
        all(type(a) is HybridActor for a in model.actors.values()) and type(model.critic) is Critic
    )
    return opts.gradient == "fused" and loss_fn is moppo_loss and fused_supports(loss) and plain


def ppo_update(
    model: ActorCritic,
    optimizer: torch.optim.Optimizer,
    flat_params: torch.nn.Parameter,
    batch: Batch,
    loss: LossOptions,
    opts: UpdateOptions,
    gen: torch.Generator,
    loss_fn: LossFn = moppo_loss,
) -> dict[str, float]:
    """Update ``model`` on ``batch``; returns the diagnostics.

    Args:
        model: actors and critic, their parameters views of ``flat_params``
            (:func:`~marl_aris.algo.networks.flatten_parameters`).
        optimizer: the optimiser over ``[flat_params]``.
        flat_params: the flat parameter, whose ``.grad`` the steps write.
        batch: the whole batch (``[M, ...]`` tensors).
        loss: the loss's coefficients.
        opts: epochs, minibatch size, clipping, gradient path.
        gen: generator of the minibatch shuffles.
        loss_fn: the loss (default :func:`~marl_aris.algo.losses.moppo_loss`).

    Returns:
        ``loss_fn``'s terms for the updated networks on the whole batch (one pass, no gradient),
        ``grad_norm`` (mean global norm before clipping) and ``log_std_mean`` (mean log sigma of
        the Gaussians, 0 without any).
    """
    fused = uses_fused(loss_fn, loss, opts, model)
    if fused:
        batch = batch.with_onehot({n: a.spec for n, a in model.actors.items()})
    packed = PackedBatch(batch)
    grad = flat_params.grad
    if grad is None:
        raise ValueError("flat_params has no .grad: make it with flatten_parameters")
    grad_norm = torch.zeros((), device=grad.device)
    steps = 0
    for _epoch in range(opts.epochs):
        perm = torch.randperm(packed.size, generator=gen, device=grad.device)
        for mb in packed.minibatches(perm, opts.minibatch_size):
            grad.zero_()
            if fused:
                moppo_backward(model, mb, loss)
            else:
                loss_fn(model, mb, loss)[0].backward()
            grad_norm += clip_grad_norm_(grad, opts.max_grad_norm)
            optimizer.step()
            steps += 1
        if opts.target_kl is not None:
            with torch.no_grad():
                terms = loss_fn(model, batch, loss)[1]
            if max(float(terms["approx_kl_discrete"]), float(terms["approx_kl_continuous"])) > opts.target_kl:
                break
    with torch.no_grad():
        row = {k: float(v) for k, v in loss_fn(model, batch, loss)[1].items()}
    log_std = [a.log_std.detach() for a in model.actors.values() if a.cont_dim]
    row["grad_norm"] = float(grad_norm) / steps
    row["log_std_mean"] = float(torch.cat(log_std).mean()) if log_std else 0.0
    return row
