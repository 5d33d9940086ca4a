"""The ``los_map`` baseline: a map of the city, line-of-sight co-phasing of the unblocked paths,
constant lambdas; no CSI (docs/baselines.md, docs/urban.md).

It sees what ``los`` sees (the known positions of BSs, users and UAVs) and the buildings (the
layout's city, :mod:`marl_aris.scenario.city`), never a fading draw; the LoS state of a hop
(blocked by a building or not, :func:`~marl_aris.physics.blockage.segments_blocked`) follows from
the two, so it knows which cascaded paths have a line-of-sight part:

* **phases**: every ARIS co-phases the line-of-sight parts of its cascaded paths whose two hops
  (BS -> ARIS and ARIS -> edge user) are both clear at its current position, toward the
  ``system.cophase_targets`` nearest edge users it reaches by such a path
  (:meth:`~marl_aris.sim.BatchedSimulator.los_phases` with the slot's blockage,
  :meth:`~marl_aris.sim.BatchedSimulator.open_targets`); a blocked hop has no line-of-sight part
  to co-phase. Without a city (or without ``channel.blockage``) every path is clear and the
  phases are ``los``'s;
* **where to hover**: an expected-reward map of the city (the Monte Carlo reward map of
  exhaustive search, :func:`baselines.exhaustive.reward_map`, with these phases and these
  lambdas instead of CSI co-phasing and the per-slot lambda search), and the best T-slot path of
  legal unit moves on it from the start (:func:`baselines.exhaustive.best_path`: it reaches the
  map's best reachable point and hovers there, and no path earns more on the map; legal: inside
  A, outside the forbidden disks and d_min from every building at or above the UAV altitude,
  :func:`baselines.exhaustive.legal_mask`). With M > 1 UAVs it is chosen per UAV in turn, each
  map with the others hovering where their paths end (the coordinate descent of exhaustive
  search, :func:`baselines.exhaustive.coordinate_descent`), and each UAV flies toward its planned
  position every slot (a move cancelled by another UAV is caught up);
* **lambdas**: the ``los`` baseline's constants (:func:`~marl_aris.task.los.search_lambdas`:
  one per clustered BS, searched on episodes of a stream of its own), in the map and in the
  episode.

The plan depends only on the layout and the config, so it is cached on disk like exhaustive
search's (:func:`baselines.exhaustive.plan`, keyed also by the phase rule and the lambdas); with
``scenario.resample_layout`` every environment plans on the city it drew (one map per UAV and
round per city: the cost of a reset).
"""

from __future__ import annotations

import torch

from baselines.exhaustive import env_plans, map_phases
from marl_aris.policies import Action, Policy
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.task.los import search_lambdas

RULE = "los_map"
"""the map and episode co-phasing rule of this baseline (:data:`baselines.exhaustive.PHASE_RULES`)"""


class LosMapPolicy(Policy):
    """Fly to the best point of the city's expected-reward map, co-phase the unblocked
    line-of-sight paths, constant lambdas (module docstring)."""

    name = "los_map"
    overrides = {"agents.phase_mode": "learned", "agents.trajectory": "learned"}

    def __init__(self, plan_seed: int = 0):
        """``plan_seed``: seed of the maps' Monte Carlo fading draws."""
        self.plan_seed = plan_seed

    @classmethod
    def from_seed(cls, seed: int) -> LosMapPolicy:
        """The plan of Monte Carlo seed ``seed`` (as exhaustive search's)."""
        return cls(plan_seed=seed)

    def reset(self, sim: BatchedSimulator, seed: int) -> None:
        lam = None
        if sim.cfg.system.access == "noma":
            lam = search_lambdas(sim.cfg, None, sim.device)
        self.lam = None if lam is None else lam.expand(sim.num_envs, -1).contiguous()
        self.plans = env_plans(sim, self.plan_seed, RULE, None if lam is None else lam.cpu())
        # [T, P, M, 2] metres, P = 1 plan (a fixed layout) or one per environment
        self.path = torch.stack([p.path.view(sim.T, -1, 2) for p in self.plans], 1).to(sim.dtype)
        self.path = self.path.to(sim.device)

    def act(self, sim: BatchedSimulator) -> Action:
        t = int(sim.t[0])  # every environment of a batch runs in lockstep
        target = self.path[t].expand(sim.num_envs, -1, -1)
        return Action(sim.moves_toward(target), map_phases(sim, RULE), self.lam)
