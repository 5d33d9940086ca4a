"""BenchMARL tasks over the batched TorchRL env (``pip install 'marl-aris[benchmarl]'``).

:class:`MarlArisTask` enumerates the package's scenarios as BenchMARL tasks; BenchMARL's
algorithms then run on them by its usual entry point::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from marl_aris.benchmarl import MarlArisTask

    Experiment(task=MarlArisTask.PAPER.get_from_yaml(), algorithm_config=MappoConfig.get_from_yaml(),
               model_config=MlpConfig.get_from_yaml(), critic_model_config=MlpConfig.get_from_yaml(),
               seed=0, config=ExperimentConfig.get_from_yaml()).run()

Every task is :class:`~marl_aris.envs.torchrl_env.ArisTorchRLEnv` with ``agents.mode:
per_entity``: groups ``power`` (one agent per clustered BS) and ``uav`` (one per ARIS), each with
one bounded continuous ``action`` entry (the UAV's move is its continuous encoding, see
:mod:`marl_aris.envs.torchrl_env`), and the global ``state`` for centralised critics (MAPPO,
MASAC, ...). The actions are continuous, so the algorithms with continuous actions fit (MAPPO,
IPPO, MASAC, ISAC, MADDPG, IDDPG); the discrete-only ones (QMIX, VDN, IQL) do not.

Tasks (the scenario as ``marl-aris`` trains it; ``get_task(config={"overrides": {...}})`` adds
``--set``-style overrides on top):

* ``PAPER`` -- the paper's point (``configs/paper.yaml``: I = 2, M = 1, K = 120, T = 250) with
  per-entity agents and the paper's action (K free phases per ARIS).
* ``HEX8_UAV3``, ``HEX16_UAV4`` -- the scale-out points of ``marl-aris reproduce scale``
  (:meth:`~marl_aris.reproduce.scale.ScalePoint.overrides`, as ``configs/hex8_uav3.yaml`` and
  ``configs/hex16_uav4.yaml``: the hex layout at the paper's obstacle density, the marl_aris
  learner's action and observation settings).

``get_from_yaml()`` builds the task from these definitions (there is no YAML file in BenchMARL's
own ``conf/task`` folder for them); a ``path`` to a YAML file with an ``overrides`` mapping is
read instead when given.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml
from benchmarl.environments.common import Task, TaskClass
from torchrl.data import Composite
from torchrl.envs import EnvBase

from marl_aris.config import Config, load_config
from marl_aris.envs.torchrl_env import ArisTorchRLEnv
from marl_aris.errors import ConfigError

ENV_NAME = "marl_aris"
"""BenchMARL's environment name of these tasks"""
TASK_KEYS = ("overrides",)
"""the keys a task config may have"""


def base_overrides(task: str) -> dict:
    """The config overrides (on the paper's defaults) of task ``task`` (a member name)."""
    if task == "PAPER":
        return {"agents.mode": "per_entity"}
    from marl_aris.reproduce.scale import ScalePoint

    cells, uavs = (int(x) for x in task.removeprefix("HEX").split("_UAV"))
    return ScalePoint(cells, uavs).overrides(load_config(None))


class MarlArisClass(TaskClass):
    """A marl_aris scenario as a BenchMARL task (module docstring). ``config``: ``{"overrides":
    {"dotted.key": value}}`` (optional) on top of the task's scenario."""

    def __init__(self, name: str, config: dict[str, Any] | None):
        config = dict(config or {})
        unknown = sorted(set(config) - set(TASK_KEYS))
        if unknown:
            raise ConfigError(f"marl_aris BenchMARL task {name}: unknown keys {unknown} "
                              f"(a task config has {', '.join(TASK_KEYS)})")
        super().__init__(name, config)
        self.cfg: Config = load_config(None, {**base_overrides(name), **(config.get("overrides") or {})})
        if self.cfg.agents.mode != "per_entity":
            raise ConfigError(f"marl_aris BenchMARL task {name}: agents.mode must be per_entity "
                              "(BenchMARL's groups are the power and uav agents)")

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device) -> Callable[[], EnvBase]:
        cfg = self.cfg
        return lambda: ArisTorchRLEnv(cfg, num_envs=num_envs, device=device, seed=seed)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        """Evaluation videos (``ArisTorchRLEnv.render``) where BenchMARL can write them: its csv
        logger encodes them with torchvision, which the setup here leaves out (it pins its own
        torch), so without torchvision the task says it has no render and evaluations run
        without video."""
        return importlib.util.find_spec("torchvision") is not None

    def max_steps(self, env: EnvBase) -> int:
        return self.cfg.scenario.slots

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite(state=env.observation_spec_unbatched["state"])

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.observation_spec_unbatched.clone()
        del spec["state"]
        del spec["info"]
        return spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    @staticmethod
    def env_name() -> str:
        return ENV_NAME


class MarlArisTask(Task):
    """The marl_aris BenchMARL tasks (module docstring)."""

    PAPER = None
    HEX8_UAV3 = None
    HEX16_UAV4 = None

    @staticmethod
    def associated_class():
        return MarlArisClass

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        """The task with its built-in definition, or with the ``overrides`` of the YAML file at
        ``path``."""
        config: dict = {}
        if path is not None:
            config = yaml.safe_load(Path(path).read_text()) or {}
        return self.get_task(config=config)
