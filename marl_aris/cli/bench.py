"""``marl-aris bench [--json]``: env-steps/s of the PettingZoo env loop, the batched simulator and
training, measured in one run on the paper config (see :mod:`marl_aris.benchmark`)."""

from __future__ import annotations

import argparse
import json

from marl_aris.cli.common import add_device_argument, add_set_argument
from marl_aris.config import load_config
from marl_aris.device import resolve_device
from marl_aris.errors import UserError


def register(sub) -> None:
    p = sub.add_parser("bench", help="measure env-steps/s of the envs and of training", description=__doc__)
    p.add_argument(
        "--config",
        default=None,
        metavar="CONFIG",
        help="config to measure (default: the paper's, as configs/paper.yaml)",
    )
    p.add_argument(
        "--num-envs",
        type=int,
        default=None,
        metavar="N",
        help="environments of the batched simulator (default 4096; --quick 256)",
    )
    p.add_argument(
        "--quick", action="store_true", help="a few seconds with fewer steps (a smoke test, not for figures)"
    )
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument(
        "--no-progress", action="store_true", help="no progress bar (shown on a terminal only, on stderr)"
    )
    add_set_argument(p)
    add_device_argument(p)
    p.set_defaults(func=run)


MAX_BENCH_ENVS = 2**18
"""largest --num-envs (2.5 GB of complex64 channel draws a slot at K = 120)"""


def run(args: argparse.Namespace) -> int:
    if args.num_envs is not None and not 1 <= args.num_envs <= MAX_BENCH_ENVS:
        raise UserError(f"--num-envs must be in 1..{MAX_BENCH_ENVS:,}, got {args.num_envs}")
    cfg = load_config(args.config, args.overrides)
    device = resolve_device(args.device, cfg)
    from marl_aris.benchmark import run_benchmark

    result = run_benchmark(
        cfg, device, quick=args.quick, num_envs=args.num_envs, progress=not args.no_progress
    )
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(
        f"marl-aris bench: {result['agents_mode']} agents, K = {result['ris_elements']}, "
        f"{result['device']}, {result['torch_threads']} torch thread(s)"
        + (" (quick)" if result["quick"] else "")
    )
    rows = [
        ("PettingZoo env loop (1 env)", result["pettingzoo_env_steps_per_s"]),
        (f"batched simulator (N = {result['batched_num_envs']})", result["batched_env_steps_per_s"]),
        (f"training vector env (N = {result['batched_num_envs']})", result["vector_env_steps_per_s"]),
        ("noise draws only (bound)", result["noise_bound_env_steps_per_s"]),
        (f"training (N = {result['train']['num_envs']})", result["train_env_steps_per_s"]),
    ]
    for name, rate in rows:
        print(f"  {name:<36}{rate:>12,.0f} env-steps/s")
    print(f"  batched / PettingZoo                {result['batched_over_pettingzoo']:>12.1f}x")
    print(f"  Gaussian samples                    {result['gaussian_samples_per_s'] / 1e6:>12.1f} M/s")
    print(f"  measured in {result['wall_s']:.1f} s")
    return 0
