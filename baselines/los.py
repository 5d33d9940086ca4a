"""The ``los`` baseline: line-of-sight co-phasing and constant lambdas, no CSI (docs/baselines.md).

It sees what a learned policy sees (the known positions of BSs, users and UAVs), never a fading
draw, so it is the reference a learned policy has to beat:

* every UAV hovers at its start (``baseline.los_path: hover``), flies to the edge user assigned
  to it and hovers above it (``edge_users``: greedy legal unit moves, one user per UAV, nearest
  first; :meth:`~marl_aris.sim.BatchedSimulator.edge_targets`,
  :func:`marl_aris.physics.mobility.moves_toward`), or follows a given list of moves;
* every ARIS co-phases the line-of-sight parts of its cascaded paths toward the edge user nearest
  to it (``baseline.los_targets: 1``), or reflects the superposition of its co-phasings toward
  its J nearest edge users (``los_targets: J``), computed from the positions after the slot's
  move (:meth:`~marl_aris.sim.BatchedSimulator.los_phases`,
  :func:`marl_aris.physics.ris.los_cophase`);
* every clustered BS transmits with one constant lambda, chosen before evaluation by a search on
  other episodes (:func:`search_lambdas`).

Protocol of the lambda search: ``baseline.los_search_episodes`` whole episodes of the policy's own
trajectory and LOS phases are simulated on a stream seeded from ``baseline.los_search_seed``
through its own spawn key (:func:`search_seed`), so they are never the episodes of an evaluation
(``run_episodes`` seeds its simulators from the evaluation seed without that key, whatever the
two integers); the lambdas on the ``baseline.lam_grid_step`` grid that maximise the mean
per-slot reward share of every cluster over those slots are kept
(:meth:`~marl_aris.physics.power.LambdaSearch.best_constant`). The lambdas do not change the
channels, so the search needs no second pass. It runs again at every ``reset`` (a fraction of a
second at the paper size); nothing is cached.
"""

from __future__ import annotations

import torch

from marl_aris.config import Config, load_config
from marl_aris.policies import Action, Policy
from marl_aris.seeding import SEARCH_STREAM, stream_seed
from marl_aris.sim.simulator import BatchedSimulator


def search_seed(los_search_seed: int) -> int:
    """The noise seed of the lambda search's simulator, from ``baseline.los_search_seed``."""
    return stream_seed(los_search_seed, SEARCH_STREAM)


def _moves(sim: BatchedSimulator, moves: torch.Tensor | None) -> torch.Tensor:
    """``[N, M]`` long: the slot's moves, those of ``baseline.los_path`` without a given path."""
    if moves is None:
        if sim.cfg.baseline.los_path == "edge_users":
            return sim.moves_toward(sim.edge_targets())
        return sim.hover()
    return moves[int(sim.t[0])].to(sim.device).expand(sim.num_envs, sim.M).contiguous()


def _los(sim: BatchedSimulator):
    """The phase function of a slot: LOS co-phasing at the slot's (post-move) positions."""
    return lambda channels: sim.los_phases(channels.uav_xy, channels.link_geometry,
                                           sim.cfg.baseline.los_targets)


def search_lambdas(cfg: Config, moves: torch.Tensor | None = None,
                   device: torch.device | str = "cpu") -> torch.Tensor:
    """The constant lambdas ``[I]`` of the ``los`` policy (see the module docstring).

    Args:
        cfg: the evaluation config (with the policy's overrides).
        moves: ``[T, M]`` or ``[T]`` long moves of the path to follow; None: the path of
            ``baseline.los_path``.
        device: torch device of the search.
    """
    b = cfg.baseline
    # the search scores lambdas on the reward, which is computed on the true channels: the CSI
    # quality of CSI-aware methods (channel.csi_nmse_db) plays no part
    cfg = load_config(cfg, {"channel.csi_nmse_db": None})
    sim = BatchedSimulator(cfg, b.los_search_episodes, device, seed=search_seed(b.los_search_seed),
                           prefetch=False)
    gains: list[torch.Tensor] = []
    gains_int: list[torch.Tensor] = []

    def capture(gain: torch.Tensor, gain_int: torch.Tensor) -> torch.Tensor:
        gains.append(gain)
        gains_int.append(gain_int)
        return sim.lam

    for _ in range(sim.T):
        sim.step(_moves(sim, moves), _los(sim), capture)
    sim.close()
    return sim.lambda_search.best_constant(torch.cat(gains), torch.cat(gains_int))


def learner_lambdas(cfg: Config, device: torch.device | str = "cpu") -> torch.Tensor:
    """:func:`search_lambdas` along the learner's own line-of-sight phases, those its
    ``los_residual`` starts at (``agents.los_targets`` edge users per ARIS): where
    ``train.lam_init: los`` and ``agents.lam_prior: los`` start the lambdas, ``[I]``."""
    return search_lambdas(load_config(cfg, {"baseline.los_targets": cfg.agents.los_targets}),
                          device=device)


class LosPolicy(Policy):
    """Hover, the edge-user path or a given path + line-of-sight co-phasing + constant searched
    lambdas."""

    name = "los"
    overrides = {"agents.phase_mode": "learned", "agents.trajectory": "learned"}

    def __init__(self, moves: torch.Tensor | None = None, path: str | None = None,
                 targets: int | None = None):
        """``moves``: ``[T, M]`` or ``[T]`` long moves of a path to follow; None: the path of
        ``baseline.los_path``, which ``path`` (``hover`` or ``edge_users``) sets when given;
        ``targets`` sets ``baseline.los_targets`` (edge users co-phased per ARIS) when given."""
        self.moves = moves
        given = {"baseline.los_path": path, "baseline.los_targets": targets}
        self.overrides = {**LosPolicy.overrides, **{k: v for k, v in given.items() if v is not None}}

    def reset(self, sim: BatchedSimulator, seed: int) -> None:
        self.lam = None
        if sim.cfg.system.access == "noma":
            lam = search_lambdas(sim.cfg, self.moves, sim.device)
            self.lam = lam.expand(sim.num_envs, -1).contiguous()

    def act(self, sim: BatchedSimulator) -> Action:
        return Action(_moves(sim, self.moves), _los(sim), self.lam)
