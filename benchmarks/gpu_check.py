"""The CUDA path against the CPU, and its speed, in one short run (issue 8; < 5 minutes).

1. **Simulator correctness.** For each case below the batched simulator runs on the CPU and on the
   accelerator with the same seed, the same actions and the same random draws (the CPU noise
   stream's blocks are copied to the accelerator: torch's CPU and CUDA generators give different
   numbers for one seed, so the devices are compared on identical inputs). Every slot the
   positions, safety flags and lambdas must agree, the rates and rewards within float tolerance
   (:data:`RATE_TOL`), and a QoS / SIC flag may differ only where its two sides are within
   tolerance of each other.
2. **Trainer on the device.** A short MO-PPO run on the accelerator: finite losses, every tensor of
   the trainer (networks, optimiser state, normalisers, rollout storage, simulator state) on the
   device after each update, and the host synchronisations per env-step counted with
   ``torch.cuda.set_sync_debug_mode`` (informational: each is a wait on the GPU).
3. **Throughput.** Env-steps/s of the batched simulator (random actions drawn on the device) at
   several batch sizes, and training env-steps/s on the paper config, on the accelerator and, for
   the baseline, on the CPU in the same run.

Usage::

    python benchmarks/gpu_check.py [--device cuda] [--quick] [--json FILE]

``--device cpu`` runs the same checks CPU against CPU (a dry run of the script where there is no
GPU; the tests use it). Exit status 0 when every check passes, 1 when one fails, 2 when the device
is not available. ``benchmarks/gpu_check.sh`` wraps it with an environment check.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
import warnings
from collections import deque
from pathlib import Path

import torch

from marl_aris.config import load_config
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.train.trainer import train, training_throughput

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "paper.yaml"
RATE_TOL = {"complex64": 1e-3, "complex128": 1e-9}
"""largest |R_u(device) - R_u(cpu)| in bps/Hz allowed, per simulator dtype: float32 rates differ
from float64 ones by at most 4e-5 bps/Hz on these cases (measured on the CPU, 64 envs x 60
slots), so two float32 devices by about twice that; float64 rates by about 1e-13"""
CASES = {
    "paper_c64_learned": ({}, "given"),
    "paper_c128_closed_form_lambda_search": (
        {"channel.dtype": "complex128", "agents.phase_mode": "closed_form"},
        "search",
    ),
    "hex6_2aris_random_phases_3bit": (
        {
            "scenario.layout": "hex",
            "scenario.num_cells": 6,
            "scenario.num_uavs": 2,
            "agents.phase_mode": "random",
            "channel.phase_bits": 3,
        },
        "given",
    ),
    "paper_oma_interference_via_ris": (
        {"system.access": "oma", "system.interference_via_ris": True},
        "given",
    ),
}
"""name -> (config overrides, lambdas: ``given`` random ones or ``search`` (the simulator's
lambda search)); together they cover learned, closed-form, random and quantised phases, NOMA
and OMA, direct and RIS interference, one and several ARIS, float32 and float64"""


# ---------------------------------------------------------------------------------------------
# 1. simulator, device against CPU on identical draws
# ---------------------------------------------------------------------------------------------


class RecordedNoise:
    """The CPU simulator's noise stream, keeping a copy of every block on the other device."""

    def __init__(self, stream, device: torch.device):
        self.stream, self.device, self.blocks = stream, device, deque()

    def next(self):
        normal, uniform = self.stream.next()
        self.blocks.append(
            (
                normal.to(self.device, copy=True),
                None if uniform is None else uniform.to(self.device, copy=True),
            )
        )
        return normal, uniform

    def seed(self, *args, **kwargs):
        self.stream.seed(*args, **kwargs)

    def close(self):
        self.stream.close()


class ReplayedNoise:
    """Hands the device simulator the blocks the CPU simulator drew, in order."""

    def __init__(self, recorded: RecordedNoise):
        self.recorded = recorded

    def next(self):
        return self.recorded.blocks.popleft()

    def seed(self, *args, **kwargs):
        """Seeding is the CPU stream's job."""

    def close(self):
        """Nothing to stop."""


def _max_abs(x: torch.Tensor) -> float:
    return float(x.abs().max()) if x.numel() else 0.0


def compare_case(
    name: str, overrides: dict, lam_mode: str, device: torch.device, num_envs: int, slots: int, seed: int = 0
) -> dict:
    """Step the case on the CPU and on ``device`` with identical inputs; the largest gaps."""
    cfg = load_config(CONFIG, {**overrides, "scenario.slots": slots})
    ref = BatchedSimulator(cfg, num_envs, "cpu", seed=seed, prefetch=False)
    acc = BatchedSimulator(cfg, num_envs, device, seed=seed, prefetch=False)
    acc.noise.close()
    ref.noise = RecordedNoise(ref.noise, acc.device)
    acc.noise = ReplayedNoise(ref.noise)
    tol = RATE_TOL[cfg.channel.dtype]
    gen = torch.Generator().manual_seed(seed + 1)
    N, M, K, I = num_envs, ref.M, ref.K, ref.I
    worst = {"rate": 0.0, "reward": 0.0, "xy": 0.0, "lam": 0.0}
    bad = {"safety": 0, "qos": 0, "sic": 0, "lam_choice": 0}
    for _ in range(slots):
        move = torch.randint(0, 5, (N, M), generator=gen)
        theta = (torch.rand(N, M, K, generator=gen, dtype=ref.dtype) * 2 - 1) * math.pi
        lam = 0.5 + 0.5 * torch.rand(N, I, generator=gen, dtype=ref.dtype).clamp(1e-3, 1 - 1e-3)
        if lam_mode == "search":
            out_r = ref.step(Action(move, theta, ref.lambda_search))
            out_a = acc.step(Action(move.to(acc.device), theta.to(acc.device), acc.lambda_search))
        else:
            out_r = ref.step(Action(move, theta, lam))
            out_a = acc.step(Action(move.to(acc.device), theta.to(acc.device), lam.to(acc.device)))
        a = {
            k: getattr(out_a, k).cpu()
            for k in ("rates", "reward", "uav_xy", "lam", "safety_violation", "qos_violation", "sic_ok")
        }
        worst["xy"] = max(worst["xy"], float((a["uav_xy"] - out_r.uav_xy).abs().max()))
        bad["safety"] += int((a["safety_violation"] != out_r.safety_violation).sum())
        same_lam = (a["lam"] == out_r.lam).all(-1)
        bad["lam_choice"] += int((~same_lam).sum())
        rows = same_lam  # a lambda-search tie broken differently changes that env's rates
        worst["rate"] = max(worst["rate"], _max_abs((a["rates"] - out_r.rates)[rows]))
        # a QoS flag may flip only where the rate sits on its threshold
        flip = a["qos_violation"] != out_r.qos_violation
        near = (out_r.rates - ref.rate_min).abs() <= tol
        bad["qos"] += int((flip & ~near).sum())
        agree = rows & ~flip.any(-1)
        worst["reward"] = max(worst["reward"], _max_abs((a["reward"] - out_r.reward)[agree]))
        bad["sic"] += int((a["sic_ok"] != out_r.sic_ok).sum())
    ref.close()
    acc.close()
    cells = N * slots
    ok = (
        worst["xy"] <= 1e-4
        and bad["safety"] == 0
        and worst["rate"] <= tol
        and worst["reward"] <= tol * ref.U * 2
        and bad["qos"] == 0
        and bad["sic"] <= max(1, cells * ref.F // 1000)
        and bad["lam_choice"] <= cells // 1000
    )
    return {
        "case": name,
        "ok": ok,
        "rate_tol": tol,
        "max_rate_err": worst["rate"],
        "max_reward_err": worst["reward"],
        "max_xy_err": worst["xy"],
        "mismatches": bad,
        "env_slots": cells,
    }


# ---------------------------------------------------------------------------------------------
# 2. trainer on the device
# ---------------------------------------------------------------------------------------------


def _tensors(obj, path: str, seen: set, depth: int = 0):
    """(name, tensor) for every tensor reachable from a marl_aris object (modules, optimiser)."""
    if id(obj) in seen or depth > 4:
        return
    seen.add(id(obj))
    if isinstance(obj, torch.Tensor):
        yield path, obj
    elif isinstance(obj, torch.nn.Module):
        for n, t in [*obj.named_parameters(), *obj.named_buffers()]:
            yield f"{path}.{n}", t
    elif isinstance(obj, torch.optim.Optimizer):
        for i, state in enumerate(obj.state.values()):
            for n, t in state.items():
                if isinstance(t, torch.Tensor) and t.dim() > 0:  # step counters may live on the CPU
                    yield f"{path}.state[{i}].{n}", t
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _tensors(v, f"{path}[{k!r}]", seen, depth + 1)
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            yield from _tensors(v, f"{path}[{i}]", seen, depth + 1)
    elif type(obj).__module__.startswith("marl_aris") and hasattr(obj, "__dict__"):
        for k, v in vars(obj).items():
            yield from _tensors(v, f"{path}.{k}", seen, depth + 1)


class DeviceAudit:
    """Trainer callback: after every update, the trainer's tensors that are not on ``device``."""

    def __init__(self, device: torch.device):
        self.device, self.off_device, self.updates = device, set(), 0

    def on_update(self, trainer) -> None:
        self.updates += 1
        for name, t in _tensors(trainer, "trainer", set()):
            if t.device.type != self.device.type and t.dtype != torch.uint8:  # uint8: RNG states
                self.off_device.add(f"{name} {tuple(t.shape)} on {t.device}")


def check_trainer(device: torch.device, episodes: int, slots: int, num_envs: int) -> dict:
    """A short run on ``device``: tensors stay there, losses finite, host syncs counted."""
    cfg = load_config(
        CONFIG,
        {"train.episodes": episodes, "train.num_envs": num_envs, "scenario.slots": slots, "train.epochs": 2},
    )
    audit = DeviceAudit(device)
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if device.type == "cuda":
            torch.cuda.set_sync_debug_mode("warn")
        try:
            summary = train(cfg, Path(tmp) / "run", device=device, progress=False, callbacks=[audit])
        finally:
            if device.type == "cuda":
                torch.cuda.set_sync_debug_mode("default")
        updates = (Path(tmp) / "run" / "updates.csv").read_text().splitlines()
    syncs = sum("synchronizing" in str(w.message) for w in caught)
    header, *rows = updates
    finite = all(math.isfinite(float(x)) for r in rows for x in r.split(",") if x)
    ok = not audit.off_device and finite and summary["episodes"] == episodes
    return {
        "ok": ok,
        "updates": audit.updates,
        "off_device": sorted(audit.off_device)[:20],
        "finite_losses": finite,
        "host_syncs": syncs,
        "host_syncs_per_env_step": syncs / max(1, summary["env_steps"]),
        "reward_last_tenth": summary["reward_last_tenth"],
    }


# ---------------------------------------------------------------------------------------------
# 3. throughput
# ---------------------------------------------------------------------------------------------


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def simulator_throughput(device: torch.device, num_envs: int, slots: int, warmup: int = 10) -> float:
    """Env-steps/s of the batched simulator on the paper config, random actions drawn on the device."""
    cfg = load_config(CONFIG, {"scenario.slots": slots + warmup})
    sim = BatchedSimulator(cfg, num_envs, device, seed=0)
    gen = torch.Generator(device=sim.device).manual_seed(0)
    N, M, K, I = num_envs, sim.M, sim.K, sim.I

    def slot():
        move = torch.randint(0, 5, (N, M), generator=gen, device=sim.device)
        theta = (torch.rand(N, M, K, generator=gen, dtype=sim.dtype, device=sim.device) * 2 - 1) * math.pi
        lam = 0.5 + 0.5 * torch.rand(N, I, generator=gen, dtype=sim.dtype, device=sim.device)
        sim.step(Action(move, theta, lam))

    for _ in range(warmup):
        slot()
    _sync(sim.device)
    tic = time.perf_counter()
    for _ in range(slots):
        slot()
    _sync(sim.device)
    wall = time.perf_counter() - tic
    sim.close()
    return num_envs * slots / wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda", help="device checked against the CPU (default cuda)")
    parser.add_argument("--quick", action="store_true", help="small sizes (a dry run of the script)")
    parser.add_argument("--json", type=Path, default=None, help="also write the report here")
    args = parser.parse_args(argv)
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        print(
            f"gpu_check: CUDA is not available to torch {torch.__version__} (use --device cpu for a dry run)",
            file=sys.stderr,
        )
        return 2
    torch.set_num_threads(1)  # the CPU side as a sweep job runs it (marl_aris.device.resolve_device)
    q = args.quick
    envs, slots = (8, 10) if q else (64, 60)
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
    precision = torch.get_float32_matmul_precision()
    report: dict = {
        "device": name,
        "torch": torch.__version__,
        "cuda": torch.version.cuda,
        "float32_matmul_precision": precision,
    }
    print(
        f"gpu_check on {name} (torch {torch.__version__}, CUDA {torch.version.cuda}, "
        f"float32 matmul precision {precision})"
    )

    print("1. simulator, device against CPU on identical draws")
    report["simulator"] = []
    for case, (overrides, lam_mode) in CASES.items():
        r = compare_case(case, overrides, lam_mode, device, envs, slots)
        report["simulator"].append(r)
        print(
            f"   {'ok  ' if r['ok'] else 'FAIL'} {case}: max rate err {r['max_rate_err']:.2e} "
            f"(tol {r['rate_tol']:.0e}), reward {r['max_reward_err']:.2e}, xy {r['max_xy_err']:.1e}, "
            f"mismatches {r['mismatches']}"
        )

    print("2. trainer on the device")
    tr = check_trainer(device, *((4, 10, 2) if q else (32, 50, 16)))
    report["trainer"] = tr
    print(
        f"   {'ok  ' if tr['ok'] else 'FAIL'} {tr['updates']} updates, finite losses "
        f"{tr['finite_losses']}, tensors off the device: {tr['off_device'] or 'none'}, "
        f"host syncs per env-step {tr['host_syncs_per_env_step']:.3f}"
    )

    print("3. throughput (env-steps/s)")
    sizes = [16, 64] if q else [16, 256, 1024, 8192]
    sim_slots = 10 if q else 50
    thr: dict = {"batched_env_steps_per_s": {}, "batched_env_steps_per_s_cpu": {}}
    for n in sizes:
        thr["batched_env_steps_per_s"][n] = simulator_throughput(device, n, sim_slots)
        print(f"   simulator {device.type} N={n}: {thr['batched_env_steps_per_s'][n]:,.0f}")
    for n in sizes[:2] if device.type != "cpu" else []:  # the CPU baseline, same run
        thr["batched_env_steps_per_s_cpu"][n] = simulator_throughput(torch.device("cpu"), n, sim_slots)
        print(f"   simulator cpu N={n}: {thr['batched_env_steps_per_s_cpu'][n]:,.0f}")
    paper = load_config(CONFIG, {"scenario.slots": 20} if q else {})
    T = paper.scenario.slots
    both = list(dict.fromkeys([device, torch.device("cpu")]))
    runs = [("paper", paper, 2 * T, dev) for dev in both]  # num_envs 1, the paper's schedule
    if not q:  # the trainer's default batch, and on the GPU its own: 256 envs, minibatch 2048
        runs += [("25_envs", load_config(paper, {"train.num_envs": 25}), 25 * T, dev) for dev in both]
        if device.type == "cuda":
            wide = load_config(paper, {"train.num_envs": 256, "train.minibatch_size": 2048})
            runs.append(("256_envs", wide, 256 * T, device))
    for label, cfg, steps, dev in runs:
        t = training_throughput(cfg, steps, dev)
        thr[f"train_env_steps_per_s_{label}_{dev.type}"] = t["train_env_steps_per_s"]
        print(
            f"   training {dev.type} ({label}: {t['num_envs']} envs, minibatch "
            f"{cfg.train.minibatch_size}, {t['updates']} updates, {t['wall_s']:.1f} s): "
            f"{t['train_env_steps_per_s']:,.0f}"
        )
    report["throughput"] = thr

    ok = all(r["ok"] for r in report["simulator"]) and tr["ok"]
    report["ok"] = ok
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    print("gpu_check: " + ("all checks passed" if ok else "CHECKS FAILED"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
