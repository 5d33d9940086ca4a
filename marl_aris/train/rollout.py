"""Step 1 of a training iteration, the rollout, on one :class:`~marl_aris.envs.vector.VectorEnv`.

:class:`RolloutLoop` runs the slots of a rollout (:mod:`marl_aris.train.trainer`, step 1) on the
environments of one vector env and writes them into a
:class:`~marl_aris.algo.storage.RolloutStorage`: the trainer's own environments
(``train.rollout_workers: 0``), or one shard of them in a rollout worker
(:mod:`marl_aris.train.workers`), which runs the very same loop on its own copy of the networks
and normalisers.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import torch

from marl_aris.algo.distributions import (
    categorical_log_prob,
    gaussian_log_prob_values,
    sample_categorical,
    sample_gaussian,
)
from marl_aris.algo.networks import HybridActor
from marl_aris.algo.normalizers import RunningMeanStd
from marl_aris.algo.storage import RolloutStorage
from marl_aris.envs.vector import VectorEnv
from marl_aris.spec import GroupAction

Observations = tuple[dict[str, torch.Tensor], torch.Tensor]
"""group -> ``[N, A, D]`` observations and the ``[N, S]`` critic state, as the env returns them"""


class RolloutLoop:
    """The stochastic policies acting on ``env``, with observations standardised on arrival.

    Args:
        env: the environments (None where another process steps them: the loop then only
            standardises what :meth:`observe` is given).
        actors: group -> the actor of each learning group.
        obs_norm: group -> the running statistics of its observations.
        state_norm: those of the critic's state (``obs_norm["joint"]`` itself when the critic
            reads the joint agent's observation, ``joint``).
        joint: the critic's state is the joint agent's observation (standardised once).
        norm_obs: standardise (``train.norm_obs``); else the inputs are the raw values.
        gen: the torch generator the actions are sampled from.
        continuous_ratios: ``train.continuous_ratios``; other than ``joint`` (more than one
            ratio), each continuous value's own log-density is stored too (``logp_values_old``).
        value: V in reward units of a standardised state ``[..., S]`` (the critic and the value
            normaliser).

    Attributes:
        obs, state: the standardised inputs of the next slot (group -> ``[N, A, D]``, ``[N, S]``).
        raw: the observations and state they were standardised from.
    """

    def __init__(
        self,
        env: VectorEnv | None,
        actors: Mapping[str, HybridActor],
        obs_norm: dict[str, RunningMeanStd],
        state_norm: RunningMeanStd,
        joint: bool,
        norm_obs: bool,
        gen: torch.Generator,
        continuous_ratios: str,
        value: Callable[[torch.Tensor], torch.Tensor],
    ):
        self.env, self.actors = env, actors
        self.obs_norm, self.state_norm, self.joint, self.norm_obs = obs_norm, state_norm, joint, norm_obs
        self.gen, self.value = gen, value
        self.value_logps = continuous_ratios != "joint"
        """store each continuous value's log-density (a ratio per part or per value)"""
        self.obs: dict[str, torch.Tensor] = {}
        self.state = torch.empty(0)
        self.raw: Observations = ({}, torch.empty(0))

    def observe(self, obs: dict[str, torch.Tensor], state: torch.Tensor, update: bool = True) -> None:
        """Standardise newly arrived observations ``[N, A, D]`` and state ``[N, S]`` (updating the
        statistics unless ``update`` is false) into :attr:`obs` and :attr:`state`."""
        self.raw = (obs, state)
        self.obs = {name: self.normalize(self.obs_norm[name], obs[name], update) for name in self.actors}
        if self.joint:  # the same values: standardise once
            self.state = self.obs["joint"][:, 0]
        else:
            self.state = self.normalize(self.state_norm, state, update)

    def normalize(self, norm: RunningMeanStd, x: torch.Tensor, update: bool) -> torch.Tensor:
        x = x.float()
        if not self.norm_obs:
            return x
        if update:
            norm.update(x)
        return norm.normalize(x)

    @torch.no_grad()
    def run(self, st: RolloutStorage, slots: int, arrived: list[Observations] | None = None) -> list[dict]:
        """``slots`` slots of every environment into the first ``slots`` entries of ``st``;
        returns the metric dicts of the episodes that ended (environment order). With
        ``arrived``, the raw observations and state that arrive after each slot are appended to
        it (what the statistics were updated with)."""
        env = self.env
        assert env is not None, "this loop steps no environments"
        finished: list[dict] = []
        for t in range(slots):
            actions = {}
            priors = env.prior_logits()  # the groups with prior logits (agents.mask_illegal_moves)
            prior_means = env.prior_means()  # ... and prior means (agents.lam_prior)
            for name, actor in self.actors.items():
                obs = self.obs[name]  # [N, A, D], normalised
                prior, prior_mean = priors.get(name), prior_means.get(name)
                logits, mean = actor(obs, prior, prior_mean)
                g = st.groups[name]
                g.obs[t] = obs
                if prior is not None:
                    g.prior[t] = prior
                if prior_mean is not None:
                    g.prior_mean[t] = prior_mean
                move = cont = None
                if actor.num_heads:
                    move = sample_categorical(logits, self.gen)  # [N, A, H]
                    g.discrete[t] = move
                    g.logp_discrete_old[t] = categorical_log_prob(logits, move)
                if actor.cont_dim:
                    u, logp = sample_gaussian(mean, actor.log_std, self.gen)  # [N, A, C]
                    g.u[t] = u
                    g.logp_cont_old[t] = logp
                    if self.value_logps:  # a ratio per part or per value
                        g.logp_values_old[t] = gaussian_log_prob_values(u, mean, actor.log_std)
                    cont = actor.spec.to_bounds(u)
                actions[name] = GroupAction(move, cont)
            st.state[t] = self.state
            st.value[t] = self.value(self.state)
            step = env.step(actions)
            st.reward[t] = step.reward
            for name, r in step.agent_rewards.items():  # groups with own_rewards
                st.own_reward[name][t] = r
            st.truncated[t] = step.truncated
            if step.final_state is not None:  # truncation: bootstrap from the final state
                final = self.normalize(self.state_norm, step.final_state, update=False)
                st.final_value[t] = self.value(final)
                finished += step.episodes
            self.observe(step.obs, step.state)
            if arrived is not None:
                arrived.append((step.obs, step.state))
        st.last_value.copy_(self.value(self.state))
        return finished
