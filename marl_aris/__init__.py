"""marl_aris: multi-agent RL for aerial-RIS-assisted CoMP-NOMA networks.

``marl_aris.parallel_env(config, overrides)`` is the PettingZoo ParallelEnv, ``marl_aris.env`` the
same as PettingZoo's AEC env, ``marl_aris.gym_env`` the Gymnasium single-agent env,
``marl_aris.torchrl_env`` the batched TorchRL env (extra ``torchrl``); importing the package
registers the Gymnasium env as ``marl_aris/ArisCompNoma-v0`` (its vector entry point is
:class:`marl_aris.wrappers.FlatVectorEnv`, for ``gymnasium.make_vec``). The envs are imported on
first use, so ``import marl_aris`` (and the CLI's argument and config checks) stay light.
"""

__version__ = "0.1.0"

import gymnasium as _gymnasium

GYM_ID = "marl_aris/ArisCompNoma-v0"
"""gymnasium id of the joint-mode env"""

MAX_EPISODE_STEPS = 250
"""``spec.max_episode_steps`` of :data:`GYM_ID`: the paper's T, the default ``scenario.slots``
(written out so that ``import marl_aris`` loads no config module; ``tests/envs/test_conventions.py``
checks they agree); ``gymnasium.make`` ends episodes there with its ``TimeLimit``"""

if GYM_ID not in _gymnasium.registry:
    _gymnasium.register(
        id=GYM_ID,
        entry_point="marl_aris.envs.gym_env:ArisCompNomaEnv",
        vector_entry_point="marl_aris.wrappers:FlatVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )


def __getattr__(name: str):
    if name == "parallel_env":
        from marl_aris.envs.parallel_env import parallel_env

        return parallel_env
    if name == "env":
        from marl_aris.envs.parallel_env import env

        return env
    if name == "gym_env":
        from marl_aris.envs.gym_env import gym_env

        return gym_env
    if name == "torchrl_env":  # needs the torchrl extra
        from marl_aris.envs.torchrl_env import torchrl_env

        return torchrl_env
    raise AttributeError(f"module 'marl_aris' has no attribute {name!r}")


__all__ = ["GYM_ID", "MAX_EPISODE_STEPS", "__version__", "env", "gym_env", "parallel_env", "torchrl_env"]
