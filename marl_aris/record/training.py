"""Trainer callbacks that put training into rerun (``marl-aris train --rerun --record-every N``).

Both follow the trainer's callback protocol (:func:`marl_aris.train.trainer.train`): optional
``on_episode(row)`` after each ``metrics.csv`` row, ``on_update(trainer)`` after each update,
``close()`` at the end.

* :class:`TrainingLogger` writes ``RUN/training.rrd``: every metrics row on the ``episode``
  timeline (``training/reward``, ``training/sum_rate``, ``training/rates`` with one series per
  user, ``training/qos_violations``, ``training/safety_violations``, and any other numeric column
  as ``training/<column>``). The file is rewritten atomically from the rows kept in memory at
  most every ``min_interval_s`` seconds and at ``close()``, so it is always complete and can be
  opened while training runs; a resumed run first takes the earlier rows from ``metrics.csv``.
* :class:`RolloutRecorder` writes ``RUN/rollouts/episode_<k>.rrd`` (k: episodes trained, five
  digits) every ``every`` training episodes: one evaluation episode of the current policy, with
  a fixed evaluation seed so successive files face the same fading and show the policy improve.
"""

from __future__ import annotations

import csv
import math
import re
import time
from pathlib import Path

import numpy as np
import rerun as rr
import torch

from marl_aris.config import Config
from marl_aris.errors import UserError
from marl_aris.evaluation import run_episodes
from marl_aris.record.blueprint import EPISODE_TIMELINE, training_blueprint
from marl_aris.record.recorder import EpisodeFile, EpisodeRecorder, write_rrd
from marl_aris.run_dir import METRICS_NAME, ROLLOUTS_DIR, TRAINING_RRD_NAME

ROLLOUT_DIGITS = 5
"""digits of k in ``episode_<k>.rrd``"""
RATE_PREFIX = "rate_"
"""metrics columns ``rate_<user>`` go to one entity, ``training/rates``"""


def log_training(rec: rr.RecordingStream, rows: list[dict[str, float]]) -> None:
    """Log metrics rows (each with an ``episode`` key) on the ``episode`` timeline."""
    episode = np.array([int(r["episode"]) for r in rows])
    keys = list(dict.fromkeys(k for r in rows for k in r if k != "episode"))
    values = np.array([[r.get(k, math.nan) for k in keys] for r in rows], dtype=np.float64)
    groups: dict[str, list[int]] = {}
    for j, k in enumerate(keys):
        groups.setdefault("training/rates" if k.startswith(RATE_PREFIX) else f"training/{k}", []).append(j)
    index = [rr.TimeColumn(EPISODE_TIMELINE, sequence=episode)]
    for path, cols in groups.items():
        names = [keys[j].removeprefix(RATE_PREFIX) if path == "training/rates" else keys[j] for j in cols]
        rec.log(path, rr.SeriesLines(names=names), static=True)
        rec.send_columns(path, index, rr.Scalars.columns(scalars=values[:, cols]))


def _numeric(row: dict) -> dict[str, float]:
    """The numeric entries of a metrics row, as floats (strings from a CSV are parsed)."""
    out = {}
    for k, v in row.items():
        try:
            out[k] = float(v)
        except (TypeError, ValueError):
            continue
    return out


class TrainingLogger:
    """Per-episode training metrics to ``RUN/training.rrd`` on the ``episode`` timeline.

    Args:
        run_dir: the run folder.
        run_name: recording name prefix (default: the folder's name).
        min_interval_s: seconds between two rewrites of the file during training.
    """

    def __init__(self, run_dir: str | Path, run_name: str | None = None, min_interval_s: float = 10.0):
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / TRAINING_RRD_NAME
        self.name = f"{run_name or self.run_dir.resolve().name}/training"
        self.min_interval_s = min_interval_s
        self.rows: list[dict[str, float]] = []
        self._started = False
        self._written = 0
        self._last_write = -math.inf

    def on_episode(self, row: dict) -> None:
        """Keep one metrics row (and, at the first, the earlier rows of a resumed run)."""
        row = _numeric(row)
        if not self._started:
            self._started = True
            self.rows = self._earlier_rows(row["episode"])
        self.rows.append(row)

    def on_update(self, trainer) -> None:
        """Rewrite the file if ``min_interval_s`` has passed since the last write."""
        if time.monotonic() - self._last_write >= self.min_interval_s:
            self.write()

    def close(self) -> None:
        """Write every row kept."""
        self.write()

    def write(self) -> None:
        """Rewrite ``training.rrd`` atomically (nothing to do without new rows)."""
        if len(self.rows) == self._written:
            return
        rows = list(self.rows)
        write_rrd(
            self.path,
            self.name,
            f"{self.run_dir.resolve()}/training",
            training_blueprint(),
            lambda rec: log_training(rec, rows),
        )
        self._written = len(rows)
        self._last_write = time.monotonic()

    def _earlier_rows(self, episode: float) -> list[dict[str, float]]:
        """Rows of ``metrics.csv`` before ``episode`` (a resumed run's history)."""
        metrics = self.run_dir / METRICS_NAME
        if not metrics.is_file():
            return []
        with open(metrics, newline="") as fh:
            rows = [_numeric(r) for r in csv.DictReader(fh)]
        return [r for r in rows if r.get("episode", math.inf) < episode]


class RolloutRecorder:
    """Every ``every`` training episodes, one evaluation episode to ``RUN/rollouts/episode_<k>.rrd``.

    Args:
        cfg: the run's config (the evaluation episode runs on it).
        run_dir: the run folder.
        every: N, training episodes between two recordings.
        seed: evaluation seed, the same for every recording.
        device: torch device of the evaluation simulator (default: the trainer's ``device``).
        run_name: recording name prefix (default: the folder's name).
    """

    def __init__(
        self,
        cfg: Config,
        run_dir: str | Path,
        every: int,
        seed: int = 0,
        device: str | torch.device | None = None,
        run_name: str | None = None,
    ):
        if every < 1:
            raise UserError(f"--record-every must be >= 1, got {every}")
        self.cfg, self.every, self.seed, self.device = cfg, int(every), seed, device
        self.dir = Path(run_dir) / ROLLOUTS_DIR
        self.run_name = run_name or Path(run_dir).resolve().name
        self.written: list[Path] = []
        # a resumed run continues after its last recording
        done = [
            int(m.group(1))
            for p in self.dir.glob("episode_*.rrd")
            if (m := re.fullmatch(r"episode_(\d+)\.rrd", p.name))
        ]
        self._last = max(done, default=0)

    def on_update(self, trainer) -> None:
        """Record a rollout when ``trainer.episodes_done`` has passed a multiple of ``every``."""
        k = int(trainer.episodes_done)
        if k // self.every <= self._last // self.every:
            return
        self._last = k
        name = f"{self.run_name}/rollout/episode_{k:0{ROLLOUT_DIGITS}d}"
        path = self.dir / f"episode_{k:0{ROLLOUT_DIGITS}d}.rrd"
        # the id holds the run folder's full path: runs in folders of one name never merge
        recorder = EpisodeRecorder([EpisodeFile(path, name, f"{self.dir.resolve()}/{name}")])
        device = self.device if self.device is not None else trainer.device
        with torch.no_grad():
            run_episodes(self.cfg, trainer.policy(), 1, self.seed, device, hook=recorder)
        self.written.append(path)

    def close(self) -> None:
        """Nothing to finish: every recording is complete when written."""
