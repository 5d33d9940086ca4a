"""What the blockage test costs per slot: :meth:`BatchedSimulator.step` with and without
``channel.blockage`` in an ``urban`` city.

The config is ``configs/hex16_uav4.yaml`` (I = 16, M = 4, K = 120) with ``scenario.city: urban``
(the buildings drawn once, ``layout_seed`` 0), on one torch thread (the CLI's setting on the CPU),
N environments stepped together, random moves, phases and lambdas drawn beforehand, the noise
drawn in line (no prefetch thread). Each figure is the fastest of ``--repeats`` timings of
``--steps`` slots, the three timings interleaved in every repeat (timeit's rule: the others only
add interference from other processes). It
reports the slot time with blockage off and on, their ratio, and the blockage test alone
(:meth:`BatchedSimulator.blocked_hops`) as a fraction of the slot without it; the target is at
most 0.2.

Usage::

    python benchmarks/blockage.py [--config configs/hex16_uav4.yaml] [--num-envs 256]
                                  [--steps 20] [--repeats 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from marl_aris.config import load_config
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator


def actions(sim: BatchedSimulator, steps: int) -> tuple:
    """``steps`` slots of random moves, phases and lambdas (drawn once, seed 0)."""
    gen = torch.Generator().manual_seed(0)
    N, M, K, I = sim.num_envs, sim.M, sim.K, sim.I
    return (
        torch.randint(0, 5, (steps, N, M), generator=gen),
        torch.rand(steps, N, M, K, generator=gen) * 6.283 - 3.1416,
        0.5 + 0.5 * torch.rand(steps, N, I, generator=gen),
    )


def slot_seconds(sim: BatchedSimulator, acts: tuple) -> float:
    """Per-slot time of one run of the slots ``acts`` from a reset."""
    moves, theta, lam = acts
    sim.reset(seed=0)
    tic = time.perf_counter()
    for s in range(len(moves)):
        sim.step(Action(moves[s], theta[s], lam[s]))
    return (time.perf_counter() - tic) / len(moves)


def test_seconds(sim: BatchedSimulator, steps: int) -> float:
    """Time of one :meth:`BatchedSimulator.blocked_hops` call at the current positions."""
    tic = time.perf_counter()
    for _ in range(steps):
        sim.blocked_hops(sim.uav_xy)
    return (time.perf_counter() - tic) / steps


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="configs/hex16_uav4.yaml")
    p.add_argument("--city", default="urban")
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    result = {"config": args.config, "city": args.city, "num_envs": args.num_envs}
    sims = {
        key: BatchedSimulator(
            load_config(args.config, {"scenario.city": args.city, "channel.blockage": key == "on"}),
            args.num_envs,
            seed=0,
            prefetch=False,
        )
        for key in ("off", "on")
    }
    acts = actions(sims["off"], args.steps)
    best = {"off": float("inf"), "on": float("inf"), "test": float("inf")}
    for _ in range(args.repeats):  # interleaved, so that each figure sees the same load
        for key, sim in sims.items():
            best[key] = min(best[key], slot_seconds(sim, acts))
        best["test"] = min(best["test"], test_seconds(sims["on"], args.steps))
    result["buildings"] = sims["on"].layout.num_buildings
    result["slot_ms_off"], result["slot_ms_on"] = 1e3 * best["off"], 1e3 * best["on"]
    result["test_ms"] = 1e3 * best["test"]
    for sim in sims.values():
        sim.close()
    result["ratio_on_off"] = result["slot_ms_on"] / result["slot_ms_off"]
    result["test_fraction_of_slot"] = result["test_ms"] / result["slot_ms_off"]
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(
            f"{args.config} in a {args.city} city ({result['buildings']} buildings), "
            f"N = {args.num_envs}, 1 thread: slot {result['slot_ms_off']:.2f} ms without "
            f"blockage, {result['slot_ms_on']:.2f} ms with (x{result['ratio_on_off']:.3f}); "
            f"the test alone {result['test_ms']:.2f} ms = "
            f"{result['test_fraction_of_slot']:.3f} of a slot"
        )
    return result


if __name__ == "__main__":
    main()
