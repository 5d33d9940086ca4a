"""``marl-aris sweep CONFIG --grid key=v1,v2 ... [--seeds N] [--backend local|ray]``: one training
run per grid point and seed, then results.csv (a row per job) and aggregate.csv (mean +- 95% CI
per grid point) in the sweep folder.

Each job trains into ``OUT/runs/<name>`` (``tx_power_dbm=10__ris_elements=60__seed1``); a second
call with the same folder reruns only the jobs without a ``summary.json``, resuming interrupted
ones from their checkpoints. A failing job is reported and the others go on (exit status 1).
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
from pathlib import Path

from tqdm import tqdm

from marl_aris.cli.common import add_device_argument, add_set_argument, check_out_dir
from marl_aris.config import load_config
from marl_aris.run_dir import ERROR_NAME
from marl_aris.runlock import hold_run_folder
from marl_aris.sweep import JobResources, JobResult, make_jobs, parse_grid, run_jobs, write_results
from marl_aris.sweep.aggregate import aggregate_table
from marl_aris.sweep.jobs import make_backend

SHOWN_METRICS = ("reward_last_tenth", "sum_rate_last_tenth")
"""metrics printed in the closing table, where the runs have them (all are in the CSV files)"""


def register(sub) -> None:
    p = sub.add_parser(
        "sweep", help="train over a grid of config values and seeds (local or Ray)", description=__doc__
    )
    p.add_argument("config", metavar="CONFIG", help="base config (.yaml)")
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2",
        help="a config key and its values (YAML, comma-separated); repeatable: the "
        "grid is the product of all keys",
    )
    p.add_argument(
        "--seeds", type=int, default=1, help="seeds per grid point: train.seed + 0..N-1 (default 1)"
    )
    p.add_argument(
        "--layouts",
        type=int,
        default=1,
        help="layout seeds per grid point and seed: scenario.layout_seed + 0..N-1; "
        "aggregate.csv is then over layouts x seeds (default 1)",
    )
    p.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="local: process pool on this machine (default); ray: a Ray task per job",
    )
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster address (auto, host:port, ray://host:10001); default: start a local Ray instance",
    )
    p.add_argument("--out", default=None, help="sweep folder (default sweeps/<config name>)")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local backend: jobs at a time (default: cores / --cpus-per-job)",
    )
    p.add_argument(
        "--cpus-per-job",
        type=_amount(positive=True),
        default=None,
        help="cores a job occupies (default 2 on the CPU: training and noise threads; 1 with a GPU)",
    )
    p.add_argument(
        "--gpus-per-job",
        type=_amount(positive=False),
        default=None,
        help="GPUs a job occupies (default 1 for cuda jobs, else 0; fractions share)",
    )
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar over the jobs (shown on a terminal only, on stderr)",
    )
    add_set_argument(p)
    add_device_argument(p)
    p.set_defaults(func=run)


def _amount(positive: bool):
    """argparse ``type=`` of ``--cpus-per-job`` / ``--gpus-per-job``: a finite number, > 0 when
    ``positive``, else >= 0."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value) or value < 0 or (positive and value == 0):
            raise argparse.ArgumentTypeError(
                f"must be a finite number {'>' if positive else '>='} 0, got {text!r}"
            )
        return value

    return parse


def _resources(args: argparse.Namespace, device: str) -> JobResources | None:
    if args.cpus_per_job is None and args.gpus_per_job is None:
        return None
    gpu = device == "cuda" or bool(args.gpus_per_job)
    default = JobResources.for_device(gpu)
    return JobResources(
        default.num_cpus if args.cpus_per_job is None else args.cpus_per_job,
        default.num_gpus if args.gpus_per_job is None else args.gpus_per_job,
    )


def _print_aggregate(results: list[JobResult]) -> None:
    columns, rows = aggregate_table(results)
    params = [c for c in columns if c not in ("seeds", "failed") and not c.endswith(("_mean", "_ci95"))]
    shown = [m for m in SHOWN_METRICS if f"{m}_mean" in columns]
    for row in rows:
        point = ", ".join(f"{k}={row[k]}" for k in params) or "base config"
        stats = []
        for m in shown:
            mean, ci = row[f"{m}_mean"], row[f"{m}_ci95"]
            if math.isnan(mean):
                continue
            stats.append(f"{m} {mean:.3f}" + ("" if math.isnan(ci) else f" +- {ci:.3f}"))
        failed = f", {row['failed']} failed" if row["failed"] else ""
        print(f"  {point}: {row['seeds']} seed(s){failed}" + (": " + ", ".join(stats) if stats else ""))


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    base = load_config(args.config, args.overrides)
    device = args.device or base.train.device
    make_backend(args.backend, args.address, args.workers)  # bad options fail before any work
    default = Path("sweeps") / Path(args.config).stem
    out = check_out_dir(str(default) if args.out is None else args.out)
    jobs = make_jobs(base, parse_grid(args.grid), args.seeds, out, device=device, layouts=args.layouts)
    with hold_run_folder(out):  # one sweep per sweep folder (each job locks its run folder)
        return _sweep(args, jobs, out, device)


def _sweep(args: argparse.Namespace, jobs: list, out: Path, device: str) -> int:
    print(f"sweep of {len(jobs)} job(s) into {out} (backend {args.backend})")

    results: dict[str, JobResult] = {}
    order = [j.name for j in jobs]
    bar = tqdm(total=len(jobs), desc="sweep", unit="job", disable=True if args.no_progress else None)

    def on_result(res: JobResult) -> None:
        results[res.job.name] = res
        n = len(results)
        if res.status == "failed":
            bar.write(
                f"[{n}/{len(jobs)}] FAILED {res.job.name}: {res.error} "
                f"(traceback in {res.job.run_dir / ERROR_NAME})",
                file=sys.stdout,
            )
        else:
            where = f" on {res.backend}" + (f"@{res.host}" if res.host else "") if res.backend else ""
            verb = "finished earlier" if res.status == "skipped" else "done"
            bar.write(f"[{n}/{len(jobs)}] {verb} {res.job.name} ({res.wall_s:.1f} s{where})", file=sys.stdout)
        bar.update()
        write_results([results[k] for k in order if k in results], out)

    handler = logging.StreamHandler(sys.stdout)
    handler.setFormatter(logging.Formatter("%(message)s"))
    logger = logging.getLogger("marl_aris.sweep")
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    # SIGTERM (timeout, a batch scheduler) stops the sweep like Ctrl-C: running jobs are ended,
    # not left behind, and resume from their checkpoints on the next call
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        final = run_jobs(
            jobs,
            backend=args.backend,
            address=args.address,
            max_workers=args.workers,
            resources=_resources(args, device),
            on_result=on_result,
        )
    finally:
        bar.close()
        signal.signal(signal.SIGTERM, previous)
        logger.removeHandler(handler)
    paths = write_results(final, out)
    counts = {s: sum(r.status == s for r in final) for s in ("done", "skipped", "failed")}
    print(
        f"{counts['done']} job(s) ran, {counts['skipped']} finished earlier, "
        f"{counts['failed']} failed; backend {args.backend}"
    )
    _print_aggregate(final)
    print(f"results: {paths[0]}, {paths[1]}")
    return 1 if counts["failed"] else 0
