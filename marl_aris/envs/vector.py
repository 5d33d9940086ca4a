"""The training vector env: N environments over the batched simulator, tensors in and out.

Agents are grouped by type; the agents of a group share one policy (parameter sharing):

* ``agents.mode: joint`` -- one group ``joint`` with one agent, the paper's single agent:
  observation = :func:`~marl_aris.sim.observations.joint_state`, actions = M moves, M*K phases
  and one lambda per clustered BS.
* ``agents.mode: per_entity`` -- group ``uav`` (agents ``uav_<m>``: one move, K phases each) and
  group ``power`` (agents ``power_<i>`` of the clustered BSs: one lambda each), with the fixed-size
  local observations of :mod:`marl_aris.sim.observations`.

Only the *active* parts of the action are exchanged: no move with ``trajectory: hover``, no phases
with ``phase_mode`` random / closed_form or without RIS, no lambda with ``access: oma``. Inactive
parts take their defaults (hover, the simulator's phase rule, the last lambda).

Continuous actions are in physical units (phases in [-pi, pi), lambdas in (0.5, 1)); mapping a
policy's unbounded samples into these bounds is the trainer's job. With ``agents.phase_param:
linear`` an ARIS's phase action is an offset and a per-element increment (two numbers, whatever
K is) that :func:`phases_from_action` turns into the K phases; with ``los_residual`` it is K
residuals on the line-of-sight co-phasing of the ARIS's position after the slot's move (a
function of the slot handed to the simulator, which knows that position). Episodes end by truncation
after T slots only; the env then resets those environments itself and hands back the final
observations and state for value bootstrapping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from marl_aris.config import Config
from marl_aris.physics.ris import wrap_phase
from marl_aris.sim.observations import (
    LocalSizes,
    joint_state,
    joint_state_dim,
    power_observations,
    uav_observations,
)
from marl_aris.sim.simulator import BatchedSimulator, StepOutput

NUM_MOVES = 5
"""size of each discrete move action (left, right, down, up, hover)"""
LINEAR_PHASE_PARAMS = 2
"""phase actions per ARIS with ``agents.phase_param: linear`` (offset and increment)"""


@dataclass(frozen=True)
class GroupSpec:
    """One agent type.

    Attributes:
        name: ``joint``, ``uav`` or ``power``.
        agents: agent names in index order.
        obs_dim: length of one agent's observation.
        num_moves: discrete sub-actions per agent, each over :data:`NUM_MOVES` choices (0: none).
        cont_low, cont_high: ``[C]`` bounds of the active continuous sub-actions per agent
            (phases first, then lambdas; C may be 0).
        num_phases: how many of the C continuous sub-actions are phases.
    """

    name: str
    agents: tuple[str, ...]
    obs_dim: int
    num_moves: int
    cont_low: torch.Tensor
    cont_high: torch.Tensor
    num_phases: int

    @property
    def num_agents(self) -> int:
        return len(self.agents)

    @property
    def cont_dim(self) -> int:
        return int(self.cont_low.numel())

    @property
    def learns(self) -> bool:
        """Whether the group has anything to decide."""
        return self.num_moves > 0 or self.cont_dim > 0


@dataclass
class GroupAction:
    """Actions of one group: ``move [N, A, num_moves]`` long, ``cont [N, A, C]`` float."""

    move: torch.Tensor | None = None
    cont: torch.Tensor | None = None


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
    """

    obs: dict[str, torch.Tensor]
    state: torch.Tensor
    reward: torch.Tensor
    truncated: torch.Tensor
    final_obs: dict[str, torch.Tensor] | None
    final_state: torch.Tensor | None
    out: StepOutput
    episodes: list[dict] = field(default_factory=list)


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
        self.sizes = LocalSizes.from_config(cfg.agents)
        self.groups = group_specs(self.sim)
        s = self.sim
        self.state_dim = joint_state_dim(s.M, s.O, s.I, s.U)
        self._acc = self._zero_accumulators()
        self._episodes_done = 0

    # ---------------------------------------------------------------------------------------
    # observations
    # ---------------------------------------------------------------------------------------

    def observations(self) -> dict[str, torch.Tensor]:
        """group -> ``[N, A, obs_dim]`` from the simulator's current state."""
        return observations(self.sim, self.groups)

    def state(self) -> torch.Tensor:
        """``[N, S]`` global state (the joint observation generalised)."""
        return joint_state(self.sim)

    # ---------------------------------------------------------------------------------------
    # reset / step
    # ---------------------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """Reset every environment; returns observations and state."""
        self.sim.reset(seed=seed)
        self._acc = self._zero_accumulators()
        return self.observations(), self.state()

    def to_sim_action(self, actions: dict[str, GroupAction]):
        """Group actions -> the simulator's ``(move [N, M], theta [N, M, K], lam [N, I])``."""
        return to_sim_action(self.sim, self.groups, actions)

    def step(self, actions: dict[str, GroupAction]) -> VecStep:
        """Apply the actions of every group for one slot; truncated environments are reset."""
        out = self.sim.step(*self.to_sim_action(actions))
        self._accumulate(out)
        truncated = out.truncated
        final_obs = final_state = None
        episodes: list[dict] = []
        if bool(truncated.any()):
            final_obs, final_state = self.observations(), self.state()
            done = torch.nonzero(truncated).flatten().tolist()
            episodes = self._finish_episodes(done)
            self.sim.reset(env_ids=done)
        return VecStep(self.observations(), self.state(), out.reward, truncated, final_obs,
                       final_state, out, episodes)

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

    def close(self) -> None:
        self.sim.close()


# ---------------------------------------------------------------------------------------------
# the same views for any simulator of the config (used by VectorEnv and by trained policies)
# ---------------------------------------------------------------------------------------------


def group_specs(sim: BatchedSimulator) -> dict[str, GroupSpec]:
    """The agent groups of ``sim.cfg.agents.mode`` with their active action parts."""
    s, cfg = sim, sim.cfg
    a = cfg.agents
    moves = a.trajectory == "learned"
    phases = a.phase_mode == "learned" and cfg.system.ris
    lams = cfg.system.access == "noma"
    P = len(s.layout.clustered_bs)
    dt, dev = s.dtype, s.device
    sizes = LocalSizes.from_config(a)

    def bounds(n_phase: int, n_lam: int):
        low = [-math.pi] * n_phase + [0.5] * n_lam
        high = [math.pi] * n_phase + [1.0] * n_lam
        return (torch.tensor(low, dtype=dt, device=dev), torch.tensor(high, dtype=dt, device=dev))

    per_ris = (LINEAR_PHASE_PARAMS if a.phase_param == "linear" else s.K) if phases else 0
    if a.mode == "joint":
        n_phase = s.M * per_ris
        low, high = bounds(n_phase, P if lams else 0)
        dim = joint_state_dim(s.M, s.O, s.I, s.U)
        return {"joint": GroupSpec("joint", ("joint",), dim, s.M if moves else 0, low, high,
                                   n_phase)}
    ids = a.agent_id_features
    uav_agents = tuple(f"uav_{m}" for m in range(s.M))
    power_agents = tuple(f"power_{i}" for i in s.layout.clustered_bs)
    low_u, high_u = bounds(per_ris, 0)
    low_p, high_p = bounds(0, 1 if lams else 0)
    return {
        "uav": GroupSpec("uav", uav_agents, sizes.uav_dim + (s.M if ids else 0),
                         1 if moves else 0, low_u, high_u, per_ris),
        "power": GroupSpec("power", power_agents, sizes.power_dim + (P if ids else 0),
                           0, low_p, high_p, 0),
    }


def observations(sim: BatchedSimulator, groups: dict[str, GroupSpec]) -> dict[str, torch.Tensor]:
    """group -> ``[N, A, obs_dim]`` observations of ``sim``'s current state (``groups`` from
    :func:`group_specs`); with ``agents.actor_rates: false`` the last slot's rates read as 0
    (the critic's :func:`~marl_aris.sim.observations.joint_state` keeps them)."""
    rates = None if sim.cfg.agents.actor_rates else torch.zeros_like(sim.rates)
    if "joint" in groups:
        return {"joint": joint_state(sim, rates).unsqueeze(1)}
    sizes = LocalSizes.from_config(sim.cfg.agents)
    obs = {"uav": uav_observations(sim, sizes, rates),
           "power": power_observations(sim, sizes, rates)}
    if sim.cfg.agents.agent_id_features:
        for name, x in obs.items():
            A = x.shape[1]
            eye = torch.eye(A, dtype=x.dtype, device=x.device).expand(x.shape[0], A, A)
            obs[name] = torch.cat([x, eye], -1)
    return obs


def to_sim_action(sim: BatchedSimulator, groups: dict[str, GroupSpec],
                  actions: dict[str, GroupAction]):
    """Group actions -> the simulator's ``(move [N, M], theta [N, M, K] | None, lam [N, I] | None)``
    (None: the simulator's default for an inactive part).

    Raises:
        ValueError: a move outside 0..4, or a continuous action outside the group's
            ``[cont_low, cont_high]`` (NaN included), naming the group (one host sync per slot
            for all the checks).
    """
    s = sim
    N = s.num_envs
    move = s.hover()
    theta = None
    lam = None
    checks: list[tuple[torch.Tensor, str]] = []
    for name, spec in groups.items():
        act = actions.get(name, GroupAction())
        if spec.num_moves:
            mv = _require(act.move, name, "move")
            checks.append((((mv >= 0) & (mv < NUM_MOVES)).all(),
                           f"agent group {name!r}: a move outside 0..{NUM_MOVES - 1}"))
            move = mv.reshape(N, s.M) if name == "joint" else mv[..., 0]
        if spec.cont_dim:
            c = _require(act.cont, name, "cont")
            checks.append((((c >= spec.cont_low) & (c <= spec.cont_high)).all(),  # NaN fails
                           f"agent group {name!r}: a continuous action outside its bounds "
                           "(phases in [-pi, pi], lambdas in [0.5, 1]) or NaN"))
            if spec.num_phases:
                param = s.cfg.agents.phase_param
                theta = phases_from_action(c[..., : spec.num_phases].reshape(N, s.M, -1), s.K,
                                           param == "linear")
                if param == "los_residual":
                    theta = _on_los(s, theta)
            if spec.cont_dim > spec.num_phases:
                lam_c = c[..., spec.num_phases:].reshape(N, -1)  # [N, P]
                lam = s.lam.clone()
                lam[:, torch.as_tensor(s.layout.clustered_bs, device=s.device)] = lam_c
    if checks and not bool(torch.stack([ok for ok, _ in checks]).all()):
        raise ValueError(next(message for ok, message in checks if not bool(ok)))
    return move, theta, lam


def phases_from_action(p: torch.Tensor, K: int, linear: bool) -> torch.Tensor:
    """The K phases of every ARIS from its phase action ``p [N, M, P]``, radians ``[N, M, K]``.

    ``agents.phase_param: elementwise`` (P = K): the phases themselves. ``linear`` (P = 2):
    offset and increment, ``theta_k = wrap(offset + k * increment)``, k = 0..K-1.
    """
    if not linear:
        return p
    k = torch.arange(K, dtype=p.dtype, device=p.device)
    return wrap_phase(p[..., :1] + p[..., 1:] * k)


def _on_los(sim: BatchedSimulator, residual: torch.Tensor):
    """``agents.phase_param: los_residual``: the phases of a slot as a function of its channels,
    ``wrap(theta_LOS + residual)`` with theta_LOS from the post-move positions only."""
    return lambda channels: wrap_phase(sim.los_phases(channels.uav_xy) + residual)


def _require(x: torch.Tensor | None, group: str, part: str) -> torch.Tensor:
    if x is None:
        raise ValueError(f"agent group {group!r} must provide its {part!r} action")
    return x
