"""How the cost of a slot, the memory and the start-up grow with I, M, K and N: the scaling table.

Every figure is CPU time of one process on one torch thread (``time.process_time``, so that a
shared machine inflates it less than wall time), the fastest of ``--repeats`` timings, and every
job (one size, one of simulator / VectorEnv / training) runs in a subprocess of its own, whose
peak resident memory (``resource.getrusage``) is the job's memory. Sizes are the scale-out
family ``configs/hex8_uav3.yaml`` (the learner at scale: hex layout, per-entity agents, two
co-phasing targets, the LOS priors) with ``scenario.num_cells`` I, ``scenario.num_uavs`` M,
``scenario.ris_elements`` K overridden:

* ``sim_us`` -- :meth:`BatchedSimulator.step` per env-slot (N environments, random moves,
  phases and lambdas drawn beforehand, the noise drawn in line); ``mem_per_env_mb`` its peak
  memory above the process's after import and set-up of one environment, per environment;
* ``vector_us`` -- :meth:`VectorEnv.step` per env-slot with random in-bounds actions (the
  line-of-sight co-phasing of ``los_residual``, observations, state and episode metrics on top
  of the simulator); ``startup_s`` / ``startup_cached_s`` -- CPU seconds of ``VectorEnv(cfg, N)``
  with an empty cache folder (the LOS lambda search of the priors) and again with the folder it
  filled (:mod:`marl_aris.cache`);
* ``train_us`` -- one MO-PPO iteration of :class:`~marl_aris.train.trainer.Trainer` (collect
  ``train.num_envs`` x ``train.rollout_slots`` env-steps, then the update), per env-step;
  ``train_startup_s`` -- CPU seconds of ``Trainer(cfg)`` with the lambda cache filled.

Tables (each measured in one run, one after the other): ``scale`` (hex-8/3 to hex-64/16, the
exact model, every job), ``radius`` (the same sizes with ``system.interference_radius_m`` = 2
inter-site distances; the priors' search shortened to one episode there, so its start-up is not
the config's), ``I`` and ``radius_I`` (M = 4, exact and with the radius), ``M`` (I = 16), ``K``
and ``N`` (hex-16/4; simulator only). For each
table the exponent ``b`` of ``cost ~ x^b`` is fitted by least squares on the logarithms, x the
table's variable (I M for ``scale`` and ``radius``, also I for ``radius``).

``--largest`` then tries each job at growing sizes (hex-64/16, hex-128/32, hex-256/64,
hex-512/128) under an address-space limit of ``--mem-gb`` (default 23) until one fails or runs
past ``--largest-timeout`` seconds: the largest config each job runs on the machine.

Usage::

    python benchmarks/scaling.py [--out DIR] [--json]        # about 10 min on 2 cores
    python benchmarks/scaling.py --full --largest --out DIR  # hex-128/32 in the tables too; long
    python benchmarks/scaling.py --quick --json              # seconds: a smoke test, not for figures

``--out DIR`` writes ``scaling.json`` and ``scaling.md`` (atomically).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BASE_CONFIG = ROOT / "configs" / "hex8_uav3.yaml"
ISD_M = 70.0
"""inter-site distance of the hex layouts (``scenario.isd_m`` of the scale-out configs), metres"""
RADIUS_M = 2 * ISD_M
"""``system.interference_radius_m`` of the ``radius`` table: 2 inter-site distances"""

SCALE = ((8, 3), (16, 4), (32, 8), (64, 16))
"""(I, M) of the ``scale`` and ``radius`` tables (``--full`` adds (128, 32))"""
TABLES: dict[str, dict] = {
    "scale": {"sizes": [(i, m, 120, 0) for i, m in SCALE], "jobs": ("sim", "vector", "train")},
    "radius": {"sizes": [(i, m, 120, 0) for i, m in SCALE], "jobs": ("sim", "vector"), "radius": True},
    "I": {"sizes": [(i, 4, 120, 0) for i in (16, 32, 64, 128)], "jobs": ("sim",)},
    "radius_I": {"sizes": [(i, 4, 120, 0) for i in (16, 32, 64, 128)], "jobs": ("sim",), "radius": True},
    "M": {"sizes": [(16, m, 120, 0) for m in (1, 2, 4, 8)], "jobs": ("sim",)},
    "K": {"sizes": [(16, 4, k, 0) for k in (30, 60, 120, 240)], "jobs": ("sim",)},
    "N": {"sizes": [(16, 4, 120, n) for n in (16, 64, 256, 1024)], "jobs": ("sim",)},
}
"""per table: the sizes (I, M, K, N; N = 0: :func:`default_envs`) and the jobs measured"""
QUICK_TABLES: dict[str, dict] = {
    "scale": {"sizes": [(2, 1, 8, 4), (4, 2, 8, 4)], "jobs": ("sim", "vector", "train")},
    "radius": {"sizes": [(2, 1, 8, 4), (4, 2, 8, 4)], "jobs": ("sim", "vector"), "radius": True},
    "N": {"sizes": [(4, 2, 8, 2), (4, 2, 8, 8)], "jobs": ("sim",)},
}
"""``--quick``: tiny sizes, a smoke test of every code path"""
LARGEST = ((64, 16), (128, 32), (256, 64), (512, 128))
"""(I, M) tried by ``--largest``, in order"""


def default_envs(I: int) -> int:
    """N of a size when its table does not fix it: 64 up to 16 cells, 16 above (the per
    env-slot cost is flat from N = 16 to 64 at hex-16/4)."""
    return 64 if I <= 16 else 16


def size_overrides(I: int, M: int, K: int, radius: bool, quick: bool) -> dict:
    """The config overrides of a size."""
    over = {"scenario.num_cells": I, "scenario.num_uavs": M, "scenario.ris_elements": K}
    if radius:
        over |= {"system.interference_radius_m": RADIUS_M, "baseline.los_search_episodes": 1}
    if quick:
        over |= {
            "scenario.slots": 8,
            "baseline.los_search_episodes": 1,
            "train.num_envs": 2,
            "train.rollout_slots": 2,
            "train.epochs": 1,
            "train.minibatch_size": 4,
            "scenario.num_obstacles": 1,
        }
    return over


# -------------------------------------------------------------------------------------------
# one job, in a subprocess
# -------------------------------------------------------------------------------------------


def _rss_mb() -> float:
    """Peak resident memory of this process so far, MB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _cpu_best(repeats: int, fn) -> float:
    """The smallest CPU time (s) of ``repeats`` calls of ``fn`` (after one warm-up call)."""
    fn()
    best = float("inf")
    for _ in range(repeats):
        tic = time.process_time()
        fn()
        best = min(best, time.process_time() - tic)
    return best


def job(kind: str, overrides: dict, num_envs: int, steps: int, repeats: int, cache: str) -> dict:
    """Measure one job (``sim``, ``vector`` or ``train``) of one size in this process."""
    os.environ["MARL_ARIS_CACHE"] = cache
    import torch

    torch.set_num_threads(1)
    from marl_aris.config import load_config
    from marl_aris.envs.vector import VectorEnv
    from marl_aris.physics.mobility import NUM_MOVES
    from marl_aris.physics.power import LAM_HIGH, LAM_LOW
    from marl_aris.sim.action import Action
    from marl_aris.sim.simulator import BatchedSimulator
    from marl_aris.spec import uniform_action
    from marl_aris.train.trainer import Trainer

    cfg = load_config(BASE_CONFIG, overrides)
    gen = torch.Generator().manual_seed(0)
    out: dict = {}
    if kind == "sim":
        BatchedSimulator(cfg, 1, seed=0, prefetch=False).close()  # set-up memory of one env
        base_mb = _rss_mb()
        N = num_envs
        sim = BatchedSimulator(cfg, N, seed=0, prefetch=False)
        moves = torch.randint(0, NUM_MOVES, (steps, N, sim.M), generator=gen)
        theta = (torch.rand(N, sim.M, sim.K, generator=gen) * 2 - 1) * torch.pi
        lam = LAM_LOW + (LAM_HIGH - LAM_LOW) * torch.rand(N, sim.I, generator=gen)

        def loop() -> None:
            for s in range(steps):
                if bool(sim.step(Action(moves[s], theta, lam)).truncated[0]):
                    sim.reset()

        out["sim_us"] = _cpu_best(repeats, loop) / (steps * N) * 1e6
        out["mem_per_env_mb"] = max(_rss_mb() - base_mb, 0.0) / N
        out["users"] = sim.U
        sim.close()
    elif kind == "vector":
        tic = time.process_time()
        venv = VectorEnv(cfg, num_envs, seed=0)
        out["startup_s"] = time.process_time() - tic
        venv.close()
        tic = time.process_time()
        venv = VectorEnv(cfg, num_envs, seed=0)
        out["startup_cached_s"] = time.process_time() - tic
        venv.reset(seed=0)
        actions = {
            name: uniform_action(spec, num_envs, gen, venv.sim.dtype) for name, spec in venv.groups.items()
        }

        def loop() -> None:
            for _ in range(steps):
                venv.step(actions)

        out["vector_us"] = _cpu_best(repeats, loop) / (steps * num_envs) * 1e6
        venv.close()
    else:
        with tempfile.TemporaryDirectory(prefix="marl-aris-scaling-") as tmp:
            tic = time.process_time()
            trainer = Trainer(cfg, tmp, progress=False)
            out["train_startup_s"] = time.process_time() - tic
            n, slots = cfg.train.num_envs, cfg.train.rollout_slots

            def iteration() -> None:
                collected, _ = trainer.collect()
                trainer.update(collected, n)

            try:
                out["train_us"] = _cpu_best(repeats, iteration) / (n * slots) * 1e6
            finally:
                trainer.close()
    out["peak_rss_mb"] = _rss_mb()
    return out


def run_job(
    kind: str,
    overrides: dict,
    num_envs: int,
    steps: int,
    repeats: int,
    cache: str,
    mem_gb: float | None = None,
    timeout: float | None = None,
) -> dict:
    """:func:`job` in a fresh subprocess (its own peak memory; an address-space limit of
    ``mem_gb`` GiB if given); ``{"error": ...}`` when it fails or runs past ``timeout`` s."""
    spec = json.dumps([kind, overrides, num_envs, steps, repeats, cache])
    cmd = [sys.executable, __file__, "--job", spec]
    if mem_gb is not None:
        cmd += ["--mem-gb", str(mem_gb)]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"error": f"past {timeout:.0f} s"}
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return {"error": f"exit {proc.returncode}: {tail[:200]}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


# -------------------------------------------------------------------------------------------
# tables
# -------------------------------------------------------------------------------------------


def fit(x: list[float], y: list[float]) -> float | None:
    """Least-squares slope of log y against log x (None with fewer than 2 points)."""
    pts = [(a, b) for a, b in zip(x, y) if b is not None and b > 0]
    if len(pts) < 2 or len({a for a, _ in pts}) < 2:
        return None
    xs, ys = np.log([a for a, _ in pts]), np.log([b for _, b in pts])
    return float(np.polyfit(xs, ys, 1)[0])


def run(tables: dict, steps: int, repeats: int, quick: bool) -> dict:
    """Every table; returns rows, exponents and the settings."""
    tic = time.perf_counter()
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="marl-aris-scaling-cache-") as root:
        for name, table in tables.items():
            radius = table.get("radius", False)
            for I, M, K, N in table["sizes"]:
                N = N or (4 if quick else default_envs(I))
                over = size_overrides(I, M, K, radius, quick)
                row = {"table": name, "I": I, "M": M, "K": K, "N": N}
                row["radius_m"] = RADIUS_M if radius else None
                cache = tempfile.mkdtemp(dir=root)  # empty: the first VectorEnv searches
                for kind in table["jobs"]:
                    res = run_job(kind, over, N, steps, repeats, cache)
                    row |= {f"{kind}_{k}" if k in ("peak_rss_mb", "error") else k: v for k, v in res.items()}
                rows.append(row)
                print(
                    f"{name:>6} I={I:<3} M={M:<3} K={K:<3} N={N:<4} "
                    + " ".join(f"{k}={v:.4g}" for k, v in row.items() if isinstance(v, float)),
                    file=sys.stderr,
                    flush=True,
                )
    fits: dict = {}
    for name in tables:
        rs = [r for r in rows if r["table"] == name]
        var = {"scale": "IM", "radius": "IM", "radius_I": "I", "I": "I", "M": "M", "K": "K", "N": "N"}[name]
        x = [r["I"] * r["M"] if var == "IM" else r[var] for r in rs]
        fits[name] = {"x": "I M" if var == "IM" else var}
        for key in ("sim_us", "vector_us", "train_us", "mem_per_env_mb", "startup_s"):
            if any(key in r for r in rs):
                fits[name][key] = fit(x, [r.get(key) for r in rs])
        if name == "radius":
            fits["radius_vs_I"] = {
                "x": "I",
                **{k: fit([r["I"] for r in rs], [r.get(k) for r in rs]) for k in ("sim_us", "vector_us")},
            }
    return {
        "rows": rows,
        "exponents": fits,
        "steps": steps,
        "repeats": repeats,
        "quick": quick,
        "radius_m": RADIUS_M,
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        "wall_s": time.perf_counter() - tic,
    }


def largest(mem_gb: float, timeout: float, steps: int, quick: bool) -> list[dict]:
    """Each job at the sizes of :data:`LARGEST` under ``mem_gb`` GiB until one fails."""
    out = []
    sizes = ((4, 2), (8, 3)) if quick else LARGEST
    with tempfile.TemporaryDirectory(prefix="marl-aris-largest-") as cache:
        for kind in ("sim", "vector", "train"):
            for I, M in sizes:
                N = 4 if quick else default_envs(I)
                over = size_overrides(I, M, 120 if not quick else 8, False, quick)
                res = run_job(kind, over, N, steps, 1, cache, mem_gb=mem_gb, timeout=timeout)
                out.append({"job": kind, "I": I, "M": M, "N": N, **res})
                print(f"largest {kind} I={I} M={M}: {res}", file=sys.stderr, flush=True)
                if "error" in res:
                    break
    return out


def _f(v, fmt: str) -> str:
    return "" if v is None else (format(v, fmt) if isinstance(v, (int, float)) else str(v))


def markdown(result: dict) -> str:
    """The tables and their fitted exponents."""
    cols = [
        ("sim_us", "simulator [us/env-slot]", ".0f"),
        ("vector_us", "VectorEnv [us/env-slot]", ".0f"),
        ("train_us", "training [us/env-step]", ".0f"),
        ("mem_per_env_mb", "memory [MB/env]", ".2f"),
        ("startup_s", "start-up [CPU s]", ".1f"),
        ("startup_cached_s", "cached [CPU s]", ".2f"),
        ("train_startup_s", "Trainer start-up, cached [CPU s]", ".2f"),
        ("sim_peak_rss_mb", "sim peak [MB]", ".0f"),
        ("vector_peak_rss_mb", "VectorEnv peak [MB]", ".0f"),
        ("train_peak_rss_mb", "train peak [MB]", ".0f"),
    ]
    lines = [
        f"One run: {result['cpus']} CPUs, load average at the end "
        f"{', '.join(f'{x:.1f}' for x in result['load_average'])}; one torch thread, CPU time, "
        f"best of {result['repeats']} x {result['steps']} slots; {result['wall_s'] / 60:.1f} min.",
    ]
    for name in dict.fromkeys(r["table"] for r in result["rows"]):
        rs = [r for r in result["rows"] if r["table"] == name]
        used = [c for c in cols if any(r.get(c[0]) is not None for r in rs)]
        errors = [c for c in ("sim_error", "vector_error", "train_error") if any(c in r for r in rs)]
        lines += ["", f"**{name}**", ""]
        head = ["I", "M", "K", "N"] + [c[1] for c in used] + errors
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in rs:
            cells = [str(r[k]) for k in ("I", "M", "K", "N")] + [_f(r.get(c[0]), c[2]) for c in used]
            cells += [str(r.get(e, "")) for e in errors]
            lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Exponent b of cost ~ x^b (least squares on the logarithms):", ""]
    keys = ("sim_us", "vector_us", "train_us", "mem_per_env_mb", "startup_s")
    lines += ["| table | x | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 2)]
    for name, f in result["exponents"].items():
        lines.append(f"| {name} | {f['x']} | " + " | ".join(_f(f.get(k), ".2f") for k in keys) + " |")
    if result.get("largest"):
        lines += ["", f"Largest size per job under {result['mem_gb']:g} GiB:", ""]
        lines += ["| job | I | M | N | peak [MB] | result |", "|---|---|---|---|---|---|"]
        for r in result["largest"]:
            peak, outcome = _f(r.get("peak_rss_mb"), ".0f"), r.get("error", "ran")
            lines.append(f"| {r['job']} | {r['I']} | {r['M']} | {r['N']} | {peak} | {outcome} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=None, help="slots per timing (default 5, quick 2)")
    p.add_argument("--repeats", type=int, default=None, help="timings per figure, best kept (default 3)")
    p.add_argument("--tables", default=None, help="comma-separated tables to run (default: all)")
    p.add_argument("--full", action="store_true", help="add hex-128/32 to the scale and radius tables")
    p.add_argument("--largest", action="store_true", help="find the largest size per job (long)")
    p.add_argument("--mem-gb", type=float, default=23.0, help="memory limit of --largest, GiB")
    p.add_argument("--largest-timeout", type=float, default=1800.0, help="seconds per --largest job")
    p.add_argument("--quick", action="store_true", help="tiny sizes: a smoke test")
    p.add_argument("--out", type=Path, default=None, help="write scaling.{json,md} here")
    p.add_argument("--json", action="store_true", help="print JSON instead of the markdown tables")
    p.add_argument("--job", default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.job is not None:  # a subprocess of run_job
        if a.mem_gb:
            limit = int(a.mem_gb * 2**30)
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        print(json.dumps(job(*json.loads(a.job))))
        return 0
    for name in ("steps", "repeats"):
        value = getattr(a, name)
        if value is not None and value < 1:
            p.error(f"--{name} must be >= 1, got {value}")
    tables = {k: dict(v) for k, v in (QUICK_TABLES if a.quick else TABLES).items()}
    if a.full and not a.quick:
        for name in ("scale", "radius"):
            tables[name]["sizes"] = tables[name]["sizes"] + [(128, 32, 120, 0)]
    if a.tables:
        wanted = a.tables.split(",")
        unknown = [t for t in wanted if t not in tables]
        if unknown:
            p.error(f"unknown table(s) {', '.join(unknown)}; known: {', '.join(tables)}")
        tables = {k: tables[k] for k in wanted}
    steps = a.steps or (2 if a.quick else 5)
    result = run(tables, steps, a.repeats or (1 if a.quick else 3), a.quick)
    if a.largest:
        result["largest"] = largest(a.mem_gb, a.largest_timeout, steps, a.quick)
        result["mem_gb"] = a.mem_gb
    if a.out is not None:
        from marl_aris.io import atomic_write_text

        atomic_write_text(a.out / "scaling.json", json.dumps(result, indent=2) + "\n")
        atomic_write_text(a.out / "scaling.md", markdown(result))
    print(json.dumps(result, indent=2) if a.json else markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
