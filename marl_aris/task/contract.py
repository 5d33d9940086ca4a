"""The agent contract: who acts, with which action parts, in which bounds and encodings.

Built once per task from the config (:meth:`AgentContract.from_config`, held by
:class:`~marl_aris.task.Task`). What a learning algorithm sees of it are the
:class:`~marl_aris.spec.GroupSpec` s of :attr:`AgentContract.groups`; what those numbers mean
here (paper Sec. III-A) is this module: the discrete decisions are UAV moves
(:data:`~marl_aris.physics.mobility.NUM_MOVES`), the angles RIS phase parameters
(:data:`PHASE_PARAMS`), the bounded values power splits lambda_i in
[:data:`~marl_aris.physics.power.LAM_LOW`, :data:`~marl_aris.physics.power.LAM_HIGH`]; which
parts a config uses (``trajectory``, ``phase_mode`` / ``ris``, ``access``); the agent groups of
``agents.mode``; and the codec from group actions to the simulator's one
:class:`~marl_aris.sim.action.Action` (:meth:`AgentContract.decode`,
:meth:`AgentContract.sim_action`).

Agent groups (agents of a group share one policy):

* ``agents.mode: joint`` -- group ``joint``, one agent (the paper's): M moves, M P_phase phase
  parameters, then one lambda per clustered BS (BS order); observation the paper's state (with
  the city views of :mod:`marl_aris.task.buildings` when the config turns them on).
* ``agents.mode: per_entity`` -- group ``uav`` (``uav_<m>``: one move and P_phase phase
  parameters each) and group ``power`` (``power_<i>`` of every clustered BS i: one lambda each).

Only the *active* parts are in a group's action (no move with ``trajectory: hover``, no phases
with ``phase_mode`` random / closed_form or without RIS, no lambda with ``access: oma``);
:meth:`AgentContract.sim_action` gives inactive parts their defaults (hover, the simulator's phase
rule, the last lambda).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import TYPE_CHECKING

import torch

from marl_aris.physics.mobility import HOVER, NUM_MOVES
from marl_aris.physics.power import LAM_HIGH, LAM_LOW
from marl_aris.physics.ris import wrap_phase
from marl_aris.sim.action import Action, LosResidual, PhaseArg
from marl_aris.sim.observations import LocalSizes, joint_state_dim
from marl_aris.spec import GroupAction, GroupSpec
from marl_aris.task.buildings import city_dims

if TYPE_CHECKING:  # types only
    from marl_aris.config import Config
    from marl_aris.scenario.layout import Layout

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
        a, M, K = cfg.agents, layout.num_uavs, cfg.scenario.ris_elements
        moves = a.trajectory == "learned"
        phases = a.phase_mode == "learned" and cfg.system.ris
        lams = cfg.system.access == "noma"
        clustered = tuple(int(i) for i in layout.clustered_bs)
        P = len(clustered)
        per_ris = PHASE_PARAMS[a.phase_param].size(K) if phases else 0
        logits = moves and (a.move_prior != "none" or a.mask_illegal_moves)  # prior logits
        means = lams and a.lam_prior != "none"  # prior means (agents.lam_prior)
        bounded = partial(GroupSpec, low=LAM_LOW, high=LAM_HIGH, bounded_map=a.lam_param)
        if a.mode == "joint":
            dim = (
                joint_state_dim(
                    M,
                    layout.num_obstacles,
                    layout.num_cells,
                    layout.num_users,
                    cfg.scenario.user_mobility != "none",
                )
                + city_dims(cfg, M)[1]
            )
            groups = {
                "joint": bounded(
                    "joint",
                    ("joint",),
                    dim,
                    M if moves else 0,
                    NUM_MOVES,
                    M * per_ris,
                    P if lams else 0,
                    prior_logits=logits,
                    prior_means=means,
                )
            }
        else:
            sizes, ids = LocalSizes.from_config(a), a.agent_id_features
            groups = {
                "uav": bounded(
                    "uav",
                    tuple(f"uav_{m}" for m in range(M)),
                    sizes.uav_dim + city_dims(cfg, M)[0] + (M if ids else 0),
                    1 if moves else 0,
                    NUM_MOVES,
                    per_ris,
                    0,
                    prior_logits=logits,
                ),
                "power": bounded(
                    "power",
                    tuple(f"power_{i}" for i in clustered),
                    sizes.power_dim + (P if ids else 0),
                    0,
                    NUM_MOVES,
                    0,
                    1 if lams else 0,
                    prior_means=means,
                    own_rewards=lams and a.power_credit == "served",
                ),
            }
        return cls(
            a.mode,
            M,
            layout.num_cells,
            K,
            clustered,
            moves,
            phases,
            lams,
            a.phase_mode,
            a.phase_param,
            groups,
        )

    @property
    def learning_groups(self) -> dict[str, GroupSpec]:
        """The groups that have something to decide."""
        return {name: g for name, g in self.groups.items() if g.learns}

    @property
    def phase_size(self) -> int:
        """P_phase, phase parameters per ARIS of ``phase_param`` (K for ``elementwise`` and
        ``los_residual``, 2 for ``linear``), whether or not the phases are learned."""
        return PHASE_PARAMS[self.phase_param].size(self.ris_elements)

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

    def sim_action(
        self,
        move: torch.Tensor | None,
        theta: PhaseArg,
        lam: torch.Tensor | None,
        num_envs: int,
        device: torch.device,
    ) -> Action:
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

    def decode(self, actions: dict[str, GroupAction], num_envs: int, device: torch.device) -> Action:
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
                checks.append(
                    (
                        ((mv >= 0) & (mv < NUM_MOVES)).all(),
                        f"agent group {name!r}: a move outside 0..{NUM_MOVES - 1}",
                    )
                )
                move = mv.reshape(N, M) if name == "joint" else mv[..., 0]
            if spec.cont_dim:
                c = _require(act.cont, name, "cont")
                low, high = spec.bounds(c.dtype, c.device)
                checks.append(
                    (
                        ((c >= low) & (c <= high)).all(),  # NaN fails
                        f"agent group {name!r}: a continuous action outside its bounds "
                        f"(phases in [-pi, pi], lambdas in [{LAM_LOW:g}, {LAM_HIGH:g}]) or NaN",
                    )
                )
                if spec.num_angles:
                    theta = self.theta(c[..., : spec.num_angles].reshape(N, M, -1))
                if spec.num_bounded:
                    lam = c[..., spec.num_angles :].reshape(N, -1)  # [N, P]
        if checks and not bool(torch.stack([ok for ok, _ in checks]).all()):
            raise ValueError(next(message for ok, message in checks if not bool(ok)))
        return self.sim_action(move, theta, lam, N, device)


def _require(x: torch.Tensor | None, group: str, part: str) -> torch.Tensor:
    if x is None:
        raise ValueError(f"agent group {group!r} must provide its {part!r} action")
    return x
