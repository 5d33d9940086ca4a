"""Training curves where people read them: TensorBoard and Weights & Biases.

``metrics.csv`` and ``updates.csv`` are always written (:mod:`marl_aris.train.trainer`); the
loggers here send *the same rows* to the dashboards CleanRL, SB3, BenchMARL and RLlib users read
their runs with, as trainer callbacks (``marl-aris train --logger ...``):

* ``csv`` -- the CSV files only;
* ``tensorboard`` -- event files in ``RUN/tensorboard/`` (:data:`~marl_aris.run_dir.TENSORBOARD_DIR`,
  ``tensorboard --logdir RUN``), through ``torch.utils.tensorboard`` (needs the ``tensorboard``
  package, ``pip install 'marl-aris[tensorboard]'``); the default when it is installed;
* ``wandb`` -- a W&B run in ``RUN/wandb/`` (project ``$WANDB_PROJECT``, default ``marl_aris``;
  the resolved config as its config); offline with ``WANDB_MODE=offline`` (``wandb sync`` later).

Every scalar column becomes one curve over ``env_steps``, named ``metrics/<column>`` (a row per
episode: reward, sum rate, per-user rates, violations) and ``updates/<column>`` (a row per PPO
update: the policy losses, approximate KL and clip fractions of each action part, ``_discrete``
for the moves and ``_continuous`` for the phases and lambdas, the entropies, value loss,
explained variance, gradient norm, mean log sigma, env-steps/s). A resumed run continues the
curves from its checkpoint: TensorBoard purges the events the interrupted run wrote after it
(``purge_step``), as the trainer cuts the CSV files back.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

from marl_aris.config import Config
from marl_aris.config.loader import config_to_dict
from marl_aris.errors import UserError
from marl_aris.run_dir import TENSORBOARD_DIR

LOGGERS = ("csv", "tensorboard", "wandb")
"""the names ``--logger`` takes"""
STEP = "env_steps"
"""the x axis of every curve (a column of both CSV files)"""
COUNTERS = ("episode", "update", "episodes", STEP)
"""columns that count progress: not logged as curves"""


def default_loggers() -> list[str]:
    """``["csv", "tensorboard"]`` when tensorboard is installed, else ``["csv"]``."""
    return ["csv", "tensorboard"] if importlib.util.find_spec("tensorboard") is not None else ["csv"]


def build_loggers(names: list[str], cfg: Config, run_dir: str | Path) -> list:
    """The trainer callbacks of logger names ``names`` (``csv`` adds none: the CSV files are
    always written).

    Raises:
        UserError: an unknown name, or a logger whose library is not installed (one line).
    """
    out: list = []
    for name in dict.fromkeys(names):
        if name not in LOGGERS:
            raise UserError(f"--logger {name!r}: expected one of {', '.join(LOGGERS)}")
        if name == "csv":
            continue
        if importlib.util.find_spec(name) is None:
            raise UserError(
                f"--logger {name} needs the {name} package: pip install 'marl-aris[{name}]' (or --logger csv)"
            )
        out.append(TensorBoardLogger(run_dir) if name == "tensorboard" else WandbLogger(cfg, run_dir))
    return out


def _scalars(row: dict, group: str) -> dict[str, float]:
    """``{"<group>/<column>": value}`` of a CSV row's numeric columns but the counters."""
    return {
        f"{group}/{k}": float(v)
        for k, v in row.items()
        if k not in COUNTERS and isinstance(v, (int, float)) and not isinstance(v, bool)
    }


class TensorBoardLogger:
    """The CSV rows as TensorBoard scalars in ``run_dir/tensorboard`` (module docstring)."""

    def __init__(self, run_dir: str | Path):
        self.log_dir = Path(run_dir) / TENSORBOARD_DIR
        self.writer = None

    def on_start(self, trainer) -> None:
        """Open the writer; events after the checkpoint's ``env_steps`` (an interrupted run's)
        are purged."""
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(str(self.log_dir), purge_step=trainer.env_steps + 1)

    def on_episode(self, row: dict) -> None:
        for tag, value in _scalars(row, "metrics").items():
            self.writer.add_scalar(tag, value, row[STEP])

    def on_update_row(self, row: dict) -> None:
        for tag, value in _scalars(row, "updates").items():
            self.writer.add_scalar(tag, value, row[STEP])

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


class WandbLogger:
    """The CSV rows as a W&B run in ``run_dir/wandb`` (module docstring); each curve over
    ``env_steps`` (``define_metric``), so the episode and update rows may interleave."""

    def __init__(self, cfg: Config, run_dir: str | Path):
        self.cfg, self.run_dir, self.run = cfg, Path(run_dir), None

    def on_start(self, trainer) -> None:
        import wandb

        self.run = wandb.init(
            project=os.environ.get("WANDB_PROJECT", "marl_aris"),
            dir=str(self.run_dir),
            name=self.run_dir.resolve().name,
            config=config_to_dict(self.cfg),
        )
        self.run.define_metric(STEP)
        self.run.define_metric("*", step_metric=STEP)

    def on_episode(self, row: dict) -> None:
        self.run.log({STEP: row[STEP], **_scalars(row, "metrics")})

    def on_update_row(self, row: dict) -> None:
        self.run.log({STEP: row[STEP], **_scalars(row, "updates")})

    def close(self) -> None:
        if self.run is not None:
            self.run.finish()
