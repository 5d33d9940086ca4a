"""The run folder (docs/training.md): its file names, and the readers and writers every module
uses (trainer, sweeps, reproduction, recording, CLI).

=====================  ======================================================================
file                   content
=====================  ======================================================================
``config.yaml``        the resolved config (:data:`CONFIG_NAME`)
``metrics.csv``        one row per training episode (:data:`METRICS_NAME`)
``updates.csv``        one row per PPO update (:data:`UPDATES_NAME`)
``checkpoint.pt``      networks, optimiser, normalisers, RNG states (:data:`CHECKPOINT_NAME`)
``summary.json``       written last: the run is finished (:data:`SUMMARY_NAME`)
``job.json``           a sweep job's backend, host and wall time (:data:`JOB_INFO_NAME`)
``error.txt``          a failed sweep job's traceback (:data:`ERROR_NAME`)
``training.rrd``       ``train --rerun``'s recording of the curves (:data:`TRAINING_RRD_NAME`)
``rollouts/``          ``train --record-every``'s episode recordings (:data:`ROLLOUTS_DIR`)
``tensorboard/``       ``train --logger tensorboard``'s event files (:data:`TENSORBOARD_DIR`)
``wandb/``             ``train --logger wandb``'s W&B run (offline or synced)
``.marl-aris.lock``    the one-writer lock of a run, sweep or reproduction folder
                       (:mod:`marl_aris.runlock`, :data:`LOCK_NAME`)
=====================  ======================================================================

The columns of the CSV files are the trainer's (:mod:`marl_aris.train.trainer`).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from marl_aris.io import atomic_write, atomic_write_text

CONFIG_NAME = "config.yaml"
METRICS_NAME = "metrics.csv"
UPDATES_NAME = "updates.csv"
CHECKPOINT_NAME = "checkpoint.pt"
SUMMARY_NAME = "summary.json"
JOB_INFO_NAME = "job.json"
ERROR_NAME = "error.txt"
TRAINING_RRD_NAME = "training.rrd"
ROLLOUTS_DIR = "rollouts"
TENSORBOARD_DIR = "tensorboard"
LOCK_NAME = ".marl-aris.lock"
"""the lock file of a run, sweep or reproduction folder (it stays; its content is the last
holder's ``<pid> <host>``)"""


def read_rows(path: str | Path) -> list[dict]:
    """The complete rows of a CSV file (a line cut by a crash is dropped; [] without the file)."""
    path = Path(path)
    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        return [r for r in reader if None not in r.values() and None not in r]


def write_rows(path: str | Path, columns: list[str], rows: list[dict]) -> None:
    """Write ``path`` atomically: the header ``columns`` and ``rows``."""

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as fh:
            writer = csv.DictWriter(fh, columns)
            writer.writeheader()
            writer.writerows(rows)

    atomic_write(Path(path), write)


def read_metrics(run_dir: str | Path) -> list[dict]:
    """The complete rows of the run's ``metrics.csv`` (strings, as csv reads them)."""
    return read_rows(Path(run_dir) / METRICS_NAME)


def read_summary(run_dir: str | Path) -> dict | None:
    """The run's ``summary.json``, None when the run has not finished (or the file is
    unreadable)."""
    try:
        return json.loads((Path(run_dir) / SUMMARY_NAME).read_text())
    except (OSError, ValueError):
        return None


def is_finished(run_dir: str | Path) -> bool:
    """Whether the run wrote its ``summary.json`` (the last file a finished run writes)."""
    return (Path(run_dir) / SUMMARY_NAME).is_file()


def write_json(path: str | Path, data: dict) -> None:
    """``data`` as indented JSON, atomically (``summary.json``, ``job.json``)."""
    atomic_write_text(Path(path), json.dumps(data, indent=2) + "\n")


def checkpoint_path(run_dir: str | Path) -> Path | None:
    """The run's checkpoint, None when it has none yet."""
    p = Path(run_dir) / CHECKPOINT_NAME
    return p if p.is_file() else None
