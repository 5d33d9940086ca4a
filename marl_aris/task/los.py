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
channels, so the search needs no second pass.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from marl_aris.config import Config, load_config
from marl_aris.seeding import SEARCH_STREAM, stream_seed
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator, SlotChannels


def search_seed(los_search_seed: int) -> int:
    """The noise seed of the lambda search's simulator, from ``baseline.los_search_seed``."""
    return stream_seed(los_search_seed, SEARCH_STREAM)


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
    return lambda channels: sim.los_phases(channels.uav_xy, channels.link_geometry,
                                           sim.cfg.system.cophase_targets)


def search_lambdas(cfg: Config, moves: torch.Tensor | None = None,
                   device: torch.device | str = "cpu") -> torch.Tensor:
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
        sim.step(Action(los_moves(sim, moves), los_phase_fn(sim), capture))
    sim.close()
    return sim.lambda_search.best_constant(torch.cat(gains), torch.cat(gains_int))
