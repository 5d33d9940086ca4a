"""The agent contract: who acts, with which action parts, in which bounds and encodings.

Written once here, built once from the config (:meth:`AgentContract.from_config`) and handed to
the simulator's adapters (the PettingZoo / Gymnasium envs through :class:`~marl_aris.envs.single.
SingleEnv`, the training :class:`~marl_aris.envs.vector.VectorEnv`), the trained policies and the
algorithm. It imports only torch, so :mod:`marl_aris.algo` depends on nothing of the wireless
system but this file.

Two levels:

* :class:`GroupSpec` -- what a learning algorithm sees of one agent type: A agents sharing a
  policy, an observation of D values, H discrete decisions of ``num_choices`` choices each, and
  C continuous values, the first ``num_angles`` of them angles (wrapped into [-pi, pi)), the
  rest bounded to ``[low, high]``. Nothing in it is wireless; :meth:`GroupSpec.to_bounds` is the
  map from a policy's unbounded samples to the bounded values.
* :class:`AgentContract` -- what those numbers mean here (paper Sec. III-A): the discrete
  decisions are UAV moves (:data:`NUM_MOVES`), the angles RIS phase parameters
  (:data:`PHASE_PARAMS`), the bounded values power splits lambda_i in
  [:data:`LAM_LOW`, :data:`LAM_HIGH`]; which parts a config uses (``trajectory``,
  ``phase_mode`` / ``ris``, ``access``); the agent groups of ``agents.mode``; and the codec from
  group actions to the simulator's one :class:`Action` (:meth:`AgentContract.decode`,
  :meth:`AgentContract.sim_action`).

Agent groups (agents of a group share one policy):

* ``agents.mode: joint`` -- group ``joint``, one agent (the paper's): M moves, M P_phase phase
  parameters, then one lambda per clustered BS (BS order); observation the paper's state.
* ``agents.mode: per_entity`` -- group ``uav`` (``uav_<m>``: one move and P_phase phase
  parameters each) and group ``power`` (``power_<i>`` of every clustered BS i: one lambda each).

Only the *active* parts are in a group's action (no move with ``trajectory: hover``, no phases
with ``phase_mode`` random / closed_form or without RIS, no lambda with ``access: oma``);
:meth:`AgentContract.sim_action` gives inactive parts their defaults (hover, the simulator's phase
rule, the last lambda).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import torch

if TYPE_CHECKING:  # types only: importing them would load the simulator
    from marl_aris.config import Config
    from marl_aris.scenario.layout import Layout
    from marl_aris.sim.simulator import SlotChannels

NUM_MOVES = 5
"""choices of one UAV's move: 0 left, 1 right, 2 down, 3 up, 4 hover (paper Sec. III-A;
:data:`marl_aris.physics.mobility.MOVES` holds their displacements)"""
HOVER = 4
"""move index of hover"""
LAM_LOW, LAM_HIGH = 0.5, 1.0
"""bounds of a power split lambda_i, the edge user's share of BS i's power (paper constraint
(9g), 0.5 < lambda_i < 1; the action spaces accept the closed interval)"""


def wrap_phase(theta: torch.Tensor) -> torch.Tensor:
    """Any phase (rad) -> [-pi, pi): ``((theta + pi) mod 2 pi) - pi``. The reflection
    exp(j theta) is 2 pi-periodic (paper eq. 3), so this changes nothing physically."""
    return torch.remainder(theta + math.pi, 2.0 * math.pi) - math.pi


class LosResidual(NamedTuple):
    """Phases as residuals on line-of-sight co-phasing (``agents.phase_param: los_residual``): the
    simulator applies ``wrap(theta_LOS + residual)``, theta_LOS co-phasing the LOS paths of the
    ARIS positions after the slot's move, from the positions only (no CSI;
    :meth:`~marl_aris.sim.BatchedSimulator.los_phases`). Residual 0 is the ``los`` baseline's
    phases."""

    residual: torch.Tensor
    """``[N, M, K]`` radians"""


PhaseArg = torch.Tensor | LosResidual | Callable[["SlotChannels"], torch.Tensor] | None
"""phases as :meth:`~marl_aris.sim.BatchedSimulator.step` takes them (:class:`Action`)"""
LamArg = torch.Tensor | Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""lambdas as :meth:`~marl_aris.sim.BatchedSimulator.step` takes them (:class:`Action`)"""


# ---------------------------------------------------------------------------------------------
# phase parametrisations (agents.phase_param)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PhaseParam:
    """How an ARIS's phase action of P values becomes its K phases.

    Attributes:
        size: K -> P, the number of phase parameters per ARIS.
        to_phases: ``(p [N, M, P], K) -> theta [N, M, K]`` radians, or a function of the
            slot's :class:`~marl_aris.sim.SlotChannels` returning them (the simulator calls it
            after the move, as for the CSI-aware baselines: a parametrisation that needs the
            slot's geometry, e.g. line-of-sight co-phasing from ``channels.uav_xy`` plus a
            learned residual ``p``, is one such function).
    """

    size: Callable[[int], int]
    to_phases: Callable[[torch.Tensor, int], PhaseArg]


def _elementwise(p: torch.Tensor, K: int) -> torch.Tensor:
    """The paper's K free phases: the action is the phases."""
    return p


def _linear(p: torch.Tensor, K: int) -> torch.Tensor:
    """Offset and per-element increment: ``theta_k = wrap(offset + k * increment)``, k = 0..K-1
    (the linear phase front with which a ULA co-phases line-of-sight paths)."""
    k = torch.arange(K, dtype=p.dtype, device=p.device)
    return wrap_phase(p[..., :1] + p[..., 1:] * k)


PHASE_PARAMS: dict[str, PhaseParam] = {
    "elementwise": PhaseParam(lambda K: K, _elementwise),
    "linear": PhaseParam(lambda K: 2, _linear),
    "los_residual": PhaseParam(lambda K: K, lambda p, K: LosResidual(p)),
}
"""``agents.phase_param`` -> its :class:`PhaseParam` (a new parametrisation is one entry here
and one value of the config's ``Literal``)"""


# ---------------------------------------------------------------------------------------------
# what the algorithm sees
# ---------------------------------------------------------------------------------------------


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
        interval (low, high) with the map m of ``bounded_map`` (mapped, not
        clipped)."""
        a = self.num_angles
        theta = wrap_phase(u[..., :a])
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


def _bounds(a: int, b: int, low: float, high: float, dtype: torch.dtype,
            device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    key = (a, b, low, high, dtype, str(device))
    if key not in _BOUNDS:
        with torch.inference_mode(False), torch.no_grad():
            _BOUNDS[key] = (torch.tensor([-math.pi] * a + [low] * b, dtype=dtype, device=device),
                            torch.tensor([math.pi] * a + [high] * b, dtype=dtype, device=device))
    return _BOUNDS[key]


@dataclass
class GroupAction:
    """Actions of one group, as a policy emits them: ``discrete [N, A, H]`` long and
    ``cont [N, A, C]`` float in the group's bounds (None where the group has none)."""

    discrete: torch.Tensor | None = None
    cont: torch.Tensor | None = None


def choice_from_continuous(x: torch.Tensor, num_choices: int) -> torch.Tensor:
    """The continuous encoding of a discrete decision: ``x`` in ``[0, num_choices]`` -> choice
    ``min(floor(x), num_choices - 1)`` (long, same shape), so each choice owns an interval of width
    1 (a Gaussian policy explores the neighbouring choices); NaN or a value outside the interval
    gives -1, which :meth:`AgentContract.decode` rejects."""
    bad = torch.isnan(x) | (x < 0) | (x > num_choices)
    return torch.where(bad, -1, x.floor().clamp(max=num_choices - 1).long())


def flat_bounds(spec: GroupSpec, dtype: torch.dtype,
                device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """``[H + C]`` closed bounds of one agent's *flat action*, the group's action as one bounded
    float vector (for libraries that take one continuous action per agent): its H discrete
    decisions in ``[0, num_choices]`` (:func:`choice_from_continuous`), then its C continuous
    values in :meth:`GroupSpec.bounds`."""
    low, high = spec.bounds(dtype, device)
    H = spec.num_heads
    return (torch.cat([low.new_zeros(H), low]),
            torch.cat([low.new_full((H,), float(spec.num_choices)), high]))


def split_flat(spec: GroupSpec, x: torch.Tensor) -> GroupAction:
    """Flat actions ``[N, A, H + C]`` (:func:`flat_bounds`) -> the group's :class:`GroupAction`."""
    H = spec.num_heads
    discrete = choice_from_continuous(x[..., :H], spec.num_choices) if H else None
    return GroupAction(discrete, x[..., H:] if spec.cont_dim else None)


# ---------------------------------------------------------------------------------------------
# what the simulator takes
# ---------------------------------------------------------------------------------------------



class Action(NamedTuple):
    """One slot's decisions for N environments, the one action type of the simulator
    (:meth:`~marl_aris.sim.BatchedSimulator.step` takes ``*action``).

    Attributes:
        move: ``[N, M]`` long, move index per UAV (0 left, 1 right, 2 down, 3 up, 4 hover).
        theta: ``[N, M, K]`` phases in radians, residuals on line-of-sight co-phasing
            (:class:`LosResidual`), a function of the slot's channels (CSI-aware policies), or
            None (the simulator's phase rule).
        lam: ``[N, I]`` lambdas in BS order (entries of unclustered BSs are ignored), a function
            ``(gain, gain_int) -> [N, I]``, or None (the last lambdas).
    """

    move: torch.Tensor
    theta: PhaseArg
    lam: LamArg | None


# ---------------------------------------------------------------------------------------------
# the contract of a config
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AgentContract:
    """The agents of one config and the codec of their actions (module docstring).

    Attributes:
        mode: ``agents.mode``.
        num_uavs, num_cells, ris_elements: M, I, K.
        clustered_bs: BS index of every power agent (the clustered BSs, ascending).
        moves, phases, lams: whether the config uses the moves (``trajectory: learned``), the
            phases (``phase_mode: learned`` with a RIS), the lambdas (``access: noma``).
        phase_mode: who sets the phases (``agents.phase_mode``): ``learned`` (the action),
            ``random`` (uniform each slot) or ``closed_form`` (CSI co-phasing), the simulator's
            rule for the last two.
        phase_param: ``agents.phase_param`` (a key of :data:`PHASE_PARAMS`).
        groups: group name -> :class:`GroupSpec`, every group of the mode (``learns`` may be
            false).
    """

    mode: str
    num_uavs: int
    num_cells: int
    ris_elements: int
    clustered_bs: tuple[int, ...]
    moves: bool
    phases: bool
    lams: bool
    phase_mode: str
    phase_param: str
    groups: dict[str, GroupSpec] = field(hash=False)

    @classmethod
    def from_config(cls, cfg: Config, layout: Layout) -> AgentContract:
        """The contract of ``cfg`` on ``layout`` (the simulator's)."""
        from marl_aris.sim.observations import LocalSizes, joint_state_dim  # observation sizes

        a, M, K = cfg.agents, layout.num_uavs, cfg.scenario.ris_elements
        moves = a.trajectory == "learned"
        phases = a.phase_mode == "learned" and cfg.system.ris
        lams = cfg.system.access == "noma"
        clustered = tuple(int(i) for i in layout.clustered_bs)
        P = len(clustered)
        per_ris = PHASE_PARAMS[a.phase_param].size(K) if phases else 0
        lam = dict(low=LAM_LOW, high=LAM_HIGH, bounded_map=a.lam_param)
        prior = dict(prior_logits=moves and (a.move_prior != "none" or a.mask_illegal_moves),
                     prior_means=lams and a.lam_prior != "none")  # agents.lam_prior
        if a.mode == "joint":
            dim = joint_state_dim(M, layout.num_obstacles, layout.num_cells, layout.num_users,
                                  cfg.scenario.user_mobility != "none")
            groups = {"joint": GroupSpec("joint", ("joint",), dim, M if moves else 0, NUM_MOVES,
                                         M * per_ris, P if lams else 0, **lam, **prior)}
        else:
            sizes, ids = LocalSizes.from_config(a), a.agent_id_features
            groups = {
                "uav": GroupSpec("uav", tuple(f"uav_{m}" for m in range(M)),
                                 sizes.uav_dim + (M if ids else 0), 1 if moves else 0, NUM_MOVES,
                                 per_ris, 0, **lam, prior_logits=prior["prior_logits"]),
                "power": GroupSpec("power", tuple(f"power_{i}" for i in clustered),
                                   sizes.power_dim + (P if ids else 0), 0, NUM_MOVES, 0,
                                   1 if lams else 0, **lam,
                                   prior_means=prior["prior_means"],
                                   own_rewards=lams and a.power_credit == "served"),
            }
        return cls(a.mode, M, layout.num_cells, K, clustered, moves, phases, lams, a.phase_mode,
                   a.phase_param, groups)

    @property
    def learning_groups(self) -> dict[str, GroupSpec]:
        """The groups that have something to decide."""
        return {name: g for name, g in self.groups.items() if g.learns}

    @property
    def uav_agents(self) -> list[str]:
        return [f"uav_{m}" for m in range(self.num_uavs)]

    @property
    def power_agents(self) -> list[str]:
        return [f"power_{i}" for i in self.clustered_bs]

    # -- codec ---------------------------------------------------------------------------------

    def theta(self, p: torch.Tensor) -> PhaseArg:
        """Phase parameters ``[N, M, P_phase]`` -> the K phases ``[N, M, K]`` (``phase_param``)."""
        return PHASE_PARAMS[self.phase_param].to_phases(p, self.ris_elements)

    def sim_action(self, move: torch.Tensor | None, theta: PhaseArg,
                   lam: torch.Tensor | None, num_envs: int, device: torch.device) -> Action:
        """Checked parts -> the simulator's :class:`Action`, the inactive parts at their defaults.

        Args:
            move: ``[N, M]`` long, or None (hover).
            theta: ``[N, M, K]`` phases (or a function of the slot's channels), or None (the
                simulator's phase rule).
            lam: ``[N, P]`` lambdas of the clustered BSs (power agents' order), or None (the
                last lambdas); scattered into BS order ``[N, I]`` here (passed on as it is when
                every BS is clustered: the simulator never writes into it).
            num_envs, device: N and the device of the hover moves made here.

        Parts the config does not use are dropped: a move becomes hover without
        ``trajectory: learned``, the phases None without learned phases, the lambdas None
        without NOMA.
        """
        if move is None or not self.moves:
            move = torch.full((num_envs, self.num_uavs), HOVER, dtype=torch.long, device=device)
        theta = theta if self.phases else None
        lam_bs = None
        if lam is not None and self.lams:
            if self.clustered_bs == tuple(range(self.num_cells)):  # every BS clustered (paper)
                lam_bs = lam
            else:
                lam_bs = lam.new_zeros(lam.shape[0], self.num_cells)
                lam_bs[:, list(self.clustered_bs)] = lam
        return Action(move, theta, lam_bs)

    def decode(self, actions: dict[str, GroupAction], num_envs: int,
               device: torch.device) -> Action:
        """Group actions (in the groups' bounds) -> the simulator's :class:`Action`.

        Raises:
            ValueError: a learning group without its action, a move outside 0..4, or a
                continuous value outside the group's bounds (NaN included), naming the group
                (one host sync per slot for all the checks).
        """
        N, M = num_envs, self.num_uavs
        move = theta = lam = None
        checks: list[tuple[torch.Tensor, str]] = []
        for name, spec in self.groups.items():
            act = actions.get(name, GroupAction())
            if spec.num_heads:
                mv = _require(act.discrete, name, "discrete")
                checks.append((((mv >= 0) & (mv < NUM_MOVES)).all(),
                               f"agent group {name!r}: a move outside 0..{NUM_MOVES - 1}"))
                move = mv.reshape(N, M) if name == "joint" else mv[..., 0]
            if spec.cont_dim:
                c = _require(act.cont, name, "cont")
                low, high = spec.bounds(c.dtype, c.device)
                checks.append((((c >= low) & (c <= high)).all(),  # NaN fails
                               f"agent group {name!r}: a continuous action outside its bounds "
                               f"(phases in [-pi, pi], lambdas in [{LAM_LOW:g}, {LAM_HIGH:g}]) or NaN"))
                if spec.num_angles:
                    theta = self.theta(c[..., : spec.num_angles].reshape(N, M, -1))
                if spec.num_bounded:
                    lam = c[..., spec.num_angles:].reshape(N, -1)  # [N, P]
        if checks and not bool(torch.stack([ok for ok, _ in checks]).all()):
            raise ValueError(next(message for ok, message in checks if not bool(ok)))
        return self.sim_action(move, theta, lam, N, device)


def _require(x: torch.Tensor | None, group: str, part: str) -> torch.Tensor:
    if x is None:
        raise ValueError(f"agent group {group!r} must provide its {part!r} action")
    return x
