"""Arguments and helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from marl_aris.config import Config, load_config
from marl_aris.errors import ConfigError, UserError
from marl_aris.run_dir import CONFIG_NAME, checkpoint_path

CONFIG_SUFFIXES = (".yaml", ".yml")


def add_set_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key (YAML value), e.g. --set channel.tx_power_dbm=10; repeatable",
    )


def seed(text: str) -> int:
    """argparse ``type=`` of every ``--seed``: an integer >= 0 (numpy rejects negative seeds)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid integer {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def add_device_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--device",
        choices=["auto", "cpu", "cuda"],
        default=None,
        help="torch device (default: the config's train.device)",
    )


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
        raise UserError(f"{path!r} does not exist (expected a config .yaml, a run folder or a checkpoint)")
    if p.is_dir():
        cfg_file = p / CONFIG_NAME
        if not cfg_file.is_file():
            raise UserError(f"run folder {path!r} has no {CONFIG_NAME}")
        return Source(load_config(cfg_file, overrides), checkpoint_path(p), p)
    if p.suffix in CONFIG_SUFFIXES:
        return Source(load_config(p, overrides), None, None)
    from marl_aris.train.checkpoint import checkpoint_config

    stored = checkpoint_config(p)
    try:
        load_config(stored)  # the checkpoint's own config, before the user's overrides
    except ConfigError as exc:
        raise UserError(f"checkpoint {path!r} holds an invalid config: {exc}") from None
    return Source(load_config(stored, overrides), p, None)


def _check_writable(folder: Path, flag: str, path: str) -> None:
    """Raise a UserError unless ``folder`` exists as a folder or can be made in a writable one.

    The nearest existing folder is probed with a nameless temporary file: ``os.access`` says yes
    to root even where nothing can be created (``/proc``). A dangling symbolic link on the way
    is named (creating through it would fail with a bare "File exists")."""
    for p in (folder, *folder.parents):
        if p.is_symlink() and not p.exists():
            raise UserError(
                f"{flag} {path!r}: {str(p)!r} is a symbolic link to {os.readlink(p)!r}, which does not exist"
            )
    existing = next(p for p in (folder, *folder.parents) if p.exists())
    if not existing.is_dir():
        raise UserError(f"{flag} {path!r} lies under {str(existing)!r}, which is a file")
    try:
        tempfile.TemporaryFile(dir=existing).close()
    except OSError as exc:
        raise UserError(
            f"{flag} {path!r}: cannot write in {str(existing)!r} ({exc.strerror or exc})"
        ) from None


def check_out_dir(path: str, flag: str = "--out") -> Path:
    """Check, before any work and without creating anything, that ``path`` can be an output
    folder: not empty, not an existing file, not under a file, and writable.

    Args:
        path: the folder as given (a str: ``Path("")`` would already be ``"."``).
        flag: the option named in the message.

    Raises:
        UserError: naming ``flag``, ``path`` and the problem.
    """
    if not path:
        raise UserError(f"{flag} is empty: give a folder")
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise UserError(f"{flag} {path!r} is a file, not a folder")
    _check_writable(out, flag, path)
    return out


def check_out_file(path: str | Path, flag: str = "--out") -> Path:
    """Check, before any work and without creating anything, that ``path`` can be written as an
    output file: not empty, not an existing folder, its folder existing or creatable and writable.

    Raises:
        UserError: naming ``flag``, ``path`` and the problem.
    """
    path = str(path)
    if not path:
        raise UserError(f"{flag} is empty: give a file")
    out = Path(path)
    if out.is_dir():
        raise UserError(f"{flag} {path!r} is a folder, not a file")
    if out.is_symlink() and not out.exists():
        raise UserError(f"{flag} {path!r} is a symbolic link to {os.readlink(out)!r}, which does not exist")
    _check_writable(out.parent, flag, path)
    return out
