"""Per env-slot cost of the simulator and of the training VectorEnv, and the VectorEnv's start-up.

On one torch thread (the CLI's setting on the CPU), for one config (default
``configs/hex16_uav4.yaml``):

* ``sim_us_per_env_slot`` -- :meth:`BatchedSimulator.step` for N environments at once (random
  moves, phases and lambdas drawn beforehand, noise drawn in line), divided by N;
* ``vector_us_per_env_slot`` -- :meth:`VectorEnv.step` with random in-bounds group actions
  (the config's phase parametrisation, e.g. ``los_residual``'s line-of-sight co-phasing, and the
  observations and state on top of the simulator), divided by N;
* ``startup_s`` -- wall time of ``VectorEnv(cfg, N)`` (the LOS lambda search of the priors
  included, or its cached result: :mod:`marl_aris.sim.lambda_cache`), first with an empty cache
  folder, then again with the same folder.

Each per-slot figure is the fastest of ``--repeats`` timings (timeit's rule).

Usage::

    python benchmarks/step_cost.py [CONFIG] [--num-envs 64] [--steps 10] [--repeats 3] [--no-startup]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]


def best_of(repeats: int, fn) -> float:
    times = []
    for _ in range(repeats):
        tic = time.perf_counter()
        fn()
        times.append(time.perf_counter() - tic)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", nargs="?", default=str(ROOT / "configs" / "hex16_uav4.yaml"))
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--no-startup", action="store_true", help="skip the start-up timings")
    p.add_argument("--set", action="append", default=[], help="KEY=VALUE config override")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    import yaml

    from marl_aris.benchmark import ACTION_POOL
    from marl_aris.config import load_config
    from marl_aris.envs.vector import VectorEnv
    from marl_aris.physics.mobility import NUM_MOVES
    from marl_aris.physics.power import LAM_HIGH, LAM_LOW
    from marl_aris.sim.action import Action
    from marl_aris.sim.simulator import BatchedSimulator
    from marl_aris.spec import uniform_action

    overrides = {k: yaml.safe_load(v) for k, v in (s.split("=", 1) for s in a.set)}
    cfg = load_config(a.config, overrides or None)
    N = a.num_envs
    result: dict = {"config": a.config, "num_envs": N, "overrides": overrides}
    sim = BatchedSimulator(cfg, N, seed=0, prefetch=False)
    gen = torch.Generator().manual_seed(0)
    M, K, I = sim.M, sim.K, sim.I
    moves = torch.randint(0, NUM_MOVES, (ACTION_POOL, N, M), generator=gen)
    theta = (torch.rand(N, M, K, generator=gen, dtype=sim.dtype) * 2 - 1) * torch.pi
    lam = LAM_LOW + (LAM_HIGH - LAM_LOW) * torch.rand(N, I, generator=gen, dtype=sim.dtype)

    def sim_loop() -> None:
        for i in range(a.steps):
            out = sim.step(Action(moves[i % ACTION_POOL], theta, lam))
            if bool(out.truncated[0]):
                sim.reset()

    sim_loop()
    result["sim_us_per_env_slot"] = best_of(a.repeats, sim_loop) / (N * a.steps) * 1e6
    sim.close()

    with tempfile.TemporaryDirectory() as cache:
        os.environ["MARL_ARIS_CACHE"] = cache
        tic = time.perf_counter()
        venv = VectorEnv(cfg, N, seed=0)
        result["startup_s"] = time.perf_counter() - tic
        if not a.no_startup:
            venv.close()
            tic = time.perf_counter()
            venv = VectorEnv(cfg, N, seed=0)
            result["startup_cached_s"] = time.perf_counter() - tic
    venv.reset(seed=0)
    actions = {name: uniform_action(spec, N, gen, venv.sim.dtype) for name, spec in venv.groups.items()}

    def venv_loop() -> None:
        for _ in range(a.steps):
            venv.step(actions)

    venv_loop()
    result["vector_us_per_env_slot"] = best_of(a.repeats, venv_loop) / (N * a.steps) * 1e6
    result["vector_over_sim"] = result["vector_us_per_env_slot"] / result["sim_us_per_env_slot"]
    venv.close()
    json.dump(result, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
