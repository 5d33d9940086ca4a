"""The training vector env: N environments over the batched simulator, tensors in and out.

Agents are grouped by type, the agents of a group sharing one policy; the groups, their action
parts and bounds are the simulator's :class:`~marl_aris.contract.AgentContract` (``joint``, or
``uav`` and ``power``), and group actions become the simulator's action through its codec
(:meth:`~marl_aris.contract.AgentContract.decode`). Observations are the joint state or the
fixed-size local observations of :mod:`marl_aris.sim.observations`.

Continuous actions are in the groups' bounds (phase parameters in [-pi, pi], lambdas in
[0.5, 1]); mapping a policy's unbounded samples into them is
:meth:`~marl_aris.contract.GroupSpec.to_bounds`. Episodes end by truncation after T slots only;
the env then resets those environments itself and hands back the final observations and state
for value bootstrapping.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torch.nn.functional as F

from marl_aris.config import Config
from marl_aris.contract import HOVER, NUM_MOVES, GroupAction, GroupSpec
from marl_aris.sim.observations import (
    LocalSizes,
    joint_state,
    joint_state_dim,
    power_observations,
    uav_observations,
)
from marl_aris.sim.simulator import AUX_STREAMS, BatchedSimulator, StepOutput


@dataclass
class VecStep:
    """What one vector step returns.

    Attributes:
        obs: group -> ``[N, A, obs_dim]``, observations for the next action (of the new episode
            in environments that were just reset).
        state: ``[N, S]`` global state for the centralised critic (same convention).
        reward: ``[N]`` team reward of the slot (eq. 12).
        truncated: ``[N]`` bool, the episode hit T slots (the environment has been reset).
        final_obs: group -> ``[N, A, obs_dim]`` observations at the end of the episode, valid
            where ``truncated`` (None when nothing was truncated).
        final_state: ``[N, S]`` likewise.
        out: the simulator's :class:`~marl_aris.sim.StepOutput` of the slot.
        episodes: one metrics dict per episode that finished in this step.
        agent_rewards: group -> ``[N, A]`` the agents' own rewards of the slot, for the groups
            with ``own_rewards`` (``agents.power_credit: served``: each power agent's BS's part,
            :meth:`~marl_aris.sim.BatchedSimulator.bs_rewards`).
    """

    obs: dict[str, torch.Tensor]
    state: torch.Tensor
    reward: torch.Tensor
    truncated: torch.Tensor
    final_obs: dict[str, torch.Tensor] | None
    final_state: torch.Tensor | None
    out: StepOutput
    episodes: list[dict] = field(default_factory=list)
    agent_rewards: dict[str, torch.Tensor] = field(default_factory=dict)


class VectorEnv:
    """N environments of ``cfg`` for training (see the module docstring).

    Args:
        cfg: the run's config.
        num_envs: N.
        device: torch device.
        seed: seed of the simulator's noise stream.
        per_env_rng: one generator per environment (environment j then equals a single
            environment seeded ``seed + j``).
    """

    def __init__(self, cfg: Config, num_envs: int, device: torch.device | str = "cpu",
                 seed: int = 0, per_env_rng: bool = False):
        self.cfg = cfg
        self.sim = BatchedSimulator(cfg, num_envs, device, seed=seed, per_env_rng=per_env_rng)
        self.num_envs = num_envs
        self.device = self.sim.device
        self.contract = self.sim.contract
        self.groups = self.contract.groups
        s = self.sim
        self.state_dim = joint_state_dim(s.M, s.O, s.I, s.U, s.mobile)
        self._acc = self._zero_accumulators()
        self._episodes_done = 0
        self.slot = 0
        """slots elapsed in the current episodes (the environments reset together: they start
        together and are truncated after T slots)"""
        self._layout_before_reset = self.sim.layout_rng_state()
        self._prior_means = prior_means(self.sim, self.groups)  # constant: searched once
        self._own_rewards = [n for n, g in self.groups.items() if g.own_rewards]
        self._clustered = torch.tensor(self.contract.clustered_bs, device=self.device)

    # ---------------------------------------------------------------------------------------
    # observations
    # ---------------------------------------------------------------------------------------

    def observations(self) -> dict[str, torch.Tensor]:
        """group -> ``[N, A, obs_dim]`` from the simulator's current state."""
        return observations(self.sim, self.groups)

    def state(self) -> torch.Tensor:
        """``[N, S]`` global state (the joint observation generalised)."""
        return joint_state(self.sim)

    def prior_logits(self) -> dict[str, torch.Tensor]:
        """group -> ``[N, A, H, n]`` prior logits of the next decision (:func:`prior_logits`)."""
        return prior_logits(self.sim, self.groups)

    def prior_means(self) -> dict[str, torch.Tensor]:
        """group -> ``[N, A, C]`` prior means of the decisions (:func:`prior_means`; the same
        every slot, computed at construction)."""
        return self._prior_means

    # ---------------------------------------------------------------------------------------
    # reset / step
    # ---------------------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """Reset every environment; returns observations and state."""
        self._layout_before_reset = self.sim.layout_rng_state()
        self.sim.reset(seed=seed)
        self._acc = self._zero_accumulators()
        self.slot = 0
        return self.observations(), self.state()

    def state_dict(self) -> dict:
        """What resuming needs, taken at an episode boundary (every environment just reset):
        ``noise`` (the simulator's noise stream, as of the next block) and
        ``layout_before_reset`` (the layout generators as they were before that reset, so that
        :meth:`load_state_dict` replays it: with ``resample_layout`` the new episodes' layouts
        come back); with imperfect CSI or moving users also ``csi`` / ``users``, their streams."""
        rng = self.sim.rng_state()
        aux = {k: rng[k] for k in AUX_STREAMS if k in rng}
        return {"noise": rng["noise"], "layout_before_reset": self._layout_before_reset, **aux}

    def load_state_dict(self, state: dict) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """Restore :meth:`state_dict` and replay the reset it was taken after; returns that
        reset's observations and state.

        Raises:
            KeyError, ValueError, TypeError: ``state`` is not a :meth:`state_dict` of this env.
        """
        aux = {k: state[k] for k in AUX_STREAMS if k in state}
        self.sim.set_rng_state({"noise": state["noise"], "layout": state["layout_before_reset"],
                                **aux})
        return self.reset()

    def step(self, actions: dict[str, GroupAction]) -> VecStep:
        """Apply the actions of every group for one slot; truncated environments are reset.

        Raises:
            ValueError: an action outside its group's bounds
                (:meth:`~marl_aris.contract.AgentContract.decode`).
        """
        out = self.sim.step(*self.contract.decode(actions, self.num_envs, self.device))
        agent_rewards = {}
        if self._own_rewards:  # agents.power_credit: served (the power agents, one per clustered BS)
            per_bs = self.sim.bs_rewards(out)[:, self._clustered]
            agent_rewards = {name: per_bs for name in self._own_rewards}
        self.slot = (self.slot + 1) % self.sim.T
        self._accumulate(out)
        truncated = out.truncated
        final_obs = final_state = None
        episodes: list[dict] = []
        if bool(truncated.any()):
            final_obs, final_state = self.observations(), self.state()
            done = torch.nonzero(truncated).flatten().tolist()
            episodes = self._finish_episodes(done)
            self._layout_before_reset = self.sim.layout_rng_state()
            self.sim.reset(env_ids=done)
        return VecStep(self.observations(), self.state(), out.reward, truncated, final_obs,
                       final_state, out, episodes, agent_rewards)

    # ---------------------------------------------------------------------------------------
    # per-episode metrics
    # ---------------------------------------------------------------------------------------

    def _zero_accumulators(self) -> dict[str, torch.Tensor]:
        N, U = self.num_envs, self.sim.U
        z = lambda *shape: torch.zeros(*shape, dtype=torch.float64, device=self.device)  # noqa: E731
        return {"reward": z(N), "sum_rate": z(N), "rates": z(N, U), "qos": z(N), "safety": z(N)}

    def _accumulate(self, out: StepOutput) -> None:
        a = self._acc
        a["reward"] += out.reward
        a["sum_rate"] += out.sum_rate
        a["rates"] += out.rates
        a["qos"] += out.qos_violation.sum(-1)
        a["safety"] += out.safety_violation.sum(-1)

    def _finish_episodes(self, done: list[int]) -> list[dict]:
        T = float(self.sim.T)
        a = {k: v[done].cpu() for k, v in self._acc.items()}
        rows = []
        for n in range(len(done)):
            self._episodes_done += 1
            row = {"episode": self._episodes_done, "reward": float(a["reward"][n]),
                   "sum_rate": float(a["sum_rate"][n]) / T}
            for u, name in enumerate(self.sim.user_names):
                row[f"rate_{name}"] = float(a["rates"][n, u]) / T
            row["qos_violations"] = int(a["qos"][n])
            row["safety_violations"] = int(a["safety"][n])
            rows.append(row)
        for v in self._acc.values():
            v[done] = 0.0
        return rows

    @property
    def user_names(self) -> list[str]:
        """``c0..c<I-1>, f0..f<F-1>``, the users of the per-episode rate metrics."""
        return self.sim.user_names

    def close(self) -> None:
        self.sim.close()


# ---------------------------------------------------------------------------------------------
# the same views for any simulator of the config (used by VectorEnv and by trained policies)
# ---------------------------------------------------------------------------------------------


ACTOR_LAMBDA = 0.75
"""the lambda the actors read with ``agents.actor_lambdas: false`` (the middle of (0.5, 1))"""


def observations(sim: BatchedSimulator, groups: dict[str, GroupSpec]) -> dict[str, torch.Tensor]:
    """group -> ``[N, A, obs_dim]`` observations of ``sim``'s current state (``groups`` of its
    contract); with ``agents.actor_rates: false`` the last slot's rates read as 0, with
    ``agents.actor_lambdas: false`` the last slot's lambdas as 0.75 (the critic's
    :func:`~marl_aris.sim.observations.joint_state` keeps both)."""
    a = sim.cfg.agents
    rates = None if a.actor_rates else torch.zeros_like(sim.rates)
    lam = None if a.actor_lambdas else torch.full_like(sim.lam, ACTOR_LAMBDA)
    if "joint" in groups:
        return {"joint": joint_state(sim, rates, lam).unsqueeze(1)}
    sizes = LocalSizes.from_config(sim.cfg.agents)
    obs = {"uav": uav_observations(sim, sizes, rates, lam),
           "power": power_observations(sim, sizes, rates, lam)}
    if sim.cfg.agents.agent_id_features:
        for name, x in obs.items():
            A = x.shape[1]
            eye = torch.eye(A, dtype=x.dtype, device=x.device).expand(x.shape[0], A, A)
            obs[name] = torch.cat([x, eye], -1)
    return obs


MASK_LOGIT = -20.0
"""prior logit (nats) of a masked move (``agents.mask_illegal_moves``): probability below 1e-8
beside a legal move, finite so that log-probabilities and entropies stay finite"""


def prior_logits(sim: BatchedSimulator, groups: dict[str, GroupSpec]) -> dict[str, torch.Tensor]:
    """group -> ``[N, A, H, n]`` float32 prior logits of the moves, for the groups whose spec has
    ``prior_logits`` (none else), the sum of: ``agents.move_prior: edge_users``,
    ``agents.move_prior_logit`` on each UAV's greedy legal unit move toward the edge user
    assigned to it (:meth:`~marl_aris.sim.BatchedSimulator.edge_targets`,
    :meth:`~marl_aris.sim.BatchedSimulator.moves_toward`: the ``los`` baseline's ``edge_users``
    path, from the positions only) and 0 on the other moves, or ``hover``, that logit on
    hovering (the ``los`` baseline's default path); ``agents.mask_illegal_moves``,
    :data:`MASK_LOGIT` on the moves that would be cancelled
    (:meth:`~marl_aris.sim.BatchedSimulator.legal_moves`). In joint mode the M heads of the one
    agent, per entity the one head of each UAV agent."""
    names = [name for name, g in groups.items() if g.prior_logits]
    if not names:
        return {}
    a = sim.cfg.agents
    prior = torch.zeros(sim.num_envs, sim.M, NUM_MOVES, device=sim.device)  # [N, M, n]
    if a.move_prior == "edge_users":
        move = sim.moves_toward(sim.edge_targets())  # [N, M]
        prior += F.one_hot(move, NUM_MOVES).float().mul_(a.move_prior_logit)
    elif a.move_prior == "hover":
        prior[..., HOVER] += a.move_prior_logit
    if a.mask_illegal_moves:
        prior.masked_fill_(~sim.legal_moves(), MASK_LOGIT)
    return {name: prior.unsqueeze(1) if name == "joint" else prior.unsqueeze(2) for name in names}


def prior_means(sim: BatchedSimulator, groups: dict[str, GroupSpec]) -> dict[str, torch.Tensor]:
    """group -> ``[N, A, C]`` float32 prior means of the pre-actions, for the groups whose spec
    has ``prior_means`` (``agents.lam_prior``; none else): ``los`` puts on each lambda the
    pre-action (:meth:`~marl_aris.contract.GroupSpec.pre_action`) of the ``los`` baseline's
    constant for that lambda's BS (:func:`baselines.los.learner_lambdas`, on its own noise stream
    ``baseline.los_search_seed``, never an evaluation episode), 0 on the angles; per entity one
    lambda per power agent, in joint mode the P lambdas of the one agent. The search simulates
    ``baseline.los_search_episodes`` episodes: call it once per env or evaluation, not per slot."""
    names = [name for name, g in groups.items() if g.prior_means]
    if not names:
        return {}
    from baselines.los import learner_lambdas  # the baseline's search, at the edge of the env

    lam = learner_lambdas(sim.cfg).float().cpu()[list(sim.contract.clustered_bs)]  # [P], agents' order
    out = {}
    for name in names:
        g = groups[name]
        u = g.pre_action(lam).to(sim.device)  # [P]
        A = g.num_agents
        mean = torch.zeros(A, g.cont_dim, device=sim.device)
        mean[:, g.num_angles:] = u.view(A, g.num_bounded)
        out[name] = mean.expand(sim.num_envs, A, g.cont_dim)
    return out
