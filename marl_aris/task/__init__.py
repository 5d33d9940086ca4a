"""The task the agents face on the simulator: agents, observations, priors, rewards, decoding
(:class:`Task`; the agent contract in :mod:`marl_aris.task.contract`)."""

from marl_aris.task.contract import PHASE_PARAMS, AgentContract
from marl_aris.task.task import Task

__all__ = ["PHASE_PARAMS", "AgentContract", "Task"]
