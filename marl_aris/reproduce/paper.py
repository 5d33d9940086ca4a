"""``reproduce paper``: the paper's Figs. 2-5 from one call (docs/design.md, "At the command line").

Order of work, each step resumable:

1. the baselines at every point and seed (exhaustive search, closed form, no RIS), each result in
   its own file (:mod:`marl_aris.reproduce.results`);
2. every MO-PPO training run (the variants of :data:`~marl_aris.reproduce.points.METHODS`) through
   the sweep machinery, which skips finished runs (:mod:`marl_aris.reproduce.jobs`);
3. the trained methods' evaluations from their checkpoints, and the diagnosis of MO-PPO's gap
   to exhaustive search (:mod:`marl_aris.reproduce.diagnosis`);
4. CSVs, PNGs, ``summary.md`` and ``results.json`` from all results
   (:mod:`marl_aris.reproduce.figures`, :mod:`marl_aris.reproduce.tables`).
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from marl_aris.config import Config
from marl_aris.io import atomic_write_text
from marl_aris.reproduce import figures
from marl_aris.reproduce.diagnosis import diagnose
from marl_aris.reproduce.jobs import run_dir, run_info, train_all, training_jobs
from marl_aris.reproduce.points import FIG2_METHODS, METHODS, PAPER_POINT, Budget
from marl_aris.reproduce.results import baseline_config, evaluate_cell
from marl_aris.reproduce.tables import (
    FINAL_FRACTION,
    Cell,
    Cells,
    Finding,
    findings,
    summary_markdown,
)
from marl_aris.run_dir import is_finished, read_metrics
from marl_aris.scenario.build import build_layout
from marl_aris.sweep.aggregate import ci95_t

log = logging.getLogger("marl_aris.reproduce")

SMOOTH_EPISODES = 25
"""Fig. 2 plots the trailing mean over this many training episodes (1/30 of N = 750)"""
SUMMARY_NAME = "summary.md"
RESULTS_NAME = "results.json"


@dataclass
class Report:
    """What :func:`reproduce_paper` produced."""

    out: Path
    """the output folder"""
    findings: list[Finding]
    """the paper's claims checked on the data"""
    failed: list[str]
    """training runs that failed (their cells are missing from the figures)"""
    wall_s: float
    """seconds this call took"""


def _finite(x: float) -> float | None:
    """JSON has no NaN: a missing statistic is null."""
    return None if math.isnan(x) else x


def training_curve(rdir: Path) -> np.ndarray | None:
    """The per-episode training reward of a finished run (``metrics.csv``), None if unfinished."""
    if not is_finished(rdir):
        return None
    return np.array([float(row["reward"]) for row in read_metrics(rdir)])


def _evaluate(
    base: Config, budget: Budget, out: Path, device: torch.device, cells: Cells, trained: bool
) -> None:
    for method, point in budget.cells():
        if METHODS[method].trained != trained:
            continue
        cell = cells.setdefault((method, point), Cell(method, point))
        for seed in range(budget.seeds):
            tic = time.perf_counter()
            res = evaluate_cell(base, method, point, seed, budget, out, device)
            if res is None:
                cell.missing += 1
                continue
            cell.results.append(res)
            log.info(
                "%s %s seed %d: sum rate %.3f, episode reward %.1f (%.1f s)",
                method,
                point.key,
                seed,
                res["mean_sum_rate"],
                res["mean_reward"],
                time.perf_counter() - tic,
            )


def reproduce_paper(
    out: str | Path,
    budget: Budget,
    base: Config,
    device: torch.device,
    backend: str = "local",
    workers: int | None = None,
) -> Report:
    """Run (or resume) the reproduction into ``out`` and write its files.

    Args:
        out: output folder.
        budget: :data:`~marl_aris.reproduce.points.FULL` or ``QUICK`` (or a smaller one in tests).
        base: the paper config (``configs/paper.yaml``) every method starts from.
        device: torch device of evaluation and training.
        backend, workers: of :func:`marl_aris.sweep.run_jobs` for the training runs.
    """
    out = Path(out)
    tic = time.perf_counter()
    cells: Cells = {}
    _evaluate(base, budget, out, device, cells, trained=False)
    jobs = training_jobs(base, budget, out, device.type)
    log.info("%d training runs (%d episodes each)", len(jobs), budget.train_episodes)
    results = train_all(jobs, backend, workers)
    _evaluate(base, budget, out, device, cells, trained=True)

    curves = {
        m: [
            c
            for s in range(budget.seeds)
            if (c := training_curve(run_dir(out, m, PAPER_POINT, s))) is not None
        ]
        for m in FIG2_METHODS
    }
    finals = {}
    for m, cs in curves.items():
        if cs:
            tails = [float(c[-max(1, round(FINAL_FRACTION * len(c))) :].mean()) for c in cs]
            finals[m] = (float(np.mean(tails)), ci95_t(tails))
    layout = build_layout(baseline_config(base, PAPER_POINT, budget).scenario)
    mo = cells.get(("mo_ppo", PAPER_POINT))
    ex = cells.get(("exhaustive", PAPER_POINT))
    # Fig. 5 shows one trained policy: the first seed that finished
    trajectory = (
        {**mo.results[0]["trajectory"], "seed": mo.results[0]["settings"]["seed"]}
        if mo and mo.results
        else None
    )
    figures.fig2(out, curves, cells, SMOOTH_EPISODES)
    figures.fig3(out, cells, budget)
    figures.fig4(out, cells, budget)
    figures.fig5(out, layout, trajectory, ex.results[0]["trajectory"] if ex and ex.results else None)

    diagnoses = [d for s in range(budget.seeds) if (d := diagnose(out, s, budget, device)) is not None]
    found = findings(cells, budget, curves, SMOOTH_EPISODES)
    info, failed = run_info(results, tic)
    atomic_write_text(
        out / SUMMARY_NAME, summary_markdown(cells, budget, found, finals, trajectory, diagnoses, info)
    )
    atomic_write_text(
        out / RESULTS_NAME,
        json.dumps(
            {
                "budget": asdict(budget),
                "run": info,
                "failed_runs": failed,
                "findings": [asdict(f) for f in found],
                "cells": [
                    {
                        "method": c.method,
                        "tx_power_dbm": c.point.tx_power_dbm,
                        "ris_elements": c.point.ris_elements,
                        "seeds": len(c.results),
                        "missing": c.missing,
                        **{
                            k: dict(zip(("mean", "ci95"), map(_finite, c.stat(k))))
                            for k in ("mean_reward", "mean_sum_rate")
                        },
                    }
                    for c in cells.values()
                ],
            },
            indent=2,
        ),
    )
    return Report(out, found, failed, info["wall_s"])
