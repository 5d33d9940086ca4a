"""The ``los`` baseline: line-of-sight co-phasing and constant lambdas, no CSI (docs/baselines.md).

It sees what a learned policy sees (the known positions of BSs, users and UAVs), never a fading
draw, so it is the reference a learned policy has to beat:

* every UAV hovers at its start (``baseline.los_path: hover``), flies to the edge user assigned
  to it and hovers above it (``edge_users``: greedy legal unit moves, one user per UAV, nearest
  first; :meth:`~marl_aris.sim.BatchedSimulator.edge_targets`,
  :func:`marl_aris.physics.mobility.moves_toward`), or follows a given list of moves;
* every ARIS co-phases the line-of-sight parts of its cascaded paths toward the edge user nearest
  to it (``system.cophase_targets: 1``), or reflects the superposition of its co-phasings toward
  its J nearest edge users (``cophase_targets: J``), computed from the positions after the slot's
  move (:meth:`~marl_aris.sim.BatchedSimulator.los_phases`,
  :func:`marl_aris.physics.ris.los_cophase`);
* every clustered BS transmits with one constant lambda, chosen before evaluation by a search on
  other episodes (:func:`~marl_aris.task.los.search_lambdas`).

The lambda search (its protocol, seeds and on-disk cache) is the task's, :mod:`marl_aris.task.los`,
shared with the learner's priors and lambda initialisation.
"""

from __future__ import annotations

import torch

from marl_aris.policies import Action, Policy
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.task.los import los_moves, los_phase_fn, search_lambdas


class LosPolicy(Policy):
    """Hover, the edge-user path or a given path + line-of-sight co-phasing + constant searched
    lambdas."""

    name = "los"
    overrides = {"agents.phase_mode": "learned", "agents.trajectory": "learned"}

    def __init__(
        self, moves: torch.Tensor | None = None, path: str | None = None, targets: int | None = None
    ):
        """``moves``: ``[T, M]`` or ``[T]`` long moves of a path to follow; None: the path of
        ``baseline.los_path``, which ``path`` (``hover`` or ``edge_users``) sets when given;
        ``targets`` sets ``system.cophase_targets`` (edge users co-phased per ARIS) when given."""
        self.moves = moves
        given = {"baseline.los_path": path, "system.cophase_targets": targets}
        self.overrides = {**LosPolicy.overrides, **{k: v for k, v in given.items() if v is not None}}

    def reset(self, sim: BatchedSimulator, seed: int) -> None:
        self.lam = None
        if sim.cfg.system.access == "noma":
            lam = search_lambdas(sim.cfg, self.moves, sim.device)
            self.lam = lam.expand(sim.num_envs, -1).contiguous()

    def act(self, sim: BatchedSimulator) -> Action:
        return Action(los_moves(sim, self.moves), los_phase_fn(sim), self.lam)
