"""BenchMARL tasks over the batched TorchRL env (``pip install 'marl-aris[benchmarl]'``, then
``pip install --no-deps 'benchmarl>=1.5,<1.6'``: BenchMARL's torchvision requirement would replace
a CPU torch, see docs/libraries.md).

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
MASAC, ...). The agents' rewards are the env's (each power agent's own with
``agents.power_credit: served``, as the marl_aris learner is credited); the prior logits and
means the env hands out are left out of BenchMARL's observation spec (its models take every
observation key as one feature vector per agent and have no place to add a prior to their
logits or means). The actions are continuous, so the algorithms with continuous actions fit (MAPPO,
IPPO, MASAC, ISAC, MADDPG, IDDPG); the discrete-only ones (QMIX, VDN, IQL) do not.

Tasks (the scenario as ``marl-aris`` trains it; ``get_task(config={"overrides": {...}})`` adds
``--set``-style overrides on top):

* ``PAPER`` -- the paper's point (``configs/paper.yaml``: I = 2, M = 1, K = 120, T = 250) with
  per-entity agents and the paper's action (K free phases per ARIS).
* ``HEX8_UAV3``, ``HEX16_UAV4`` -- the scale-out points of ``marl-aris reproduce scale``
  (:meth:`~marl_aris.reproduce.scale.ScalePoint.overrides`, as ``configs/hex8_uav3.yaml`` and
  ``configs/hex16_uav4.yaml``: the hex layout at the paper's obstacle density, the marl_aris
  learner's action and observation settings).

``get_from_yaml()`` builds the task from these definitions; a ``path`` to a YAML file with an
``overrides`` mapping is read instead when given (through the capped reader of every config,
:func:`marl_aris.config.loader.load_yaml`).

BenchMARL's own command line finds the tasks as ``marl_aris/paper``, ``marl_aris/hex8_uav3`` and
``marl_aris/hex16_uav4``::

    python -m benchmarl.run algorithm=mappo task=marl_aris/paper experiment.max_n_frames=6000

The package ships their hydra task files (:data:`CONF_DIR`: ``task/marl_aris/<task>.yaml``, each
``overrides: {}``) and a hydra search-path plugin (``hydra_plugins/marl_aris_benchmarl``) that
hydra discovers in any installed package: when the search path is BenchMARL's, it appends
:data:`CONF_DIR` and registers the tasks in BenchMARL's task registry (:func:`register`), so
BenchMARL's YAML benchmarks and multiruns (``-m task=marl_aris/paper,marl_aris/hex8_uav3``) list
them like its own.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import Any

try:
    from benchmarl.environments.common import Task, TaskClass
except ModuleNotFoundError as exc:  # the extra holds BenchMARL's requirements, not BenchMARL
    raise ModuleNotFoundError(
        f"{exc}: marl_aris.benchmarl needs BenchMARL, pip install --no-deps "
        "'benchmarl>=1.5,<1.6' after the benchmarl extra (docs/libraries.md)",
        name=exc.name,
    ) from None
from torchrl.data import Composite
from torchrl.envs import EnvBase

from marl_aris.config import Config, load_config
from marl_aris.config.loader import MAX_YAML_DEPTH, load_yaml
from marl_aris.envs.torchrl_env import ArisTorchRLEnv
from marl_aris.errors import ConfigError

ENV_NAME = "marl_aris"
"""BenchMARL's environment name of these tasks"""
TASK_KEYS = ("overrides",)
"""the keys a task config may have"""
CONF_DIR = Path(__file__).resolve().parent / "benchmarl_conf"
"""the hydra config folder of the tasks (``task/marl_aris/<task>.yaml``), appended to BenchMARL's
search path by the ``marl_aris_benchmarl`` hydra plugin"""


def base_overrides(task: str) -> dict:
    """The config overrides (on the paper's defaults) of task ``task`` (a member name)."""
    if task == "PAPER":
        return {"agents.mode": "per_entity"}
    from marl_aris.reproduce.scale import ScalePoint

    cells, uavs = (int(x) for x in task.removeprefix("HEX").split("_UAV"))
    return ScalePoint(cells, uavs).overrides(load_config(None))


def flat_overrides(overrides: Any, where: str) -> dict[str, Any]:
    """``{"dotted.key": value}`` from a task's ``overrides``: dotted keys, nested mappings (as
    hydra's ``+task.overrides.scenario.slots=32`` builds them) or both; at most
    :data:`~marl_aris.config.loader.MAX_YAML_DEPTH` levels, as every config."""
    if overrides is None:
        return {}
    if not isinstance(overrides, dict):
        raise ConfigError(
            f"{where}: overrides must be a mapping of config keys, got {type(overrides).__name__}"
        )
    out: dict[str, Any] = {}
    stack = [(str(k), v, 1) for k, v in overrides.items()]
    while stack:
        key, value, depth = stack.pop()
        if depth > MAX_YAML_DEPTH:
            raise ConfigError(f"{where}: overrides nested deeper than {MAX_YAML_DEPTH} levels")
        if isinstance(value, dict):
            stack.extend((f"{key}.{k}", v, depth + 1) for k, v in value.items())
        else:
            out[key] = value
    return out


def register() -> None:
    """Add the tasks to BenchMARL's task registry (``benchmarl.environments.task_config_registry``,
    names ``marl_aris/<task>``), which its hydra entry point resolves ``task=`` against; done on
    import of this module."""
    from benchmarl.environments import task_config_registry

    task_config_registry.update({f"{ENV_NAME}/{task.name.lower()}": task for task in MarlArisTask})


class MarlArisClass(TaskClass):
    """A marl_aris scenario as a BenchMARL task (module docstring). ``config``: ``{"overrides":
    {"dotted.key": value}}`` (optional) on top of the task's scenario."""

    def __init__(self, name: str, config: dict[str, Any] | None):
        config = dict(config or {})
        unknown = sorted(set(config) - set(TASK_KEYS))
        if unknown:
            raise ConfigError(
                f"marl_aris BenchMARL task {name}: unknown keys {unknown} "
                f"(a task config has {', '.join(TASK_KEYS)})"
            )
        super().__init__(name, config)
        overrides = flat_overrides(config.get("overrides"), f"marl_aris BenchMARL task {name}")
        self.cfg: Config = load_config(None, {**base_overrides(name), **overrides})
        if self.cfg.agents.mode != "per_entity":
            raise ConfigError(
                f"marl_aris BenchMARL task {name}: agents.mode must be per_entity "
                "(BenchMARL's groups are the power and uav agents)"
            )

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device
    ) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise ConfigError(
                f"marl_aris BenchMARL task {self.name}: the actions are continuous only "
                "(continuous_actions=False: use a continuous-action algorithm, e.g. "
                "MAPPO, IPPO, MASAC)"
            )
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
        for group in env.group_map:  # BenchMARL's models read every key as a feature vector
            for key in ("prior_logits", "prior_means"):
                if key in spec[group].keys():
                    del spec[group, key]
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
            where = f"BenchMARL task file {str(path)!r}"
            if not Path(path).is_file():
                raise ConfigError(f"{where} does not exist")
            config = load_yaml(Path(path).read_text(errors="replace"), where) or {}
            if not isinstance(config, dict):
                raise ConfigError(f"{where} must hold a mapping (overrides: ...)")
        return self.get_task(config=config)


register()
