"""Training curves in TensorBoard and W&B (``train --logger``): the rows of metrics.csv and
updates.csv, read back from the event files; a resumed run purges the interrupted run's events
after its checkpoint; W&B through a stand-in module (wandb itself is optional). The progress
bars of ``evaluate``, ``sweep`` and ``bench``."""

from __future__ import annotations

import csv
import io
import sys
import types
from pathlib import Path

import pytest

from marl_aris.cli import main
from marl_aris.config import load_config
from marl_aris.run_dir import TENSORBOARD_DIR
from marl_aris.train.loggers import build_loggers, default_loggers
from marl_aris.train.trainer import train

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper.yaml"
TINY = {
    "scenario.ris_elements": 4,
    "scenario.slots": 10,
    "train.rollout_slots": 5,
    "train.num_envs": 2,
    "train.episodes": 4,
    "train.epochs": 1,
    "train.minibatch_size": 10,
}
"""two rounds of two 10-slot episodes, two updates per round"""
needs_tensorboard = pytest.mark.skipif(
    __import__("importlib").util.find_spec("tensorboard") is None,
    reason="tensorboard is not installed (pip install -e '.[tensorboard]')",
)


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def scalars(run: Path) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run / TENSORBOARD_DIR))
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


@needs_tensorboard
def test_train_logger_tensorboard_writes_the_csv_rows_as_event_files(tmp_path, capsys):
    run = tmp_path / "run"
    argv = [
        "train",
        str(PAPER),
        "--out",
        str(run),
        "--no-progress",
        "--logger",
        "tensorboard",
        *[a for k, v in TINY.items() for a in ("--set", f"{k}={v}")],
    ]
    assert main(argv) == 0
    curves = scalars(run)
    metrics, updates = read_csv(run / "metrics.csv"), read_csv(run / "updates.csv")
    for column in ("reward", "sum_rate", "qos_violations", "safety_violations"):
        assert [(s, pytest.approx(v, rel=1e-5)) for s, v in curves[f"metrics/{column}"]] == [
            (int(r["env_steps"]), float(r[column])) for r in metrics
        ]
    for column in (
        "pg_loss_discrete",
        "pg_loss_continuous",
        "approx_kl_discrete",
        "approx_kl_continuous",
        "clipfrac_discrete",
        "clipfrac_continuous",
        "value_loss",
        "explained_variance",
        "grad_norm",
    ):
        assert [(s, pytest.approx(v, rel=1e-5, abs=1e-7)) for s, v in curves[f"updates/{column}"]] == [
            (int(r["env_steps"]), float(r[column])) for r in updates
        ]
    assert "metrics/episode" not in curves and "updates/update" not in curves  # counters


@needs_tensorboard
def test_a_resumed_run_continues_the_curves_from_its_checkpoint(tmp_path):
    class Crash(Exception):
        pass

    class CrashAtUpdate:
        def on_update(self, trainer):
            if trainer.updates_done == 3:  # after round 1's checkpoint, before round 2's
                raise Crash

    cfg = load_config(PAPER, TINY)
    run = tmp_path / "run"
    with pytest.raises(Crash):
        train(
            cfg, run, progress=False, callbacks=[*build_loggers(["tensorboard"], cfg, run), CrashAtUpdate()]
        )
    train(cfg, run, resume=True, progress=False, callbacks=build_loggers(["tensorboard"], cfg, run))
    steps = [s for s, _ in scalars(run)["updates/value_loss"]]
    assert steps == [int(r["env_steps"]) for r in read_csv(run / "updates.csv")]  # no duplicate
    assert len(steps) == 4


def test_logger_wandb_through_a_stand_in_module(tmp_path, monkeypatch):
    logged, calls = [], {}

    class Run:
        def define_metric(self, name, step_metric=None):
            calls.setdefault("define_metric", []).append((name, step_metric))

        def log(self, data):
            logged.append(dict(data))

        def finish(self):
            calls["finish"] = True

    def init(**kwargs):
        calls["init"] = kwargs
        return Run()

    fake = types.ModuleType("wandb")
    fake.init = init
    fake.__spec__ = __import__("importlib").machinery.ModuleSpec("wandb", None)
    monkeypatch.setitem(sys.modules, "wandb", fake)
    cfg = load_config(PAPER, TINY)
    run = tmp_path / "run"
    train(cfg, run, progress=False, callbacks=build_loggers(["wandb"], cfg, run))
    assert calls["init"]["dir"] == str(run) and calls["init"]["config"]["train"]["episodes"] == 4
    assert ("*", "env_steps") in calls["define_metric"] and calls["finish"]
    rewards = [d["metrics/reward"] for d in logged if "metrics/reward" in d]
    assert rewards == pytest.approx([float(r["reward"]) for r in read_csv(run / "metrics.csv")])
    assert sum("updates/approx_kl_continuous" in d for d in logged) == 4


def test_logger_choices_and_a_missing_library_are_one_line_errors(tmp_path, monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name in ("tensorboard", "wandb") else real(name, *a),
    )
    assert default_loggers() == ["csv"]
    assert (
        main(
            [
                "train",
                str(PAPER),
                "--out",
                str(tmp_path / "run"),
                "--logger",
                "wandb",
                "--set",
                "train.episodes=1",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert "--logger wandb needs the wandb package" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "run").exists()


# ---------------------------------------------------------------------------------------------
# progress bars of evaluate, sweep and bench (on a terminal, off with --no-progress)
# ---------------------------------------------------------------------------------------------


class Terminal(io.StringIO):
    """stderr as a terminal: tqdm shows its bars on terminals only."""

    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize(
    "argv, bar",
    [
        (
            ["evaluate", str(PAPER), "--policy", "random", "--episodes", "3", "--set", "scenario.slots=4"],
            "evaluate: 100%",
        ),
        (["bench", "--quick", "--num-envs", "8", "--set", "scenario.slots=4"], "bench: 100%"),
        (
            [
                "sweep",
                str(PAPER),
                "--workers",
                "1",
                "--set",
                "train.episodes=1",
                "--set",
                "scenario.slots=4",
                "--set",
                "scenario.ris_elements=4",
            ],
            "sweep: 100%",
        ),
    ],
)
def test_progress_bars_on_a_terminal_and_no_progress(argv, bar, tmp_path, monkeypatch, capsys):
    if argv[0] == "sweep":  # the second call finds the job finished: its bar, no training
        argv = [*argv, "--out", str(tmp_path / "sweep")]
    for extra, shown in (([], True), (["--no-progress"], False)):
        err = Terminal()
        monkeypatch.setattr(sys, "stderr", err)
        assert main([*argv, *extra]) == 0
        assert (bar in err.getvalue()) is shown, err.getvalue()[-500:]
        capsys.readouterr()
