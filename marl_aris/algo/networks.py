"""MO-PPO networks (paper Sec. III-B): per agent type a hybrid actor, and one critic.

* :class:`HybridActor` -- a shared trunk (two hidden layers of ``hidden`` tanh units) feeding the
  discrete actor (n logits per decision: the 5 moves) and the continuous actor (Gaussian means of
  the angles and bounded values -- phases and lambdas --, with state-independent log-stds). The
  two output layers are stored as one ``Linear(hidden, n H + C)`` whose rows split into the two
  heads: the same two independent
  linear maps, one matrix multiply. The complexity of Sec. III-C is then
  ``O(n^2 (Q_s + Q_d + Q_c))`` with Q_s = 2 shared and Q_d = Q_c = 1 head layers.
* :class:`Critic` -- V(s) on the global state (in joint mode the paper's state; in multi-agent
  mode ``state()``, the centralised critic of CTDE / MAPPO), two hidden tanh layers, one output.
  It predicts the *normalised* value when value normalisation is on.
* :class:`ActorCritic` -- one actor per agent group that has something to decide (parameter
  sharing among the agents of a group) and the critic.

Both are :class:`MLP` s, whose backward pass is written out (:meth:`MLP.backward`): the update
runs about 30k minibatch steps (paper Table I) on networks of some 20k weights, where autograd's
bookkeeping costs more than the arithmetic. ``tests/algo/test_algo.py`` checks it against autograd.

Initialisation as CleanRL ``ppo_continuous_action.py``: orthogonal weights with gain sqrt(2) in
hidden layers, 0.01 for the policy outputs, 1 for the value output, zero biases.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import cast

import torch
from torch import nn

from marl_aris.spec import GroupSpec

HIDDEN_GAIN = math.sqrt(2.0)
"""orthogonal-init gain of hidden layers (CleanRL)"""
POLICY_GAIN = 0.01
"""orthogonal-init gain of the policy output layer: near-uniform moves, means near 0 (CleanRL)"""
VALUE_GAIN = 1.0
"""orthogonal-init gain of the value output layer (CleanRL)"""
NORM_EPS = 1e-6
"""added to the gradient norm before dividing by it (as ``torch.nn.utils.clip_grad_norm_``)"""


def layer_init(layer: nn.Linear, gain: float) -> nn.Linear:
    """Orthogonal weights with ``gain``, zero bias."""
    nn.init.orthogonal_(layer.weight, gain)
    nn.init.zeros_(layer.bias)
    return layer


class MLP(nn.Module):
    """``in_dim -> hidden -> hidden -> out_dim``, tanh after each hidden layer, linear output.

    Args:
        in_dim, hidden, out_dim: layer widths.
        out_gain: orthogonal-init gain of the output layer.
    """

    def __init__(self, in_dim: int, hidden: int, out_dim: int, out_gain: float):
        super().__init__()
        linears = [
            layer_init(nn.Linear(in_dim, hidden), HIDDEN_GAIN),
            layer_init(nn.Linear(hidden, hidden), HIDDEN_GAIN),
            layer_init(nn.Linear(hidden, out_dim), out_gain),
        ]
        self.layers = nn.ModuleList(linears)
        # (W, b) of each layer, read without nn.Module's attribute lookup in the update loop
        self.weights: tuple[tuple[torch.Tensor, torch.Tensor], ...] = tuple(
            (layer.weight, layer.bias) for layer in linears
        )

    def activations(self, x: torch.Tensor) -> list[torch.Tensor]:
        """``[x, h_1, h_2, y]`` for x ``[..., in_dim]``, each flattened to ``[M, width]``."""
        acts = [x.reshape(-1, x.shape[-1])]
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(self.weights):
            y = torch.addmm(b, acts[-1], w.t())  # y = h W^T + b
            acts.append(torch.tanh(y) if i < last else y)
        return acts

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``[..., in_dim] -> [..., out_dim]``."""
        return self.activations(x)[-1].view(*x.shape[:-1], -1)

    def backward(self, acts: list[torch.Tensor], grad_y: torch.Tensor) -> None:
        """Write ``dL/dW`` and ``dL/db`` of every layer into its ``.grad`` (which must exist),
        given the activations of :meth:`activations` and ``grad_y = dL/dy`` ``[M, out_dim]``::

            dL/dW_l = g_l^T h_{l-1},   dL/db_l = sum_rows g_l,
            g_{l-1} = (g_l W_l) * (1 - h_{l-1}^2)      (tanh' = 1 - tanh^2)
        """
        g = grad_y
        for i in reversed(range(len(self.weights))):
            w, b = self.weights[i]
            torch.mm(g.t(), acts[i], out=w.grad)
            torch.sum(g, 0, out=b.grad)
            if i > 0:
                h = acts[i]
                g = (g @ w).mul_(1.0 - h * h)


class HybridActor(nn.Module):
    """pi_theta_d and pi_theta_c of one agent type.

    Args:
        spec: the group (D = ``obs_dim``, H = ``num_heads`` decisions of n = ``num_choices``
            choices, C = ``cont_dim`` continuous pre-actions; H = 0 or C = 0: no such actor).
        hidden: neurons per hidden layer.
        log_std_init: initial log sigma of every Gaussian dimension.
        log_std_init_angles: initial log sigma of the angle dimensions (the first
            ``spec.num_angles``) when given, else ``log_std_init``.
    """

    def __init__(
        self, spec: GroupSpec, hidden: int, log_std_init: float, log_std_init_angles: float | None = None
    ):
        super().__init__()
        self.spec: GroupSpec = spec
        self.num_heads: int = spec.num_heads
        self.num_choices: int = spec.num_choices
        self.cont_dim: int = spec.cont_dim
        self.net = MLP(spec.obs_dim, hidden, self.num_heads * self.num_choices + self.cont_dim, POLICY_GAIN)
        init = torch.full((self.cont_dim,), float(log_std_init))
        if log_std_init_angles is not None:
            init[: spec.num_angles] = float(log_std_init_angles)
        self.log_std: nn.Parameter = nn.Parameter(init)

    @torch.no_grad()
    def init_mean(self, mean: torch.Tensor) -> None:
        """Start the Gaussian means at ``mean`` ``[C]`` (pre-actions): the bias of the mean
        rows of the output layer, whose weights (gain 0.01) add only a small state-dependent
        part at the start. All agents of the group share it (parameter sharing)."""
        self.net.weights[-1][1][self.num_heads * self.num_choices :] = mean

    def split(self, out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The head's output ``[..., n H + C]`` -> logits ``[..., H, n]`` and means ``[..., C]``."""
        k = self.num_heads * self.num_choices
        return out[..., :k].unflatten(-1, (self.num_heads, self.num_choices)), out[..., k:]

    def forward(
        self, obs: torch.Tensor, prior: torch.Tensor | None = None, prior_mean: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """obs ``[..., D]`` -> logits ``[..., H, n]`` and means ``[..., C]``; the environment's
        prior logits ``[..., H, n]`` (``spec.prior_logits``) and prior means ``[..., C]``
        (``spec.prior_means``), where given, are added to the network's (it learns residuals
        on them)."""
        logits, mean = self.split(self.net(obs))
        return (
            logits if prior is None else logits + prior,
            mean if prior_mean is None else mean + prior_mean,
        )


class Critic(nn.Module):
    """V(s): state ``[..., S]`` -> ``[...]``."""

    def __init__(self, state_dim: int, hidden: int):
        super().__init__()
        self.net = MLP(state_dim, hidden, 1, VALUE_GAIN)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        return self.net(state).squeeze(-1)


class ActorCritic(nn.Module):
    """The actors of the learning groups and the centralised critic.

    Args:
        groups: name -> :class:`~marl_aris.spec.GroupSpec` of the groups that learn
            (``spec.learns``).
        state_dim: S, length of the critic's input.
        hidden: neurons per hidden layer.
        log_std_init: initial log sigma of the Gaussians.
        log_std_init_angles: that of the angle dimensions, if different (None: the same).
    """

    def __init__(
        self,
        groups: dict[str, GroupSpec],
        state_dim: int,
        hidden: int,
        log_std_init: float,
        log_std_init_angles: float | None = None,
    ):
        super().__init__()
        # a ModuleDict (registers the actors' parameters), read as the mapping it is
        self.actors = cast(
            Mapping[str, HybridActor],
            nn.ModuleDict(
                {
                    name: HybridActor(g, hidden, log_std_init, log_std_init_angles)
                    for name, g in groups.items()
                }
            ),
        )
        self.critic = Critic(state_dim, hidden)


def flatten_parameters(module: nn.Module) -> nn.Parameter:
    """Make every parameter of ``module`` a view into one flat Parameter, and every ``.grad`` a
    view into its flat ``.grad``.

    The cost of an optimiser step on a small network is the per-tensor overhead, not the
    arithmetic: Adam, gradient clipping and zeroing on one flat tensor are one kernel each
    instead of one per parameter tensor. Gradients are written (:meth:`MLP.backward`) or
    accumulated (autograd) into the ``.grad`` views in place, so zero them with
    ``flat.grad.zero_()``, never with ``set_to_none``. Call after moving the module to its
    device.
    """
    params = list(module.parameters())
    flat = nn.Parameter(torch.cat([p.detach().reshape(-1) for p in params]))
    flat.grad = torch.zeros_like(flat)
    offset = 0
    for p in params:
        n = p.numel()
        p.data = flat.data[offset : offset + n].view_as(p)
        p.grad = flat.grad[offset : offset + n].view_as(p)
        offset += n
    return flat


def clip_grad_norm_(grad: torch.Tensor, max_norm: float) -> torch.Tensor:
    """Scale the flat gradient in place to global L2 norm at most ``max_norm`` (as
    ``torch.nn.utils.clip_grad_norm_``, on the one tensor of :func:`flatten_parameters`);
    returns the norm before clipping."""
    norm = torch.linalg.vector_norm(grad)
    grad.mul_((max_norm / (norm + NORM_EPS)).clamp_(max=1.0))
    return norm
