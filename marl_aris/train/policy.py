"""Trained MO-PPO actors as a :class:`~marl_aris.policies.Policy`.

:class:`NetworkPolicy` acts on any :class:`~marl_aris.sim.BatchedSimulator` whose config gives
the same agent groups as training: it holds the simulator's :class:`~marl_aris.task.Task`, as
the training :class:`~marl_aris.envs.vector.VectorEnv` does, so it reads the same observations
and prior logits and means, standardises them with the frozen training statistics, and maps
actions the same way (:meth:`~marl_aris.spec.GroupSpec.to_bounds`,
:meth:`~marl_aris.task.Task.decode`).

Evaluation acts deterministically: the most likely move of every discrete head (the mode of
pi_d) and the Gaussian mean mapped to the bounds (wrap for phases, 0.5 + 0.5 sigmoid for lambdas)
-- the mode of pi_c before the map. The critic is not needed to act and is not loaded, so a
per-entity policy trained at one (I, M) can act at another (its local observations have a fixed
size).

:class:`CheckpointPolicy` builds the actors from a checkpoint file for a given config; a
checkpoint whose networks do not fit the config is a one-line
:class:`~marl_aris.errors.CheckpointError`.
"""

from __future__ import annotations

import copy
from pathlib import Path

import torch
from torch import nn

from marl_aris.algo.networks import HybridActor
from marl_aris.algo.normalizers import RunningMeanStd
from marl_aris.config import Config
from marl_aris.errors import CheckpointError
from marl_aris.policies import Policy
from marl_aris.scenario.build import build_layout
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.spec import GroupAction, GroupSpec
from marl_aris.task import AgentContract, Task
from marl_aris.train.checkpoint import entry, load_checkpoint, load_state_matching


def learning_groups(cfg: Config) -> dict[str, GroupSpec]:
    """The agent groups of ``cfg`` that have something to learn."""
    return AgentContract.from_config(cfg, build_layout(cfg.scenario)).learning_groups


class NetworkPolicy(Policy):
    """Deterministic actors of a trained MO-PPO model (see the module docstring).

    Args:
        actors: group name -> :class:`HybridActor` (copied; later training does not change it).
        obs_norm: group name -> observation statistics, or None when ``train.norm_obs`` is off.
    """

    name = "checkpoint"

    def __init__(self, actors: nn.ModuleDict, obs_norm: dict[str, RunningMeanStd] | None):
        self.actors = copy.deepcopy(actors).eval()
        self.obs_norm = copy.deepcopy(obs_norm)
        self.task: Task | None = None
        """the task of the simulator (set by :meth:`reset`)"""

    def reset(self, sim: BatchedSimulator, seed: int) -> None:
        task = Task(sim.cfg, sim)
        groups = task.groups
        for name, actor in self.actors.items():
            g = groups.get(name)
            if g is None or (g.num_heads, g.cont_dim) != (actor.num_heads, actor.cont_dim):
                raise ValueError(
                    f"the simulator's agent group {name!r} does not match the policy's "
                    f"(moves {actor.num_heads}, continuous {actor.cont_dim})"
                )
        self.task = task
        task.prior_means()  # constant over the episodes (agents.lam_prior): searched here
        self.actors.to(sim.device)
        if self.obs_norm is not None:
            for norm in self.obs_norm.values():
                norm.to(sim.device)

    @torch.no_grad()
    def act(self, sim: BatchedSimulator) -> Action:
        task = self.task
        assert task is not None and task.sim is sim, "reset(sim) before act(sim)"
        groups = task.groups
        obs, priors, prior_means = task.observations(), task.prior_logits(), task.prior_means()
        actions = {}
        for name, actor in self.actors.items():
            x = obs[name].float()
            if self.obs_norm is not None:
                x = self.obs_norm[name].normalize(x)
            logits, mean = actor(x, priors.get(name), prior_means.get(name))
            move = logits.argmax(-1) if actor.num_heads else None
            cont = groups[name].to_bounds(mean).to(sim.dtype) if actor.cont_dim else None
            actions[name] = GroupAction(move, cont)
        return task.decode(actions)


class CheckpointPolicy(NetworkPolicy):
    """The actors stored in the checkpoint ``path``, built for ``cfg``.

    Raises:
        CheckpointError: missing or corrupt file, or networks whose groups or shapes do not fit
            the config (e.g. ``--set scenario.ris_elements`` changed the phase head).
    """

    def __init__(self, path: str | Path, cfg: Config):
        data = load_checkpoint(path)
        groups = learning_groups(cfg)
        stored = sorted(entry(data, path, "model", "actors", kind=dict))
        if stored != sorted(groups):
            raise CheckpointError(
                f"checkpoint {str(path)!r} holds actors for groups {stored} but "
                f"the config (agents.mode={cfg.agents.mode}) needs {sorted(groups)}"
            )
        hidden, log_std = cfg.train.hidden, cfg.train.log_std_init
        actors = nn.ModuleDict({n: HybridActor(g, hidden, log_std) for n, g in groups.items()})
        for name, actor in actors.items():
            state = entry(data, path, "model", "actors", name, kind=dict)
            load_state_matching(actor, state, path, f"actors.{name}.")
        obs_norm = None
        stats = entry(data, path, "normalizers", "obs")
        if stats is not None:
            obs_norm = {n: RunningMeanStd((g.obs_dim,)) for n, g in groups.items()}
            for name, norm in obs_norm.items():
                try:
                    norm.load_state_dict(entry(data, path, "normalizers", "obs", name, kind=dict))
                except (KeyError, ValueError, TypeError) as exc:
                    raise CheckpointError(
                        f"checkpoint {str(path)!r} does not fit the config: "
                        f"observation statistics of {name!r}: {exc}"
                    ) from None
        super().__init__(actors, obs_norm)
