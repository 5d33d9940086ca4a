"""A sweep killed with SIGKILL (the OOM killer, a scheduler's hard timeout) leaves no job alive:
the local backend's job processes get a parent-death signal, end, and release their run
folders, so a rerun of the sweep can resume them at once.

The sweep runs in its own session and is bounded by timeouts; whatever is left is killed in a
``finally``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from marl_aris.runlock import LOCK_NAME, RunFolderBusy, hold_run_folder

ROOT = Path(__file__).resolve().parents[2]
TIMEOUT_S = 120


def _alive(pid: int) -> bool:
    """A live process (a zombie that nobody reaped yet has ended: it runs no code)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def _busy(out: Path) -> list[Path]:
    """The run folders whose lock some process holds."""
    busy = []
    for run in sorted(out.glob("runs/*")):
        try:
            with hold_run_folder(run):
                pass
        except RunFolderBusy:
            busy.append(run)
    return busy


def _job_pids(out: Path) -> list[int]:
    return [
        int(p.read_text().split()[0])
        for p in sorted(out.glob(f"runs/*/{LOCK_NAME}"))
        if p.read_text().strip()
    ]


SWEEP = [
    "--grid",
    "channel.tx_power_dbm=10,20",
    "--set",
    "train.episodes=100000",
    "--set",
    "train.num_envs=2",
    "--set",
    "scenario.slots=20",
    "--set",
    "train.rollout_slots=10",
    "--set",
    "scenario.ris_elements=4",
]
"""two jobs that would train for hours"""


def _kill_sweep_then_check_jobs(out: Path, backend: list[str], jobs_expected: int) -> None:
    """Start a sweep in its own session, SIGKILL it once every job is training, and check that
    every job process ends within a minute; kills whatever is left (the session included)."""
    cmd = [
        sys.executable,
        "-m",
        "marl_aris",
        "sweep",
        str(ROOT / "configs" / "paper.yaml"),
        "--out",
        str(out),
        *backend,
        *SWEEP,
    ]
    log = out.parent / "sweep.log"
    with open(log, "w") as fh:
        proc = subprocess.Popen(
            cmd,
            stdout=fh,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
    jobs: list[int] = []
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while len(list(out.glob("runs/*/checkpoint.pt"))) < jobs_expected:  # jobs are training
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()[-2000:]
            time.sleep(0.2)
        jobs = _job_pids(out)
        assert len(jobs) == jobs_expected and proc.pid not in jobs and all(map(_alive, jobs))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=TIMEOUT_S)
        deadline = time.monotonic() + 60
        # every job process ends, and nothing (a retry of a task, say) holds a run folder then
        while (any(map(_alive, jobs)) or _busy(out)) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not [p for p in jobs if _alive(p)], "a job outlived its sweep"
        assert not _busy(out), "a run folder is still held after the sweep died"
    finally:
        for pid in {proc.pid, *jobs, *_job_pids(out)} - {os.getpid()}:  # _busy locked some
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        try:  # what else the sweep started in its session (Ray's own processes)
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        if proc.poll() is None:
            proc.wait(timeout=TIMEOUT_S)


def test_sigkill_of_a_local_sweep_ends_every_job(tmp_path):
    out = tmp_path / "sweep"
    _kill_sweep_then_check_jobs(out, ["--workers", "2"], 2)
    assert not list(out.rglob("*.tmp"))  # SIGTERM unwound the jobs: no temporary file left


def test_sigkill_of_a_ray_sweep_ends_its_tasks(tmp_path):
    """The local Ray instance the sweep starts shares its fate: the raylet ends with the
    driver and takes the tasks' worker processes with it (measured: about 4 s; on a loaded
    machine Ray may first retry a task in a new worker, which ends with the raylet too)."""
    pytest.importorskip("ray", reason="Ray is not installed (pip install '.[ray]')")
    _kill_sweep_then_check_jobs(tmp_path / "sweep", ["--backend", "ray", "--cpus-per-job", "1"], 2)


CHILD = """
import ctypes, os, signal, sys, time
from marl_aris.sweep import local
if sys.argv[1] == "watch":  # as where prctl is missing: the parent-watching thread
    def no_libc(*args, **kwargs):
        raise OSError("no libc here")
    ctypes.CDLL = no_libc
signal.signal(signal.SIGTERM, local._exit_on_term)
local._die_with_parent(os.getppid())
print(os.getpid(), flush=True)
time.sleep(120)
"""
MIDDLE = """
import subprocess, sys, time
child = subprocess.Popen([sys.executable, "-c", sys.argv[1], sys.argv[2]], stdout=sys.stdout)
time.sleep(120)
"""


@pytest.mark.parametrize("mode", ["prctl", "watch"])
def test_a_job_ends_when_its_parent_is_killed(mode):
    """The job side alone: a parent (standing in for the sweep) killed with SIGKILL ends its
    child, by the kernel's parent-death signal or by the thread that watches the parent."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    middle = subprocess.Popen(
        [sys.executable, "-c", MIDDLE, CHILD, mode],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    child = None
    try:
        child = int(middle.stdout.readline())  # the child armed its signal, then printed
        assert _alive(child)
        os.kill(middle.pid, signal.SIGKILL)
        middle.wait(timeout=TIMEOUT_S)
        deadline = time.monotonic() + 30
        while _alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(child)
    finally:
        for pid in (middle.pid, child):
            if pid is not None and _alive(pid):
                os.kill(pid, signal.SIGKILL)
        middle.communicate(timeout=TIMEOUT_S)


def test_a_job_whose_parent_is_already_gone_ends_at_once():
    code = (
        "import signal\nfrom marl_aris.sweep import local\n"
        "signal.signal(signal.SIGTERM, local._exit_on_term)\n"
        "local._die_with_parent(-1)\n"  # not its parent: as if the sweep died before
        "import time; time.sleep(60)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        timeout=TIMEOUT_S,
    )
    assert done.returncode == 128 + signal.SIGTERM
