"""Start-up of ``VectorEnv`` and ``Trainer`` at one size, cold (an empty cache) and cached.

Each figure is the CPU time (``time.process_time``, one torch thread) of one construction in a
fresh subprocess, so that every lazy import and first call is counted where a user's process
pays it:

* ``vector_cold_s`` -- ``VectorEnv(cfg, N)`` with an empty cache folder (the LOS lambda search of
  the priors, :func:`marl_aris.task.los.search_lambdas`); ``vector_cached_s`` -- the same with
  the folder it filled (:mod:`marl_aris.cache`);
* ``trainer_cold_s`` / ``trainer_cached_s`` -- ``Trainer(cfg)`` (its ``train.num_envs``
  environments, networks, optimiser, run folder) likewise; ``of_which_dynamo_s`` -- the part of
  each Trainer figure that is torch importing ``torch._dynamo``, which its optimisers do on
  their first construction in a process (once per process, whatever the config), timed on its
  own just before the Trainer.

Sizes are the scale-out family of ``benchmarks/scaling.py`` (``configs/hex8_uav3.yaml`` with
``scenario.num_cells`` I and ``scenario.num_uavs`` M; N = 64 up to 16 cells, 16 above).

Usage::

    python benchmarks/startup.py [--cells 64] [--uavs 16] [--set KEY=VALUE ...]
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from scaling import BASE_CONFIG, default_envs  # noqa: E402


def job(kind: str, overrides: dict, cache: str) -> dict:
    """One construction (``vector`` or ``trainer``) in this process, CPU seconds."""
    os.environ["MARL_ARIS_CACHE"] = cache
    import torch

    torch.set_num_threads(1)
    from marl_aris.config import load_config
    from marl_aris.envs.vector import VectorEnv
    from marl_aris.train.trainer import Trainer

    cfg = load_config(BASE_CONFIG, overrides)
    out: dict = {}
    if kind == "vector":
        tic = time.process_time()
        VectorEnv(cfg, default_envs(cfg.scenario.num_cells), seed=0).close()
        out["s"] = time.process_time() - tic
    else:
        tic = time.process_time()
        import torch._dynamo  # noqa: F401  (what the first optimiser imports)

        out["dynamo_s"] = time.process_time() - tic
        with tempfile.TemporaryDirectory(prefix="marl-aris-startup-") as run:
            tic = time.process_time()
            Trainer(cfg, run, progress=False).close()
            out["s"] = time.process_time() - tic + out["dynamo_s"]
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def run_job(kind: str, overrides: dict, cache: str) -> dict:
    """:func:`job` in a fresh subprocess (one thread)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, __file__, "--job", json.dumps([kind, overrides, cache])]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cells", type=int, default=64, help="scenario.num_cells I (default 64)")
    p.add_argument("--uavs", type=int, default=16, help="scenario.num_uavs M (default 16)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="more overrides (YAML)")
    p.add_argument("--job", default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.job is not None:
        print(json.dumps(job(*json.loads(a.job))))
        return 0
    import yaml

    overrides = {"scenario.num_cells": a.cells, "scenario.num_uavs": a.uavs}
    for item in a.set:
        key, _, value = item.partition("=")
        overrides[key] = yaml.safe_load(value)
    out: dict = {"I": a.cells, "M": a.uavs, "overrides": overrides}
    for kind in ("vector", "trainer"):
        with tempfile.TemporaryDirectory(prefix="marl-aris-startup-cache-") as cache:
            cold, cached = run_job(kind, overrides, cache), run_job(kind, overrides, cache)
        out[f"{kind}_cold_s"], out[f"{kind}_cached_s"] = round(cold["s"], 2), round(cached["s"], 2)
        out[f"{kind}_peak_rss_mb"] = round(max(cold["peak_rss_mb"], cached["peak_rss_mb"]))
        if kind == "trainer":
            out["of_which_dynamo_s"] = round(cached["dynamo_s"], 2)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
