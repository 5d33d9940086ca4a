"""From a config, a grid of values and a number of seeds to the list of training jobs.

A grid is ``{"dotted.key": [v1, v2, ...], ...}``; the jobs are the Cartesian product of its
values times the seeds, one :class:`~marl_aris.sweep.jobs.TrainJob` each. A job's name is built
from its grid values and seed (``tx_power_dbm=10__ris_elements=60__seed1``), so the same point
gets the same run folder on every call and a finished one is found again.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from marl_aris.config import Config, config_to_dict, load_config
from marl_aris.config.loader import ConfigSource, excerpt, load_yaml, shorten
from marl_aris.errors import ConfigError, UserError
from marl_aris.io import short_digest
from marl_aris.scenario.build import build_layout
from marl_aris.seeding import seed_range
from marl_aris.sweep.jobs import RUNS_DIR, TrainJob

SEED_KEY = "train.seed"
"""the config key a job's seed is written to (set by ``seeds``, never by the grid)"""
LAYOUT_KEY = "scenario.layout_seed"
"""the config key a job's layout seed is written to with ``layouts > 1``"""
_SAFE = re.compile(r"[A-Za-z0-9._+-]+")
_MAX_NAME = 200
"""longest job name (a folder name; file systems allow 255 bytes)"""


def parse_grid(items: Sequence[str]) -> dict[str, list[Any]]:
    """Parse ``["key=v1,v2", ...]`` (the ``--grid`` arguments) into ``{key: [v1, v2]}``.

    Values are YAML, split at commas outside brackets and quotes, so
    ``scenario.uav_start=[[0,35]],[[20,35]]`` gives two values.

    Raises:
        UserError: a malformed item, an empty value, a key given twice.
    """
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key or not raw.strip():
            raise UserError(f"--grid {item!r}: expected key=v1,v2,..., e.g. channel.tx_power_dbm=10,20")
        if key in grid:
            raise UserError(f"--grid {key}: given twice (put all its values in one --grid)")
        values = []
        for token in _split_top_level(raw, item):
            if not token.strip():
                raise UserError(f"--grid {item!r}: empty value in the list")
            values.append(load_yaml(token, f"--grid {shorten(key)} value {excerpt(token)}"))
        grid[key] = values
    return grid


def _split_top_level(raw: str, item: str) -> list[str]:
    """Split at commas that are not inside ``[]``, ``{}`` or quotes."""
    tokens, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(raw):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            tokens.append(raw[start:i])
            start = i + 1
    if depth != 0 or quote:
        raise UserError(f"--grid {item!r}: unbalanced brackets or quotes")
    tokens.append(raw[start:])
    return tokens


def make_jobs(
    source: ConfigSource,
    grid: Mapping[str, Sequence[Any]],
    seeds: int | Sequence[int],
    out_dir: str | Path,
    overrides: Mapping[str, Any] | Sequence[str] | None = None,
    device: str = "cpu",
    layouts: int = 1,
) -> list[TrainJob]:
    """One :class:`TrainJob` per grid point and seed (and layout), in grid order then seed order
    (then layout order).

    Every job's config is loaded and its layout built here, so a bad value stops the sweep before
    anything runs rather than failing one job.

    Args:
        source: the base config (a YAML path, a dict or a :class:`Config`).
        grid: ``{"dotted.key": [values]}``; ``{}`` gives one point (the base config).
        seeds: N for seeds ``train.seed + 0 .. N-1`` of the base config, or the seeds themselves.
        out_dir: the sweep folder; job ``name`` runs in ``out_dir/runs/name``.
        overrides: applied to the base config before the grid (as ``--set``).
        device: ``cpu``, ``cuda`` or ``auto`` (resolved where the job runs).
        layouts: N > 1 repeats every grid point and seed over the layout seeds
            ``scenario.layout_seed + 0 .. N-1`` of the base config (job names end in
            ``__layout<seed>``); the layouts are not grid values, so the aggregate of a point is
            over layouts x seeds (layouts as a sample of the scenario, not a parameter).

    Raises:
        ConfigError: an unknown key or a bad value, naming the grid key; ``train.seed`` (or, with
            layouts, ``scenario.layout_seed``) in the grid; two points with the same job name.
    """
    base = load_config(source, overrides)
    if SEED_KEY in grid:
        raise ConfigError(f"grid key {SEED_KEY!r}: give seeds with --seeds, not as a grid key")
    if layouts < 1:
        raise UserError(f"--layouts must be >= 1, got {layouts}")
    if layouts > 1 and LAYOUT_KEY in grid:
        raise ConfigError(f"grid key {LAYOUT_KEY!r}: give layouts with --layouts or as a grid key, not both")
    layout_seeds = seed_range(base.scenario.layout_seed, layouts) if layouts > 1 else [None]
    for key, values in grid.items():
        if not values:
            raise ConfigError(f"grid key {key!r}: no values")
        for value in values:
            _point_config(base, {key: value}, f"grid {key}={value!r}")
    if isinstance(seeds, int):
        if seeds < 1:
            raise UserError(f"--seeds must be >= 1, got {seeds}")
        seeds = seed_range(base.train.seed, seeds)
    runs = Path(out_dir) / RUNS_DIR
    keys = list(grid)
    jobs: list[TrainJob] = []
    seen: dict[str, dict] = {}
    for combo in itertools.product(*(grid[k] for k in keys)):
        point = dict(zip(keys, combo))
        where = "grid point " + ", ".join(f"{k}={v!r}" for k, v in point.items())
        cfg = _point_config(base, point, where)
        params = {k: _get_dotted(cfg, k) for k in keys}  # canonical types (10 -> 10.0 for floats)
        for seed in seeds:
            for ls in layout_seeds:
                job_cfg = load_config(cfg, {SEED_KEY: int(seed)})
                name = job_name(params, int(seed))
                if ls is not None:
                    job_cfg = _point_config(job_cfg, {LAYOUT_KEY: ls}, f"{where}, layout seed {ls}")
                    name += f"__layout{ls}"
                if name in seen:
                    raise ConfigError(f"grid points {seen[name]} and {params} give the same job {name!r}")
                seen[name] = params
                jobs.append(TrainJob(name, job_cfg, runs / name, params, device))
    return jobs


def _point_config(base: Config, point: Mapping[str, Any], where: str) -> Config:
    """The base config with ``point`` applied and its layout built, or a ConfigError saying where."""
    try:
        cfg = load_config(base, dict(point))
        build_layout(cfg.scenario)
    except UserError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return cfg


def _get_dotted(cfg: Config, key: str) -> Any:
    node: Any = config_to_dict(cfg)
    for part in key.split("."):
        node = node[part]
    return node


def job_name(params: Mapping[str, Any], seed: int) -> str:
    """A stable folder name for a grid point and seed: ``key=value`` parts (sorted by key, the
    last component of the key unless two keys share it) then ``seed<N>``, joined by ``__``.

    A value that is not a plain token (a list, text with spaces) is written as its safe
    characters plus a hash of its YAML, so different values never share a name.
    """
    keys = sorted(params)
    last = [k.rsplit(".", 1)[-1] for k in keys]
    short = {k: (s if last.count(s) == 1 else k) for k, s in zip(keys, last)}
    parts = [f"{short[k]}={_format_value(params[k])}" for k in keys] + [f"seed{seed}"]
    name = "__".join(parts)
    if len(name) > _MAX_NAME:
        name = name[: _MAX_NAME - 9] + "-" + short_digest(name)
    return name


def _format_value(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return yaml.safe_dump(value).split("\n")[0]  # true / false / null
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    text = (
        str(value)
        if isinstance(value, (int, float, str))
        else yaml.safe_dump(value, default_flow_style=True).strip()
    )
    if _SAFE.fullmatch(text):
        return text
    safe = "_".join(_SAFE.findall(text))[:40]
    return f"{safe}-{short_digest(text)}" if safe else short_digest(text)
