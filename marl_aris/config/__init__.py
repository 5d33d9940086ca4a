"""Typed configs: dataclass schema, YAML loading, ``--set`` overrides and validation."""

from marl_aris.config.loader import (
    all_keys,
    config_to_dict,
    config_to_yaml,
    load_config,
    parse_overrides,
    save_config,
    validate,
)
from marl_aris.config.schema import (
    AgentsConfig,
    BaselineConfig,
    ChannelConfig,
    Config,
    ScenarioConfig,
    SystemConfig,
)
from marl_aris.config.train import TrainConfig

__all__ = [
    "AgentsConfig",
    "BaselineConfig",
    "ChannelConfig",
    "Config",
    "ScenarioConfig",
    "SystemConfig",
    "TrainConfig",
    "all_keys",
    "config_to_dict",
    "config_to_yaml",
    "load_config",
    "parse_overrides",
    "save_config",
    "validate",
]
