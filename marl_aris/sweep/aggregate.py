"""The sweep's result files: ``results.csv`` (a row per job) and ``aggregate.csv`` (a row per
grid point, mean and 95% confidence interval over its seeds).

Metric columns are :func:`~marl_aris.sweep.jobs.run_metrics` of each run: the numeric entries
of its ``summary.json`` and the last-tenth means of its per-episode ``metrics.csv`` columns. The
confidence interval is Student's t interval of the mean over the finished seeds,
``t_{0.975, n-1} s / sqrt(n)`` (a handful of seeds is too few for the normal approximation); it
is left empty for a single seed.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from marl_aris.io import atomic_write_text
from marl_aris.sweep.jobs import JobResult

RESULTS_NAME = "results.csv"
"""a row per job"""
AGGREGATE_NAME = "aggregate.csv"
"""a row per grid point"""
JOB_COLUMNS = ("name", "seed", "status", "error", "wall_s", "backend", "host", "run_dir")
"""the fixed columns of results.csv (the grid values come after ``name``, metrics last)"""
_T975 = (
    12.706,
    4.303,
    3.182,
    2.776,
    2.571,
    2.447,
    2.365,
    2.306,
    2.262,
    2.228,
    2.201,
    2.179,
    2.160,
    2.145,
    2.131,
    2.120,
    2.110,
    2.101,
    2.093,
    2.086,
    2.080,
    2.074,
    2.069,
    2.064,
    2.060,
    2.056,
    2.052,
    2.048,
    2.045,
    2.042,
)
"""0.975 quantiles of Student's t for 1..30 degrees of freedom (standard tables)"""
_Z975 = 1.959963984540054


def t975(df: int) -> float:
    """The 0.975 quantile of Student's t with ``df`` degrees of freedom: the table up to 30, the
    Cornish-Fisher expansion beyond (error < 1e-4 there)."""
    if df < 1:
        raise ValueError(f"degrees of freedom must be >= 1, got {df}")
    if df <= len(_T975):
        return _T975[df - 1]
    z = _Z975
    return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)


def ci95_t(values: Sequence[float]) -> float:
    """Half-width of the 95% t confidence interval of the mean (NaN for fewer than 2 values)."""
    n = len(values)
    if n < 2:
        return math.nan
    return t975(n - 1) * float(np.std(values, ddof=1)) / math.sqrt(n)


def _param_keys(results: Iterable[JobResult]) -> list[str]:
    keys: dict[str, None] = {}
    for r in results:
        keys.update(dict.fromkeys(r.job.params))
    return list(keys)


def _metric_keys(results: Iterable[JobResult], taken: set[str]) -> list[str]:
    keys: dict[str, None] = {}
    for r in results:
        keys.update(dict.fromkeys(k for k in r.metrics if k not in taken))
    return list(keys)


def _cell(value: Any) -> Any:
    """A grid value as a CSV cell: numbers and text as they are, lists and null as YAML."""
    if isinstance(value, (int, float, str)) and not isinstance(value, bool):
        return value
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


def _csv(columns: Sequence[str], rows: Iterable[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()})
    return buf.getvalue()


def results_table(results: Sequence[JobResult]) -> tuple[list[str], list[dict]]:
    """Columns and rows of results.csv: name, grid values, seed, status, error, wall_s, backend,
    host, run_dir, then every metric of the summaries (empty where a job has none)."""
    params = _param_keys(results)
    metrics = _metric_keys(results, set(params) | set(JOB_COLUMNS) | {"layout_seed"})
    # several layouts per grid point (``sweep --layouts``): say which layout each run had
    layouts = (
        len({r.job.config.scenario.layout_seed for r in results}) > 1 and "scenario.layout_seed" not in params
    )
    fixed = [JOB_COLUMNS[1], *(["layout_seed"] if layouts else []), *JOB_COLUMNS[2:]]
    columns = ["name", *params, *fixed, *metrics]
    rows = []
    for r in results:
        row: dict[str, Any] = {"name": r.job.name}
        row.update({k: _cell(r.job.params[k]) if k in r.job.params else "" for k in params})
        if layouts:
            row["layout_seed"] = r.job.config.scenario.layout_seed
        row.update(
            seed=r.job.seed,
            status=r.status,
            error=r.error,
            wall_s=round(r.wall_s, 3),
            backend=r.backend,
            host=r.host,
            run_dir=str(r.job.run_dir),
        )
        row.update({k: r.metrics.get(k, "") for k in metrics})
        rows.append(row)
    return columns, rows


def aggregate_table(results: Sequence[JobResult]) -> tuple[list[str], list[dict]]:
    """Columns and rows of aggregate.csv: the grid values, ``seeds`` (finished runs: seeds x
    layouts with ``sweep --layouts``), ``failed``, then ``<metric>_mean`` and ``<metric>_ci95``
    for every metric, over the finished runs."""
    params = _param_keys(results)
    metrics = _metric_keys(results, set(params) | set(JOB_COLUMNS))
    groups: dict[tuple, list[JobResult]] = {}
    for r in results:
        key = tuple(yaml.safe_dump(r.job.params.get(k)) for k in params)
        groups.setdefault(key, []).append(r)
    columns = [*params, "seeds", "failed"]
    for m in metrics:
        columns += [f"{m}_mean", f"{m}_ci95"]
    rows = []
    for members in groups.values():
        first = members[0].job.params
        ok = [r for r in members if r.status != "failed"]
        row: dict[str, Any] = {k: _cell(first[k]) if k in first else "" for k in params}
        row.update(seeds=len(ok), failed=len(members) - len(ok))
        for m in metrics:
            vals = [r.metrics[m] for r in ok if m in r.metrics]
            row[f"{m}_mean"] = float(np.mean(vals)) if vals else math.nan
            row[f"{m}_ci95"] = ci95_t(vals)
        rows.append(row)
    return columns, rows


def write_results(results: Sequence[JobResult], out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``results.csv`` and ``aggregate.csv`` into ``out_dir`` atomically; return the paths."""
    out = Path(out_dir)
    paths = out / RESULTS_NAME, out / AGGREGATE_NAME
    for path, table in zip(paths, (results_table(results), aggregate_table(results))):
        atomic_write_text(path, _csv(*table))
    return paths
