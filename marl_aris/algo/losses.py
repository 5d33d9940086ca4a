"""The MO-PPO objective (paper eq. 15 and Algorithm 1): written once, in :func:`moppo_loss`.

Each agent group's discrete and continuous policies have their own importance ratios
``r^d = pi_d(a|s) / pi_d_old(a|s)`` and ``r^c = pi_c(u|s) / pi_c_old(u|s)`` and their own clipped
surrogate objectives (eq. 15; the paper's continuous one "is expressed similarly")::

    L^CLIP = E_t[ min(r_t A_t, clip(r_t, 1 - eps, 1 + eps) A_t) ]

They are not one joint log-probability: the two policies are optimised as independent
distributions (Sec. III-B, after Algorithm 1). In multi-agent mode every agent of a group
contributes its own ratios per sample with the team advantage (as MAPPO), and E_t is the mean
over the B samples and A agents. One Adam step minimises the sum over groups of both negated
surrogates and entropy bonuses, plus the value loss::

    loss = sum_g [ -L_d^CLIP - L_c^CLIP - c_H (H_d + H_c) ] + c_v 1/2 E[(V(s) - G)^2]

The discrete surrogate uses the batch's ``adv_discrete`` where it has one (per-head advantages:
a longer GAE for the moves, whose effect lasts, than for the phases and lambdas, whose effect is
one slot's), else the same A_t as the continuous one. A group whose batch carries ``adv`` (the
agents' own advantages ``[B, A]``, groups with ``own_rewards``) uses it in its continuous
surrogate instead of the team's.

**Changing the loss.** :func:`moppo_loss` is the loss, written once: it returns the scalar
whose autograd gradient every update uses by default, and the logged terms. A new term or variant
(per-head advantages, value clipping, another distribution) is a change there plus, where it
needs a switch, a field of :class:`LossOptions` and the ``train.*`` key of the same name (the
defaults live in :class:`marl_aris.config.train.TrainConfig` only; the trainer passes the values
in, :mod:`marl_aris.train.options`).

**The fused gradient (opt-in).** :func:`moppo_backward` writes the same gradient in closed form,
for speed (``train.gradient: fused``): the update takes about 30k minibatch steps (Table I), and
in eager PyTorch the cost of a step is the number of tensor operations, so the gradient with
respect to the networks' *outputs* is written out below and backpropagated through the MLPs by
:meth:`~marl_aris.algo.networks.MLP.backward`, without autograd. It serves only the plain loss:
:func:`fused_supports` is true only when every field of :class:`LossOptions` is either one it
implements (:data:`FUSED_OPTIONS`) or has a value it implements in :data:`PLAIN_OPTIONS`, so a new
option falls back to autograd by itself, and ``tests/algo/test_algo.py`` holds the fused gradient
equal to autograd of :func:`moppo_loss` (a change of the formula there that the fused path does
not follow fails that test). With ``n = B A``,
``m = 1`` where the unclipped term is the minimum (``r A <= clip(r) A``, also inside the clip
range) and ``m = 0`` where the clipped, constant term is::

    d(-L^CLIP)/d log pi      = -m r A / n
    d log pi_d / d z_hk      = 1{k = a_h} - p_hk                 (z: logits, p = softmax(z))
    d H_d / d z_hk           = -p_hk (log p_hk + H_h)             (H_h: entropy of head h)
    d log pi_c / d mu        = (u - mu) / sigma^2
    d log pi_c / d log sigma = ((u - mu) / sigma)^2 - 1,    d H_c / d log sigma = 1
    d (1/2 E[(V - G)^2]) / d V = (V - G) / B

With ``continuous_ratios: per_value`` the continuous lines hold per value c, with r_c, m_c and
``d(-L^CLIP)/d log pi_c = -m_c r_c A / n`` (the C surrogates are summed).

Diagnostics, as CleanRL names them (``docs/rl-algorithms/ppo.md``): ``approx_kl`` is the
low-variance estimator ``E[(r - 1) - log r]`` of KL(pi_old || pi)
(http://joschu.net/blog/kl-approx.html) and ``clipfrac`` the fraction of samples whose ratio
lies outside [1 - eps, 1 + eps]. With ``continuous_ratios: per_value`` the continuous
``approx_kl`` is the sum of the values' estimates (the KL of a diagonal Gaussian is the sum of its
values' KLs, so it stays comparable with the joint one's) and ``clipfrac`` the fraction of
(sample, value) ratios outside the range.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch

from marl_aris.algo.distributions import (
    LOG_SQRT_2PI,
    categorical_log_prob_entropy,
    gaussian_entropy,
    gaussian_log_prob,
    gaussian_log_prob_values,
)
from marl_aris.algo.networks import ActorCritic
from marl_aris.algo.storage import Batch

TERMS = (
    "pg_loss_discrete",
    "pg_loss_continuous",
    "approx_kl_discrete",
    "approx_kl_continuous",
    "clipfrac_discrete",
    "clipfrac_continuous",
    "entropy_discrete",
    "entropy_continuous",
    "value_loss",
)
"""names of the logged terms of :func:`moppo_loss`"""


@dataclass(frozen=True)
class LossOptions:
    """Coefficients and switches of the MO-PPO loss: the values of the ``train.*`` keys of the
    same names (documented, with their defaults, in :class:`marl_aris.config.train.TrainConfig`)."""

    clip_coef: float
    """epsilon of the clipped surrogates (eq. 15)"""
    vf_coef: float
    """c_v, weight of the value loss"""
    ent_coef: float
    """c_H, weight of the entropy bonus"""
    continuous_ratios: str
    """``joint``: one ratio over all C continuous values of a group (eq. 15); ``split``: the
    angles and the bounded values of a group each have their own ratio and clipped surrogate
    (summed), so that a few bounded values are not drowned by many angles in one ratio;
    ``per_value``: every value has its own ratio ``r_c = pi_c(u_c|s) / pi_c_old(u_c|s)`` (the
    Gaussian is diagonal, so the joint ratio is their product) and clipped surrogate, summed
    over the C values, so that the clip bounds each value's step (one ratio over C values
    leaves the clip range after a step of about eps / sqrt(C) standard deviations per value,
    and then passes no gradient and limits nothing); at ``r_c = 1`` its gradient is the
    joint one's"""


FUSED_OPTIONS = frozenset({"clip_coef", "vf_coef", "ent_coef"})
"""the :class:`LossOptions` fields :func:`moppo_backward` implements at any value"""
PLAIN_OPTIONS: dict[str, frozenset] = {"continuous_ratios": frozenset({"joint", "per_value"})}
"""field -> the values of it that :func:`moppo_backward` implements; a field in neither this nor
:data:`FUSED_OPTIONS` (a new option) means autograd"""


def fused_supports(opts: LossOptions) -> bool:
    """Whether :func:`moppo_backward` computes the gradient of :func:`moppo_loss` with ``opts``."""
    return all(
        f.name in FUSED_OPTIONS or getattr(opts, f.name) in PLAIN_OPTIONS.get(f.name, ())
        for f in fields(opts)
    )


def clipped_surrogate(
    logp: torch.Tensor, logp_old: torch.Tensor, adv: torch.Tensor, clip_coef: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``-L^CLIP`` (eq. 15), approx_kl and clipfrac of one policy (scalars).

    Args:
        logp, logp_old: ``[B, A]`` log-probabilities of the sampled actions under the current
            policy and under the one that collected them.
        adv: ``[B, 1]`` advantages (the team's), or ``[B, A]`` (each agent's own).
        clip_coef: epsilon.
    """
    logratio = logp - logp_old
    ratio = logratio.exp()
    surrogate = torch.min(ratio * adv, ratio.clamp(1.0 - clip_coef, 1.0 + clip_coef) * adv)
    approx_kl = ((ratio - 1.0) - logratio).mean()
    clipfrac = ((ratio - 1.0).abs() > clip_coef).mean(dtype=ratio.dtype)
    return -surrogate.mean(), approx_kl, clipfrac


def moppo_loss(
    model: ActorCritic, mb: Batch, opts: LossOptions
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The MO-PPO loss of a batch (module docstring) and its logged terms.

    Args:
        model: the actors and critic.
        mb: B transitions (:class:`~marl_aris.algo.storage.Batch`; ``ret`` normalised like the
            critic's output).
        opts: coefficients.

    Returns:
        the scalar loss, and name in :data:`TERMS` -> scalar: the negated surrogates and the
        entropies (nats per agent) summed over groups, approx_kl and clipfrac averaged over the
        groups that have that policy (0 where none has), and the value loss.
    """
    adv = mb.adv.unsqueeze(-1)
    adv_d = adv if mb.adv_discrete is None else mb.adv_discrete.unsqueeze(-1)
    parts: dict[str, list[torch.Tensor]] = {k: [] for k in TERMS}
    for name, actor in model.actors.items():
        g = mb.groups[name]
        logits, mean = actor(g.obs, g.prior, g.prior_mean)
        policies = []
        if actor.num_heads:
            logp, ent = categorical_log_prob_entropy(logits, g.discrete)
            policies.append(("discrete", logp, g.logp_discrete_old, ent.mean(), adv_d, 1))
        if actor.cont_dim:
            ent = gaussian_entropy(actor.log_std)
            a, C = actor.spec.num_angles, actor.cont_dim
            adv_c = adv if g.adv is None else g.adv  # [B, 1] team, or [B, A] the agents' own
            if opts.continuous_ratios == "per_value":
                assert g.logp_values_old is not None, "per-value ratios need logp_values_old"
                logp = gaussian_log_prob_values(g.u, mean, actor.log_std)  # [B, A, C]
                policies.append(("continuous", logp, g.logp_values_old, ent, adv_c.unsqueeze(-1), C))
            elif opts.continuous_ratios == "split" and 0 < a < C:
                assert g.logp_values_old is not None, "split ratios need logp_values_old"
                for sl in (slice(0, a), slice(a, C)):
                    logp = gaussian_log_prob(g.u[..., sl], mean[..., sl], actor.log_std[sl])
                    logp_old = g.logp_values_old[..., sl].sum(-1)
                    policies.append(("continuous", logp, logp_old, ent / 2, adv_c, 1))
            else:
                logp = gaussian_log_prob(g.u, mean, actor.log_std)
                policies.append(("continuous", logp, g.logp_cont_old, ent, adv_c, 1))
        for kind, logp, logp_old, ent, a_t, n in policies:
            pg, kl, cf = clipped_surrogate(logp, logp_old, a_t, opts.clip_coef)
            pg, kl = n * pg, n * kl  # per_value: summed over the C ratios, clipfrac their mean
            for key, value in (("pg_loss", pg), ("approx_kl", kl), ("clipfrac", cf), ("entropy", ent)):
                parts[f"{key}_{kind}"].append(value)
    parts["value_loss"].append(0.5 * (model.critic(mb.state) - mb.ret).square().mean())
    zero = adv.new_zeros(())
    t = {
        k: (torch.stack(v).mean() if k.startswith(("approx_kl", "clipfrac")) else torch.stack(v).sum())
        if v
        else zero
        for k, v in parts.items()
    }
    loss = (
        t["pg_loss_discrete"]
        + t["pg_loss_continuous"]
        - opts.ent_coef * (t["entropy_discrete"] + t["entropy_continuous"])
        + opts.vf_coef * t["value_loss"]
    )
    return loss, t


# ---------------------------------------------------------------------------------------------
# the fused gradient of the plain loss
# ---------------------------------------------------------------------------------------------


def _surrogate_grad(
    logp: torch.Tensor, logp_old: torch.Tensor, adv: torch.Tensor, clip_coef: float
) -> torch.Tensor:
    """``d(-L^CLIP)/d logp = -m r A / n`` for ``[B, A]`` log-probabilities (module docstring)."""
    ratio = (logp - logp_old).exp_()
    unclipped = ratio * adv
    clipped = ratio.clamp_(1.0 - clip_coef, 1.0 + clip_coef).mul_(adv)
    return unclipped.mul_(unclipped <= clipped).mul_(-1.0 / logp.numel())


@torch.no_grad()
def moppo_backward(model: ActorCritic, mb: Batch, opts: LossOptions) -> None:
    """Write the gradient of :func:`moppo_loss` on minibatch ``mb`` into the parameters'
    ``.grad``, in closed form (module docstring), backpropagated by
    :meth:`~marl_aris.algo.networks.MLP.backward`. Needs ``onehot`` in every group with
    discrete decisions (:meth:`~marl_aris.algo.storage.Batch.with_onehot`) and
    :func:`fused_supports` of ``opts``."""
    clip_coef, vf_coef, ent_coef = opts.clip_coef, opts.vf_coef, opts.ent_coef
    adv = mb.adv.unsqueeze(-1)  # [B, 1], the team advantage of every agent
    adv_d = adv if mb.adv_discrete is None else mb.adv_discrete.unsqueeze(-1)
    B = adv.shape[0]
    for name, actor in model.actors.items():
        g = mb.groups[name]
        net, log_std, H, C = actor.net, actor.log_std, actor.num_heads, actor.cont_dim
        n = actor.num_choices
        A = g.obs.shape[1]
        acts = net.activations(g.obs)
        out = acts[-1].view(B, A, -1)  # [B, A, n H + C]
        k = H * n
        grad_out = torch.empty_like(out)
        if H:  # pi_d: softmax over n choices per head
            logits = out[..., :k].unflatten(-1, (H, n))
            if g.prior is not None:  # the environment's prior logits (constant: d/dz unchanged)
                logits = logits + g.prior
            logp_all = logits.log_softmax(-1)
            p = logp_all.exp()  # [B, A, H, n]
            onehot = g.onehot
            logp = (onehot * logp_all).sum((-1, -2))  # [B, A]
            gd = _surrogate_grad(logp, g.logp_discrete_old, adv_d, clip_coef)
            g_logits = (onehot - p).mul_(gd[..., None, None])
            if ent_coef:
                ent_h = (p * logp_all).sum(-1, keepdim=True).neg_()
                g_logits += (ent_coef / (B * A)) * p * (logp_all + ent_h)
            grad_out[..., :k] = g_logits.flatten(-2)
        if C:  # pi_c: diagonal Gaussian of the pre-actions u
            inv_std = torch.exp(-log_std)
            mean = out[..., k:] if g.prior_mean is None else out[..., k:] + g.prior_mean
            z = (g.u - mean).mul_(inv_std)  # [B, A, C]
            z2 = z.square()
            adv_c = adv if g.adv is None else g.adv  # [B, 1] team, or [B, A] the agents' own
            if opts.continuous_ratios == "per_value":  # a ratio per value, summed over the C
                logp = z2.mul(-0.5).sub_(log_std + LOG_SQRT_2PI)  # [B, A, C]
                assert g.logp_values_old is not None, "per_value ratios need the values' old log-densities"
                gc = _surrogate_grad(logp, g.logp_values_old, adv_c.unsqueeze(-1), clip_coef).mul_(C)
            else:
                logp = z2.sum(-1).mul_(-0.5).sub_(log_std.sum() + LOG_SQRT_2PI * C)
                gc = _surrogate_grad(logp, g.logp_cont_old, adv_c, clip_coef).unsqueeze_(-1)
            torch.mul(z.mul_(inv_std), gc, out=grad_out[..., k:])
            torch.sub(z2.sub_(1.0).mul_(gc).sum((0, 1)), ent_coef, out=log_std.grad)
        net.backward(acts, grad_out.view(B * A, -1))
    net = model.critic.net
    acts = net.activations(mb.state)
    grad_v = (acts[-1].squeeze(-1) - mb.ret).mul_(vf_coef / B)
    net.backward(acts, grad_v.unsqueeze(-1))
