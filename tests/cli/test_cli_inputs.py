"""Bad command-line input (docs/guarantees.md): one line on stderr naming the problem, exit status
2, no traceback, and nothing written: every case fails before any work starts."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

import marl_aris.evaluation
import marl_aris.record.recorder
import marl_aris.reproduce
import marl_aris.train.trainer
from marl_aris.cli import main
from marl_aris.cli import sweep as sweep_cli
from marl_aris.cli.common import check_out_dir, check_out_file

PAPER = str(Path(__file__).resolve().parents[2] / "configs" / "paper.yaml")
TB = [
    "--no-progress",
    "--set",
    "train.episodes=2",
    "--set",
    "train.num_envs=2",
    "--set",
    "scenario.slots=5",
    "--set",
    "train.rollout_slots=5",
    "--device",
    "cpu",
]
"""a tiny training budget (never reached: the input is rejected first)"""
EVAL = ["--policy", "closed_form", "--episodes", "1", "--device", "cpu", "--set", "scenario.slots=3"]


def _cannot_write(folder: str) -> bool:
    """Whether no file can be made in ``folder`` (``os.access`` says yes to root even on /proc)."""
    try:
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return True
    return False


PROC = pytest.mark.skipif(not _cannot_write("/proc"), reason="/proc is writable here")


def _no_work(*args, **kwargs):
    raise AssertionError("work started despite bad input")


@pytest.fixture(autouse=True)
def no_work(monkeypatch):
    """Training, evaluation, recording, sweeps and reproductions fail the test if they start."""
    monkeypatch.setattr(marl_aris.train.trainer, "train", _no_work)
    monkeypatch.setattr(marl_aris.evaluation, "run_episodes", _no_work)
    monkeypatch.setattr(marl_aris.record.recorder, "record_episodes", _no_work)
    monkeypatch.setattr(sweep_cli, "run_jobs", _no_work)
    for target in marl_aris.reproduce.TARGETS:
        monkeypatch.setitem(marl_aris.reproduce.TARGETS, target, _no_work)


@pytest.fixture
def afile(tmp_path) -> Path:
    """An existing file, which no command may change."""
    path = tmp_path / "afile"
    path.write_text("keep")
    return path


def snapshot(root: Path) -> dict[str, str | None]:
    """Every path under ``root`` with a file's text (None for a folder)."""
    return {str(p): None if p.is_dir() else p.read_text() for p in sorted(root.rglob("*"))}


def rejects(capsys, argv: list[str], *words: str) -> None:
    """``marl-aris ARGV`` exits 2 with one line on stderr that holds ``words``."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith(f"marl-aris {argv[0]}: error: ") and err.count("\n") == 1, err
    for word in words:
        assert word in err, err


def rejects_in(capsys, tmp_path: Path, argv: list[str], *words: str) -> None:
    """:func:`rejects`, and nothing under ``tmp_path`` is written, changed or removed."""
    before = snapshot(tmp_path)
    rejects(capsys, argv, *words)
    assert snapshot(tmp_path) == before


# --- 1, 2: --out ---------------------------------------------------------------------------------


def out_dirs(tmp_path: Path) -> list[tuple[str, str]]:
    """Bad output folders and a word of their message."""
    afile = tmp_path / "afile"
    return [
        (str(afile), "is a file, not a folder"),
        (str(afile / "sub"), "which is a file"),
        ("/dev/null", "is a file, not a folder"),
        ("", "--out is empty"),
    ]


def test_train_bad_out(tmp_path, afile, capsys):
    for out, word in out_dirs(tmp_path):
        rejects_in(capsys, tmp_path, ["train", PAPER, *TB, "--out", out], word)


def test_sweep_bad_out(tmp_path, afile, capsys):
    for out, word in out_dirs(tmp_path):
        rejects_in(capsys, tmp_path, ["sweep", PAPER, "--out", out], word)


@pytest.mark.parametrize("target", ["paper", "scale"])
def test_reproduce_bad_out(tmp_path, afile, capsys, target):
    for out, word in out_dirs(tmp_path):
        rejects_in(capsys, tmp_path, ["reproduce", target, "--quick", "--out", out], word)


def test_record_bad_out(tmp_path, afile, capsys):
    (tmp_path / "dir.rrd").mkdir()
    (tmp_path / "many_ep001.rrd").mkdir()
    for out, episodes, word in [
        (afile / "x.rrd", "1", "which is a file"),
        (tmp_path / "dir.rrd", "1", "dir.rrd' is a folder, not a file"),
        (tmp_path / "many.rrd", "2", "many_ep001.rrd' is a folder"),
    ]:
        rejects_in(
            capsys, tmp_path, ["record", PAPER, *EVAL, "--episodes", episodes, "--out", str(out)], word
        )


@PROC
@pytest.mark.parametrize(
    "argv",
    [
        ["train", PAPER, *TB, "--out", "/proc/marl_aris_x"],
        ["sweep", PAPER, "--out", "/proc/marl_aris_x"],
        ["reproduce", "paper", "--quick", "--out", "/proc/marl_aris_x"],
        ["record", PAPER, *EVAL, "--out", "/proc/marl_aris_x.rrd"],
    ],
)
def test_unwritable_out(capsys, argv):
    rejects(capsys, argv, "/proc/marl_aris_x", "cannot write in '/proc'")
    assert not Path("/proc/marl_aris_x").exists()


def test_out_checks_create_nothing(tmp_path):
    assert check_out_dir(str(tmp_path / "a" / "b")) == tmp_path / "a" / "b"
    assert check_out_file(tmp_path / "c" / "x.rrd") == tmp_path / "c" / "x.rrd"
    assert list(tmp_path.iterdir()) == []


def test_escaping_oserror_is_one_line(tmp_path, capsys, monkeypatch):
    def fail(*args, **kwargs):
        raise PermissionError(13, "Permission denied", "/some/file")

    monkeypatch.setattr(marl_aris.train.trainer, "train", fail)
    rejects(
        capsys, ["train", PAPER, *TB, "--out", str(tmp_path / "run")], "error: /some/file: Permission denied"
    )


# --- 3: --resume -----------------------------------------------------------------------------------


def test_resume_missing_folder(tmp_path, capsys):
    out = tmp_path / "does_not_exist"
    rejects_in(
        capsys,
        tmp_path,
        ["train", PAPER, *TB, "--out", str(out), "--resume"],
        f"--resume: nothing to resume, '{out}' does not exist",
    )


def test_resume_existing_folder_still_trains(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(
        marl_aris.train.trainer, "train", lambda cfg, out, resume, **kw: calls.append((out, resume)) or {}
    )
    assert main(["train", PAPER, *TB, "--out", str(tmp_path), "--resume"]) == 0
    assert calls == [(tmp_path, True)]


# --- 4, 5: workers and per-job resources ---------------------------------------------------------


@pytest.mark.parametrize(
    "extra, word",
    [
        (["--workers", "0"], "--workers must be >= 1, got 0"),
        (["--workers", "-1"], "--workers must be >= 1, got -1"),
        (["--backend", "ray", "--workers", "2"], "--workers is for --backend local"),
    ],
)
def test_reproduce_bad_workers(tmp_path, capsys, extra, word):
    (tmp_path / "summary.md").write_text("earlier results")
    rejects_in(capsys, tmp_path, ["reproduce", "paper", "--quick", "--out", str(tmp_path), *extra], word)


@pytest.mark.parametrize(
    "extra, word",
    [
        (["--cpus-per-job", "nan"], "--cpus-per-job"),
        (["--cpus-per-job", "inf"], "--cpus-per-job"),
        (["--cpus-per-job", "0"], "--cpus-per-job"),
        (["--gpus-per-job", "nan"], "--gpus-per-job"),
        (["--gpus-per-job", "-1"], "--gpus-per-job"),
    ],
)
def test_sweep_bad_resources(tmp_path, capsys, extra, word):
    rejects_in(
        capsys,
        tmp_path,
        ["sweep", PAPER, "--out", str(tmp_path / "s"), *extra],
        word,
        "must be a finite number",
    )


# --- 6, 7: seeds and MARL_ARIS_THREADS -------------------------------------------------------------


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", PAPER, *EVAL],
        ["record", PAPER, *EVAL, "--out", "x.rrd"],
        ["train", PAPER, *TB, "--out", "run"],
    ],
)
def test_negative_seed(tmp_path, capsys, argv):
    argv = [str(tmp_path / a) if a in ("x.rrd", "run") else a for a in argv]
    rejects_in(capsys, tmp_path, [*argv, "--seed", "-1"], "--seed: must be >= 0, got -1")


@pytest.mark.parametrize("threads", ["abc", "0", "-2", ""])
def test_bad_thread_count(capsys, monkeypatch, threads):
    monkeypatch.setenv("MARL_ARIS_THREADS", threads)
    rejects(capsys, ["evaluate", PAPER, *EVAL], "MARL_ARIS_THREADS must be an integer >= 1")


# --- 8: play --------------------------------------------------------------------------------------


def test_play_folder(tmp_path, capsys):
    rejects(capsys, ["play", str(tmp_path)], "is a folder", ".rrd")
