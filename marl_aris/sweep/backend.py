"""The interface between :func:`~marl_aris.sweep.jobs.run_jobs` and its backends: what a job
occupies (:class:`JobResources`) and what a backend does (:class:`Backend`).

:mod:`marl_aris.sweep.local` and :mod:`marl_aris.sweep.ray_backend` implement it and import only
this module from the sweep; :mod:`marl_aris.sweep.jobs` picks one
(:func:`~marl_aris.sweep.jobs.make_backend`), so no module of the sweep imports one that imports
it back.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Literal, Protocol

NOISE_THREAD_CPUS = 1.0
"""extra cores a CPU job occupies: the simulator draws the next slot's noise on a worker thread
(:mod:`marl_aris.sim.noise`) beside the one intra-op torch thread of the training loop"""

BackendName = Literal["local", "ray"]


@dataclass(frozen=True)
class JobResources:
    """What one job occupies while it runs: Ray task resources, and what sizes the local pool."""

    num_cpus: float = 1.0 + NOISE_THREAD_CPUS
    """cores per job (CPU default: the training thread plus the simulator's noise thread)"""
    num_gpus: float = 0.0
    """GPUs per job (fractions share a GPU between jobs)"""

    @classmethod
    def for_device(cls, gpu: bool) -> JobResources:
        """Defaults: 2 cores on the CPU; 1 core and 1 GPU on CUDA (no noise thread there)."""
        return cls(1.0, 1.0) if gpu else cls()


class Backend(Protocol):
    """What :func:`~marl_aris.sweep.jobs.run_jobs` needs of a backend (:mod:`~marl_aris.sweep.local`,
    :mod:`~marl_aris.sweep.ray_backend`)."""

    name: str

    def connect(self) -> None:
        """Reach the workers (start or join a Ray instance; nothing for the local pool)."""

    def gpus(self) -> float:
        """GPUs the workers have in total."""

    def start(self, resources: JobResources) -> str:
        """Get ready to run jobs that each need ``resources``; returns a one-line description."""

    def submit(self, fn: Callable, *args) -> Future:
        """Run ``fn(*args)`` on a worker."""

    def close(self, cancel: bool) -> None:
        """Release the workers (cancelling what has not finished when ``cancel``)."""
