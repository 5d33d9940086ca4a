"""Train MO-PPO from Python, then compare it with the baselines on the same evaluation episodes.

Trains the paper's single-agent MO-PPO (``configs/paper.yaml``) for ``--episodes`` episodes into
``--out``, then evaluates the trained policy (deterministic actions) next to random actions, hover
with random phases, the closed form and no RIS, every policy on the same fading (one evaluation
seed), and prints mean episode reward, sum rate and the edge user's rate for each.

Usage::

    python examples/train_and_compare.py [--episodes 750] [--out runs/example] [--eval-episodes 20]

The same from the command line::

    marl-aris train configs/paper.yaml --out runs/example
    marl-aris evaluate runs/example --policy checkpoint --episodes 20 --seed 123 --json
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from baselines import ClosedFormPolicy, HoverRandomPhasePolicy, NoRisPolicy, RandomPolicy
from marl_aris.config import load_config
from marl_aris.evaluation import run_episodes, summarize
from marl_aris.train.policy import CheckpointPolicy
from marl_aris.train.trainer import train

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=750, help="training episodes (default 750)")
    ap.add_argument("--out", default="runs/example", help="run folder (default runs/example)")
    ap.add_argument("--eval-episodes", type=int, default=20, help="evaluation episodes (default 20)")
    ap.add_argument("--seed", type=int, default=123, help="evaluation seed (default 123)")
    ap.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override, as marl-aris --set (repeatable)",
    )
    args = ap.parse_args()
    torch.set_num_threads(1)  # small networks: one thread is the fastest on a CPU

    cfg = load_config(PAPER, [f"train.episodes={args.episodes}", *args.overrides])
    summary = train(cfg, args.out)
    print(
        f"trained {summary['episodes']} episodes in {summary['wall_s']:.0f} s "
        f"({summary['train_env_steps_per_s']:.0f} env-steps/s)"
    )

    policies = [
        ("MO-PPO (trained)", CheckpointPolicy(Path(args.out) / "checkpoint.pt", cfg)),
        ("random", RandomPolicy()),
        ("hover, random phases", HoverRandomPhasePolicy()),
        ("closed form", ClosedFormPolicy()),
        ("no RIS", NoRisPolicy()),
    ]
    edge = cfg.scenario.num_cells  # users are the I centre users, then the edge users
    print(f"{'policy':24s} {'episode reward':>16s} {'sum rate':>10s} {'edge rate':>10s}  [bps/Hz]")
    for label, policy in policies:
        s = summarize(run_episodes(cfg, policy, args.eval_episodes, seed=args.seed), label, args.seed)
        edge_rate = list(s["mean_rates"].values())[edge]
        print(
            f"{label:24s} {s['mean_reward']:9.1f} ± {s['reward_ci95']:5.1f} "
            f"{s['mean_sum_rate']:10.3f} {edge_rate:10.3f}"
        )


if __name__ == "__main__":
    main()
