"""The training vector env: N environments over the batched simulator, tensors in and out.

Agents are grouped by type, the agents of a group sharing one policy; the groups, their action
parts and bounds, observations, priors, own rewards and the decoding of group actions into the
simulator's action are the env's :class:`~marl_aris.task.Task` (``joint``, or ``uav`` and
``power``; :class:`~marl_aris.task.contract.AgentContract`).

Continuous actions are in the groups' bounds (phase parameters in [-pi, pi], lambdas in
[0.5, 1]); mapping a policy's unbounded samples into them is
:meth:`~marl_aris.spec.GroupSpec.to_bounds`. Episodes end by truncation after T slots only;
the env then resets those environments itself and hands back the final observations and state
for value bootstrapping.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from marl_aris.config import Config
from marl_aris.sim.simulator import AUX_STREAMS, BatchedSimulator, StepOutput
from marl_aris.spec import GroupAction
from marl_aris.task import Task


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

    def __init__(
        self,
        cfg: Config,
        num_envs: int,
        device: torch.device | str = "cpu",
        seed: int = 0,
        per_env_rng: bool = False,
    ):
        self.cfg = cfg
        self.sim = BatchedSimulator(cfg, num_envs, device, seed=seed, per_env_rng=per_env_rng)
        self.num_envs = num_envs
        self.device = self.sim.device
        self.task = Task(cfg, self.sim)
        self.contract = self.task.contract
        self.groups = self.task.groups
        self.state_dim = self.task.state_dim
        self._acc = self._zero_accumulators()
        self._episodes_done = 0
        self.slot = 0
        """slots elapsed in the current episodes (the environments reset together: they start
        together and are truncated after T slots)"""
        self._layout_before_reset = self.sim.layout_rng_state()
        self.task.prior_means()  # constant: searched once, here

    # ---------------------------------------------------------------------------------------
    # observations
    # ---------------------------------------------------------------------------------------

    def observations(self) -> dict[str, torch.Tensor]:
        """group -> ``[N, A, obs_dim]`` from the simulator's current state."""
        return self.task.observations()

    def state(self) -> torch.Tensor:
        """``[N, S]`` global state (the joint observation generalised)."""
        return self.task.state()

    def prior_logits(self) -> dict[str, torch.Tensor]:
        """group -> ``[N, A, H, n]`` prior logits of the next decision
        (:meth:`~marl_aris.task.Task.prior_logits`)."""
        return self.task.prior_logits()

    def prior_means(self) -> dict[str, torch.Tensor]:
        """group -> ``[N, A, C]`` prior means of the decisions
        (:meth:`~marl_aris.task.Task.prior_means`; the same every slot, computed at
        construction)."""
        return self.task.prior_means()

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
        self.sim.set_rng_state({"noise": state["noise"], "layout": state["layout_before_reset"], **aux})
        return self.reset()

    def step(self, actions: dict[str, GroupAction]) -> VecStep:
        """Apply the actions of every group for one slot; truncated environments are reset.

        Raises:
            ValueError: an action outside its group's bounds
                (:meth:`~marl_aris.task.Task.decode`).
        """
        out = self.sim.step(self.task.decode(actions))
        agent_rewards = self.task.agent_rewards(out)  # agents.power_credit: served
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
        return VecStep(
            self.observations(),
            self.state(),
            out.reward,
            truncated,
            final_obs,
            final_state,
            out,
            episodes,
            agent_rewards,
        )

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
            row = {
                "episode": self._episodes_done,
                "reward": float(a["reward"][n]),
                "sum_rate": float(a["sum_rate"][n]) / T,
            }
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
