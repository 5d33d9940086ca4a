"""The line-of-sight lambda search: the constant lambdas of the ``los`` baseline and the learner.

The ``los`` baseline (``baselines/los.py``) and the learner's priors and starting lambdas
(``agents.lam_prior: los``, ``train.lam_init: los``) use the same search, so it lives with the
task: nothing outside ``baselines/`` imports the baselines.

Protocol: ``baseline.los_search_episodes`` whole episodes of the policy's own trajectory and LOS
phases are simulated on a stream seeded from ``baseline.los_search_seed`` through its own spawn
key (:func:`search_seed`), so they are never the episodes of an evaluation (``run_episodes``
seeds its simulators from the evaluation seed without that key, whatever the two integers); the
lambdas on the ``baseline.lam_grid_step`` grid that maximise the mean per-slot reward share of
every cluster over those slots are kept
(:meth:`~marl_aris.physics.power.LambdaSearch.best_constant`). The lambdas do not change the
channels, so the search needs no second pass. Its result depends only on the layout, the config
and the path, so it is computed once and cached on disk (:func:`marl_aris.cache.cached_lambdas`,
validated, keyed by a digest of layout, config, path and code, written atomically): a training
run (its priors and lambda initialisation), its evaluations and ``los`` share it. Its cost is
fixed by the config: :func:`search_episodes` x T simulator env-slots (``los_search_episodes``,
fewer where I T times that exceeds the budget ``baseline.los_search_cells_slots``; with
``resample_layout`` over that many sampled layouts, still once per config, never per episode)
and the constant search over those rows, whose memory is O(I) numbers per row
(:meth:`~marl_aris.physics.power.LambdaSearch.best_constant_of`) plus chunks of at most
:data:`~marl_aris.physics.power.ELEMENT_BUDGET` numbers per temporary.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch

from marl_aris.cache import cached_lambdas
from marl_aris.config import Config, load_config
from marl_aris.physics.power import LambdaSearch
from marl_aris.physics.rates import NomaTerms, cat_terms
from marl_aris.scenario.build import build_layout
from marl_aris.scenario.layout import Layout
from marl_aris.seeding import SEARCH_STREAM, stream_seed
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator, SlotChannels


def search_seed(los_search_seed: int) -> int:
    """The noise seed of the lambda search's simulator, from ``baseline.los_search_seed``."""
    return stream_seed(los_search_seed, SEARCH_STREAM)


def search_episodes(cfg: Config, num_cells: int) -> int:
    """Episodes the search simulates on a layout of ``num_cells`` BSs (I):
    ``baseline.los_search_episodes``, capped by the budget ``baseline.los_search_cells_slots``
    of episodes x T x I (at least one episode).

    A slot's cost grows as I M K, so a fixed number of episodes makes the search grow as
    I^2 on the scale-out family (M with I); with the budget it grows as M K. The default budget
    binds only above 16 cells of 250 slots (the paper config and hex-8/3 keep their 16
    episodes); fewer episodes make each BS's constant noisier, by less than the spread between
    two 16-episode seeds at hex-32/8 and hex-64/16 (docs/performance.md).
    """
    b = cfg.baseline
    if b.los_search_cells_slots is None:
        return b.los_search_episodes
    return min(b.los_search_episodes, max(1, b.los_search_cells_slots // (num_cells * cfg.scenario.slots)))


def los_moves(sim: BatchedSimulator, moves: torch.Tensor | None) -> torch.Tensor:
    """``[N, M]`` long: the slot's moves, those of ``baseline.los_path`` without a given path."""
    if moves is None:
        if sim.cfg.baseline.los_path == "edge_users":
            return sim.moves_toward(sim.edge_targets())
        return sim.hover()
    return moves[int(sim.t[0])].to(sim.device).expand(sim.num_envs, sim.M).contiguous()


def los_phase_fn(sim: BatchedSimulator) -> Callable[[SlotChannels], torch.Tensor]:
    """The phase function of a slot: LOS co-phasing at the slot's (post-move) positions
    (``system.cophase_targets`` edge users per ARIS, as the learner's ``los_residual``)."""
    return lambda channels: sim.los_phases(
        channels.uav_xy, channels.link_geometry, sim.cfg.system.cophase_targets
    )


def search_lambdas(
    cfg: Config, moves: torch.Tensor | None = None, device: torch.device | str = "cpu"
) -> torch.Tensor:
    """The constant lambdas ``[I]`` of the ``los`` policy (see the module docstring), along
    the line-of-sight phases that the learner's ``los_residual`` starts at too (the same
    ``system.cophase_targets``): where ``train.lam_init: los`` and ``agents.lam_prior: los``
    start the lambdas.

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
    return cached_lambdas(
        cfg,
        layout,
        moves,
        device,
        clustered,
        dtype,
        Path(__file__),
        lambda: _search(cfg, layout, moves, device),
    )


def search_terms(
    cfg: Config,
    layout: Layout,
    moves: torch.Tensor | None,
    device: torch.device | str,
    episodes: int,
    seed: int,
) -> tuple[LambdaSearch, NomaTerms]:
    """The search's rows: ``episodes`` episodes of ``T`` slots of ``los`` (its moves, LOS
    phases) on noise seed :func:`search_seed` of ``seed``, each slot's lambda-independent terms
    (O(I) numbers per environment and slot, :meth:`~marl_aris.physics.power.LambdaSearch.terms`;
    slot-major: row ``t episodes + e`` is slot t of episode e), not its gains; and the search
    that reads them."""
    sim = BatchedSimulator(cfg, episodes, device, seed=search_seed(seed), prefetch=False, layout=layout)
    terms: list[NomaTerms] = []

    def capture(gain: torch.Tensor, gain_int: torch.Tensor) -> torch.Tensor:
        terms.append(sim.lambda_search.terms(gain, gain_int))
        return sim.lam

    for _ in range(sim.T):
        sim.step(Action(los_moves(sim, moves), los_phase_fn(sim), capture))
    sim.close()
    return sim.lambda_search, cat_terms(terms)


def _search(
    cfg: Config, layout: Layout, moves: torch.Tensor | None, device: torch.device | str
) -> torch.Tensor:
    """:func:`search_lambdas` without the cache: the best constant lambdas over
    :func:`search_episodes` episodes of :func:`search_terms`."""
    episodes = search_episodes(cfg, len(layout.bs_xy))
    search, terms = search_terms(cfg, layout, moves, device, episodes, cfg.baseline.los_search_seed)
    return search.best_constant_of(terms)
