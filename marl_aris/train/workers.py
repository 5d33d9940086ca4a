"""Rollout workers: one training run's environments stepped by W processes (``train.rollout_workers``).

With ``train.rollout_workers: W >= 1`` the N = ``train.num_envs`` environments of a run are W
**shards** of consecutive environments (:func:`shard_sizes`: as equal as possible, the first
N mod W one larger). Shard w is a :class:`Shard`: a :class:`~marl_aris.envs.vector.VectorEnv` of
its n_w environments on the CPU, seeded with shard w's own noise seed, and a copy of the networks
and normalisers sampling with its own seed (:func:`marl_aris.seeding.shard_seeds`), so its draws
depend on the run's seed and w only, never on the process that steps it. Each shard lives in a
Ray actor (one CPU each; on a local instance with fewer CPUs than W they share them), and every
update collects all of them synchronously:

1. the learner sends every shard one snapshot (:meth:`RolloutWorkers.collect`): the flat
   parameter vector of actors and critic (:func:`~marl_aris.algo.networks.flatten_parameters`)
   and the statistics of the observation, state and value normalisers, CPU tensors;
2. each shard standardises its current observations with those statistics and runs the slots
   of the rollout with the trainer's own loop (:class:`~marl_aris.train.rollout.RolloutLoop`:
   priors, sampled moves and pre-actions, values, bootstrapping at truncation), updating its copy
   of the statistics from its own observations slot by slot;
3. it returns its part of the rollout storage (the standardised inputs, samples,
   log-probabilities, rewards, truncations and values, ``[slots, n_w, ...]``), the raw
   observations that arrived after each slot and the metrics of the episodes that ended;
4. the learner writes shard w into its storage at environments ``offset_w .. offset_w + n_w - 1``
   and merges the raw observations into its statistics slot by slot, all N environments of a slot
   at once, as the in-process loop does; the update is the in-process one.

Only the snapshot (a few hundred kB at most) goes out and the rollout comes back: the learner
may sit on the GPU (``train.device``) while the workers' environments stay on CPUs.

**What equals what.** ``rollout_workers: 0`` steps one VectorEnv of N environments on one noise
and one sampling stream in the trainer's process, today's loop. W shards draw from W streams of
their own, so W >= 1 runs differ from it (and from each other) as any two seeds do. The same W
shards stepped one after another in the trainer's process (``RolloutWorkers(..., inline=True)``,
the trainer's ``rollout_backend="inline"``) give the very same ``metrics.csv`` rewards as the Ray
actors: that is the in-process run over the same shards the tests compare with.

**A dead worker** (its process killed, its node lost) stops the run with one line naming the
worker, and the run folder resumes (``--resume``) from its last checkpoint, written at the end of
a round of episodes as always: a shard cannot be restarted in the middle of its episodes and
give the same draws.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, fields

import torch

from marl_aris.algo.networks import ActorCritic, flatten_parameters
from marl_aris.algo.normalizers import RunningMeanStd
from marl_aris.algo.storage import RolloutStorage
from marl_aris.config import Config, config_to_dict, load_config
from marl_aris.device import apply_thread_env
from marl_aris.envs.vector import VectorEnv
from marl_aris.errors import UserError
from marl_aris.ray_cluster import connect, is_local, ray_module
from marl_aris.seeding import generator, shard_seeds
from marl_aris.spec import GroupSpec
from marl_aris.task.contract import AgentContract
from marl_aris.train.rollout import Observations, RolloutLoop

log = logging.getLogger("marl_aris.train")

RAY_FLAG = "--ray-address"
"""the command-line option with the cluster address"""


class WorkerDied(UserError):
    """A rollout worker's process is gone; the message names it (and the trainer adds where the
    run resumes from)."""


def shard_sizes(num_envs: int, workers: int) -> list[int]:
    """Environments of each of ``workers`` shards of ``num_envs``: as equal as possible, the first
    ``num_envs mod workers`` one larger (consecutive environments, in order)."""
    base, extra = divmod(num_envs, workers)
    return [base + (w < extra) for w in range(workers)]


@dataclass(frozen=True)
class EnvInfo:
    """What the learner needs of the environments it does not step itself.

    Attributes:
        contract: the agent contract (groups, clustered BSs).
        state_dim: S, length of the critic's state.
        joint: the critic's state is the joint agent's observation
            (:attr:`~marl_aris.task.Task.critic_reads_actor_obs`).
        user_names: the users of the per-episode rate metrics.
    """

    contract: AgentContract
    state_dim: int
    joint: bool
    user_names: list[str]

    @classmethod
    def of(cls, env: VectorEnv) -> EnvInfo:
        return cls(env.contract, env.state_dim, env.task.critic_reads_actor_obs, list(env.user_names))


def new_model(cfg: Config, groups: dict[str, GroupSpec], state_dim: int) -> ActorCritic:
    """Actors and critic of ``cfg.train``'s sizes (weights drawn from torch's global generator)."""
    t = cfg.train
    return ActorCritic(groups, state_dim, t.hidden, t.log_std_init, t.log_std_init_phase)


def new_normalizers(
    groups: dict[str, GroupSpec], state_dim: int, joint: bool, device: torch.device | str
) -> tuple[dict[str, RunningMeanStd], RunningMeanStd, RunningMeanStd]:
    """Fresh statistics of the observations (per group), the critic's state (the joint group's
    own when ``joint``) and the value targets."""
    obs = {n: RunningMeanStd((g.obs_dim,), device) for n, g in groups.items()}
    state = obs["joint"] if joint else RunningMeanStd((state_dim,), device)
    return obs, state, RunningMeanStd((), device)


def value_function(model: ActorCritic, value_norm: RunningMeanStd, norm_value: bool):
    """V(s) in reward units of a standardised state ``[..., S]`` (``train.norm_value``:
    the critic predicts standardised returns)."""

    def value(state: torch.Tensor) -> torch.Tensor:
        v = model.critic(state)
        return value_norm.denormalize(v) if norm_value else v

    return value


def storage_tensors(st: RolloutStorage) -> dict[tuple[str, ...], torch.Tensor]:
    """Every ``[T^, N, ...]`` buffer of ``st`` by a key (``("reward",)``,
    ``("own_reward", group)``, ``("groups", group, field)``); ``last_value`` is not one."""
    out: dict[tuple[str, ...], torch.Tensor] = {
        (k,): getattr(st, k) for k in ("state", "value", "reward", "truncated", "final_value")
    }
    for name, r in st.own_reward.items():
        out[("own_reward", name)] = r
    for name, g in st.groups.items():
        for f in fields(g):
            v = getattr(g, f.name)
            if isinstance(v, torch.Tensor):
                out[("groups", name, f.name)] = v
    return out


@dataclass
class ShardRollout:
    """One shard's part of a rollout (CPU tensors).

    Attributes:
        tensors: :func:`storage_tensors` key -> ``[slots, n, ...]``.
        last_value: ``[n]`` V of the state after the segment.
        arrived_obs: group -> ``[slots, n, A, D]`` the raw observations that arrived after each
            slot (the new episode's where one was reset).
        arrived_state: ``[slots, n, S]`` the raw critic states likewise.
        episodes: metrics of the episodes that ended (environment order).
    """

    tensors: dict[tuple[str, ...], torch.Tensor]
    last_value: torch.Tensor
    arrived_obs: dict[str, torch.Tensor]
    arrived_state: torch.Tensor
    episodes: list[dict]


class Shard:
    """The environments of one shard and a copy of the networks acting on them (a Ray actor, or
    in the trainer's process when inline).

    Args:
        cfg: the run's config, as :func:`~marl_aris.config.config_to_dict` writes it.
        num_envs: n, the shard's environments.
        noise_seed: seed of the environments' noise (and their resets).
        sampling_seed: seed of the actions' sampling.
        own_process: set this process's torch threads (``MARL_ARIS_THREADS``, else one).
    """

    def __init__(self, cfg: dict, num_envs: int, noise_seed: int, sampling_seed: int, own_process: bool):
        if own_process and not apply_thread_env():
            torch.set_num_threads(1)
        self.cfg = cfg = load_config(cfg)
        t = cfg.train
        self.noise_seed = noise_seed
        self.env = VectorEnv(cfg, num_envs, "cpu", seed=noise_seed)
        self.info = EnvInfo.of(self.env)
        groups = self.info.contract.learning_groups
        self.model = new_model(cfg, groups, self.info.state_dim)
        self.flat = flatten_parameters(self.model)
        self.obs_norm, self.state_norm, self.value_norm = new_normalizers(
            groups, self.info.state_dim, self.info.joint, "cpu"
        )
        self.gen = generator(sampling_seed)
        self.loop = RolloutLoop(
            self.env,
            self.model.actors,
            self.obs_norm,
            self.state_norm,
            self.info.joint,
            t.norm_obs,
            self.gen,
            t.continuous_ratios,
            value_function(self.model, self.value_norm, t.norm_value),
        )
        cpu = torch.device("cpu")
        self.storage = RolloutStorage(groups, t.rollout_slots, num_envs, self.info.state_dim, cpu)

    def describe(self) -> EnvInfo:
        return self.info

    def reset(self) -> Observations:
        """Reset the environments with the shard's noise seed; returns the raw observations."""
        self.loop.raw = self.env.reset(seed=self.noise_seed)
        return self.loop.raw

    def state_dict(self) -> dict:
        """The environments' :meth:`~marl_aris.envs.vector.VectorEnv.state_dict` and the sampling
        generator's state (``sampling``), at an episode boundary."""
        return {**self.env.state_dict(), "sampling": self.gen.get_state()}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` and replay the reset it was taken after."""
        self.gen.set_state(state["sampling"])
        self.loop.raw = self.env.load_state_dict(state)

    def collect(self, params: torch.Tensor, norms: dict, slots: int) -> ShardRollout:
        """``slots`` slots with the learner's snapshot (see the module docstring)."""
        self.flat.data.copy_(params)
        for name, s in norms["obs"].items():
            self.obs_norm[name].load_state_dict(s)
        if norms["state"] is not None:
            self.state_norm.load_state_dict(norms["state"])
        self.value_norm.load_state_dict(norms["value"])
        self.loop.observe(*self.loop.raw, update=False)  # the learner's statistics hold them
        arrived: list[Observations] = []
        episodes = self.loop.run(self.storage, slots, arrived)
        return ShardRollout(
            {k: v[:slots] for k, v in storage_tensors(self.storage).items()},
            self.storage.last_value.clone(),
            {name: torch.stack([obs[name] for obs, _ in arrived]) for name in self.obs_norm},
            torch.stack([state for _, state in arrived]),
            episodes,
        )

    def close(self) -> None:
        self.env.close()


class RolloutWorkers:
    """The W shards of a run (module docstring), on Ray actors or, ``inline``, in this process.

    Args:
        cfg: the run's config (W = ``cfg.train.rollout_workers`` >= 1).
        env_seed, policy_seed: the run's environment and policy seeds
            (:func:`~marl_aris.seeding.train_seeds`), split into the shards' own.
        address: a running Ray cluster to join (``--ray-address``); None: the Ray instance this
            process is connected to, or a local one started here (and shut down by :meth:`close`).
        inline: step the shards one after another in this process, no Ray.

    Attributes:
        sizes: n_w, environments of each shard.
        info: the environments' :class:`EnvInfo`.
        slot: slots elapsed in the current episodes.
    """

    def __init__(
        self,
        cfg: Config,
        env_seed: int,
        policy_seed: int,
        address: str | None = None,
        inline: bool = False,
    ):
        W = cfg.train.rollout_workers
        self.sizes = shard_sizes(cfg.train.num_envs, W)
        self.T = cfg.scenario.slots
        self.slot = 0
        self._ray = None
        self._started = False
        seeds = shard_seeds(env_seed, policy_seed, W)
        args = [(config_to_dict(cfg), n, noise, sampling) for n, (noise, sampling) in zip(self.sizes, seeds)]
        if inline:
            self._shards: list = [Shard(*a, own_process=False) for a in args]
        else:
            self._started = connect(address, RAY_FLAG, "train.rollout_workers >= 1", "or set it to 0")
            self._ray = ray = ray_module("train.rollout_workers >= 1")
            cpus = float(ray.cluster_resources().get("CPU", 0.0))
            num_cpus = 1.0
            if cpus < W:
                if is_local(self._started, address):
                    num_cpus = cpus / W  # one machine: W workers share its cores
                else:
                    log.warning("%d rollout workers ask for one CPU each, the cluster has %g now", W, cpus)
            actor = ray.remote(num_cpus=num_cpus, max_restarts=0)(Shard)
            self._shards = [actor.remote(*a, own_process=True) for a in args]
        self.info: EnvInfo = self._call("describe")[0]

    @property
    def inline(self) -> bool:
        return self._ray is None

    def _call(self, method: str, *per_shard_args: list) -> list:
        """``method`` of every shard (the w-th of each argument list to shard w), all at once;
        their results in shard order.

        Raises:
            WorkerDied: a worker's process is gone.
        """
        n = len(self._shards)
        args = [[a[w] for a in per_shard_args] for w in range(n)]
        if self.inline:
            return [getattr(s, method)(*a) for s, a in zip(self._shards, args)]
        ray = self._ray
        refs = [getattr(s, method).remote(*a) for s, a in zip(self._shards, args)]
        results = []
        for w, ref in enumerate(refs):
            try:
                results.append(ray.get(ref))
            except ray.exceptions.RayActorError as exc:
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                raise WorkerDied(
                    f"rollout worker {w} (environments {sum(self.sizes[:w])}.."
                    f"{sum(self.sizes[: w + 1]) - 1}) died: {first}"
                ) from None
        return results

    def reset(self) -> Observations:
        """Reset every shard (each with its noise seed); the raw observations of all N
        environments, shard after shard."""
        self.slot = 0
        return _concat(self._call("reset"))

    def state_dict(self) -> list[dict]:
        """Every shard's :meth:`Shard.state_dict`, in shard order."""
        return self._call("state_dict")

    def load_state_dict(self, states: list[dict]) -> None:
        """Restore :meth:`state_dict` (ValueError: another number of shards)."""
        if not isinstance(states, list) or len(states) != len(self._shards):
            count = len(states) if isinstance(states, list) else type(states).__name__
            raise ValueError(f"the checkpoint holds {count} rollout shards, the run has {len(self._shards)}")
        self._call("load_state_dict", states)
        self.slot = 0

    def collect(
        self, st: RolloutStorage, slots: int, params: torch.Tensor, norms: dict
    ) -> tuple[list[dict], list[Observations]]:
        """``slots`` slots of every shard with the snapshot ``params`` / ``norms`` (module
        docstring), written into ``st`` (on any device); returns the metrics of the episodes that
        ended (environment order) and, per slot, the raw observations of all N environments that
        arrived after it."""
        snapshot: tuple = (params, norms)
        if not self.inline:
            snapshot = (self._ray.put(params), self._ray.put(norms))  # one copy for all workers
        n = len(self._shards)
        parts: list[ShardRollout] = self._call("collect", [snapshot[0]] * n, [snapshot[1]] * n, [slots] * n)
        dest = storage_tensors(st)
        offset = 0
        for part, size in zip(parts, self.sizes):
            for key, v in part.tensors.items():
                dest[key][:slots, offset : offset + size] = v
            st.last_value[offset : offset + size] = part.last_value
            offset += size
        arrived = [
            _concat([({k: v[t] for k, v in p.arrived_obs.items()}, p.arrived_state[t]) for p in parts])
            for t in range(slots)
        ]
        self.slot = (self.slot + slots) % self.T
        return [row for p in parts for row in p.episodes], arrived

    def close(self) -> None:
        """Stop the shards (and the Ray instance this object started)."""
        shards, self._shards = self._shards, []
        if self.inline:
            for s in shards:
                s.close()
            return
        ray = self._ray
        for s in shards:
            ray.kill(s)
        if self._started:
            ray.shutdown()
            self._started = False


def _concat(parts: list[Observations]) -> Observations:
    """Observations of several shards as those of all their environments (dimension 0)."""
    obs = {name: torch.cat([o[name] for o, _ in parts]) for name in parts[0][0]}
    return obs, torch.cat([s for _, s in parts])
