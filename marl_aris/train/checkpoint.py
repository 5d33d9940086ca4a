"""Checkpoint files: one ``torch.save`` dict, written atomically.

Format ``marl_aris.checkpoint.v1``: ``{"format", "config" (resolved config dict), ...}``; the
trainer adds model and optimiser state. Loading never trusts a file blindly: a missing, truncated
or foreign file, and one holding values no run writes (complex or non-finite tensors, impossible
counters; :func:`check_values`), is a :class:`~marl_aris.errors.CheckpointError` naming it.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import torch
import yaml

from marl_aris.config.loader import load_yaml
from marl_aris.errors import CheckpointError, ConfigError
from marl_aris.io import atomic_write_bytes

FORMAT = "marl_aris.checkpoint.v1"
"""value of the ``format`` key of every checkpoint"""


def save_checkpoint(path: str | Path, payload: dict) -> None:
    """Write ``payload`` (plus the format tag) to ``path`` atomically."""
    buf = io.BytesIO()
    torch.save({"format": FORMAT, **payload}, buf)
    atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """Read a checkpoint, or raise CheckpointError saying why it cannot be used."""
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"checkpoint {str(p)!r} does not exist")
    try:
        data = torch.load(p, map_location=map_location, weights_only=True)
    except Exception as exc:  # torch raises many types for a corrupt file
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CheckpointError(f"checkpoint {str(p)!r} is corrupt or unreadable ({reason[:120]})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{str(p)!r} is not a marl_aris checkpoint (format {FORMAT})")
    entry(data, p, "config", kind=dict)
    data["config"] = _capped_config(data["config"], p)
    try:
        check_values(data, p)
    except RecursionError:
        raise CheckpointError(f"checkpoint {str(p)!r} is damaged: nested too deeply") from None
    return data


def _capped_config(config: dict, path: Path) -> dict:
    """The stored config through the capped YAML reader of every config
    (:func:`marl_aris.config.loader.load_yaml`) before anything walks it: a pickle may share one
    list among many entries (a "billion laughs" of references, a few hundred bytes), which YAML
    writes as anchors and aliases, not copies, so the reader's limits refuse it unexpanded."""
    where = f"checkpoint {str(path)!r} is damaged: its config"
    try:
        text = yaml.safe_dump(config, sort_keys=False)
    except (yaml.YAMLError, RecursionError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{where} holds values no config has ({type(exc).__name__})") from None
    try:
        return load_yaml(text, "its config")
    except ConfigError as exc:
        raise CheckpointError(f"checkpoint {str(path)!r} is damaged: {exc}") from None


def check_values(data: dict, path: str | Path) -> None:
    """Refuse what no training run writes, naming the entry: a complex tensor (torch would load
    it into real weights with a warning, dropping the imaginary part), a NaN or infinite
    tensor element or number, normaliser statistics no update gives (a negative variance, a
    count <= 0), and impossible ``progress`` counters (negative, not integers, more
    episodes than ``train.episodes``, a negative wall time).

    Raises:
        CheckpointError: ``checkpoint 'PATH' is damaged: <entry> ...``.
    """
    where = f"checkpoint {str(path)!r} is damaged"
    for name, value in _leaves(data, ""):
        if isinstance(value, torch.Tensor):
            if value.is_complex():
                raise CheckpointError(
                    f"{where}: {name} is complex ({value.dtype}); every saved tensor is real"
                )
            if value.is_floating_point() and not bool(torch.isfinite(value).all()):
                raise CheckpointError(f"{where}: {name} holds NaN or infinite values")
        elif isinstance(value, complex):
            raise CheckpointError(f"{where}: {name} is complex ({value!r})")
        elif isinstance(value, float) and not math.isfinite(value):
            raise CheckpointError(f"{where}: {name} is {value!r}")
    _check_normalizers(data.get("normalizers"), "normalizers", where)
    progress = data.get("progress")
    if not isinstance(progress, dict):
        return  # a checkpoint without counters (not one of the trainer's)
    try:
        most = int(data["config"]["train"]["episodes"])
    except (KeyError, TypeError, ValueError):
        most = None
    for key in ("episodes", "updates", "env_steps"):
        value = progress.get(key)
        top = most if key == "episodes" else None
        if value is None:
            continue
        if (
            isinstance(value, bool)
            or not isinstance(value, int)
            or value < 0
            or (top is not None and value > top)
        ):
            allowed = f"0..{top} (train.episodes)" if top is not None else ">= 0"
            raise CheckpointError(f"{where}: progress.{key} is {value!r}; it must be an integer in {allowed}")
    wall = progress.get("wall_s")
    if wall is not None and (isinstance(wall, bool) or not isinstance(wall, (int, float)) or wall < 0):
        raise CheckpointError(f"{where}: progress.wall_s is {wall!r}; it must be a number >= 0")


def _check_normalizers(node, name: str, where: str) -> None:
    """Running statistics (``{"mean", "var", "count"}``, :mod:`marl_aris.algo.normalizers`)
    anywhere under ``normalizers``: a variance no update gives (negative) or a count that is not
    a number > 0 is refused by name."""
    if not isinstance(node, dict):
        return
    if {"mean", "var", "count"} <= set(node):
        var, count = node["var"], node["count"]
        if isinstance(var, torch.Tensor) and not var.is_complex() and bool((var < 0).any()):
            raise CheckpointError(f"{where}: {name}.var holds negative values (a variance is >= 0)")
        if isinstance(count, bool) or not isinstance(count, (int, float)) or not count > 0:
            raise CheckpointError(f"{where}: {name}.count is {count!r}; it must be a number > 0")
        return
    for key, value in node.items():
        _check_normalizers(value, f"{name}.{key}", where)


def _leaves(node, name: str, seen: set[int] | None = None):
    """``(dotted name, value)`` of every non-container entry of a loaded checkpoint, each
    container once (a pickle may share one container among many entries, or nest one in
    itself: the walk stays as long as the file, never its expansion)."""
    seen = set() if seen is None else seen
    if isinstance(node, (dict, list, tuple)):
        if id(node) in seen:
            return
        seen.add(id(node))
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, f"{name}.{key}" if name else str(key), seen)
    elif isinstance(node, (list, tuple)):
        for i, value in enumerate(node):
            yield from _leaves(value, f"{name}[{i}]", seen)
    else:
        yield name, node


def entry(data: dict, path: str | Path, *keys: str, kind: type | None = None):
    """``data[keys[0]][keys[1]]...`` of a loaded checkpoint, or a CheckpointError naming the
    first missing part (a damaged or hand-made file); ``kind``: the type the entry must have."""
    node = data
    for depth, key in enumerate(keys):
        if not isinstance(node, dict) or key not in node:
            raise CheckpointError(
                f"checkpoint {str(path)!r} is incomplete: it has no {'.'.join(keys[: depth + 1])}"
            )
        node = node[key]
    if kind is not None and not isinstance(node, kind):
        raise CheckpointError(
            f"checkpoint {str(path)!r} is damaged: {'.'.join(keys)} is of type "
            f"{type(node).__name__}, not {kind.__name__}"
        )
    return node


def checkpoint_config(path: str | Path) -> dict:
    """The resolved config stored in a checkpoint."""
    return load_checkpoint(path)["config"]


def load_state_matching(module: torch.nn.Module, state: dict, path: str | Path, prefix: str = "") -> None:
    """Load ``state`` into ``module`` after checking that every tensor is there with its shape.

    Raises:
        CheckpointError: one line naming the first missing, unexpected or mis-shaped tensor.
    """
    where = f"checkpoint {str(path)!r} does not fit the config"
    own = module.state_dict()
    for key, tensor in own.items():
        if key not in state:
            raise CheckpointError(f"{where}: it has no {prefix}{key}")
        if not isinstance(state[key], torch.Tensor):
            raise CheckpointError(
                f"checkpoint {str(path)!r} is damaged: {prefix}{key} is of type "
                f"{type(state[key]).__name__}, not a tensor"
            )
        got = tuple(state[key].shape)
        if got != tuple(tensor.shape):
            raise CheckpointError(
                f"{where}: {prefix}{key} is {list(got)} in the checkpoint but {list(tensor.shape)} "
                "for this config (scenario sizes, agents.* or train.hidden differ from the run's)"
            )
    extra = sorted(set(state) - set(own))
    if extra:
        raise CheckpointError(f"{where}: unexpected {prefix}{extra[0]}")
    module.load_state_dict(state)
