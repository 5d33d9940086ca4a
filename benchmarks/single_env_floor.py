"""Where the time of one PettingZoo step goes, and the floor per-call overhead puts under it.

The PettingZoo env steps one environment (N = 1), so a slot is a few hundred operations on tiny
arrays and its speed is set by per-call overhead, not arithmetic. This script measures, in one
process on one torch thread, for ``--config`` in its agent mode:

* ``pettingzoo_us_per_step`` -- the public ParallelEnv loop (as ``marl-aris bench``);
* the same step split into its parts, each timed on its own over the same actions:
  ``actions_us`` (checking and mapping the agents' actions), ``simulator_us``
  (:meth:`BatchedSimulator.step`), ``observations_us`` and ``infos_us`` (rewards, flags and the
  info dicts: the one tensor -> Python conversion per slot); the rest of the loop is
  ``adapter_us`` (PettingZoo's dicts);
* ``torch_calls_per_step`` -- operator calls made from Python per step (torch.profiler events
  whose parent is not another operator: the calls that each pay the dispatch overhead);
* ``torch_us_per_call`` / ``numpy_us_per_call`` -- the cost of one elementwise multiply and one
  reduction on a ``[1, 2, 3]`` float32 array in each library (the per-call overhead alone);
* ``floor_us_torch`` / ``floor_us_numpy`` -- ``torch_calls_per_step`` times those per-call costs:
  what the same number of calls would cost at best in each library, before any Python around
  them;
* ``target_us_per_step`` -- 1e6 / ``--target`` (issue 3 asks for 3,000 steps/s).

Usage::

    python benchmarks/single_env_floor.py [--config configs/paper.yaml] [--set agents.mode=per_entity]
        [--steps 2000] [--json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np
import torch

from marl_aris.benchmark import action_pool, step_loop
from marl_aris.config import load_config
from marl_aris.envs.parallel_env import ArisCompNomaParallelEnv

ROOT = Path(__file__).resolve().parents[1]


def _us_per_call(fn, n: int) -> float:
    """Mean microseconds of ``fn()`` over ``n`` calls (after one warm-up call)."""
    fn()
    tic = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - tic) / n * 1e6


def per_call_overhead(n: int = 20000) -> tuple[float, float]:
    """``(torch_us, numpy_us)``: mean of one multiply and one last-axis sum on ``[1, 2, 3]``."""
    a = np.ones((1, 2, 3), np.float32)
    t = torch.ones(1, 2, 3)
    numpy_us = (_us_per_call(lambda: a * a, n) + _us_per_call(lambda: a.sum(-1), n)) / 2
    with torch.inference_mode():
        torch_us = (_us_per_call(lambda: t * t, n) + _us_per_call(lambda: t.sum(-1), n)) / 2
    return torch_us, numpy_us


def python_level_calls(env: ArisCompNomaParallelEnv, pool: list, steps: int) -> float:
    """Operator calls from Python per ParallelEnv step (profiler events without an operator
    parent)."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        step_loop(env, pool, steps)
    top = [
        e
        for e in prof.events()
        if e.name.startswith("aten::")
        and (e.cpu_parent is None or not e.cpu_parent.name.startswith("aten::"))
    ]
    return len(top) / steps


def measure(cfg, steps: int, seed: int = 0) -> dict:
    env = ArisCompNomaParallelEnv(cfg)
    pool = action_pool(env, seed)
    single = env._env  # the SingleEnv the adapter wraps: its parts are timed one by one
    step_loop(env, pool, min(steps, 100))  # warm-up
    whole = _us_per_call(lambda: step_loop(env, pool, steps), 1) / steps

    if single.mode == "joint":
        map_action = single.mapper.joint
        actions = [a["joint"] for a in pool]
    else:

        def map_action(a):
            return single.mapper.per_entity(a, single.uav_agents, single.power_agents)

        actions = pool
    inputs = [map_action(a) for a in actions]
    k = itertools.count()
    actions_us = _us_per_call(lambda: map_action(actions[next(k) % len(actions)]), steps)

    sim = single.sim
    outs = []

    def sim_step() -> None:
        if sim.t[0] >= sim.T:
            sim.reset()
        with torch.inference_mode():
            outs.append(sim.step(inputs[len(outs) % len(inputs)]))

    simulator_us = _us_per_call(sim_step, steps)
    observations_us = _us_per_call(single.observations, steps)
    j = itertools.count()

    def infos() -> None:
        out = outs[next(j) % len(outs)]
        single.reward(out), single.truncated(out), single.info(out)

    infos_us = _us_per_call(infos, steps)
    calls = python_level_calls(env, pool, min(steps, 500))
    env.close()
    parts = actions_us + simulator_us + observations_us + infos_us
    return {
        "pettingzoo_us_per_step": whole,
        "pettingzoo_steps_per_s": 1e6 / whole,
        "actions_us": actions_us,
        "simulator_us": simulator_us,
        "observations_us": observations_us,
        "infos_us": infos_us,
        "adapter_us": whole - parts,
        "torch_calls_per_step": calls,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", default=str(ROOT / "configs" / "paper.yaml"))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--target", type=float, default=3000.0, help="steps/s aimed for")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    cfg = load_config(args.config, args.set)
    result = measure(cfg, args.steps)
    torch_us, numpy_us = per_call_overhead()
    calls = result["torch_calls_per_step"]
    result.update(
        torch_us_per_call=torch_us,
        numpy_us_per_call=numpy_us,
        floor_us_torch=calls * torch_us,
        floor_us_numpy=calls * numpy_us,
        target_us_per_step=1e6 / args.target,
        agents_mode=cfg.agents.mode,
        torch=torch.__version__,
        numpy=np.__version__,
    )
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for key, value in result.items():
            print(f"{key:24s} {value:.1f}" if isinstance(value, float) else f"{key:24s} {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
