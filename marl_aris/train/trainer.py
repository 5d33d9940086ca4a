"""MO-PPO trainer: the paper's Algorithm 1, single-agent (``agents.mode: joint``) and
shared-critic multi-agent (``agents.mode: per_entity``), over the batched training vector env.

One iteration (read :meth:`Trainer.run` top to bottom):

1. **Rollout** -- N = ``train.num_envs`` environments run T^ = ``train.rollout_slots`` slots
   together, or what remains of their episodes when that is less (Algorithm 1's "partial
   trajectories with T^ transitions"; every rollout lies inside one episode). Every slot each learning
   group's actor samples its moves from pi_d and its Gaussian pre-actions u from pi_c; u is mapped
   to phases in [-pi, pi) and lambdas in (0.5, 1) (:meth:`marl_aris.spec.GroupSpec.to_bounds`)
   and the log-probabilities of what was sampled are stored. The centralised critic evaluates V on the
   global state (in joint mode the paper's state). Episodes end by truncation after T slots; the
   environments reset themselves and V of the final state is kept for bootstrapping.
   The loop is :class:`~marl_aris.train.rollout.RolloutLoop`; with ``train.rollout_workers: W``
   it runs on W shards of the environments in Ray actors (:mod:`marl_aris.train.workers`).
2. **Advantages** -- eq. 14, the n-step return to the end of the segment (or GAE), bootstrapped at
   the segment's end and at truncation (:mod:`marl_aris.algo.advantages`), then standardised.
3. **Update** -- E = ``train.epochs`` passes over the N T^ transitions in minibatches of B; per
   minibatch one Adam step on the MO-PPO loss (:func:`marl_aris.algo.losses.moppo_loss`: both
   clipped surrogate objectives, the value loss and the entropy bonus), after global
   gradient-norm clipping (:func:`marl_aris.algo.update.ppo_update`; ``train.gradient``).
4. **Log and checkpoint** -- a row per PPO update in ``updates.csv``; when a round of N episodes
   ends (every ceil(T / T^) updates), a row per episode in ``metrics.csv`` and the checkpoint.

The paper's schedule is N = 1, T^ = T (an update after every episode); the defaults keep its 250
transitions per update and its number of updates and Adam steps (:mod:`marl_aris.config.train`).
The number of episodes stays ``train.episodes``: the last round uses only as many environments as
episodes remain.

Observations and the critic's state are standardised once, when they arrive, with running
statistics updated from every observation the policy acts on (:mod:`marl_aris.algo.normalizers`).

Files of a run folder (docs/design.md, "At the command line"):

(names and readers: :mod:`marl_aris.run_dir`)

* ``config.yaml`` -- the resolved config;
* ``metrics.csv`` -- one row per training episode: ``episode``, ``env_steps`` (episode x T),
  ``reward`` (cumulative eq.-12 reward), ``sum_rate`` (mean R_sum per slot, bps/Hz),
  ``rate_<user>`` (mean R_u per slot), ``qos_violations`` (user-slots with R_u <= R_u^min),
  ``safety_violations`` (cancelled UAV moves), ``wall_s`` (training wall time so far);
* ``updates.csv`` -- one row per PPO update: ``update``, ``episodes`` and ``env_steps`` done so
  far, then CleanRL's diagnostics, evaluated for the updated networks on the update's whole batch
  (so they say how far this update moved the policy): ``pg_loss_discrete`` /
  ``pg_loss_continuous`` (negated surrogates), ``approx_kl_*`` (KL(old || new) estimate, large
  values mean a large policy change), ``clipfrac_*`` (fraction of ratios outside the clip
  range), ``entropy_discrete`` / ``entropy_continuous`` (nats per agent), ``value_loss`` (1/2
  squared error of the normalised value), ``explained_variance`` (1 - Var[G - V] / Var[G] before
  the update, 1 is a perfect critic), ``grad_norm`` (mean global gradient norm before clipping),
  ``log_std_mean`` (mean log sigma of the Gaussians), ``steps_per_s`` (env-steps per second of
  the iteration, rollout and update), ``wall_s``;
* ``checkpoint.pt`` -- networks, optimiser, normalisers, every RNG state and the counters, written
  atomically after every ``train.checkpoint_every`` rounds of episodes and after the last;
* ``summary.json`` -- episodes, env-steps, wall time, throughput, rewards of the first and last
  tenth of training.

Resume (``resume=True``) continues from the checkpoint with the CSV files cut back to the rows it
covers; a seeded run resumed gives the same rows (but ``wall_s`` and ``steps_per_s``) as one never
interrupted.
"""

from __future__ import annotations

import csv
import math
import os
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from tqdm import tqdm

from marl_aris.algo.advantages import advantages, own_advantages
from marl_aris.algo.losses import TERMS
from marl_aris.algo.networks import flatten_parameters
from marl_aris.algo.storage import RolloutStorage
from marl_aris.algo.update import ppo_update
from marl_aris.config import Config, config_to_dict, load_config, save_config
from marl_aris.device import torch_device
from marl_aris.envs.vector import VectorEnv
from marl_aris.errors import CheckpointError, UserError
from marl_aris.run_dir import (
    CHECKPOINT_NAME,
    CONFIG_NAME,
    METRICS_NAME,
    SUMMARY_NAME,
    UPDATES_NAME,
    read_metrics,
    read_rows,
    write_json,
    write_rows,
)
from marl_aris.runlock import hold_run_folder
from marl_aris.seeding import forked_torch_seed, generator, train_seeds
from marl_aris.task.los import search_lambdas
from marl_aris.train.checkpoint import load_checkpoint, load_state_matching, save_checkpoint
from marl_aris.train.options import loss_options, update_options
from marl_aris.train.policy import NetworkPolicy
from marl_aris.train.rollout import RolloutLoop
from marl_aris.train.workers import (
    EnvInfo,
    RolloutWorkers,
    WorkerDied,
    new_model,
    new_normalizers,
    value_function,
)

ADV_EPS = 1e-8
"""added to the advantage standard deviation (CleanRL)"""
UPDATE_COLUMNS = (
    "update",
    "episodes",
    "env_steps",
    *TERMS,
    "explained_variance",
    "grad_norm",
    "log_std_mean",
    "steps_per_s",
    "wall_s",
)
"""columns of updates.csv (see the module docstring)"""


class Trainer:
    """MO-PPO on ``cfg`` writing into ``out_dir`` (see the module docstring).

    Args:
        cfg: the run's config (``cfg.train`` holds the hyperparameters).
        out_dir: the run folder.
        device: torch device (None: ``cfg.train.device``).
        callbacks: objects with the optional methods of :func:`train`'s ``callbacks``.
        progress: show a progress bar.
        ray_address: the Ray cluster the rollout workers join (``train.rollout_workers`` >= 1;
            None: the Ray instance this process is connected to, or a local one).
        rollout_backend: ``ray``, the shards on Ray actors, or ``inline``, the same shards
            stepped one after another in this process (:mod:`marl_aris.train.workers`).

    Attributes:
        episodes_done: training episodes finished and logged.
        updates_done: PPO updates done.
        env_steps: environment steps learned from.
        device: the torch device of simulator and networks.
    """

    def __init__(
        self,
        cfg: Config,
        out_dir: str | Path,
        device: str | torch.device | None = None,
        callbacks: Sequence = (),
        progress: bool = True,
        ray_address: str | None = None,
        rollout_backend: Literal["ray", "inline"] = "ray",
    ):
        t = cfg.train
        self.cfg, self.out_dir = cfg, Path(out_dir)
        self.device = torch_device(device if device is not None else cfg.train.device)
        self.callbacks = list(callbacks)
        self.progress = progress
        self.env_seed, policy_seed, init_seed = train_seeds(t.seed)

        # -- environments, networks, optimiser, normalisers -------------------------------------
        # train.rollout_workers: 0 steps one VectorEnv here; W >= 1, W shards in workers
        self.env: VectorEnv | None = None
        self.workers: RolloutWorkers | None = None
        if t.rollout_workers:
            inline = rollout_backend == "inline"
            self.workers = RolloutWorkers(cfg, self.env_seed, policy_seed, ray_address, inline)
            self.info = self.workers.info
        else:
            self.env = VectorEnv(cfg, t.num_envs, self.device, seed=self.env_seed)
            self.info = EnvInfo.of(self.env)
        self.contract, self.state_dim = self.info.contract, self.info.state_dim
        self.groups = self.contract.learning_groups
        if not self.groups:
            self.close()
            raise UserError(
                "nothing to learn: agents.trajectory is hover, phases are not learned "
                "(agents.phase_mode / system.ris) and there is no lambda (system.access)"
            )
        with forked_torch_seed(init_seed):  # network init from the run's seed only
            self.model = new_model(cfg, self.groups, self.state_dim)
        if t.lam_init == "los":
            self._start_at_los_lambdas()
        self.model.to(self.device)
        self.flat_params = flatten_parameters(self.model)  # one tensor for Adam and clipping
        fused = {"fused": True} if self.device.type in ("cpu", "cuda") else {}
        self.optimizer = torch.optim.Adam([self.flat_params], lr=t.lr, eps=t.adam_eps, **fused)
        # in joint mode the critic's input is the agent's observation (the paper's state), unless
        # the actor does not see the rates or lambdas (agents.actor_rates / actor_lambdas: false)
        self.joint = self.info.joint
        self.obs_norm, self.state_norm, self.value_norm = new_normalizers(
            self.groups, self.state_dim, self.joint, self.device
        )
        self.gen = generator(policy_seed, self.device)
        self.storage = RolloutStorage(self.groups, t.rollout_slots, t.num_envs, self.state_dim, self.device)
        self.loss_options, self.update_options = loss_options(t), update_options(t)
        # the in-process rollout; with workers it only merges their observations' statistics
        self.loop = RolloutLoop(
            self.env,
            self.model.actors,
            self.obs_norm,
            self.state_norm,
            self.joint,
            t.norm_obs,
            self.gen,
            self.loss_options.continuous_ratios,
            value_function(self.model, self.value_norm, t.norm_value),
        )

        # -- counters and the current observations -------------------------------------------------
        self.episodes_done = 0
        self.updates_done = 0
        self.env_steps = 0
        self.wall_before = 0.0  # training wall time of earlier sessions (resume)
        self.checkpointed = None  # episodes the last checkpoint written or loaded covers
        self.user_names = self.info.user_names
        self.loop.observe(*(self.workers.reset() if self.workers else self.env.reset(seed=self.env_seed)))

    def _start_at_los_lambdas(self) -> None:
        """``train.lam_init: los``: start every group's lambda means at the ``los`` baseline's
        searched constants (angles at 0), through the actor's generic
        :meth:`~marl_aris.algo.networks.HybridActor.init_mean`."""
        # agents.lam_prior: those groups' means already sit on the env's prior means
        actors = [a for a in self.model.actors.values() if a.spec.num_bounded and not a.spec.prior_means]
        if not actors:
            return
        clustered = list(self.contract.clustered_bs)
        lam = search_lambdas(self.cfg, device=self.device)[clustered].float()  # [P], BS order
        for actor in actors:
            g = actor.spec
            u = g.pre_action(lam.cpu())  # [P]
            mean = torch.zeros(g.cont_dim)
            # joint: the P lambdas of the one agent; power: one lambda per agent, shared policy
            mean[g.num_angles :] = u if g.num_bounded == len(u) else u.mean()
            actor.init_mean(mean)

    # ===========================================================================================
    # the policy and the normalised inputs
    # ===========================================================================================

    def policy(self) -> NetworkPolicy:
        """The current actors as a deterministic :class:`~marl_aris.policies.Policy` (a copy)."""
        return NetworkPolicy(self.model.actors, self.obs_norm if self.cfg.train.norm_obs else None)

    # ===========================================================================================
    # 1. rollout
    # ===========================================================================================

    @torch.no_grad()
    def collect(self) -> tuple[int, list[dict]]:
        """T^ slots (or the rest of the episodes) in each of the N environments with the
        stochastic policies (:class:`~marl_aris.train.rollout.RolloutLoop`, in this process or
        in the rollout workers); fills the storage and returns the number of slots and the
        metric dicts of the episodes that ended (environment order)."""
        T = self.cfg.scenario.slots
        if self.workers is None:
            slots = min(self.cfg.train.rollout_slots, T - self.env.slot)
            return slots, self.loop.run(self.storage, slots)
        slots = min(self.cfg.train.rollout_slots, T - self.workers.slot)
        norms = {
            "obs": {n: _cpu(s.state_dict()) for n, s in self.obs_norm.items()},
            "state": None if self.joint else _cpu(self.state_norm.state_dict()),
            "value": _cpu(self.value_norm.state_dict()),
        }
        params = self.flat_params.detach().cpu()
        finished, arrived = self.workers.collect(self.storage, slots, params, norms)
        for obs, state in arrived:  # all N environments of a slot at once, as in this process
            self.loop.observe({n: o.to(self.device) for n, o in obs.items()}, state.to(self.device))
        return slots, finished

    # ===========================================================================================
    # 2.-3. advantages and update
    # ===========================================================================================

    def update(self, slots: int, num_envs: int) -> dict:
        """PPO update on the first ``slots`` slots of the first ``num_envs`` environments of the
        rollout; returns the diagnostics of updates.csv."""
        t, st = self.cfg.train, self.storage
        T_hat, n = slots, num_envs  # T^ slots of the segment (L is the area's side elsewhere)
        values = st.value[:T_hat, :n]
        adv, ret = advantages(
            st.reward[:T_hat, :n],
            values,
            st.truncated[:T_hat, :n],
            st.final_value[:T_hat, :n],
            st.last_value[:n],
            t.gamma,
            1.0 if t.advantage == "nstep" else t.gae_lambda,
        )
        adv_moves = None
        if t.gae_lambda_moves is not None:  # the moves' own advantages (train.gae_lambda_moves)
            adv_moves = advantages(
                st.reward[:T_hat, :n],
                values,
                st.truncated[:T_hat, :n],
                st.final_value[:T_hat, :n],
                st.last_value[:n],
                t.gamma,
                t.gae_lambda_moves,
            )[0]
        explained_var = 1.0 - float((ret - values).var() / ret.var().clamp(min=ADV_EPS))
        if t.norm_value:
            self.value_norm.update(ret)
            ret = self.value_norm.normalize(ret, clip=None)
        # the agents' own one-slot advantages (groups with own_rewards: agents.power_credit)
        own_adv = {name: own_advantages(r[:T_hat, :n]) for name, r in st.own_reward.items()}
        if t.norm_adv:
            adv = _standardize(adv)
            if adv_moves is not None:
                adv_moves = _standardize(adv_moves)
            own_adv = {name: _standardize(a) for name, a in own_adv.items()}
        batch = st.batch(T_hat, n, adv, ret, adv_moves, own_adv)
        row = ppo_update(
            self.model,
            self.optimizer,
            self.flat_params,
            batch,
            self.loss_options,
            self.update_options,
            self.gen,
        )
        self.updates_done += 1
        self.env_steps += T_hat * n
        row["explained_variance"] = explained_var
        return row

    # ===========================================================================================
    # 4. the training loop, logging and checkpoints
    # ===========================================================================================

    def run(self, resume: bool = False) -> dict:
        """Train until ``train.episodes`` episodes are done; returns the summary."""
        cfg, t = self.cfg, self.cfg.train
        self._prepare_run_dir(resume)
        metrics = open(self.out_dir / METRICS_NAME, "a", newline="")
        updates = open(self.out_dir / UPDATES_NAME, "a", newline="")
        metric_writer = csv.DictWriter(metrics, self.metric_columns())
        update_writer = csv.DictWriter(updates, UPDATE_COLUMNS)
        bar = tqdm(
            total=t.episodes,
            initial=self.episodes_done,
            unit="ep",
            disable=not self.progress,
            dynamic_ncols=True,
            desc="train",
        )
        T = cfg.scenario.slots
        start, start_steps = time.perf_counter(), self.env_steps
        try:
            for cb in self.callbacks:
                if hasattr(cb, "on_start"):  # the checkpoint (if any) is loaded
                    cb.on_start(self)
            while self.episodes_done < t.episodes:
                tic = time.perf_counter()
                used = min(t.num_envs, t.episodes - self.episodes_done)  # fixed within a round
                try:
                    slots, finished = self.collect()
                except WorkerDied as exc:
                    raise WorkerDied(f"{exc}; the run stopped: {self._resume_hint()}") from None
                finished = finished[:used]
                for row in finished:  # a round of episodes ended: one metrics row each
                    self.episodes_done += 1
                    row["episode"] = self.episodes_done
                    row["env_steps"] = self.episodes_done * T
                    row["wall_s"] = round(self.wall_before + time.perf_counter() - start, 3)
                    metric_writer.writerow(row)
                    for cb in self.callbacks:
                        if hasattr(cb, "on_episode"):
                            cb.on_episode(dict(row))
                diag = self.update(slots, used)
                wall = self.wall_before + time.perf_counter() - start
                diag.update(
                    update=self.updates_done,
                    episodes=self.episodes_done,
                    env_steps=self.env_steps,
                    wall_s=round(wall, 3),
                    steps_per_s=used * slots / (time.perf_counter() - tic),
                )
                update_writer.writerow(diag)
                for cb in self.callbacks:
                    if hasattr(cb, "on_update_row"):
                        cb.on_update_row(dict(diag))
                if finished:  # the environments have just reset: a point to resume from
                    rounds = math.ceil(self.episodes_done / t.num_envs)
                    if self.episodes_done >= t.episodes or rounds % t.checkpoint_every == 0:
                        for fh in (metrics, updates):  # the rows a checkpoint covers go first
                            fh.flush()
                            os.fsync(fh.fileno())
                        self.save(self.out_dir / CHECKPOINT_NAME, wall)
                    sps = (self.env_steps - start_steps) / (time.perf_counter() - start)
                    bar.update(len(finished))
                    bar.set_postfix(
                        reward=f"{np.mean([r['reward'] for r in finished]):.0f}",
                        sum_rate=f"{np.mean([r['sum_rate'] for r in finished]):.2f}",
                        steps_s=f"{sps:.0f}",
                    )
                for cb in self.callbacks:
                    if hasattr(cb, "on_update"):
                        cb.on_update(self)
        finally:
            bar.close()
            metrics.close()
            updates.close()
            self.close()
            for cb in self.callbacks:
                if hasattr(cb, "close"):
                    cb.close()
        session_s = time.perf_counter() - start
        summary = self.summary(session_s)
        write_json(self.out_dir / SUMMARY_NAME, summary)
        return summary

    def close(self) -> None:
        """Release the environments or the rollout workers (:meth:`run` does it when it ends)."""
        if self.env is not None:
            self.env.close()
        if self.workers is not None:
            self.workers.close()

    def metric_columns(self) -> list[str]:
        """Columns of metrics.csv."""
        return (
            ["episode", "env_steps", "reward", "sum_rate"]
            + [f"rate_{u}" for u in self.user_names]
            + ["qos_violations", "safety_violations", "wall_s"]
        )

    def summary(self, session_s: float) -> dict:
        """summary.json: counters, wall time (all sessions of a resumed run), end-to-end
        throughput and the learning curve's ends."""
        rows = read_metrics(self.out_dir)
        rewards = np.array([float(r["reward"]) for r in rows])
        tenth = max(1, len(rewards) // 10)
        t = self.cfg.train
        wall = self.wall_before + session_s
        return {
            "episodes": self.episodes_done,
            "env_steps": self.env_steps,
            "updates": self.updates_done,
            "num_envs": t.num_envs,
            "rollout_slots": t.rollout_slots,
            "seed": t.seed,
            "device": str(self.device),
            "wall_s": round(wall, 3),
            "session_wall_s": round(session_s, 3),
            "train_env_steps_per_s": self.env_steps / wall if wall > 0 else 0.0,
            "reward_first_tenth": float(rewards[:tenth].mean()) if len(rewards) else None,
            "reward_last_tenth": float(rewards[-tenth:].mean()) if len(rewards) else None,
            "best_reward": float(rewards.max()) if len(rewards) else None,
            "checkpoint": CHECKPOINT_NAME,
        }

    # -- checkpoint / resume ----------------------------------------------------------------------

    def state_dict(self) -> dict:
        """Everything a resumed run needs to continue exactly (taken when the environments have
        just reset, at the end of a round of episodes)."""
        norm = self.cfg.train.norm_obs
        return {
            "config": config_to_dict(self.cfg),
            "model": {
                "actors": {n: a.state_dict() for n, a in self.model.actors.items()},
                "critic": self.model.critic.state_dict(),
            },
            "optimizer": self.optimizer.state_dict(),
            "normalizers": {
                "obs": {n: s.state_dict() for n, s in self.obs_norm.items()} if norm else None,
                "state": self.state_norm.state_dict(),
                "value": self.value_norm.state_dict(),
            },
            "rng": {"policy": self.gen.get_state(), **self._env_rng()},
            "progress": {
                "episodes": self.episodes_done,
                "updates": self.updates_done,
                "env_steps": self.env_steps,
            },
        }

    def _env_rng(self) -> dict:
        """The environments' streams: the VectorEnv's state dict, or ``shards``, each rollout
        shard's (:meth:`~marl_aris.train.workers.Shard.state_dict`)."""
        if self.workers is not None:
            return {"shards": self.workers.state_dict()}
        return self.env.state_dict()

    def save(self, path: Path, wall_s: float) -> None:
        data = self.state_dict()
        data["progress"]["wall_s"] = wall_s
        save_checkpoint(path, data)
        self.checkpointed = self.episodes_done

    def load(self, path: Path) -> None:
        """Restore a checkpoint of this config (CheckpointError when it does not fit)."""
        data = load_checkpoint(path)  # on the CPU: RNG states must be CPU tensors
        _check_same_config(data["config"], self.cfg, path)
        try:
            for name, actor in self.model.actors.items():
                load_state_matching(actor, data["model"]["actors"][name], path, f"actors.{name}.")
            load_state_matching(self.model.critic, data["model"]["critic"], path, "critic.")
            self.optimizer.load_state_dict(data["optimizer"])
            norms = data["normalizers"]
            if norms["obs"] is not None:
                for name, s in self.obs_norm.items():
                    s.load_state_dict(norms["obs"][name])
            self.state_norm.load_state_dict(norms["state"])
            self.value_norm.load_state_dict(norms["value"])
            rng = data["rng"]
            self.gen.set_state(rng["policy"])
            progress = data["progress"]
            self.episodes_done = int(progress["episodes"])
            self.updates_done = int(progress["updates"])
            self.env_steps = int(progress["env_steps"])
            self.wall_before = float(progress["wall_s"])
            # the environments were reset right after the checkpointed round: replay that
            # reset, whose observations the statistics already hold
            if self.workers is not None:
                self.workers.load_state_dict(rng["shards"])  # they standardise at each rollout
            else:
                self.loop.observe(*self.env.load_state_dict(rng), update=False)
        except (KeyError, ValueError, RuntimeError, TypeError, AttributeError) as exc:
            raise CheckpointError(f"checkpoint {str(path)!r} cannot be resumed: {exc}") from None
        self.checkpointed = self.episodes_done

    def _resume_hint(self) -> str:
        """Where ``--resume`` continues this run from."""
        if self.checkpointed is None:
            return f"it has no checkpoint yet, --resume in {str(self.out_dir)!r} starts it afresh"
        return (
            f"--resume in {str(self.out_dir)!r} continues it from its checkpoint "
            f"after episode {self.checkpointed}"
        )

    def _prepare_run_dir(self, resume: bool) -> None:
        """Write config.yaml and the CSV headers, or cut the CSVs back to the checkpoint."""
        out = self.out_dir
        ckpt = out / CHECKPOINT_NAME
        existing = [n for n in (CHECKPOINT_NAME, METRICS_NAME) if (out / n).exists()]
        if existing and not resume:
            raise UserError(
                f"run folder {str(out)!r} already holds a run ({existing[0]}); "
                "pass --resume to continue it or choose another --out"
            )
        out.mkdir(parents=True, exist_ok=True)
        if resume and ckpt.is_file():
            self.load(ckpt)
            _truncate_csv(out / METRICS_NAME, self.metric_columns(), self.episodes_done, ckpt)
            _truncate_csv(out / UPDATES_NAME, list(UPDATE_COLUMNS), self.updates_done, ckpt)
            return
        save_config(self.cfg, out / CONFIG_NAME)
        for name, columns in ((METRICS_NAME, self.metric_columns()), (UPDATES_NAME, UPDATE_COLUMNS)):
            _truncate_csv(out / name, list(columns), 0, None)


# ===============================================================================================
# helpers
# ===============================================================================================


def _cpu(state: dict) -> dict:
    """A normaliser's state dict with its tensors on the CPU (what crosses to the workers)."""
    return {k: v.cpu() if isinstance(v, torch.Tensor) else v for k, v in state.items()}


def _standardize(adv: torch.Tensor) -> torch.Tensor:
    """Advantages with mean 0 and standard deviation 1 over the batch (``train.norm_adv``)."""
    return (adv - adv.mean()) / (adv.std() + ADV_EPS)


def _check_same_config(stored: dict, cfg: Config, path: Path) -> None:
    """A resumed run must use the checkpoint's config (the device may change)."""
    try:
        stored_cfg = load_config(stored)
    except UserError as exc:
        raise CheckpointError(f"checkpoint {str(path)!r} holds an invalid config: {exc}") from None
    a, b = config_to_dict(stored_cfg), config_to_dict(cfg)
    for section in a:
        for key in a[section]:
            if (section, key) == ("train", "device"):
                continue
            if a[section][key] != b[section][key]:
                raise CheckpointError(
                    f"--resume: {section}.{key} is {b[section][key]!r} but the run in "
                    f"{str(path.parent)!r} used {a[section][key]!r}; resume with the run's config"
                )


def _truncate_csv(path: Path, columns: list[str], rows: int, ckpt: Path | None) -> None:
    """Rewrite ``path`` atomically with the header and its first ``rows`` complete rows."""
    kept = read_rows(path)[:rows]
    if len(kept) < rows:
        raise CheckpointError(
            f"{str(path)!r} holds {len(kept)} rows but checkpoint "
            f"{str(ckpt)!r} covers {rows}; the run folder is damaged"
        )
    write_rows(path, columns, kept)


# ===============================================================================================
# public entry points
# ===============================================================================================


def train(
    cfg: Config,
    out_dir: str | Path,
    resume: bool = False,
    device: str | torch.device | None = None,
    progress: bool = True,
    callbacks: Sequence = (),
    ray_address: str | None = None,
) -> dict:
    """Train MO-PPO on ``cfg`` into the run folder ``out_dir``; returns the summary.

    Args:
        cfg: the resolved config.
        out_dir: run folder (config.yaml, metrics.csv, updates.csv, checkpoint.pt, summary.json).
        resume: continue the run in ``out_dir`` from its checkpoint (from scratch if it has none).
        device: torch device (None: ``cfg.train.device``).
        progress: show a progress bar (episode, reward, sum rate, steps/s).
        callbacks: objects with optional ``on_start(trainer)`` (before the first rollout, the
            checkpoint loaded), ``on_episode(row)`` (after each metrics.csv row),
            ``on_update_row(row)`` (after each updates.csv row), ``on_update(trainer)`` (after
            each update; see :class:`Trainer`) and ``close()`` (:mod:`marl_aris.train.loggers`).
        ray_address: the Ray cluster the rollout workers join (``train.rollout_workers`` >= 1;
            None: the instance this process is connected to, or a local one started for the run).

    On the CPU, run it with one torch intra-op thread (:func:`marl_aris.device.resolve_device`,
    as every ``marl-aris`` command does): the networks are small and a second thread only adds
    synchronisation (``marl-aris bench`` measures training throughput).

    The run holds ``out_dir``'s lock (:mod:`marl_aris.runlock`) from before the trainer is built
    (its rollout workers started, its first file written) to after its last file: one writer per
    run folder, and a busy folder is refused before any worker starts.

    Raises:
        UserError: ``out_dir`` holds a run and ``resume`` is false.
        RunFolderBusy: another process is running in ``out_dir``.
        CheckpointError: the checkpoint is corrupt or belongs to another config.
        WorkerDied: a rollout worker's process is gone (the run folder resumes from its last
            checkpoint).
    """
    with hold_run_folder(out_dir):  # before the Trainer: a busy folder starts no Ray workers
        trainer = Trainer(cfg, out_dir, device, callbacks, progress, ray_address)
        try:
            return trainer.run(resume)
        finally:
            trainer.close()


def training_throughput(cfg: Config, env_steps: int = 25 * 250, device: str | torch.device = "cpu") -> dict:
    """End-to-end training speed (rollout, updates, logging, checkpoints) with ``cfg``'s
    hyperparameters, over at least ``env_steps`` environment steps in a temporary folder.

    It trains whole rounds of ``train.num_envs`` episodes, as many as ``env_steps`` needs.

    Returns:
        ``{"train_env_steps_per_s", "env_steps", "wall_s", "episodes", "num_envs", "updates"}``.
    """
    N, T = cfg.train.num_envs, cfg.scenario.slots
    episodes = N * max(1, math.ceil(env_steps / (N * T)))
    run_cfg = load_config(cfg, {"train.episodes": episodes})
    with tempfile.TemporaryDirectory(prefix="marl-aris-bench-") as tmp:
        tic = time.perf_counter()
        summary = train(run_cfg, Path(tmp) / "run", device=device, progress=False)
        wall = time.perf_counter() - tic
    steps = summary["env_steps"]
    return {
        "train_env_steps_per_s": steps / wall,
        "env_steps": steps,
        "wall_s": wall,
        "episodes": episodes,
        "num_envs": N,
        "updates": summary["updates"],
    }
