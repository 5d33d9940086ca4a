"""One writer per run folder (marl_aris.runlock) and the removal of dead writers' temporary files
(marl_aris.io): a second process is refused with one line naming the folder and the holder's
pid, a dead holder never blocks, and nothing of the first run is lost.

Every process started here is bounded by a timeout and killed in a ``finally``.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml

from marl_aris.cli import main
from marl_aris.config import load_config
from marl_aris.errors import UserError
from marl_aris.io import atomic_write_text, remove_dead_temporaries, writer_pid
from marl_aris.runlock import LOCK_NAME, RunFolderBusy, hold_run_folder

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper.yaml"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
TINY = {
    "scenario.ris_elements": 4,
    "scenario.slots": 20,
    "train.rollout_slots": 10,
    "train.num_envs": 2,
    "train.episodes": 8,
    "train.epochs": 1,
    "train.minibatch_size": 16,
}
"""four rounds of two 20-slot episodes"""
TIMEOUT_S = 120


def _python(code: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code), *args],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for(path: Path, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + TIMEOUT_S
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{path} did not appear"
        time.sleep(0.05)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.communicate(timeout=TIMEOUT_S)


HOLD = """
import sys, time
from pathlib import Path
from marl_aris.runlock import hold_run_folder
with hold_run_folder(sys.argv[1]):
    Path(sys.argv[2]).touch()
    time.sleep(600)
"""
"""a process that holds a folder's lock until it is killed"""


def test_a_second_process_is_refused_naming_the_folder_and_the_holders_pid(tmp_path):
    folder, ready = tmp_path / "run", tmp_path / "ready"
    holder = _python(HOLD, str(folder), str(ready))
    try:
        _wait_for(ready, holder)
        with pytest.raises(RunFolderBusy) as err:
            with hold_run_folder(folder):
                pass
        message = str(err.value)
        assert "\n" not in message and str(folder) in message and f"pid {holder.pid} " in message
    finally:
        _stop(holder)
    # the kernel dropped the killed holder's lock: its lock file, left behind, blocks nobody
    assert (folder / LOCK_NAME).is_file()
    with hold_run_folder(folder):
        assert (folder / LOCK_NAME).read_text().split()[0] == str(os.getpid())


def test_the_lock_is_reentrant_in_one_process_and_released_after_the_outer_block(tmp_path):
    folder = tmp_path / "run"
    probe = (
        "import sys\nfrom marl_aris.runlock import hold_run_folder\nwith hold_run_folder(sys.argv[1]): pass\n"
    )
    with hold_run_folder(folder):
        with hold_run_folder(folder / "."):  # the same folder by another name
            pass
        busy = subprocess.run(
            [sys.executable, "-c", probe, str(folder)],
            env=ENV,
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
        )
        assert busy.returncode == 1 and "RunFolderBusy" in busy.stderr  # still held
    free = subprocess.run(
        [sys.executable, "-c", probe, str(folder)], env=ENV, capture_output=True, text=True, timeout=TIMEOUT_S
    )
    assert free.returncode == 0, free.stderr


def test_the_holder_removes_temporary_files_of_dead_writers_only(tmp_path):
    folder = tmp_path / "run"
    (folder / "rollouts").mkdir(parents=True)
    (folder / "other").mkdir()
    (folder / "other" / LOCK_NAME).touch()  # another run folder inside: its holder's business
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    dead_pid = int(dead.stdout)
    planted = {
        folder / f".metrics.csv.{dead_pid}.abc123.tmp": False,  # a killed writer's
        folder / "rollouts" / f".episode_00005.rrd.{dead_pid}.x_y.tmp": False,
        folder / ".checkpoint.pt.k2j4m1.tmp": False,  # an older release's name, no pid
        folder / f".summary.json.{os.getpid()}.live.tmp": True,  # a live writer's: kept
        folder / "other" / f".metrics.csv.{dead_pid}.abc.tmp": True,  # not this holder's folder
        folder / "notes.tmp": True,  # not hidden: not a temporary file of atomic_write
    }
    for path in planted:
        path.write_text("partial")
    with hold_run_folder(folder):
        pass
    assert {p: p.exists() for p in planted} == planted


def test_atomic_write_puts_its_pid_in_the_temporary_name_and_names_the_target_on_errors(tmp_path):
    seen = []

    def write(tmp: Path) -> None:
        seen.append(tmp.name)
        raise OSError(28, "No space left on device")  # a full disk: the error names no file

    target = tmp_path / "metrics.csv"
    with pytest.raises(OSError) as err:
        from marl_aris.io import atomic_write

        atomic_write(target, write)
    assert err.value.filename == str(target) and err.value.errno == 28
    assert writer_pid(seen[0]) == os.getpid() and seen[0].startswith(".metrics.csv.")
    assert not list(tmp_path.iterdir())  # the temporary file went with the error
    atomic_write_text(target, "ok")
    assert remove_dead_temporaries(tmp_path) == [] and target.read_text() == "ok"


# ---------------------------------------------------------------------------------------------
# two trainings in one run folder
# ---------------------------------------------------------------------------------------------


GATED_TRAIN = """
import sys, time
from pathlib import Path
from marl_aris.config import load_config
from marl_aris.train.trainer import train

class Gate:  # after the first checkpoint, wait until the test opens the gate
    def on_update(self, trainer):
        if trainer.updates_done == 2:
            Path(sys.argv[3]).touch()
            deadline = time.monotonic() + 300
            while not Path(sys.argv[4]).exists() and time.monotonic() < deadline:
                time.sleep(0.05)

cfg = load_config(sys.argv[1])
train(cfg, sys.argv[2], device="cpu", progress=False, callbacks=[Gate()])
"""


def _tiny_yaml(tmp_path: Path) -> Path:
    data = yaml.safe_load(PAPER.read_text()) or {}
    for key, value in TINY.items():
        section, name = key.split(".")
        data.setdefault(section, {})[name] = value
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_train_resume_beside_a_running_train_is_refused_and_nothing_is_lost(tmp_path, capsys):
    config, run = _tiny_yaml(tmp_path), tmp_path / "run"
    waiting, gate = tmp_path / "waiting", tmp_path / "gate"
    first = _python(GATED_TRAIN, str(config), str(run), str(waiting), str(gate))
    try:
        _wait_for(waiting, first)  # the first run is half-way, with a checkpoint
        before = sorted(p.name for p in run.iterdir())
        rows_before = (run / "metrics.csv").read_bytes()
        code = main(["train", str(config), "--out", str(run), "--resume", "--no-progress", "--device", "cpu"])
        err = capsys.readouterr().err
        assert code == 2
        assert err.count("\n") == 1 and str(run) in err and f"pid {first.pid} " in err, err
        assert sorted(p.name for p in run.iterdir()) == before
        assert (run / "metrics.csv").read_bytes() == rows_before
        gate.touch()
        _, stderr = first.communicate(timeout=TIMEOUT_S)
        assert first.returncode == 0, stderr
    finally:
        _stop(first)
    with open(run / "metrics.csv", newline="") as fh:
        episodes = [int(r["episode"]) for r in csv.DictReader(fh)]
    assert episodes == list(range(1, TINY["train.episodes"] + 1))
    assert json.loads((run / "summary.json").read_text())["episodes"] == TINY["train.episodes"]
    # the folder is intact: a later --resume of the finished run is accepted and changes nothing
    assert (
        main(["train", str(config), "--out", str(run), "--resume", "--no-progress", "--device", "cpu"]) == 0
    )
    with open(run / "metrics.csv", newline="") as fh:
        assert [int(r["episode"]) for r in csv.DictReader(fh)] == episodes


def test_train_into_a_busy_folder_is_refused_before_the_trainer_is_built(tmp_path, monkeypatch):
    """The lock comes first: a refused run starts no rollout workers and runs no search."""
    from marl_aris.train import trainer as trainer_module

    folder, ready = tmp_path / "run", tmp_path / "ready"
    holder = _python(HOLD, str(folder), str(ready))
    try:
        _wait_for(ready, holder)
        monkeypatch.setattr(trainer_module, "Trainer", lambda *a, **k: pytest.fail("Trainer built"))
        with pytest.raises(RunFolderBusy):
            trainer_module.train(load_config(_tiny_yaml(tmp_path)), folder, progress=False)
    finally:
        _stop(holder)


def test_a_sweep_job_in_a_busy_run_folder_fails_without_touching_it(tmp_path):
    from marl_aris.config import load_config
    from marl_aris.sweep.jobs import TrainJob, execute

    folder, ready = tmp_path / "job", tmp_path / "ready"
    holder = _python(HOLD, str(folder), str(ready))
    try:
        _wait_for(ready, holder)
        job = TrainJob("job", load_config(PAPER, TINY), folder)
        res = execute(lambda j: pytest.fail("the job must not run"), job, "local")
        assert res.status == "failed" and "RunFolderBusy" in res.error and str(holder.pid) in res.error
        assert sorted(p.name for p in folder.iterdir()) == [LOCK_NAME]  # no error.txt written
    finally:
        _stop(holder)


def test_kill_9_of_a_holder_never_blocks_the_next_train(tmp_path):
    config, run = _tiny_yaml(tmp_path), tmp_path / "run"
    waiting = tmp_path / "waiting"
    first = _python(GATED_TRAIN, str(config), str(run), str(waiting), str(tmp_path / "never"))
    try:
        _wait_for(waiting, first)
        os.kill(first.pid, signal.SIGKILL)
        first.communicate(timeout=TIMEOUT_S)
    finally:
        _stop(first)
    assert (
        main(["train", str(config), "--out", str(run), "--resume", "--no-progress", "--device", "cpu"]) == 0
    )
    assert not list(run.rglob("*.tmp"))


def test_a_folder_the_lock_created_is_removed_when_the_run_wrote_nothing(tmp_path):
    with hold_run_folder(tmp_path / "empty"):
        assert (tmp_path / "empty" / LOCK_NAME).is_file()
    assert not (tmp_path / "empty").exists()  # a run that failed early leaves no folder
    with hold_run_folder(tmp_path / "used") as folder:
        (folder / "config.yaml").write_text("{}")
    assert sorted(p.name for p in (tmp_path / "used").iterdir()) == [LOCK_NAME, "config.yaml"]
    (tmp_path / "existing").mkdir()
    with hold_run_folder(tmp_path / "existing"):
        pass
    assert (tmp_path / "existing").is_dir()  # the user's folder stays


@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", str(PAPER), "--grid", "channel.tx_power_dbm=10,20"],
        ["reproduce", "paper", "--quick"],
    ],
)
def test_sweep_and_reproduce_refuse_a_busy_output_folder_before_any_work(tmp_path, capsys, argv):
    folder, ready = tmp_path / "out", tmp_path / "ready"
    holder = _python(HOLD, str(folder), str(ready))
    try:
        _wait_for(ready, holder)
        assert main([*argv, "--out", str(folder)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"pid {holder.pid} " in err and str(folder) in err, err
        assert sorted(p.name for p in folder.iterdir()) == [LOCK_NAME]
    finally:
        _stop(holder)


@pytest.mark.parametrize("plant", ["symlink", "hardlink", "fifo"])
def test_a_lock_file_planted_as_a_link_or_fifo_is_refused_and_its_target_untouched(tmp_path, plant):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    run = tmp_path / "run"
    run.mkdir()
    lock = run / LOCK_NAME
    {
        "symlink": lambda: lock.symlink_to(victim),
        "hardlink": lambda: os.link(victim, lock),
        "fifo": lambda: os.mkfifo(lock),
    }[plant]()
    with pytest.raises(UserError, match="not a lock file; remove it") as info:
        with hold_run_folder(run):
            pass
    assert len(str(info.value).splitlines()) == 1
    assert victim.read_text() == "precious\n"
