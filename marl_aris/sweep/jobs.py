"""Training jobs and :func:`run_jobs`, which runs them on a local process pool or on Ray.

A :class:`TrainJob` is one training run: a resolved config (its seed included), a run folder and
the grid values that produced it. :func:`run_jobs` skips every job whose run folder already holds
a ``summary.json`` (a finished run), submits the others to a backend, and returns one
:class:`JobResult` per job. A job that raises is recorded as ``failed`` with its error (the
traceback goes to ``error.txt`` in its run folder) and the other jobs go on; a job interrupted
part-way resumes from its checkpoint the next time.

Backends (the interface in :mod:`marl_aris.sweep.backend`; :mod:`marl_aris.sweep.local`,
:mod:`marl_aris.sweep.ray_backend`):

* ``local``: a fresh ``spawn`` process per job, scheduled by a ``concurrent.futures`` thread
  pool sized to the cores of this machine divided by the cores a job occupies;
* ``ray``: a Ray task per job (``ray.init()`` starts a local instance, or ``address`` connects to
  a running cluster) with the job's CPU and GPU needs as the task's resources; every worker must
  have ``marl_aris`` installed and see the run folders (a shared file system on a cluster).
"""

from __future__ import annotations

import json
import logging
import socket
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from marl_aris.config import Config, config_to_dict, load_config
from marl_aris.errors import UserError
from marl_aris.io import atomic_write_text
from marl_aris.run_dir import CONFIG_NAME, ERROR_NAME, JOB_INFO_NAME, read_metrics, read_summary, write_json
from marl_aris.runlock import RunFolderBusy, hold_run_folder
from marl_aris.sweep.backend import Backend, BackendName, JobResources

log = logging.getLogger("marl_aris.sweep")

RUNS_DIR = "runs"
"""sub-folder of a sweep folder that holds one run folder per job"""
CURVE_COUNTERS = ("episode", "env_steps", "wall_s")
"""columns of metrics.csv that count progress rather than measure the policy"""

Status = Literal["done", "skipped", "failed"]


@dataclass(frozen=True)
class TrainJob:
    """One training run of a sweep."""

    name: str
    """stable identity (grid values and seed, see :func:`~marl_aris.sweep.grid.job_name`); also
    the run folder's name"""
    config: Config
    """resolved config of the run, grid values and ``train.seed`` applied"""
    run_dir: Path
    """the run folder: ``config.yaml``, ``metrics.csv``, checkpoints, ``summary.json``"""
    params: Mapping[str, Any] = field(default_factory=dict)
    """the grid values of the job, ``{"dotted.key" or label: value}`` (columns of results.csv)"""
    device: str = "cpu"
    """``cpu``, ``cuda`` or ``auto`` (cuda when the worker that runs it sees a GPU)"""

    @property
    def seed(self) -> int:
        """``train.seed`` of the job."""
        return self.config.train.seed


@dataclass
class JobResult:
    """The outcome of one job of :func:`run_jobs`."""

    job: TrainJob
    """the job"""
    status: Status
    """``done`` (ran in this call), ``skipped`` (finished in an earlier call, not rerun) or
    ``failed``"""
    summary: dict | None = None
    """the run's ``summary.json`` (None when failed)"""
    error: str = ""
    """one line, ``ExceptionType: message``, when failed"""
    wall_s: float = 0.0
    """seconds the job ran (for a skipped job: in the call that ran it)"""
    backend: str = ""
    """backend that ran it (for a skipped job: the one that ran it first)"""
    host: str = ""
    """host name of the machine that ran it"""
    metrics: dict[str, float] = field(default_factory=dict)
    """:func:`run_metrics` of the finished run (empty when failed)"""


JobFn = Callable[[TrainJob], dict]
"""``job_fn(job) -> summary``: trains ``job`` into ``job.run_dir`` (writing its ``summary.json``);
must be a module-level function so it can be sent to another process"""


def train_job(job: TrainJob) -> dict:
    """The default job: :func:`marl_aris.train.trainer.train` into the run folder, resuming from
    its checkpoint when an earlier call was interrupted (from scratch without one); no progress
    bar."""
    from marl_aris.device import resolve_device
    from marl_aris.train.trainer import train

    device = resolve_device(job.device, job.config)  # also 1 intra-op thread on the CPU
    return train(job.config, job.run_dir, resume=True, device=device, progress=False)


def execute(job_fn: JobFn, job: TrainJob, backend: str) -> JobResult:
    """Run one job where the backend placed it, holding its run folder's lock
    (:mod:`marl_aris.runlock`) throughout; an exception becomes a ``failed`` result, and so does
    a run folder in use by another process (left untouched: not even ``error.txt`` is written)."""
    try:
        with hold_run_folder(job.run_dir):
            return _execute(job_fn, job, backend)
    except RunFolderBusy as exc:
        return JobResult(job, "failed", None, _one_line(exc), 0.0, backend, socket.gethostname())


def _execute(job_fn: JobFn, job: TrainJob, backend: str) -> JobResult:
    host = socket.gethostname()
    start = time.perf_counter()
    try:
        summary = job_fn(job)
    except Exception as exc:
        wall_s = time.perf_counter() - start
        text = traceback.format_exc()
        try:
            atomic_write_text(job.run_dir / ERROR_NAME, text)
        except OSError:  # the run folder itself is unusable; the error line still says why
            pass
        return JobResult(job, "failed", None, _one_line(exc), wall_s, backend, host)
    wall_s = time.perf_counter() - start
    info = {
        "name": job.name,
        "backend": backend,
        "host": host,
        "wall_s": wall_s,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    write_json(job.run_dir / JOB_INFO_NAME, info)
    (job.run_dir / ERROR_NAME).unlink(missing_ok=True)
    return JobResult(job, "done", summary, "", wall_s, backend, host, run_metrics(summary, job.run_dir))


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def finished_result(job: TrainJob) -> JobResult | None:
    """A ``skipped`` result when the job's run folder holds a readable ``summary.json``."""
    summary = read_summary(job.run_dir)
    if summary is None:
        return None
    try:
        info = json.loads((job.run_dir / JOB_INFO_NAME).read_text())
    except (OSError, ValueError):
        info = {}
    return JobResult(
        job,
        "skipped",
        summary,
        "",
        float(info.get("wall_s", 0.0)),
        str(info.get("backend", "")),
        str(info.get("host", "")),
        run_metrics(summary, job.run_dir),
    )


def run_metrics(summary: dict | None, run_dir: Path) -> dict[str, float]:
    """What results.csv reports of a finished run.

    The numeric entries of its summary (nested keys joined with ``.``; text and booleans left
    out), and for every per-episode column of its ``metrics.csv`` (reward, sum_rate, rate_<user>,
    qos_violations, safety_violations) ``<column>_last_tenth``: the mean over the last tenth of
    the training episodes, the trained policy's level (the trainer's ``reward_last_tenth`` rule).
    """
    out = _flatten(summary or {})
    rows = read_metrics(run_dir)
    tail = rows[-max(1, len(rows) // 10) :] if rows else []
    for column in tail[0] if tail else {}:
        if column in CURVE_COUNTERS:
            continue
        try:
            values = [float(r[column]) for r in tail]
        except (TypeError, ValueError):
            continue
        out.setdefault(f"{column}_last_tenth", sum(values) / len(values))
    return out


def _flatten(d: dict, prefix: str = "") -> dict[str, float]:
    out: dict[str, float] = {}
    for key, value in d.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out[f"{prefix}{key}"] = float(value)
    return out


def check_run_dir(job: TrainJob) -> None:
    """Refuse a run folder that holds a run of a different config (a reused sweep folder).

    ``train.device`` may differ: where a run trained does not change what it is.

    Raises:
        UserError: naming the run folder and the first key that differs.
    """
    path = job.run_dir / CONFIG_NAME
    if not path.is_file():
        return
    try:
        old = config_to_dict(load_config(path))
    except UserError as exc:
        raise UserError(f"run folder {str(job.run_dir)!r}: {exc}") from None
    new = config_to_dict(job.config)
    for d in (old, new):
        d["train"].pop("device", None)
    key = _first_difference(old, new)
    if key is not None:
        raise UserError(
            f"run folder {str(job.run_dir)!r} holds a run with a different config ({key}: "
            f"{_dotted(old, key)!r} there, {_dotted(new, key)!r} now); use another --out"
        )


def _first_difference(a: dict, b: dict, prefix: str = "") -> str | None:
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            sub = _first_difference(va, vb, f"{prefix}{k}.")
            if sub is not None:
                return sub
        elif va != vb:
            return prefix + k
    return None


def _dotted(d: dict, key: str) -> Any:
    for part in key.split("."):
        d = d.get(part) if isinstance(d, dict) else None
    return d


def make_backend(backend: BackendName, address: str | None, max_workers: int | None) -> Backend:
    """The backend called ``backend``.

    Building a backend starts nothing (no process, no cluster connection), so the CLI calls this
    to check its backend options before any work.

    Raises:
        UserError: an unknown backend; ``address`` with ``local``, ``max_workers`` < 1 or with
            ``ray``; Ray not installed.
    """
    if max_workers is not None and max_workers < 1:
        raise UserError(f"--workers must be >= 1, got {max_workers}")
    if backend == "local":
        if address is not None:
            raise UserError("--address is for --backend ray (the local backend has no cluster)")
        from marl_aris.sweep.local import LocalBackend

        return LocalBackend(max_workers)
    if backend == "ray":
        if max_workers is not None:
            raise UserError(
                "--workers is for --backend local (Ray sizes itself from the "
                "cluster's resources and --cpus-per-job / --gpus-per-job)"
            )
        from marl_aris.sweep.ray_backend import RayBackend

        return RayBackend(address)
    raise UserError(f"--backend: {backend!r} is not available; use local or ray")


def run_jobs(
    jobs: Sequence[TrainJob],
    backend: BackendName = "local",
    address: str | None = None,
    max_workers: int | None = None,
    resources: JobResources | None = None,
    job_fn: JobFn = train_job,
    on_result: Callable[[JobResult], None] | None = None,
) -> list[JobResult]:
    """Run every job that has not finished yet; one result per job, in the order of ``jobs``.

    Args:
        jobs: the jobs (distinct names and run folders).
        backend: ``local`` (process pool on this machine) or ``ray`` (a Ray task per job).
        address: Ray only: a running cluster's address (``auto``, ``host:port``,
            ``ray://host:10001``); None starts a local Ray instance for the call.
        max_workers: local only: jobs at a time (default: cores // ``resources.num_cpus``, and
            1 // ``resources.num_gpus`` when jobs use the GPU).
        resources: per-job CPU / GPU needs (default :meth:`JobResources.for_device`: a GPU per
            job when a job's device is ``cuda``, or ``auto`` and the workers have GPUs).
        job_fn: what a job runs (default :func:`train_job`); a module-level function.
        on_result: called in this process with each result as it arrives (skipped jobs first).

    Raises:
        UserError: a reused run folder with a different config, ``cuda`` jobs without GPUs, bad
            backend options. Failing jobs do not raise: they come back as ``failed`` results.
    """
    names = [j.name for j in jobs]
    if len(set(names)) != len(names):
        raise UserError("run_jobs: job names must be distinct")
    if resources is not None and (resources.num_cpus <= 0 or resources.num_gpus < 0):
        raise UserError(f"--cpus-per-job must be > 0 and --gpus-per-job >= 0, got {resources}")
    runner = make_backend(backend, address, max_workers)
    for job in jobs:
        check_run_dir(job)
    results: dict[str, JobResult] = {}
    todo = []
    for job in jobs:
        done = finished_result(job)
        if done is None:
            todo.append(job)
        else:
            results[job.name] = done
            if on_result is not None:
                on_result(done)
    if todo:
        log.info("%d of %d jobs finished earlier; running %d", len(jobs) - len(todo), len(jobs), len(todo))
        for res in _run_on(runner, todo, resources, job_fn, on_result):
            results[res.job.name] = res
    return [results[name] for name in names]


def _run_on(
    runner: Backend,
    todo: list[TrainJob],
    resources: JobResources | None,
    job_fn: JobFn,
    on_result: Callable[[JobResult], None] | None,
) -> list[JobResult]:
    runner.connect()
    cancel = True
    try:
        gpus = runner.gpus()
        if any(j.device == "cuda" for j in todo) and gpus == 0:
            where = "in the Ray cluster" if runner.name == "ray" else "on this machine"
            raise UserError(f"--device cuda: no GPU {where} (use --device cpu)")
        if resources is None:
            gpu = any(j.device == "cuda" or (j.device == "auto" and gpus > 0) for j in todo)
            resources = JobResources.for_device(gpu)
        log.info("%s", runner.start(resources))
        futures = {runner.submit(execute, job_fn, job, runner.name): job for job in todo}
        out = []
        for fut in as_completed(futures):
            try:
                res = fut.result()
            except Exception as exc:  # the worker died (killed, out of memory): not the job's code
                res = JobResult(
                    futures[fut], "failed", None, f"worker lost: {_one_line(exc)}", backend=runner.name
                )
            out.append(res)
            if on_result is not None:
                on_result(res)
        cancel = False
        return out
    finally:
        runner.close(cancel)
