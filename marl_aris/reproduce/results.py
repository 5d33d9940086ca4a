"""Evaluation of one (method, point, seed) cell, stored in its own JSON file.

``OUT/points/<method>/<point>/seed<s>.json`` holds the :func:`marl_aris.evaluation.summarize`
summary of ``Budget.eval_episodes`` evaluation episodes (simulator seed
:func:`~marl_aris.seeding.eval_seed` of s),
the settings that produced it, the mean lambda applied per BS, and the mean trajectory of UAV 0 over the first
:data:`~marl_aris.reproduce.points.FIG5_EPISODES` of those episodes (for Fig. 5). A file whose
settings match is reused, never recomputed, so an interrupted reproduction resumes where it
stopped; files are written atomically.

* A baseline is evaluated on the paper config at the point (exhaustive search with the budget's
  grid and Monte Carlo samples, its plan from Monte Carlo seed s).
* A trained method is evaluated from its run's checkpoint (deterministic actions, see
  :mod:`marl_aris.train.policy`) on the run's own config.

The steps are the study protocol's (:mod:`marl_aris.reproduce.protocol`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from marl_aris.config import Config, load_config
from marl_aris.reproduce.jobs import run_dir
from marl_aris.reproduce.points import (
    FIG5_EPISODES,
    FIG5_EVERY_SLOTS,
    METHODS,
    Budget,
    Point,
)
from marl_aris.reproduce.protocol import cached, evaluate_policy, trained_policy
from marl_aris.seeding import eval_seed
from marl_aris.sim.simulator import BatchedSimulator, StepOutput

POINTS_DIR = "points"
"""sub-folder of the output folder with one result file per cell and seed"""
RESULT_FORMAT = 1
"""version of the result files' content; bump it when the fields change, so old files are
recomputed rather than reused"""


def result_path(out: Path, method: str, point, seed: int, trained_at=None) -> Path:
    """Where the result of one cell and seed is stored: ``points/METHOD/POINT/seedS.json``, or
    ``from_TRAINED_seedS.json`` beside it for a policy trained at another point (zero-shot).
    ``point`` and ``trained_at`` are any study's points (they have a ``key``)."""
    name = f"seed{seed}.json" if trained_at in (None, point) else f"from_{trained_at.key}_seed{seed}.json"
    return out / POINTS_DIR / method / point.key / name


class TrajectoryRecorder:
    """Step hook of :func:`~marl_aris.evaluation.run_episodes`: positions of UAV 0 in the first
    ``episodes`` episodes after every slot, ``xy [episodes, T + 1, 2]`` (slot 0: the start)."""

    def __init__(self, episodes: int, slots: int):
        self.episodes = episodes
        self.xy = np.full((episodes, slots + 1, 2), np.nan)

    def __call__(self, sim: BatchedSimulator, out: StepOutput, first_episode: int) -> None:
        rows = min(self.episodes - first_episode, sim.num_envs)
        if rows <= 0:
            return
        t = int(out.t[0])  # every environment of a batch runs in lockstep
        if t == 1:
            self.xy[first_episode : first_episode + rows, 0] = sim.uav_start_xy[:rows, 0].cpu().numpy()
        self.xy[first_episode : first_episode + rows, t] = out.uav_xy[:rows, 0].cpu().numpy()

    def summary(self, every: int) -> dict:
        """Mean position every ``every`` slots, and how far episodes stray from it (metres)."""
        slots = list(range(0, self.xy.shape[1], every))
        sampled = self.xy[:, slots]
        mean = sampled.mean(0)
        spread = np.sqrt(((sampled - mean) ** 2).sum(-1)).max()
        return {
            "episodes": self.episodes,
            "slot": slots,
            "x": mean[:, 0].tolist(),
            "y": mean[:, 1].tolist(),
            "max_deviation_m": float(spread),
        }


class LambdaMeter:
    """Step hook: the mean lambda applied per BS over every slot and episode."""

    def __init__(self):
        self.total: torch.Tensor | None = None
        self.count = 0

    def __call__(self, sim: BatchedSimulator, out: StepOutput, first_episode: int) -> None:
        s = out.lam.double().sum(0)
        self.total = s if self.total is None else self.total + s
        self.count += out.lam.shape[0]

    def mean(self) -> list[float]:
        return (self.total / self.count).tolist()


def cell_settings(method: str, point: Point, seed: int, budget: Budget) -> dict:
    """What a cell's result depends on beyond the code (a stored result is reused only if equal)."""
    settings = {
        "format": RESULT_FORMAT,
        "method": method,
        "point": point.key,
        "seed": seed,
        "eval_seed": eval_seed(seed),
        "eval_episodes": budget.eval_episodes,
    }
    if METHODS[method].trained:
        settings["train_episodes"] = budget.train_episodes
    elif method == "exhaustive":
        settings["grid_m"] = budget.exhaustive_grid_m
        settings["mc_samples"] = budget.exhaustive_mc_samples
    return settings


def baseline_config(base: Config, point: Point, budget: Budget) -> Config:
    """The config a baseline is evaluated on: the paper config at the point, the budget's grid."""
    return load_config(
        base,
        {
            **point.overrides,
            "baseline.grid_m": budget.exhaustive_grid_m,
            "baseline.mc_samples": budget.exhaustive_mc_samples,
        },
    )


def evaluate_cell(
    base: Config,
    method: str,
    point: Point,
    seed: int,
    budget: Budget,
    out: Path,
    device: str | torch.device = "cpu",
) -> dict | None:
    """The stored or freshly computed result of one cell and seed.

    Returns None for a trained method whose run has not finished (its training failed).
    """

    m = METHODS[method]
    rdir = run_dir(out, method, point, seed) if m.trained else None

    def compute() -> dict | None:
        if rdir is not None:
            trained = trained_policy(rdir)
            if trained is None:
                return None
            cfg, policy = trained
        else:
            cfg, policy = baseline_config(base, point, budget), m.policy(seed)
        traj = TrajectoryRecorder(min(FIG5_EPISODES, budget.eval_episodes), cfg.scenario.slots)
        lam = LambdaMeter()

        def hook(sim: BatchedSimulator, step: StepOutput, first_episode: int) -> None:
            traj(sim, step, first_episode)
            lam(sim, step, first_episode)

        summary = evaluate_policy(cfg, policy, method, seed, budget.eval_episodes, device, hook)[1]
        result = {**summary, "mean_lambda": lam.mean(), "trajectory": traj.summary(FIG5_EVERY_SLOTS)}
        plan = getattr(policy, "plan", None)
        if plan is not None:  # exhaustive: the Monte Carlo estimate its path maximised
            result["expected_reward"] = plan.expected_return
        return result

    return cached(
        result_path(out, method, point, seed), cell_settings(method, point, seed, budget), compute, run=rdir
    )
