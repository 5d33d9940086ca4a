"""Cost of recording an episode to .rrd, per slot, on the paper config (K = 120).

Runs the same episodes twice in one process, without and with the recorder, and reports:

* ``hook_ms_per_slot``: time spent inside the recorder hook (collecting every slot, then building
  and writing the files at the episode end), over all slots: the cost recording adds, measured
  directly;
* ``collect_ms_per_slot`` and ``write_ms_per_episode``: the two parts of it;
* ``plain_ms_per_slot`` / ``recorded_ms_per_slot``: whole-loop wall time per slot, for scale
  (their difference is noisier than the direct measurement on a shared machine);
* ``file_kib``: size of one episode's .rrd.

Usage::

    python benchmarks/record_overhead.py [--config configs/paper.yaml] [--policy closed_form]
        [--episodes 2] [--repeats 2] [--json]

Target (issue 6): ``hook_ms_per_slot <= 1`` on the paper config.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import torch

from marl_aris.config import load_config
from marl_aris.evaluation import run_episodes
from marl_aris.record.recorder import EpisodeRecorder, episode_files
from marl_aris.registry import make_baseline


class TimedHook:
    """Wraps a hook and sums the time spent in it, split into slot calls and the final call."""

    def __init__(self, hook: EpisodeRecorder, slots: int):
        self.hook, self.slots = hook, slots
        self.calls = 0
        self.collect_s = 0.0
        self.write_s = 0.0

    def __call__(self, sim, out, first_episode) -> None:
        t0 = time.perf_counter()
        self.hook(sim, out, first_episode)
        dt = time.perf_counter() - t0
        self.calls += 1
        if self.calls % self.slots == 0:  # the episode's last slot writes the files
            self.write_s += dt
        else:
            self.collect_s += dt


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="configs/paper.yaml")
    ap.add_argument("--policy", default="closed_form")
    ap.add_argument("--episodes", type=int, default=2, help="episodes per measurement, one at a time")
    ap.add_argument("--repeats", type=int, default=2, help="measurements (the fastest is kept)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    cfg = load_config(args.config)
    policy = make_baseline(args.policy)
    T = cfg.scenario.slots
    best: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            plain = recorded = 0.0
            collect = write = 0.0
            for e in range(args.episodes):  # one episode per batch: the CLI default
                t0 = time.perf_counter()
                run_episodes(cfg, policy, 1, seed=e, device="cpu")
                plain += time.perf_counter() - t0
                files = episode_files(Path(tmp) / f"r{r}_e{e}.rrd", 1, "bench", args.policy, e, cfg)
                hook = TimedHook(EpisodeRecorder(files), T)
                t0 = time.perf_counter()
                run_episodes(cfg, policy, 1, seed=e, device="cpu", hook=hook)
                recorded += time.perf_counter() - t0
                collect += hook.collect_s
                write += hook.write_s
            slots = args.episodes * T
            result = {
                "hook_ms_per_slot": (collect + write) / slots * 1e3,
                "collect_ms_per_slot": collect / slots * 1e3,
                "write_ms_per_episode": write / args.episodes * 1e3,
                "plain_ms_per_slot": plain / slots * 1e3,
                "recorded_ms_per_slot": recorded / slots * 1e3,
            }
            if not best or result["hook_ms_per_slot"] < best["hook_ms_per_slot"]:
                best = result
        best["file_kib"] = (Path(tmp) / "r0_e0.rrd").stat().st_size / 1024
    best.update(
        config=args.config,
        policy=args.policy,
        slots=T,
        ris_elements=cfg.scenario.ris_elements,
        episodes=args.episodes,
    )
    if args.json:
        print(json.dumps(best, indent=2))
    else:
        for k, v in best.items():
            print(f"{k:24s} {v:.3f}" if isinstance(v, float) else f"{k:24s} {v}")
    return best


if __name__ == "__main__":
    main()
