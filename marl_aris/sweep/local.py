"""The ``local`` backend: jobs on this machine, each in a fresh ``spawn`` process.

A ``concurrent.futures.ThreadPoolExecutor`` of ``workers`` threads schedules the jobs; each thread
starts one process per job and waits for its result. A fresh process per job keeps jobs apart
(torch thread settings, CUDA context, memory) at the cost of one interpreter start and
``import torch`` per job, small next to a training run, and a job whose process dies (killed, out
of memory, a crash in native code) fails alone: a ``ProcessPoolExecutor`` would mark every
other running job failed with it. The processes are daemonic, so a job cannot start processes of
its own, and they end with the sweep even when it is killed with SIGKILL (a parent-death
signal, :func:`_die_with_parent`).

The pool runs ``cores // num_cpus`` jobs at a time, where the cores are those this process may run
on. CUDA jobs all use the default GPU, so they run at most ``1 // num_gpus`` at a time (four with
``num_gpus = 0.25``); the ``ray`` backend spreads jobs over several GPUs.
"""

from __future__ import annotations

import ctypes
import math
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from multiprocessing.connection import Connection

import torch

from marl_aris.sweep.backend import JobResources

_SPAWN = multiprocessing.get_context("spawn")


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, which containers and ``taskset`` set)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def default_workers(resources: JobResources) -> int:
    """Jobs at a time that fit this machine's cores (and the default GPU), at least 1."""
    n = math.floor(available_cores() / resources.num_cpus)
    if resources.num_gpus > 0:
        n = min(n, math.floor(1.0 / resources.num_gpus))
    return max(1, n)


def _exit_on_term(signum, frame):
    raise SystemExit(128 + signum)


PR_SET_PDEATHSIG = 1
"""``prctl(2)`` option (``<linux/prctl.h>``): the signal the kernel sends a process when the
thread that started it ends, its parent's death included"""
PARENT_POLL_S = 1.0
"""where ``prctl`` is missing (not Linux), how often a job checks that its sweep is alive"""


def _die_with_parent(parent_pid: int) -> None:
    """End this job (SIGTERM) when the sweep that started it ends, however it ends: ``kill -9``,
    the OOM killer, a scheduler's hard timeout.

    On Linux the kernel sends the signal (``PR_SET_PDEATHSIG``; the parent is the pool thread
    that started the process, which waits for it until it ends); elsewhere a daemon thread
    polls the parent pid. A parent already gone before this ran ends the job at once."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        armed = libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) == 0
    except (OSError, AttributeError):  # no libc prctl: not Linux
        armed = False
    if not armed:
        threading.Thread(
            target=_watch_parent, args=(parent_pid,), daemon=True, name="marl-aris-parent-watch"
        ).start()
    if os.getppid() != parent_pid:  # the sweep died before the signal was armed
        os.kill(os.getpid(), signal.SIGTERM)


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os.kill(os.getpid(), signal.SIGTERM)


def _child(conn: Connection, fn: Callable, args: tuple, parent_pid: int) -> None:
    """In the job's process: send back ``fn(*args)`` (nothing if it raises or the process dies).

    Ctrl-C reaches every process of the terminal's group: the job ignores it and the sweep
    (the parent) ends it with SIGTERM, which here unwinds the job like an exit (temporary files
    and multiprocessing semaphores are cleaned up), so the interrupt prints one line. The job
    also gets SIGTERM when the sweep dies (:func:`_die_with_parent`): no job outlives its
    sweep, and none goes on writing into a run folder that a rerun sweep would use."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _exit_on_term)
    _die_with_parent(parent_pid)
    try:
        conn.send(fn(*args))
    finally:
        conn.close()


class LocalBackend:
    """Fresh ``spawn`` processes scheduled by a thread pool.

    Args:
        max_workers: jobs at a time (default :func:`default_workers`).
    """

    name = "local"

    def __init__(self, max_workers: int | None = None):
        self.max_workers = max_workers
        self._pool: ThreadPoolExecutor | None = None
        self._live: set = set()
        self._lock = threading.Lock()
        self._closing = False

    def connect(self) -> None:
        """Nothing to reach: the processes are started per job."""

    def gpus(self) -> float:
        """GPUs this machine has."""
        return float(torch.cuda.device_count())

    def start(self, resources: JobResources) -> str:
        """Start the scheduling threads."""
        workers = self.max_workers or default_workers(resources)
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="marl-aris-sweep")
        gpu = f", {resources.num_gpus:g} of the default GPU" if resources.num_gpus else ""
        return (
            f"local backend: {workers} job(s) at a time on {available_cores()} core(s), "
            f"{resources.num_cpus:g} core(s){gpu} per job, a fresh process each"
        )

    def submit(self, fn: Callable, *args) -> Future:
        """Run ``fn(*args)`` in a fresh process once a worker thread is free."""
        assert self._pool is not None, "start() first"
        return self._pool.submit(self._run, fn, args)

    def _run(self, fn: Callable, args: tuple):
        recv, send = _SPAWN.Pipe(duplex=False)
        proc = _SPAWN.Process(target=_child, args=(send, fn, args, os.getpid()), daemon=True)
        with self._lock:
            if self._closing:
                raise ChildProcessError("the sweep was cancelled before the job started")
            proc.start()
            self._live.add(proc)
        send.close()
        try:
            return recv.recv()
        except EOFError:
            proc.join()
            raise ChildProcessError(
                f"the job's process ended with exit code {proc.exitcode} before returning a result"
            ) from None
        finally:
            recv.close()
            proc.join()
            with self._lock:
                self._live.discard(proc)

    def close(self, cancel: bool) -> None:
        """Wait for the running jobs, or with ``cancel`` drop the queued ones and end the running
        processes (their checkpoints let the next call resume them)."""
        if self._pool is None:
            return
        if cancel:
            self._pool.shutdown(wait=False, cancel_futures=True)
            with self._lock:
                self._closing = True
                for proc in self._live:
                    proc.terminate()
        self._pool.shutdown(wait=True)
        self._pool = None
