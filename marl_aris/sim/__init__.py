"""The batched simulator that owns state, reward and constraints."""

from marl_aris.sim.simulator import BatchedSimulator, SlotChannels, StepOutput

__all__ = ["BatchedSimulator", "SlotChannels", "StepOutput"]
