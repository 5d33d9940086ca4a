"""Arguments and helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass
from pathlib import Path

from marl_aris.config import Config, load_config
from marl_aris.errors import UserError

CONFIG_SUFFIXES = (".yaml", ".yml")


def add_set_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
        help="override a config key (YAML value), e.g. --set channel.tx_power_dbm=10; repeatable",
    )


def add_device_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--device", choices=["auto", "cpu", "cuda"], default=None,
                        help="torch device (default: the config's train.device)")


@dataclass
class Source:
    """What a CONFIG | RUN_DIR | CHECKPOINT argument points at."""

    config: Config
    checkpoint: Path | None
    run_dir: Path | None


def resolve_source(path: str, overrides: list[str]) -> Source:
    """Load the config behind a CONFIG file, a RUN_DIR (its ``config.yaml``) or a CHECKPOINT."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"{path!r} does not exist (expected a config .yaml, a run folder or a "
                        "checkpoint)")
    if p.is_dir():
        cfg_file = p / "config.yaml"
        if not cfg_file.is_file():
            raise UserError(f"run folder {path!r} has no config.yaml")
        from marl_aris.train.checkpoint import latest_checkpoint

        return Source(load_config(cfg_file, overrides), latest_checkpoint(p), p)
    if p.suffix in CONFIG_SUFFIXES:
        return Source(load_config(p, overrides), None, None)
    from marl_aris.train.checkpoint import checkpoint_config

    return Source(load_config(checkpoint_config(p), overrides), p, None)


def resolve_device(requested: str | None, cfg: Config):
    """``auto`` -> cuda when available, else cpu; ``cuda`` without a GPU is a UserError."""
    import torch  # here, not at import: argument and config errors come back without loading torch

    name = requested or cfg.train.device
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise UserError("--device cuda: no CUDA device is available (use --device cpu)")
    device = torch.device(name)
    if device.type == "cpu" and "MARL_ARIS_THREADS" not in os.environ:
        # one intra-op thread: the simulator draws the next slot's noise on the other core
        torch.set_num_threads(1)
    elif "MARL_ARIS_THREADS" in os.environ:
        torch.set_num_threads(int(os.environ["MARL_ARIS_THREADS"]))
    return device
