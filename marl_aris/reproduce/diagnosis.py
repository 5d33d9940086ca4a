"""Where MO-PPO loses against exhaustive search: the trained policy with one part replaced.

The trained MO-PPO policy decides three things each slot: the move, the K phases and lambda.
Evaluating it with one decision swapped for a reference shows what each part costs, on the same
evaluation fading (simulator seed :func:`~marl_aris.seeding.eval_seed` of s) as the cells of the figures:

========================  ======================================================================
variant                   what changes
========================  ======================================================================
``as_trained``            nothing (the Fig. 2 / Fig. 3 number)
``los_phases``            phases co-phased on the line-of-sight part of the RIS links only: the
                          best a policy without CSI can do with its phases (they depend only on
                          the ARIS position)
``csi_phases``            CSI-aware co-phasing every slot (what exhaustive search uses)
``best_lambda``           the best lambda of the slot on the fine grid (CSI-aware)
``trajectory_only``       CSI co-phasing and the best lambda: only the learned moves remain;
                          against ``closed_form`` (same, hovering) it shows whether the learned
                          trajectory beats staying at the start, against ``exhaustive`` how far it
                          is from the best path
========================  ======================================================================

The observation holds the last slot's rates, so a swapped part can also change the moves the
policy takes; the variants bound what each part costs rather than split the gap exactly.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import torch

from marl_aris.policies import Action, Policy
from marl_aris.reproduce.jobs import run_dir
from marl_aris.reproduce.points import PAPER_POINT, Budget
from marl_aris.reproduce.protocol import cached, evaluate_policy, trained_policy
from marl_aris.reproduce.results import POINTS_DIR, RESULT_FORMAT, LambdaMeter
from marl_aris.seeding import eval_seed
from marl_aris.sim.simulator import BatchedSimulator

PhaseSource = Literal["policy", "los", "csi"]
PowerSource = Literal["policy", "best"]

VARIANTS: dict[str, tuple[PhaseSource, PowerSource]] = {
    "as_trained": ("policy", "policy"),
    "los_phases": ("los", "policy"),
    "csi_phases": ("csi", "policy"),
    "best_lambda": ("policy", "best"),
    "trajectory_only": ("csi", "best"),
}
"""variant -> (where the phases come from, where lambda comes from); see the module docstring"""
LABELS = {
    "as_trained": "MO-PPO as trained",
    "los_phases": "+ line-of-sight co-phasing (no CSI)",
    "csi_phases": "+ CSI co-phasing",
    "best_lambda": "+ best lambda (CSI)",
    "trajectory_only": "+ CSI co-phasing and best lambda (learned moves only)",
}
"""row labels of the summary table"""


class Ablated(Policy):
    """``inner``'s moves, with its phases and lambda taken from ``inner`` or a reference."""

    name = "ablated"

    def __init__(self, inner: Policy, phases: PhaseSource, power: PowerSource):
        self.inner, self.phase_source, self.power_source = inner, phases, power

    def reset(self, sim: BatchedSimulator, seed: int) -> None:
        self.inner.reset(sim, seed)

    def act(self, sim: BatchedSimulator) -> Action:
        a = self.inner.act(sim)
        theta = {
            "policy": a.theta,
            "csi": sim.cophase,
            "los": lambda ch: sim.los_phases(ch.uav_xy, ch.link_geometry),
        }[self.phase_source]
        lam = a.lam if self.power_source == "policy" else sim.lambda_search
        return Action(a.move, theta, lam)


def diagnosis_path(out: Path, seed: int) -> Path:
    """Where the diagnosis of MO-PPO's seed ``seed`` is stored (beside its evaluation)."""
    return out / POINTS_DIR / "mo_ppo" / PAPER_POINT.key / f"diagnosis_seed{seed}.json"


def diagnose(out: Path, seed: int, budget: Budget, device: str | torch.device = "cpu") -> dict | None:
    """Mean episode reward and sum rate of every variant for MO-PPO's run of ``seed`` at the paper
    point (stored, reused like a cell's result); None when the run has not finished."""
    settings = {
        "format": RESULT_FORMAT,
        "seed": seed,
        "eval_seed": eval_seed(seed),
        "eval_episodes": budget.eval_episodes,
        "train_episodes": budget.train_episodes,
        "variants": list(VARIANTS),
    }

    rdir = run_dir(out, "mo_ppo", PAPER_POINT, seed)

    def compute() -> dict | None:
        trained = trained_policy(rdir)
        if trained is None:
            return None
        cfg, inner = trained
        result: dict = {}
        for name, (phases, power) in VARIANTS.items():
            lam = LambdaMeter()
            stats = evaluate_policy(
                cfg, Ablated(inner, phases, power), "mo_ppo", seed, budget.eval_episodes, device, hook=lam
            )[0]
            result[name] = {
                "mean_reward": float(stats.reward.mean()),
                "mean_sum_rate": float(stats.sum_rate.mean()),
                "mean_rates": dict(zip(stats.user_names, stats.rates.mean(0).tolist())),
                "qos_violation_rate": float(stats.qos_violation_rate.mean()),
                "safety_violations": float(stats.safety_violations.mean()),
                "mean_lambda": lam.mean(),
            }
        return result

    return cached(diagnosis_path(out, seed), settings, compute, run=rdir)
