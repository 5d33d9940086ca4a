"""Policies that need no CSI: uniformly random actions, and hover with random phases."""

from __future__ import annotations

import torch

from marl_aris.physics.mobility import NUM_MOVES
from marl_aris.physics.power import LAM_HIGH, LAM_LOW
from marl_aris.policies import Policy, uniform_phases
from marl_aris.seeding import generator
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator


class RandomPolicy(Policy):
    """Every slot: a uniform move per UAV, uniform phases, lambda uniform in (0.5, 1)."""

    name = "random"
    overrides = {"agents.phase_mode": "learned", "agents.trajectory": "learned"}

    def reset(self, sim: BatchedSimulator, seed: int) -> None:
        self.gen = generator(seed, sim.device)

    def act(self, sim: BatchedSimulator) -> Action:
        N = sim.num_envs
        move = torch.randint(0, NUM_MOVES, (N, sim.M), generator=self.gen, device=sim.device)
        u = torch.rand(N, sim.I, generator=self.gen, dtype=sim.dtype, device=sim.device)
        return Action(move, uniform_phases(sim, self.gen), LAM_LOW + (LAM_HIGH - LAM_LOW) * u)


class HoverRandomPhasePolicy(Policy):
    """Every UAV stays at its start; phases uniform each slot; a fixed lambda (``baseline.lam``)."""

    name = "hover_random_ps"
    overrides = {"agents.phase_mode": "learned"}

    def reset(self, sim: BatchedSimulator, seed: int) -> None:
        self.gen = generator(seed, sim.device)
        self.lam = torch.full((sim.num_envs, sim.I), sim.cfg.baseline.lam, dtype=sim.dtype, device=sim.device)

    def act(self, sim: BatchedSimulator) -> Action:
        return Action(sim.hover(), uniform_phases(sim, self.gen), self.lam)
