"""The on-disk cache of searched results that depend only on the layout and the config: the
``los`` baseline's constant lambdas (:func:`cached_lambdas`) and exhaustive-search plans
(``baselines/exhaustive.py``).

Every entry lives under :func:`cache_root` (``$MARL_ARIS_CACHE``, default
``~/.cache/marl_aris``), is named by a digest of what it was computed from (layout, config, code
version; :func:`code_version`), is written atomically (:func:`marl_aris.io.atomic_write_bytes`)
and is checked before it is used: a stale, altered or damaged file is recomputed and replaced
(one warning line says why), and a cache that cannot be written means no cache, not a failure.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import logging
import os
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from marl_aris.config import Config, config_to_dict
from marl_aris.io import atomic_write_bytes
from marl_aris.scenario.layout import Layout

log = logging.getLogger("marl_aris.cache")

CACHE_ENV = "MARL_ARIS_CACHE"
"""environment variable naming the cache folder"""
CODE_SOURCES = ("physics", "scenario", "sim")
"""sub-packages of marl_aris whose code every cached result depends on"""
KEY_CHARS = 20
"""hex digits of a digest in a cache file's name (the whole digest is stored inside)"""


def cache_root() -> Path:
    """``$MARL_ARIS_CACHE``, default ``~/.cache/marl_aris``."""
    return Path(os.environ.get(CACHE_ENV, Path.home() / ".cache" / "marl_aris"))


def code_version(*extra: Path) -> str:
    """SHA-256 of the package version, the source of :data:`CODE_SOURCES` and of ``extra``
    files (the module that computes the result): a change to any of them is a new entry."""
    root = sys.modules[__name__.partition(".")[0]]  # the package root: Python imports it first
    package = Path(__file__).resolve().parent
    files = sorted(f for sub in CODE_SOURCES for f in (package / sub).glob("*.py"))
    h = hashlib.sha256(root.__version__.encode())
    for f in [*files, *extra]:
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def layout_inputs(layout: Layout) -> dict:
    """The layout's positions and clusters as JSON-able lists (part of a digest)."""
    return {
        k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in dataclasses.asdict(layout).items()
    }


class DamagedEntry(Exception):
    """A cache file that cannot be used; the message says why."""


def expect(ok: bool, what: str) -> None:
    """Raise :class:`DamagedEntry` with ``what`` unless ``ok``."""
    if not ok:
        raise DamagedEntry(what)


def load_entry(path: Path, fmt: str, digest: str) -> dict:
    """The dict of a cache file of format ``fmt`` computed from ``digest``.

    Raises:
        DamagedEntry: unreadable, another format, or another digest.
    """
    try:
        data = torch.load(path, weights_only=True)
    except Exception as exc:  # torch raises many types (and long messages) for a damaged file
        raise DamagedEntry(f"unreadable as a torch file: {type(exc).__name__}") from None
    expect(isinstance(data, dict) and data.get("format") == fmt, "not an entry of this release")
    expect(data.get("digest") == digest, "computed from another layout, config or code version")
    return data


def store_entry(path: Path, data: dict, what: str) -> None:
    """Write ``data`` to ``path`` atomically; a cache that cannot be written is no cache (one
    warning line), not a failure."""
    buf = io.BytesIO()
    torch.save(data, buf)
    try:
        atomic_write_bytes(path, buf.getvalue())
    except OSError as exc:
        log.warning(
            "%s: cannot write the cache %s (%s); running without it",
            what,
            exc.filename or path,
            exc.strerror or exc,
        )


# ---------------------------------------------------------------------------------------------
# the los baseline's constant lambdas
# ---------------------------------------------------------------------------------------------

LAMBDA_FORMAT = "marl_aris.los_lambdas.v1"
"""``format`` entry of a lambda cache file: ``{"format", "digest", "lam"}``"""
LAMBDA_BASELINE_KEYS = (
    "lam_grid_step",
    "los_search_episodes",
    "los_search_cells_slots",
    "los_search_seed",
    "los_path",
)
"""the ``baseline`` keys the lambda search reads (its co-phasing targets,
``system.cophase_targets``, are in the ``system`` section)"""


def lambda_digest(cfg: Config, layout: Layout, moves: torch.Tensor | None, device: str, source: Path) -> str:
    """SHA-256 of what the LOS lambda search is computed from: the layout, the config sections
    that decide the slots' rewards (``scenario``, ``channel``, ``system``, ``agents.phase_mode``),
    the search's ``baseline`` keys (:data:`LAMBDA_BASELINE_KEYS`), the path's moves, the device
    type, :data:`LAMBDA_FORMAT` and the code version (with ``source``, the search's module)."""
    d = config_to_dict(cfg)
    inputs = {k: d[k] for k in ("scenario", "channel", "system")}
    inputs["baseline"] = {k: d["baseline"][k] for k in LAMBDA_BASELINE_KEYS}
    inputs["phase_mode"] = d["agents"]["phase_mode"]
    inputs["layout"] = layout_inputs(layout)
    inputs["moves"] = None if moves is None else moves.tolist()
    inputs.update(device=torch.device(device).type, format=LAMBDA_FORMAT, code=code_version(source))
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


def lambda_path(digest: str) -> Path:
    """``<cache root>/los_lambdas/<digest>.pt``."""
    return cache_root() / "los_lambdas" / f"{digest[:KEY_CHARS]}.pt"


def check_lambdas(lam, clustered: torch.Tensor, step: float, dtype: torch.dtype) -> torch.Tensor:
    """A cached lambda vector checked: ``[I]`` of ``dtype``, 0 exactly at the BSs outside every
    cluster (``clustered [I]`` bool) and on the grid ``0.5 + j step``, 0 < j < 0.5 / step,
    elsewhere (as :class:`~marl_aris.physics.power.LambdaSearch` makes it).

    Raises:
        DamagedEntry: the first check that fails.
    """
    I = clustered.shape[0]
    expect(isinstance(lam, torch.Tensor), "lam is not a tensor")
    expect(
        lam.dtype == dtype and tuple(lam.shape) == (I,),
        f"lam is {lam.dtype} {list(lam.shape)}, not {dtype} [{I}]",
    )
    expect(bool(torch.isfinite(lam).all()), "lam is not finite")
    J = int(round(0.5 / step))
    j = torch.round((lam.double() - 0.5) / step).long()
    on_grid = (0.5 + j.to(dtype) * step) == lam
    inside = (j >= 1) & (j <= J - 1)
    expect(
        bool(torch.where(clustered, on_grid & inside, lam == 0).all()),
        "lam is not on the lambda grid (0 outside every cluster)",
    )
    return lam


def cached_lambdas(
    cfg: Config,
    layout: Layout,
    moves: torch.Tensor | None,
    device: torch.device | str,
    clustered: torch.Tensor,
    dtype: torch.dtype,
    source: Path,
    compute: Callable[[], torch.Tensor],
) -> torch.Tensor:
    """The LOS lambda constants ``[I]`` of ``cfg``: from the cache when a checked entry
    (:func:`check_lambdas`) exists for this layout, config, path and code, else ``compute()``,
    stored for the next run, its evaluations and ``los``."""
    digest = lambda_digest(cfg, layout, moves, str(device), source)
    path = lambda_path(digest)
    step = cfg.baseline.lam_grid_step
    if path.exists():
        try:
            data = load_entry(path, LAMBDA_FORMAT, digest)
            return check_lambdas(data.get("lam"), clustered.cpu(), step, dtype).to(device)
        except DamagedEntry as exc:
            log.warning("los lambdas: ignoring the cached lambdas %s (%s); searching again", path, exc)
    lam = compute()
    store_entry(path, {"format": LAMBDA_FORMAT, "digest": digest, "lam": lam.detach().cpu()}, "los lambdas")
    return lam
