"""The task: who the agents are, what each observes, its priors, its own reward, how its action
decodes -- the one place every face reads them from.

:class:`Task` sits on one :class:`~marl_aris.sim.BatchedSimulator` (N environments) and the
config it was built from. The training :class:`~marl_aris.envs.VectorEnv`, the TorchRL env (and
so the BenchMARL task), the PettingZoo and Gymnasium envs and the trained policies each hold one,
so the same config and seed present the same task in every face.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from marl_aris.sim.action import Action
from marl_aris.sim.observations import joint_state_dim
from marl_aris.spec import GroupAction, GroupSpec
from marl_aris.task.buildings import CityView, city_dims
from marl_aris.task.contract import AgentContract
from marl_aris.task.observations import joint_view, observations, prior_logits, prior_means

if TYPE_CHECKING:
    from marl_aris.config import Config
    from marl_aris.sim.simulator import BatchedSimulator, StepOutput


class Task:
    """The agents' view of ``sim`` under ``cfg`` (module docstring).

    Args:
        cfg: the config ``sim`` was built from.
        sim: the simulator (any N).

    Attributes:
        contract: the :class:`~marl_aris.task.contract.AgentContract` of ``cfg`` on the
            simulator's layout (agent groups, action parts, the codec).
        groups: group name -> :class:`~marl_aris.spec.GroupSpec`, every group of the mode.
        state_dim: S, length of :meth:`state`.
        city: the :class:`~marl_aris.task.buildings.CityView` of the simulator (what the agents
            see of its buildings: ``agents.obs_buildings``, ``agents.state_city_grid``).
    """

    def __init__(self, cfg: Config, sim: BatchedSimulator):
        self.cfg, self.sim = cfg, sim
        self.contract = AgentContract.from_config(cfg, sim.layout)
        self.groups = self.contract.groups
        self.state_dim = joint_state_dim(sim.M, sim.O, sim.I, sim.U, sim.mobile) + city_dims(cfg, sim.M)[1]
        self.city = CityView(sim)
        self._own_rewards = [n for n, g in self.groups.items() if g.own_rewards]
        self._clustered = torch.tensor(self.contract.clustered_bs, dtype=torch.long, device=sim.device)
        self._prior_means: dict[str, torch.Tensor] | None = None

    @property
    def learning_groups(self) -> dict[str, GroupSpec]:
        """The groups that have something to decide."""
        return self.contract.learning_groups

    # -- what the agents and the critic see --------------------------------------------------

    def observations(self) -> dict[str, torch.Tensor]:
        """group -> ``[N, A, obs_dim]`` observations of the current state
        (:func:`~marl_aris.task.observations.observations`: the actor-input switches applied,
        the city seen as ``agents.obs_buildings`` and ``agents.state_city_grid`` say)."""
        return observations(self.sim, self.groups, self.city)

    def state(self) -> torch.Tensor:
        """``[N, S]`` global state for a centralised critic, the paper's state generalised
        (:func:`~marl_aris.task.observations.joint_view`: the paper's state, every UAV's
        nearest buildings, the city grid; it keeps the rates and lambdas that the actor-input
        switches hide)."""
        return joint_view(self.sim, self.city)

    @property
    def critic_reads_actor_obs(self) -> bool:
        """Whether the critic's state is the (one) actor's observation: joint mode with every
        actor input on (``agents.actor_rates`` and ``agents.actor_lambdas``), so that a learner
        may standardise the two once."""
        a = self.cfg.agents
        return "joint" in self.groups and a.actor_rates and a.actor_lambdas

    def prior_logits(self) -> dict[str, torch.Tensor]:
        """group -> ``[N, A, H, n]`` prior logits of the next decision, for the groups with
        ``prior_logits`` (:func:`~marl_aris.task.observations.prior_logits`)."""
        return prior_logits(self.sim, self.groups)

    def prior_means(self) -> dict[str, torch.Tensor]:
        """group -> ``[N, A, C]`` prior means, for the groups with ``prior_means``
        (:func:`~marl_aris.task.observations.prior_means`); constant, searched on the first call
        and kept."""
        if self._prior_means is None:
            self._prior_means = prior_means(self.sim, self.groups, self.contract.clustered_bs)
        return self._prior_means

    # -- rewards and actions -------------------------------------------------------------------

    def agent_rewards(self, out: StepOutput) -> dict[str, torch.Tensor]:
        """group -> ``[N, A]`` the agents' own rewards of the slot, for the groups with
        ``own_rewards`` (``agents.power_credit: served``: each power agent's BS's part,
        :meth:`~marl_aris.sim.BatchedSimulator.bs_rewards`); the other groups' agents get the
        team reward ``out.reward``."""
        if not self._own_rewards:
            return {}
        per_bs = self.sim.bs_rewards(out)[:, self._clustered]
        return {name: per_bs for name in self._own_rewards}

    def rewards(self, out: StepOutput) -> dict[str, torch.Tensor]:
        """group -> ``[N, A]`` the reward of every agent of every group: its own
        (:meth:`agent_rewards`) where its group has one, else the team reward of eq. 12."""
        own = self.agent_rewards(out)
        return {
            name: own[name] if name in own else out.reward.unsqueeze(1).expand(-1, g.num_agents)
            for name, g in self.groups.items()
        }

    def decode(self, actions: dict[str, GroupAction]) -> Action:
        """Group actions (in the groups' bounds) -> the simulator's
        :class:`~marl_aris.sim.action.Action` (:meth:`AgentContract.decode
        <marl_aris.task.contract.AgentContract.decode>`; ``agents.phase_param`` decides what
        the phase values mean).

        Raises:
            ValueError: as :meth:`~marl_aris.task.contract.AgentContract.decode`.
        """
        return self.contract.decode(actions, self.sim.num_envs, self.sim.device)

    def sim_action(
        self, move: torch.Tensor | None, phase: torch.Tensor | None, lam: torch.Tensor | None
    ) -> Action:
        """Checked parts -> the simulator's :class:`~marl_aris.sim.action.Action`: ``phase``
        ``[N, M, P_phase]`` the phase parameters of ``agents.phase_param`` (the K phases with
        the default ``elementwise``), decoded as :meth:`decode` does; the other parts as
        :meth:`~marl_aris.task.contract.AgentContract.sim_action` takes them."""
        theta = None if phase is None else self.contract.theta(phase)
        return self.contract.sim_action(move, theta, lam, self.sim.num_envs, self.sim.device)
