"""The MO-PPO training runs of ``reproduce paper``, handed to the sweep machinery.

One :class:`~marl_aris.sweep.TrainJob` per trained method, point and seed (the paper config's
training schedule, ``train.episodes`` from the budget), in
``OUT/runs/<method>/<point>/seed<s>``; :func:`marl_aris.sweep.run_jobs` skips the runs that
already hold a ``summary.json`` (resumability), resumes interrupted ones from their checkpoints,
and reports a failing run without stopping the others.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from marl_aris.config import Config, load_config
from marl_aris.reproduce.points import METHODS, Budget, Point
from marl_aris.sim.noise import PREFETCH_MIN_ENVS
from marl_aris.sweep import JobResources, JobResult, TrainJob, run_jobs

log = logging.getLogger("marl_aris.reproduce")


def run_dir(out: Path, method: str, point: Point, seed: int) -> Path:
    """The run folder of one training run."""
    return out / "runs" / method / point.key / f"seed{seed}"


def training_config(base: Config, method: str, point: Point, seed: int, budget: Budget) -> Config:
    """The paper config at ``point`` with the method's switches, the budget and the seed."""
    m = METHODS[method]
    assert m.trained, f"{method} is not trained"
    return load_config(
        base,
        {
            **point.overrides,
            **m.overrides,
            "train.episodes": budget.train_episodes,
            "train.seed": seed,
        },
    )


def training_jobs(base: Config, budget: Budget, out: Path, device: str) -> list[TrainJob]:
    """Every training run the budget's trained (method, point) cells need, seeds innermost."""
    jobs = []
    for method, point in budget.cells():
        if not METHODS[method].trained:
            continue
        for seed in range(budget.seeds):
            cfg = training_config(base, method, point, seed, budget)
            name = f"{method}_{point.key}_seed{seed}"
            params = {
                "method": method,
                "tx_power_dbm": point.tx_power_dbm,
                "ris_elements": point.ris_elements,
            }
            jobs.append(TrainJob(name, cfg, run_dir(out, method, point, seed), params, device))
    return jobs


def job_resources(jobs: list[TrainJob]) -> JobResources | None:
    """One core per CPU job that steps fewer environments than the simulator's noise-prefetch
    threshold (no noise thread, :data:`marl_aris.sim.noise.PREFETCH_MIN_ENVS`); otherwise None,
    the sweep's default (a core for the noise thread as well)."""
    if all(j.device == "cpu" and j.config.train.num_envs < PREFETCH_MIN_ENVS for j in jobs):
        return JobResources(num_cpus=1.0)
    return None


def train_all(jobs: list[TrainJob], backend: str = "local", workers: int | None = None) -> list[JobResult]:
    """Run the jobs that have not finished (:func:`marl_aris.sweep.run_jobs`), logging each
    result as it arrives; failed runs come back as ``failed`` results."""

    def report(res: JobResult) -> None:
        if res.status == "failed":
            log.warning("training %s failed: %s (see %s)", res.job.name, res.error, res.job.run_dir)
        else:
            log.info("training %s %s (%.0f s)", res.job.name, res.status, res.wall_s)

    return run_jobs(
        jobs, backend=backend, max_workers=workers, resources=job_resources(jobs), on_result=report
    )


def run_info(results: list[JobResult], tic: float) -> tuple[dict, list[str]]:
    """The run facts a study's summary reports, and the names of the failed training jobs.

    Args:
        results: the training results of this call (:func:`train_all`).
        tic: ``time.perf_counter()`` at the call's start.

    Returns:
        ``(info, failed)``: info holds ``finished`` (local time), ``wall_s`` and the counts of
        ``trained``, ``skipped`` (finished in an earlier call) and ``failed`` jobs.
    """
    failed = [r.job.name for r in results if r.status == "failed"]
    info = {
        "finished": time.strftime("%Y-%m-%d %H:%M"),
        "wall_s": time.perf_counter() - tic,
        "trained": sum(r.status == "done" for r in results),
        "skipped": sum(r.status == "skipped" for r in results),
        "failed": len(failed),
    }
    return info, failed
