"""``marl-aris evaluate CONFIG|RUN_DIR|CHECKPOINT --policy NAME``: mean reward and rates."""

from __future__ import annotations

import argparse
import json

from marl_aris.cli.common import (
    add_device_argument,
    add_set_argument,
    resolve_source,
    seed,
)
from marl_aris.cli.policies import POLICIES, make_policy
from marl_aris.device import resolve_device
from marl_aris.errors import UserError


def register(sub) -> None:
    p = sub.add_parser("evaluate", help="evaluate a policy over whole episodes", description=__doc__)
    p.add_argument("source", metavar="CONFIG|RUN_DIR|CHECKPOINT")
    p.add_argument("--policy", required=True, help="one of: " + ", ".join(POLICIES))
    p.add_argument("--episodes", type=int, default=10, help="episodes to run (default 10)")
    p.add_argument("--seed", type=seed, default=0, help="evaluation seed (default 0)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument(
        "--no-progress", action="store_true", help="no progress bar (shown on a terminal only, on stderr)"
    )
    add_set_argument(p)
    add_device_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.episodes < 1:
        raise UserError(f"--episodes must be >= 1, got {args.episodes}")
    source = resolve_source(args.source, args.overrides)
    device = resolve_device(args.device, source.config)
    policy = make_policy(args.policy, source)
    from marl_aris.evaluation import run_episodes, summarize

    stats = run_episodes(
        source.config, policy, args.episodes, args.seed, device, progress=not args.no_progress
    )
    summary = summarize(stats, args.policy, args.seed)
    if policy.variant:
        summary["variant"] = policy.variant
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        label = summary["policy"] + (f" ({policy.variant})" if policy.variant else "")
        print(f"policy {label}: {summary['episodes']} episodes, seed {args.seed}")
        print(f"  mean episode reward  {summary['mean_reward']:.2f} +- {summary['reward_ci95']:.2f} (95% CI)")
        print(f"  mean sum rate        {summary['mean_sum_rate']:.3f} bps/Hz")
        for user, rate in summary["mean_rates"].items():
            print(f"  rate {user:<16}{rate:.3f} bps/Hz")
        print(f"  QoS violation rate   {summary['qos_violation_rate']:.3f}")
        print(f"  safety violations    {summary['safety_violations']:.2f} per episode")
    return 0
