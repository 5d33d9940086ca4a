"""``marl-aris train CONFIG``: train MO-PPO into a run folder (docs/design.md, "At the command line").

Writes ``config.yaml`` (resolved), ``metrics.csv`` (a row per episode), ``updates.csv`` (a row per
PPO update), ``checkpoint.pt`` (atomic) and ``summary.json`` into ``--out``, with a progress bar;
the same curves to TensorBoard (the default when it is installed) or W&B with ``--logger``.
``--resume`` continues an interrupted run from its last complete checkpoint.
With ``train.rollout_workers: W`` (W >= 1) the environments are stepped by W Ray actors, on a
local Ray instance or, with ``--ray-address``, on a running cluster.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from marl_aris.cli.common import (
    add_device_argument,
    add_set_argument,
    check_out_dir,
    seed,
)
from marl_aris.config import load_config
from marl_aris.device import resolve_device
from marl_aris.errors import UserError
from marl_aris.train.loggers import LOGGERS, build_loggers, default_loggers

RUNS_DIR = Path("runs")
"""parent of the default run folders, ``runs/<config name>-seed<N>``"""


def register(sub) -> None:
    p = sub.add_parser(
        "train", help="train MO-PPO (single-agent or shared-critic multi-agent)", description=__doc__
    )
    p.add_argument("config", metavar="CONFIG", help="config YAML, e.g. configs/paper.yaml")
    p.add_argument("--out", default=None, help="run folder (default: runs/<config name>-seed<N>)")
    p.add_argument("--seed", type=seed, default=None, help="train.seed (default: the config's)")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its last complete checkpoint (a folder "
        "without one starts afresh)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--logger",
        action="append",
        choices=LOGGERS,
        default=None,
        help="where the training curves go besides metrics.csv and updates.csv, "
        "repeatable: csv (the CSV files only), tensorboard (RUN/tensorboard), "
        "wandb (RUN/wandb; WANDB_MODE=offline works offline); default: "
        "tensorboard when it is installed",
    )
    p.add_argument(
        "--rerun",
        action="store_true",
        help="log every metrics row to RUN/training.rrd on an 'episode' timeline",
    )
    p.add_argument(
        "--record-every",
        type=int,
        default=None,
        metavar="N",
        help="every N training episodes, record one evaluation episode of the current "
        "policy to RUN/rollouts/episode_<k>.rrd",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDR",
        help="Ray cluster the rollout workers join (auto, host:port, ray://host:10001; "
        "train.rollout_workers >= 1); default: start a local Ray instance",
    )
    add_set_argument(p)
    add_device_argument(p)
    p.set_defaults(func=run)


def build_callbacks(args: argparse.Namespace, cfg, out: Path) -> list:
    """Trainer callbacks requested on the command line: ``--logger`` (:mod:`marl_aris.train.loggers`),
    ``--rerun`` and ``--record-every N`` (:mod:`marl_aris.record.training`)."""
    from marl_aris.record.training import RolloutRecorder, TrainingLogger

    callbacks: list = build_loggers(args.logger or default_loggers(), cfg, out)
    if args.rerun:
        callbacks.append(TrainingLogger(out))
    if args.record_every is not None:
        callbacks.append(RolloutRecorder(cfg, out, args.record_every))
    return callbacks


def run(args: argparse.Namespace) -> int:
    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"train.seed={args.seed}")
    if args.device is not None:
        overrides.append(f"train.device={args.device}")
    if not Path(args.config).is_file() or Path(args.config).suffix not in (".yaml", ".yml"):
        raise UserError(f"CONFIG {args.config!r} must be an existing .yaml file")
    cfg = load_config(args.config, overrides)
    if args.ray_address is not None and not cfg.train.rollout_workers:
        raise UserError("--ray-address is for train.rollout_workers >= 1 (--set train.rollout_workers=W)")
    default = RUNS_DIR / f"{Path(args.config).stem}-seed{cfg.train.seed}"
    out = str(default) if args.out is None else args.out
    if args.resume and not Path(out).exists():
        raise UserError(f"--resume: nothing to resume, {out!r} does not exist")
    out = check_out_dir(out)
    device = resolve_device(args.device, cfg)
    from marl_aris.train.trainer import train

    try:
        summary = train(
            cfg,
            out,
            resume=args.resume,
            device=device,
            progress=not args.no_progress,
            callbacks=build_callbacks(args, cfg, out),
            ray_address=args.ray_address,
        )
    except OSError as exc:
        if exc.filename is not None:
            raise
        # a write into an open CSV file (a full disk) names no file: name the run folder
        raise OSError(exc.errno, exc.strerror or str(exc), str(out)) from None
    print(json.dumps({"run_dir": str(out), **summary}, indent=2))
    return 0
