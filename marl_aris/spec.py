"""What a learning algorithm sees of a task: agent groups, their actions and bounds.

Nothing here is wireless and it imports only torch, so :mod:`marl_aris.algo` and the flat-action
wrappers depend on this module alone. The task (:mod:`marl_aris.task`) says what the numbers
mean for the aerial-RIS network.

* :class:`GroupSpec` -- one agent type: A agents sharing a policy, an observation of D values,
  H discrete decisions of ``num_choices`` choices each, and C continuous values, the first
  ``num_angles`` of them angles (wrapped into [-pi, pi)), the rest bounded to ``[low, high]``;
  with the priors and own rewards the environment hands the group.
* :class:`GroupAction` -- a group's actions as a policy emits them.
* :data:`BOUNDED_MAPS` / :data:`BOUNDED_INVERSES` -- the maps of unbounded pre-actions onto the
  bounds and their inverses (:meth:`GroupSpec.to_bounds`, :meth:`GroupSpec.pre_action`).
* :func:`flat_bounds`, :func:`split_flat`, :func:`choice_from_continuous` -- a group's action as
  one bounded float vector (the flat action, for libraries with one continuous action per agent).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch


def wrap_angle(x: torch.Tensor) -> torch.Tensor:
    """Any angle (rad) -> [-pi, pi): ``((x + pi) mod 2 pi) - pi``."""
    return torch.remainder(x + math.pi, 2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class GroupSpec:
    """One agent type, as a learning algorithm sees it (nothing wireless).

    Attributes:
        name: the group's name (``joint``, ``uav``, ``power``; any string for other tasks).
        agents: agent names in index order (A = their number).
        obs_dim: D, length of one agent's observation.
        num_heads: H, discrete decisions per agent (0: none).
        num_choices: choices of each discrete decision.
        num_angles: continuous values per agent that are angles, wrapped into [-pi, pi) (first).
        num_bounded: continuous values per agent bounded to ``[low, high]`` (after the angles).
        low, high: bounds of the bounded values.
        bounded_map: how an unbounded pre-action becomes a bounded value
            (:data:`BOUNDED_MAPS`).
        prior_logits: the environment hands the group, with every observation, prior logits
            ``[A, H, num_choices]`` that the policy adds to its own logits of the discrete
            decisions (as an action mask would be added; the network learns a residual on them).
        prior_means: likewise prior means ``[A, C]`` added to the policy's Gaussian means of
            the continuous values (pre-actions).
        own_rewards: the environment hands the group, with every step, a reward per agent
            ``[A]`` (its own credit) besides the team reward: the agents' continuous values are
            credited with it (a one-slot advantage), their discrete decisions keep the team's.
    """

    name: str
    agents: tuple[str, ...]
    obs_dim: int
    num_heads: int
    num_choices: int
    num_angles: int
    num_bounded: int
    low: float = 0.0
    high: float = 1.0
    bounded_map: str = "sigmoid"
    prior_logits: bool = False
    prior_means: bool = False
    own_rewards: bool = False

    @property
    def num_agents(self) -> int:
        return len(self.agents)

    @property
    def cont_dim(self) -> int:
        """C, continuous values per agent (angles, then bounded)."""
        return self.num_angles + self.num_bounded

    @property
    def learns(self) -> bool:
        """Whether the group has anything to decide."""
        return self.num_heads > 0 or self.cont_dim > 0

    def to_bounds(self, u: torch.Tensor) -> torch.Tensor:
        """Unbounded pre-actions ``u [..., C]`` -> values in the bounds ``[..., C]``: the angles
        wrapped into [-pi, pi), the bounded values ``low + (high - low) m(u)`` in the open
        interval (low, high) with the map m of ``bounded_map`` (mapped, not clipped: a clipped
        value would pile probability on the bound)."""
        a = self.num_angles
        theta = wrap_angle(u[..., :a])
        x = self.low + (self.high - self.low) * BOUNDED_MAPS[self.bounded_map](u[..., a:])
        return torch.cat([theta, x], -1)

    def pre_action(self, x: torch.Tensor) -> torch.Tensor:
        """Bounded values ``x [..., num_bounded]`` in the open interval (low, high) -> the
        pre-actions u that :meth:`to_bounds` maps onto them (the inverse of ``bounded_map``;
        for ``fold`` the branch through u in [-2, 2]), e.g. the starting Gaussian mean of a
        policy that should begin at given values."""
        y = (x - self.low) / (self.high - self.low)
        return BOUNDED_INVERSES[self.bounded_map](y)

    def bounds(self, dtype: torch.dtype, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """``[C]`` closed bounds of the continuous values: ``[-pi, pi]`` for the angles,
        ``[low, high]`` for the rest (cached per dtype and device; read-only)."""
        return _bounds(self.num_angles, self.num_bounded, self.low, self.high, dtype, device)


FOLD_MARGIN = 1e-3
"""the ``fold`` map stays this share of the interval inside each bound (open interval)"""


def _fold(u: torch.Tensor) -> torch.Tensor:
    """Triangle wave of period 8 onto [m, 1 - m] (m = :data:`FOLD_MARGIN`): ``1/2 + u/4`` for
    u in [-2, 2], reflected at the bounds beyond. Its slope is +-1/4 everywhere (the sigmoid's at
    0), so a value on a bound is reached at a finite pre-action with full sensitivity, where the
    sigmoid's slope vanishes (``lambda = 0.505`` needs u = -4.6 and has slope 0.005 there).
    Like the phase wrap it does not depend on the network, so the PPO ratios of u are
    unchanged; exploration around a bound reflects off it."""
    t = 1.0 - ((u + 2.0).remainder(8.0) - 4.0).abs() / 4.0
    return FOLD_MARGIN + (1.0 - 2.0 * FOLD_MARGIN) * t


BOUNDED_MAPS: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
    "sigmoid": torch.sigmoid,
    "fold": _fold,
}
"""``agents.lam_param`` -> the map of an unbounded pre-action onto (0, 1): ``sigmoid``, a smooth
bijection (the paper's lambda = 0.5 + 0.5 sigmoid(u)), or ``fold`` (:func:`_fold`)"""


def _unfold(y: torch.Tensor) -> torch.Tensor:
    """The pre-action u in [-2, 2] that :func:`_fold` maps onto y (clamped into its range)."""
    t = ((y - FOLD_MARGIN) / (1.0 - 2.0 * FOLD_MARGIN)).clamp(0.0, 1.0)
    return 4.0 * t - 2.0


BOUNDED_INVERSES: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
    "sigmoid": torch.logit,
    "fold": _unfold,
}
"""the inverse of each map of :data:`BOUNDED_MAPS` (:meth:`GroupSpec.pre_action`)"""

_BOUNDS: dict[tuple, tuple[torch.Tensor, torch.Tensor]] = {}


def _bounds(
    a: int, b: int, low: float, high: float, dtype: torch.dtype, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor]:
    key = (a, b, low, high, dtype, str(device))
    if key not in _BOUNDS:
        with torch.inference_mode(False), torch.no_grad():
            _BOUNDS[key] = (
                torch.tensor([-math.pi] * a + [low] * b, dtype=dtype, device=device),
                torch.tensor([math.pi] * a + [high] * b, dtype=dtype, device=device),
            )
    return _BOUNDS[key]


@dataclass
class GroupAction:
    """Actions of one group, as a policy emits them: ``discrete [N, A, H]`` long and
    ``cont [N, A, C]`` float in the group's bounds (None where the group has none)."""

    discrete: torch.Tensor | None = None
    cont: torch.Tensor | None = None


def uniform_action(
    spec: GroupSpec,
    num_envs: int,
    gen: torch.Generator,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str = "cpu",
) -> GroupAction:
    """A uniformly random action of every agent of ``spec`` in each of ``num_envs`` environments
    (benchmarks and smoke runs): each discrete decision uniform over its choices, each continuous
    value uniform over ``[low, high)`` of :meth:`GroupSpec.bounds`; drawn from ``gen``, which
    must live on ``device``."""
    shape = (num_envs, spec.num_agents)
    move = (
        torch.randint(0, spec.num_choices, (*shape, spec.num_heads), generator=gen, device=device)
        if spec.num_heads
        else None
    )
    u = torch.rand(*shape, spec.cont_dim, generator=gen, dtype=dtype, device=device)
    low, high = spec.bounds(dtype, torch.device(device))
    return GroupAction(move, low + (high - low) * u)


def choice_from_continuous(x: torch.Tensor, num_choices: int) -> torch.Tensor:
    """The continuous encoding of a discrete decision: ``x`` in ``[0, num_choices]`` -> choice
    ``min(floor(x), num_choices - 1)`` (long, same shape), so each choice owns an interval of width
    1 (a Gaussian policy explores the neighbouring choices); NaN or a value outside the interval
    gives -1, which a task's decoder rejects
    (:meth:`marl_aris.task.Task.decode`)."""
    bad = torch.isnan(x) | (x < 0) | (x > num_choices)
    return torch.where(bad, -1, x.floor().clamp(max=num_choices - 1).long())


def flat_bounds(
    spec: GroupSpec, dtype: torch.dtype, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor]:
    """``[H + C]`` closed bounds of one agent's *flat action*, the group's action as one bounded
    float vector (for libraries that take one continuous action per agent): its H discrete
    decisions in ``[0, num_choices]`` (:func:`choice_from_continuous`), then its C continuous
    values in :meth:`GroupSpec.bounds`."""
    low, high = spec.bounds(dtype, device)
    H = spec.num_heads
    return (
        torch.cat([low.new_zeros(H), low]),
        torch.cat([low.new_full((H,), float(spec.num_choices)), high]),
    )


def split_flat(spec: GroupSpec, x: torch.Tensor) -> GroupAction:
    """Flat actions ``[N, A, H + C]`` (:func:`flat_bounds`) -> the group's :class:`GroupAction`."""
    H = spec.num_heads
    discrete = choice_from_continuous(x[..., :H], spec.num_choices) if H else None
    return GroupAction(discrete, x[..., H:] if spec.cont_dim else None)
