"""The policy interface shared by baselines, trained checkpoints, evaluation and recording.

A policy acts on a :class:`~marl_aris.sim.BatchedSimulator` for all N environments at once. Its
:class:`~marl_aris.sim.action.Action` (the simulator's one action type) may hold tensors or
CSI-aware functions of the slot's channels (see
:meth:`BatchedSimulator.step`), so baselines with perfect CSI (the paper's assumption) and learned
policies that only see observations use the same loop::

    policy.reset(sim, seed)
    while not done:
        out = sim.step(policy.act(sim))
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import torch

from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator

__all__ = ["Action", "Policy", "uniform_phases"]


class Policy(ABC):
    """A decision rule for every environment of a simulator."""

    name: ClassVar[str] = "policy"
    """the ``--policy`` name (its entry in :data:`marl_aris.registry.POLICIES`)"""
    overrides: ClassVar[dict] = {}
    """config overrides the policy needs (e.g. ``{"system.ris": False}`` for no-RIS)"""
    variant: str | None = None
    """what the policy became on the last :meth:`reset`'s scenario when that differs from what
    its name says (exhaustive search with moving users: ``per-slot best move``); reports label
    the policy with it"""

    @classmethod
    def from_seed(cls, seed: int) -> Policy:
        """The policy for a run seeded ``seed`` (:func:`marl_aris.registry.make_baseline`): a
        policy with no seed-dependent construction ignores it."""
        return cls()

    def reset(self, sim: BatchedSimulator, seed: int) -> None:  # noqa: B027 - optional hook
        """Called at the start of every batch of episodes, with a seed for the policy's own RNG."""

    @abstractmethod
    def act(self, sim: BatchedSimulator) -> Action:
        """The decisions for the coming slot, from the simulator's current state."""


def uniform_phases(sim: BatchedSimulator, gen: torch.Generator) -> torch.Tensor:
    """``[N, M, K]`` phases uniform in [-pi, pi) from ``gen``."""
    u = torch.rand(sim.num_envs, sim.M, sim.K, generator=gen, dtype=sim.dtype, device=sim.device)
    return (2.0 * u - 1.0) * torch.pi
