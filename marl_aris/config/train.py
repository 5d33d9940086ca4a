"""MO-PPO training hyperparameters (paper Table I and Sec. III-B).

The paper's values are the defaults (lr, clip, gamma, N, E, B, neurons). Each PPO update
learns from ``num_envs x rollout_slots`` transitions: partial trajectories of T^ slots from
environments stepped together (Algorithm 1, "a set of partial trajectories with T^ transitions",
A3C-style). The paper steps one environment and updates after each 250-slot episode; the
defaults step 25 environments for 10 slots, a documented departure for speed that keeps the size
and number of the updates: 250 transitions, E = 20 epochs of minibatches of B = 128 (128 + 122) per
update, 750 updates and 750 x 20 x 2 = 30k Adam steps in all. ``num_envs: 1, rollout_slots:
250`` is the paper's schedule exactly (several times slower on a CPU: one environment per
simulator step). Details the paper leaves open (normalisation, gradient clipping,
initial log-std) follow CleanRL's ``ppo_continuous_action.py`` and are listed with their source.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass
class TrainConfig:
    """Hyperparameters of MO-PPO; the defaults are the paper's (Table I) where it gives them."""

    episodes: int = 750
    """N, training episodes in total (summed over the parallel environments)"""
    num_envs: int = 25
    """environments stepped together (paper: 1, see the module docstring); each finished
    episode is one row of metrics.csv"""
    rollout_slots: int = 10
    """T^, slots each environment runs between two PPO updates (paper: 250, one episode); a
    rollout also ends with the episode, so the last one of an episode is shorter when T^ does
    not divide ``scenario.slots``"""
    lr: float = 2.75e-4
    """Adam learning rate"""
    clip_coef: float = 0.1
    """epsilon, PPO clipping parameter of both surrogate objectives"""
    gamma: float = 0.98
    """discount factor"""
    epochs: int = 20
    """E, passes over each rollout per update"""
    minibatch_size: int = 128
    """B, transitions per minibatch"""
    target_kl: float | None = None
    """KL early stopping (CleanRL's ``target_kl``): after each epoch the update stops when the
    approx_kl of either policy on the whole batch exceeds this (nats); null: all E epochs"""
    hidden: int = 64
    """neurons per hidden layer"""
    advantage: Literal["nstep", "gae"] = "nstep"
    """advantage estimator: ``nstep`` is the paper's eq. 14, the n-step return to the end of the
    T^-slot segment (A3C); ``gae`` is generalised advantage estimation with ``gae_lambda``"""
    gae_lambda: float = 0.95
    """lambda of GAE (``advantage: gae``; CleanRL's default)"""
    gae_lambda_moves: float | None = None
    """lambda of the discrete (move) policy's own GAE advantages, if not the same advantage as
    the continuous policy's (null): e.g. 0.95 for the moves, whose effect lasts, beside
    ``advantage: gae, gae_lambda: 0`` for the phases and lambdas, whose effect is one slot's.
    The critic's target stays that of ``advantage`` / ``gae_lambda``"""
    continuous_ratios: Literal["joint", "split", "per_value"] = "joint"
    """importance ratios of the continuous policy: ``joint``, one over all its values (the
    paper's eq. 15); ``split``, one for the phase values and one for the lambdas of a group,
    each with its own clipped surrogate (joint mode: 2 lambdas no longer share one ratio with
    M K phases; per-entity groups hold only one kind, so nothing changes there); or
    ``per_value``, one ratio and clipped surrogate per value (each phase and each lambda), so
    that the clip bounds the step of every value (:class:`marl_aris.algo.losses.LossOptions`).
    Not in the fused gradient: ``split`` and ``per_value`` use autograd"""
    vf_coef: float = 0.5
    """c_v, weight of the value loss in the single Adam objective (CleanRL)"""
    ent_coef: float = 0.0
    """c_H, weight of the entropy bonus of both policies (CleanRL's continuous-action default)"""
    max_grad_norm: float = 0.5
    """global gradient-norm clipping threshold (CleanRL)"""
    gradient: Literal["autograd", "fused"] = "autograd"
    """how each minibatch's gradient is computed: ``autograd`` of the one loss,
    :func:`marl_aris.algo.losses.moppo_loss`, or (opt-in) ``fused``, its hand-written closed form
    for the plain loss (faster on a CPU; equal up to float rounding, held so by a test; autograd
    wherever the loss is not the plain one, e.g. ``continuous_ratios: split``)"""
    adam_eps: float = 1e-5
    """Adam epsilon (CleanRL)"""
    log_std_init: float = 0.0
    """initial log sigma of the Gaussian pre-actions (CleanRL: sigma = 1)"""
    log_std_init_phase: float | None = None
    """initial log sigma of the phase pre-actions, if not ``log_std_init`` (null): e.g. -2.3
    (0.1 rad) keeps ``los_residual`` phases near coherent while exploring, lambdas keep theirs"""
    lam_init: Literal["none", "los"] = "none"
    """starting Gaussian mean of the lambda pre-actions: ``none``, 0 (lambda 0.75 with the
    sigmoid map; the paper's, CleanRL's zero bias), or ``los``, the constant lambdas that the
    ``los`` baseline searches on its own noise stream (``baseline.los_search_seed``, never an
    evaluation episode, along the learner's own line-of-sight phases:
    :func:`marl_aris.task.los.search_lambdas`), mapped back through
    ``agents.lam_param``. In ``per_entity`` mode the power agents share one policy, so they all
    start at the mean pre-action of their BSs' constants"""
    norm_adv: bool = True
    """standardise the advantages of each rollout to zero mean and unit variance"""
    norm_obs: bool = True
    """standardise observations and the critic's state with running statistics"""
    norm_value: bool = True
    """the critic predicts returns standardised with running statistics (MAPPO's ValueNorm)"""
    checkpoint_every: int = 1
    """write the checkpoint after every this many rounds of ``num_envs`` episodes (and after the
    last); a resumed run restarts from the last one"""
    seed: int = 0
    """seed of the run (environment noise, layout resampling, network initialisation)"""
    device: Literal["auto", "cpu", "cuda"] = "auto"
    """torch device of simulator and networks (auto: cuda when available; with
    ``rollout_workers`` the learner's, the workers' environments stay on the CPU)"""
    rollout_workers: int = 0
    """W, processes that step the ``num_envs`` environments: 0 steps them in the trainer's own
    process; W >= 1 splits them into W shards of consecutive environments (the first
    ``num_envs mod W`` one larger), each on a Ray actor with its own noise and sampling streams,
    all collected every update (:mod:`marl_aris.train.workers`; ``marl-aris train --ray-address``
    joins a running cluster). Different W draw different streams: a run resumes with its own"""
