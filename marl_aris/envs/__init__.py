"""Thin adapters over the batched simulator: the PettingZoo ParallelEnv, the Gymnasium env and the
training vector env (the gymnasium id is the package's, :data:`marl_aris.GYM_ID`)."""

from marl_aris.envs.gym_env import ArisCompNomaEnv, gym_env
from marl_aris.envs.parallel_env import ArisCompNomaParallelEnv, parallel_env
from marl_aris.envs.vector import VecStep, VectorEnv
from marl_aris.spec import GroupAction, GroupSpec

__all__ = [
    "ArisCompNomaEnv",
    "ArisCompNomaParallelEnv",
    "GroupAction",
    "GroupSpec",
    "VecStep",
    "VectorEnv",
    "gym_env",
    "parallel_env",
]
