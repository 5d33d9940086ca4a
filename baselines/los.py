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
channels, so the search needs no second pass. Its result depends only on the layout, the config
and the path, so it is computed once and cached on disk (:func:`marl_aris.cache.cached_lambdas`,
validated, keyed by a digest of layout, config, path and code, written atomically): a training
run (its priors and lambda initialisation), its evaluations and ``los`` share it. Its cost is
fixed by the config: ``los_search_episodes`` x T simulator env-slots (with ``resample_layout``
over that many sampled layouts, still once per config, never per episode) and the constant
search over those rows, whose memory is O(I) numbers per row
(:meth:`~marl_aris.physics.power.LambdaSearch.best_constant_of`) plus chunks of at most
:data:`~marl_aris.physics.power.ELEMENT_BUDGET` numbers per temporary.
"""

from __future__ import annotations

from pathlib import Path

import torch

from marl_aris.cache import cached_lambdas
from marl_aris.config import Config, load_config
from marl_aris.physics.rates import NomaTerms, cat_terms
from marl_aris.policies import Action, Policy
from marl_aris.scenario.build import build_layout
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
    """The constant lambdas ``[I]`` of the ``los`` policy (see the module docstring), searched
    once per layout, config and path and cached (:func:`marl_aris.cache.cached_lambdas`).

    Args:
        cfg: the evaluation config (with the policy's overrides).
        moves: ``[T, M]`` or ``[T]`` long moves of the path to follow; None: the path of
            ``baseline.los_path``.
        device: torch device of the search.
    """
    # the search scores lambdas on the reward, which is computed on the true channels: the CSI
    # quality of CSI-aware methods (channel.csi_nmse_db) plays no part
    cfg = load_config(cfg, {"channel.csi_nmse_db": None})
    layout = build_layout(cfg.scenario)
    dtype = torch.float32 if cfg.channel.dtype == "complex64" else torch.float64
    clustered = torch.as_tensor(layout.membership).any(0)
    return cached_lambdas(cfg, layout, moves, device, clustered, dtype, Path(__file__),
                          lambda: _search(cfg, layout, moves, device))


def _search(cfg: Config, layout, moves: torch.Tensor | None,
            device: torch.device | str) -> torch.Tensor:
    """:func:`search_lambdas` without the cache: ``los_search_episodes`` episodes of ``T``
    slots; the search keeps each slot's lambda-independent terms (O(I) numbers per environment
    and slot, :meth:`~marl_aris.physics.power.LambdaSearch.terms`), not its gains."""
    b = cfg.baseline
    sim = BatchedSimulator(cfg, b.los_search_episodes, device, seed=search_seed(b.los_search_seed),
                           prefetch=False, layout=layout)
    terms: list[NomaTerms] = []

    def capture(gain: torch.Tensor, gain_int: torch.Tensor) -> torch.Tensor:
        terms.append(sim.lambda_search.terms(gain, gain_int))
        return sim.lam

    for _ in range(sim.T):
        sim.step(_moves(sim, moves), _los(sim), capture)
    sim.close()
    return sim.lambda_search.best_constant_of(cat_terms(terms))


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
