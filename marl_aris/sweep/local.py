"""The ``local`` backend: a process pool on this machine, a fresh ``spawn`` process per job.

A fresh process per job keeps jobs apart (torch thread settings, CUDA context, memory) at the
cost of one interpreter start and ``import torch`` per job, small next to a training run. The
pool runs ``cores // num_cpus`` jobs at a time, where the cores are those this process may run
on. CUDA jobs all use the default GPU, so they run at most ``1 // num_gpus`` at a time (four
with ``num_gpus = 0.25``); the ``ray`` backend spreads jobs over several GPUs.
"""

from __future__ import annotations

import math
import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor

import torch

from marl_aris.sweep.jobs import JobResources


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, which containers and ``taskset`` set)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def default_workers(resources: JobResources) -> int:
    """Jobs at a time that fit this machine's cores (and the default GPU), at least 1."""
    n = math.floor(available_cores() / resources.num_cpus)
    if resources.num_gpus > 0:
        n = min(n, math.floor(1.0 / resources.num_gpus))
    return max(1, n)


class LocalBackend:
    """``concurrent.futures.ProcessPoolExecutor`` (spawn, one job per worker process).

    Args:
        max_workers: jobs at a time (default :func:`default_workers`).
    """

    name = "local"

    def __init__(self, max_workers: int | None = None):
        self.max_workers = max_workers
        self._pool: ProcessPoolExecutor | None = None

    def connect(self) -> None:
        """Nothing to reach: the workers are started by :meth:`start`."""

    def gpus(self) -> float:
        """GPUs this machine has."""
        return float(torch.cuda.device_count())

    def start(self, resources: JobResources) -> str:
        """Start the pool."""
        workers = self.max_workers or default_workers(resources)
        self._pool = ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
            max_tasks_per_child=1,
        )
        gpu = f", {resources.num_gpus:g} of the default GPU" if resources.num_gpus else ""
        return (f"local backend: process pool of {workers} worker(s) on {available_cores()} "
                f"core(s), {resources.num_cpus:g} core(s){gpu} per job")

    def submit(self, fn: Callable, *args) -> Future:
        """Run ``fn(*args)`` in a fresh worker process."""
        assert self._pool is not None, "start() first"
        return self._pool.submit(fn, *args)

    def close(self, cancel: bool) -> None:
        """Shut the pool down (without waiting for running jobs when ``cancel``)."""
        if self._pool is not None:
            self._pool.shutdown(wait=not cancel, cancel_futures=cancel)
            self._pool = None
