"""MO-PPO training hyperparameters (paper Table I and Sec. III-B)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass
class TrainConfig:
    """Hyperparameters of MO-PPO; the defaults are the paper's (Table I)."""

    episodes: int = 750
    """N, training episodes in total (summed over the parallel environments)"""
    num_envs: int = 1
    """environments stepped together; each finished episode is one row of metrics.csv"""
    lr: float = 2.75e-4
    """Adam learning rate"""
    clip_coef: float = 0.1
    """epsilon, PPO clipping parameter"""
    gamma: float = 0.98
    """discount factor"""
    epochs: int = 20
    """E, passes over each rollout per update"""
    minibatch_size: int = 128
    """B, transitions per minibatch"""
    hidden: int = 64
    """neurons per hidden layer"""
    seed: int = 0
    """seed of the run (environment noise, layout resampling, network initialisation)"""
    device: Literal["auto", "cpu", "cuda"] = "auto"
    """torch device of simulator and networks (auto: cuda when available)"""
