"""Checkpoint files: one ``torch.save`` dict, written atomically.

Format ``marl_aris.checkpoint.v1``: ``{"format", "config" (resolved config dict), ...}``; the
trainer adds model and optimiser state. Loading never trusts a file blindly: a missing, truncated
or foreign file is a :class:`~marl_aris.errors.CheckpointError` naming it.
"""

from __future__ import annotations

import io
from pathlib import Path

import torch

from marl_aris.errors import CheckpointError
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
    return data


def entry(data: dict, path: str | Path, *keys: str, kind: type | None = None):
    """``data[keys[0]][keys[1]]...`` of a loaded checkpoint, or a CheckpointError naming the
    first missing part (a damaged or hand-made file); ``kind``: the type the entry must have."""
    node = data
    for depth, key in enumerate(keys):
        if not isinstance(node, dict) or key not in node:
            raise CheckpointError(f"checkpoint {str(path)!r} is incomplete: it has no "
                                  f"{'.'.join(keys[:depth + 1])}")
        node = node[key]
    if kind is not None and not isinstance(node, kind):
        raise CheckpointError(f"checkpoint {str(path)!r} is damaged: {'.'.join(keys)} is of type "
                              f"{type(node).__name__}, not {kind.__name__}")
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
            raise CheckpointError(f"checkpoint {str(path)!r} is damaged: {prefix}{key} is of type "
                                  f"{type(state[key]).__name__}, not a tensor")
        got = tuple(state[key].shape)
        if got != tuple(tensor.shape):
            raise CheckpointError(
                f"{where}: {prefix}{key} is {list(got)} in the checkpoint but {list(tensor.shape)} "
                "for this config (scenario sizes, agents.* or train.hidden differ from the run's)")
    extra = sorted(set(state) - set(own))
    if extra:
        raise CheckpointError(f"{where}: unexpected {prefix}{extra[0]}")
    module.load_state_dict(state)
