"""Thin adapters over the batched simulator: the training vector env (and the PettingZoo /
Gymnasium environments)."""

from marl_aris.envs.vector import GroupAction, GroupSpec, VecStep, VectorEnv

__all__ = ["GroupAction", "GroupSpec", "VecStep", "VectorEnv"]
