"""marl_aris: multi-agent RL for aerial-RIS-assisted CoMP-NOMA networks.

``marl_aris.parallel_env(config, overrides)`` is the PettingZoo ParallelEnv, ``marl_aris.gym_env``
the Gymnasium single-agent env; importing the package registers the latter with gymnasium as
``marl_aris/ArisCompNoma-v0``.
"""

__version__ = "0.1.0"

import gymnasium as _gymnasium

from marl_aris.envs import GYM_ID, gym_env, parallel_env

if GYM_ID not in _gymnasium.registry:
    _gymnasium.register(id=GYM_ID, entry_point="marl_aris.envs.gym_env:ArisCompNomaEnv")

__all__ = ["GYM_ID", "__version__", "gym_env", "parallel_env"]
