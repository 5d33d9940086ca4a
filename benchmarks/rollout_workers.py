"""Training with and without rollout workers (``train.rollout_workers``), one round each, in one run.

    python benchmarks/rollout_workers.py [CONFIG] [--runs 0,2,2i,0] [--episodes 25] [--set KEY=VALUE ...]

Each entry of ``--runs`` trains ``--episodes`` episodes (default: one round of the config's
``train.num_envs``) into a temporary folder: ``W`` with W Ray actors (0: the in-process loop),
``Wi`` the same W shards stepped in this process (``rollout_backend="inline"``). Prints one JSON
line per run: the start-up (Ray and the workers' environments included), the training wall time
and env-steps/s (``summary.json``), and the wall and CPU seconds of the rollouts and of the
updates in this process (for ``Wi`` also each shard's rollout CPU seconds: what a worker spends).
On a shared machine compare CPU seconds: the wall time follows the load. One torch thread.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import torch

from marl_aris.config import load_config
from marl_aris.train import workers
from marl_aris.train.trainer import Trainer


def timed(acc: list[float], fn):
    """``fn`` adding its wall and CPU seconds to ``acc``."""

    def call(*args):
        wall, cpu = time.perf_counter(), time.process_time()
        out = fn(*args)
        acc[0] += time.perf_counter() - wall
        acc[1] += time.process_time() - cpu
        return out

    return call


def one_run(config: str, spec: str, episodes: int | None, overrides: list[str], out: Path) -> dict:
    W, backend = int(spec.rstrip("i")), "inline" if spec.endswith("i") else "ray"
    if episodes is None:  # one round
        episodes = load_config(config, overrides).train.num_envs
    cfg = load_config(config, [*overrides, f"train.rollout_workers={W}", f"train.episodes={episodes}"])
    shard_cpu: list[float] = []
    collect = workers.Shard.collect  # patched here: inline shards only (actors import afresh)

    def shard_collect(self, *args):
        cpu = time.process_time()
        result = collect(self, *args)
        shard_cpu.append(time.process_time() - cpu)
        return result

    workers.Shard.collect = shard_collect
    try:
        tic = time.perf_counter()
        trainer = Trainer(cfg, out, progress=False, rollout_backend=backend)
        start_s = time.perf_counter() - tic
        rollout, update = [0.0, 0.0], [0.0, 0.0]
        trainer.collect = timed(rollout, trainer.collect)
        trainer.update = timed(update, trainer.update)
        summary = trainer.run()
    finally:
        workers.Shard.collect = collect
    row = {
        "run": spec,
        "start_s": round(start_s, 2),
        "train_wall_s": summary["wall_s"],
        "train_env_steps_per_s": round(summary["train_env_steps_per_s"], 1),
        "rollout_wall_s": round(rollout[0], 2),
        "rollout_cpu_s": round(rollout[1], 2),
        "update_wall_s": round(update[0], 2),
        "update_cpu_s": round(update[1], 2),
    }
    if shard_cpu:
        row["shard_rollout_cpu_s"] = [round(sum(shard_cpu[w::W]), 2) for w in range(W)]
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", nargs="?", default="configs/hex16_uav4.yaml")
    p.add_argument("--runs", default="0,2,2i,0")
    p.add_argument("--episodes", type=int, default=None)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory(prefix="marl-aris-workers-") as tmp:
        for i, spec in enumerate(args.runs.split(",")):
            row = one_run(args.config, spec, args.episodes, args.set, Path(tmp) / f"run{i}")
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
