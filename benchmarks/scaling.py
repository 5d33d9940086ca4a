"""How the per-slot cost grows with the number of cells I, aerial RIS M and RIS elements K.

Two costs, each measured on one torch thread (the CLI's setting on the CPU) on the ``hex``
layout in ``per_entity`` mode, every other key the paper's (``configs/paper.yaml``) except the
obstacles, fixed at the paper's O = 2 so that only I, M and K change:

* ``sim_us_per_env_slot`` -- :meth:`BatchedSimulator.step` for N environments at once (default
  N = 1024; random moves, phases and lambdas drawn beforehand), divided by N. The noise is drawn in
  line (no prefetch thread), so the figure is the whole work of a slot on one core.
* ``train_us_per_env_step`` -- one MO-PPO iteration of the trainer (``Trainer.collect``: the
  rollout of ``train.num_envs`` x ``train.rollout_slots`` env-steps with actor sampling, the
  centralised critic and storage; ``Trainer.update``: E epochs of minibatch Adam steps on both
  clipped objectives and the value loss), divided by the env-steps it learns from; split into
  ``rollout_us_per_env_step`` and ``update_us_per_env_step``.

Each figure is the fastest of ``--repeats`` timings (timeit's rule: the others only add
interference from other processes). Sweeps: I alone, M alone, K alone, and all three together
(:data:`SWEEPS`). For each sweep and cost the script fits the exponent ``b`` of
``cost ~ (I M K)^b`` (least squares on the logarithms): ``b <= 1`` means the cost grows no faster
than linearly in I M K.

Usage::

    python benchmarks/scaling.py [--num-envs 1024] [--repeats 3] [--steps 5] [--out DIR] [--json]
    python benchmarks/scaling.py --quick --json     # seconds: a smoke test, not for figures

``--out DIR`` writes ``scaling.json``, ``scaling.csv`` and ``scaling.md`` (atomically).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from marl_aris.config import Config, load_config
from marl_aris.io import atomic_write_text
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.train.trainer import Trainer

ROOT = Path(__file__).resolve().parents[1]
PAPER_CONFIG = ROOT / "configs" / "paper.yaml"

Size = tuple[int, int, int]
"""(I, M, K)"""
SWEEPS: dict[str, tuple[Size, ...]] = {
    "I": tuple((i, 2, 120) for i in (2, 4, 8, 16, 32)),
    "M": tuple((8, m, 120) for m in (1, 2, 4, 8)),
    "K": tuple((8, 2, k) for k in (30, 60, 120, 240, 480)),
    "joint": ((2, 1, 30), (4, 2, 60), (8, 4, 120), (12, 6, 180)),
}
"""sizes per sweep: one factor at a time around (I, M, K) = (8, 2, 120), then all three together"""
QUICK_SWEEPS: dict[str, tuple[Size, ...]] = {
    "I": ((2, 1, 8), (4, 1, 8)),
    "M": ((4, 1, 8), (4, 2, 8)),
    "K": ((4, 1, 8), (4, 1, 16)),
    "joint": ((2, 1, 8), (4, 2, 16)),
}
"""a few tiny sizes for ``--quick``"""
QUICK_TRAIN = {"train.num_envs": 2, "train.rollout_slots": 2, "train.epochs": 1}
"""``--quick`` training schedule (the paper's otherwise)"""
NUM_OBSTACLES = 2
"""O of every size: the paper's, so that only I, M and K change"""


@dataclass
class Row:
    """One size of one sweep (microseconds)."""

    sweep: str
    num_cells: int
    num_uavs: int
    ris_elements: int
    num_users: int
    imk: int
    sim_us_per_env_slot: float
    rollout_us_per_env_step: float
    update_us_per_env_step: float
    train_us_per_env_step: float


def size_config(size: Size, overrides: dict | None = None) -> Config:
    """The paper config on the hex layout at (I, M, K), per-entity agents."""
    I, M, K = size
    return load_config(
        PAPER_CONFIG,
        {
            "scenario.layout": "hex",
            "scenario.num_cells": I,
            "scenario.num_uavs": M,
            "scenario.ris_elements": K,
            "scenario.num_obstacles": NUM_OBSTACLES,
            "agents.mode": "per_entity",
            **(overrides or {}),
        },
    )


def best_of(repeats: int, fn) -> float:
    """The smallest of ``repeats`` wall-clock timings of ``fn()`` in seconds."""
    best = math.inf
    for _ in range(repeats):
        tic = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - tic)
    return best


def sim_cost(cfg: Config, num_envs: int, steps: int, repeats: int) -> tuple[float, int]:
    """``(seconds per env-slot, U)`` of the batched simulator."""
    sim = BatchedSimulator(cfg, num_envs, seed=0, prefetch=False)
    gen = torch.Generator().manual_seed(0)
    N, M, K, I = num_envs, sim.M, sim.K, sim.I
    moves = torch.randint(0, 5, (steps, N, M), generator=gen)
    theta = (torch.rand(N, M, K, generator=gen, dtype=sim.dtype) * 2 - 1) * torch.pi
    lam = 0.5 + 0.5 * torch.rand(N, I, generator=gen, dtype=sim.dtype)

    def loop() -> None:
        for s in range(steps):
            if bool(sim.step(Action(moves[s], theta, lam)).truncated[0]):
                sim.reset()

    sim.step(Action(moves[0], theta, lam))  # warm-up
    per_slot = best_of(repeats, loop) / steps
    users = sim.U
    sim.close()
    return per_slot / N, users


def train_cost(cfg: Config, repeats: int) -> tuple[float, float]:
    """``(rollout, update)`` seconds per env-step of one MO-PPO iteration."""
    with tempfile.TemporaryDirectory(prefix="marl-aris-scaling-") as tmp:
        trainer = Trainer(cfg, tmp, progress=False)
        try:
            slots, _ = trainer.collect()  # warm-up
            trainer.update(slots, cfg.train.num_envs)
            rollout = best_of(repeats, trainer.collect)
            n = cfg.train.num_envs
            update = best_of(repeats, lambda: trainer.update(cfg.train.rollout_slots, n))
        finally:
            trainer.close()
    steps = cfg.train.num_envs * cfg.train.rollout_slots
    return rollout / steps, update / steps


def exponent(rows: list[Row], key: str) -> float:
    """Least-squares slope of log(cost) against log(I M K)."""
    x = np.log([r.imk for r in rows])
    y = np.log([getattr(r, key) for r in rows])
    return float(np.polyfit(x, y, 1)[0])


COSTS = ("sim_us_per_env_slot", "train_us_per_env_step", "rollout_us_per_env_step", "update_us_per_env_step")
"""the measured costs, each fitted per sweep"""


def run(num_envs: int, steps: int, repeats: int, quick: bool) -> dict:
    """Every sweep; returns rows, exponents and the settings."""
    sweeps = QUICK_SWEEPS if quick else SWEEPS
    train_over = QUICK_TRAIN if quick else {}
    rows: list[Row] = []
    tic = time.perf_counter()
    for name, sizes in sweeps.items():
        for size in sizes:
            cfg = size_config(size, train_over)
            sim_s, users = sim_cost(cfg, num_envs, steps, repeats)
            roll_s, upd_s = train_cost(cfg, repeats)
            I, M, K = size
            rows.append(
                Row(
                    name,
                    I,
                    M,
                    K,
                    users,
                    I * M * K,
                    1e6 * sim_s,
                    1e6 * roll_s,
                    1e6 * upd_s,
                    1e6 * (roll_s + upd_s),
                )
            )
            print(
                f"{name:>5} I={I:<3} M={M:<2} K={K:<4} sim {rows[-1].sim_us_per_env_slot:9.2f} "
                f"us/env-slot, train {rows[-1].train_us_per_env_step:9.1f} us/env-step",
                file=sys.stderr,
                flush=True,
            )
    fits = {
        name: {key: exponent([r for r in rows if r.sweep == name], key) for key in COSTS} for name in sweeps
    }
    t = load_config(PAPER_CONFIG).train if not quick else size_config((2, 1, 8), train_over).train
    return {
        "rows": [asdict(r) for r in rows],
        "exponents": fits,
        "num_envs": num_envs,
        "steps": steps,
        "repeats": repeats,
        "quick": quick,
        "train": {
            "num_envs": t.num_envs,
            "rollout_slots": t.rollout_slots,
            "epochs": t.epochs,
            "minibatch_size": t.minibatch_size,
        },
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "wall_s": time.perf_counter() - tic,
    }


def markdown(result: dict) -> str:
    """The table of every size and the fitted exponents."""
    lines = [
        f"Per-slot cost vs I, M, K (hex layout, per-entity agents, O = {NUM_OBSTACLES}; "
        f"simulator: N = {result['num_envs']} environments, noise in line; training: "
        f"{result['train']['num_envs']} envs x {result['train']['rollout_slots']} slots per "
        f"iteration, {result['train']['epochs']} epochs, minibatch "
        f"{result['train']['minibatch_size']}; {result['torch_threads']} torch thread, best "
        f"of {result['repeats']})",
        "",
        "| sweep | I | M | K | users | I M K | simulator [us / env-slot] | rollout "
        "[us / env-step] | update [us / env-step] | training [us / env-step] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['sweep']} | {r['num_cells']} | {r['num_uavs']} | {r['ris_elements']} | "
            f"{r['num_users']} | {r['imk']} | {r['sim_us_per_env_slot']:.2f} | "
            f"{r['rollout_us_per_env_step']:.1f} | {r['update_us_per_env_step']:.1f} | "
            f"{r['train_us_per_env_step']:.1f} |"
        )
    lines += [
        "",
        "Exponent b of cost ~ (I M K)^b per sweep (least squares on the logarithms):",
        "",
        "| sweep | simulator | training | rollout | update |",
        "|---|---|---|---|---|",
    ]
    for name, fit in result["exponents"].items():
        lines.append(
            f"| {name} | {fit['sim_us_per_env_slot']:.2f} | "
            f"{fit['train_us_per_env_step']:.2f} | {fit['rollout_us_per_env_step']:.2f} | "
            f"{fit['update_us_per_env_step']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def write(out: Path, result: dict) -> None:
    """``scaling.json``, ``scaling.csv``, ``scaling.md`` in ``out``."""
    atomic_write_text(out / "scaling.json", json.dumps(result, indent=2) + "\n")
    buf = io.StringIO()
    writer = csv.DictWriter(buf, list(result["rows"][0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(result["rows"])
    atomic_write_text(out / "scaling.csv", buf.getvalue())
    atomic_write_text(out / "scaling.md", markdown(result))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, default=None, help="N of the simulator (default 1024, quick 16)")
    p.add_argument("--steps", type=int, default=None, help="slots per simulator timing (default 5)")
    p.add_argument(
        "--repeats", type=int, default=None, help="timings per figure, the best is kept (default 3, quick 1)"
    )
    p.add_argument("--quick", action="store_true", help="tiny sizes and schedule: a smoke test")
    p.add_argument("--out", type=Path, default=None, help="write scaling.{json,csv,md} here")
    p.add_argument("--json", action="store_true", help="print JSON instead of the markdown table")
    args = p.parse_args(argv)
    for name in ("num_envs", "steps", "repeats"):
        value = getattr(args, name)
        if value is not None and value < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1, got {value}")
    torch.set_num_threads(1)
    result = run(
        args.num_envs or (16 if args.quick else 1024),
        args.steps or (2 if args.quick else 5),
        args.repeats or (1 if args.quick else 3),
        args.quick,
    )
    if args.out is not None:
        write(args.out, result)
    print(json.dumps(result, indent=2) if args.json else markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
