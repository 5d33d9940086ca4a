"""Run a policy for whole episodes on the batched simulator and summarise what it achieved.

Episodes run side by side (one environment each, up to ``max_batch`` at a time). Per episode:
the cumulative eq.-12 reward over the T slots (the paper's Fig. 2 quantity), the mean sum rate and
per-user rates per slot, the fraction of user-slots that violate QoS, the number of safety
violations, and the fraction of cluster-slots where SIC holds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from marl_aris.config import Config, load_config
from marl_aris.policies import Policy
from marl_aris.seeding import evaluation_seeds
from marl_aris.sim.simulator import BatchedSimulator, StepOutput

StepHook = Callable[[BatchedSimulator, StepOutput, int], None]
"""``hook(sim, out, first_episode)`` after every slot (``first_episode``: index of env 0)."""


@dataclass
class EpisodeStats:
    """Per-episode results, numpy arrays over E episodes.

    Attributes:
        reward: ``[E]`` cumulative eq.-12 reward over the episode.
        sum_rate: ``[E]`` mean R_sum per slot, bps/Hz.
        rates: ``[E, U]`` mean R_u per slot, bps/Hz.
        qos_violation_rate: ``[E]`` fraction of user-slots with R_u <= R_u^min.
        safety_violations: ``[E]`` cancelled moves, summed over slots and UAVs.
        sic_ok_rate: ``[E]`` fraction of cluster-slots where SIC decoding holds.
        user_names: the U user names.
    """

    reward: np.ndarray
    sum_rate: np.ndarray
    rates: np.ndarray
    qos_violation_rate: np.ndarray
    safety_violations: np.ndarray
    sic_ok_rate: np.ndarray
    user_names: list[str]


def policy_config(cfg: Config, policy: Policy) -> Config:
    """``cfg`` with the overrides the policy needs (e.g. no RIS for ``no_ris``)."""
    return load_config(cfg, dict(policy.overrides)) if policy.overrides else cfg


def run_episodes(
    cfg: Config,
    policy: Policy,
    episodes: int,
    seed: int = 0,
    device: str | torch.device = "cpu",
    max_batch: int = 256,
    hook: StepHook | None = None,
    progress: bool = False,
) -> EpisodeStats:
    """Run ``episodes`` full episodes of ``policy`` and collect :class:`EpisodeStats`.

    The simulator of batch b is seeded from ``seed`` and b, the policy from a separate stream, so
    results are reproducible and different seeds give independent fading. ``progress``: a
    progress bar in episodes (fractions as the slots of a batch pass) on a terminal (stderr).
    """
    cfg = policy_config(cfg, policy)
    seeds = evaluation_seeds(seed, math.ceil(episodes / max_batch))
    chunks: list[dict[str, np.ndarray]] = []
    user_names: list[str] = []
    bar = tqdm(
        total=episodes,
        desc="evaluate",
        unit="ep",
        disable=None if progress else True,
        bar_format="{l_bar}{bar}| {n:.1f}/{total} [{elapsed}<{remaining}]",
    )
    for b, start in enumerate(range(0, episodes, max_batch)):
        n = min(max_batch, episodes - start)
        sim = BatchedSimulator(cfg, num_envs=n, device=device, seed=seeds[b][0])
        user_names = sim.user_names
        policy.reset(sim, seeds[b][1])
        acc = {
            k: torch.zeros(n, dtype=torch.float64, device=sim.device)
            for k in ("reward", "sum_rate", "qos", "safety", "sic")
        }
        rates = torch.zeros(n, sim.U, dtype=torch.float64, device=sim.device)
        for _ in range(sim.T):
            out = sim.step(policy.act(sim))
            acc["reward"] += out.reward
            acc["sum_rate"] += out.sum_rate
            acc["qos"] += out.qos_violation.double().mean(-1)
            acc["safety"] += out.safety_violation.double().sum(-1)
            acc["sic"] += out.sic_ok.double().mean(-1) if sim.F else 1.0
            rates += out.rates
            if hook is not None:
                hook(sim, out, start)
            bar.update(n / sim.T)
        sim.close()
        T = float(sim.T)
        chunks.append(
            {
                "reward": acc["reward"].cpu().numpy(),
                "sum_rate": (acc["sum_rate"] / T).cpu().numpy(),
                "rates": (rates / T).cpu().numpy(),
                "qos": (acc["qos"] / T).cpu().numpy(),
                "safety": acc["safety"].cpu().numpy(),
                "sic": (acc["sic"] / T).cpu().numpy(),
            }
        )
    bar.close()
    cat = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}
    return EpisodeStats(
        cat["reward"], cat["sum_rate"], cat["rates"], cat["qos"], cat["safety"], cat["sic"], user_names
    )


def ci95(values: np.ndarray) -> float:
    """Half-width of the normal-approximation 95% confidence interval of the mean."""
    return float(1.96 * values.std(ddof=1) / math.sqrt(len(values))) if len(values) > 1 else 0.0


def summarize(stats: EpisodeStats, policy: str, seed: int) -> dict:
    """The JSON summary of ``marl-aris evaluate`` (docs/design.md, "At the command line")."""
    return {
        "policy": policy,
        "episodes": int(len(stats.reward)),
        "seed": seed,
        "mean_reward": float(stats.reward.mean()),
        "reward_ci95": ci95(stats.reward),
        "mean_sum_rate": float(stats.sum_rate.mean()),
        "sum_rate_ci95": ci95(stats.sum_rate),
        "mean_rates": {u: float(v) for u, v in zip(stats.user_names, stats.rates.mean(0))},
        "qos_violation_rate": float(stats.qos_violation_rate.mean()),
        "safety_violations": float(stats.safety_violations.mean()),
        "sic_ok_rate": float(stats.sic_ok_rate.mean()),
    }
