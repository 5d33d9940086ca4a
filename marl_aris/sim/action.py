"""The simulator's one action type: what :meth:`~marl_aris.sim.BatchedSimulator.step` takes.

An :class:`Action` holds one slot's decisions for N environments in the engine's vocabulary
(move indices of :mod:`marl_aris.physics.mobility`, phases in radians, lambdas in BS order).
Who decides them, and how an agent's numbers become them, is the task's business
(:mod:`marl_aris.task`); baselines build them directly.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import torch

if TYPE_CHECKING:  # types only
    from marl_aris.sim.channels import SlotChannels


class LosResidual(NamedTuple):
    """Phases as residuals on line-of-sight co-phasing (``agents.phase_param: los_residual``): the
    simulator applies ``wrap(theta_LOS + residual)``, theta_LOS co-phasing the LOS paths of the
    ARIS positions after the slot's move, from the positions only (no CSI;
    :meth:`~marl_aris.sim.BatchedSimulator.los_phases`). Residual 0 is the ``los`` baseline's
    phases."""

    residual: torch.Tensor
    """``[N, M, K]`` radians"""


PhaseArg = torch.Tensor | LosResidual | Callable[["SlotChannels"], torch.Tensor] | None
"""phases as :class:`Action` holds them"""
LamArg = torch.Tensor | Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""lambdas as :class:`Action` holds them"""


class Action(NamedTuple):
    """One slot's decisions for N environments, the one action type of the simulator
    (:meth:`~marl_aris.sim.BatchedSimulator.step` takes it).

    Attributes:
        move: ``[N, M]`` long, move index per UAV (0 left, 1 right, 2 down, 3 up, 4 hover;
            :data:`~marl_aris.physics.mobility.MOVES`).
        theta: ``[N, M, K]`` phases in radians, residuals on line-of-sight co-phasing
            (:class:`LosResidual`), a function of the slot's channels (CSI-aware policies), or
            None (the simulator's phase rule).
        lam: ``[N, I]`` lambdas in BS order (entries of unclustered BSs are ignored), a function
            ``(gain, gain_int) -> [N, I]``, or None (the last lambdas).
    """

    move: torch.Tensor
    theta: PhaseArg = None
    lam: LamArg | None = None
