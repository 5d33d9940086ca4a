"""One environment seen through agents: what the PettingZoo and Gymnasium adapters share.

:class:`SingleEnv` wraps a :class:`~marl_aris.sim.BatchedSimulator` with ``num_envs = 1``. It
names the agents, builds their spaces once, checks and maps their actions, and turns the
simulator's state into numpy observations and per-agent ``infos``. It has no opinion on API
conventions (dicts of agents, auto-reset): that is the adapters' job.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping

import numpy as np
import torch

from marl_aris.config import Config, load_config
from marl_aris.config.loader import ConfigSource, parse_overrides
from marl_aris.device import apply_thread_env
from marl_aris.envs.spaces import (
    ActionMapper,
    joint_action_space,
    joint_state_space,
    power_action_space,
    power_observation_space,
    uav_action_space,
    uav_observation_space,
)
from marl_aris.errors import ConfigError
from marl_aris.record.style import FRAME_FPS
from marl_aris.sim.observations import LocalSizes
from marl_aris.sim.simulator import BatchedSimulator, StepOutput
from marl_aris.task import Task

JOINT_AGENT = "joint"
"""name of the single agent of ``agents.mode: joint``"""

RENDER_MODES = ["ansi", "human", "rgb_array"]
"""the render modes of the Gymnasium and PettingZoo envs: a text summary of the slot, a live
rerun view (:mod:`marl_aris.record.live`), a top-down RGB frame (:mod:`marl_aris.record.frame`)"""
RENDER_FPS = FRAME_FPS
"""``metadata["render_fps"]``: slots per second of a video of frames (display only)"""


def check_render_mode(render_mode) -> None:
    """Raises ``ValueError`` unless ``render_mode`` is None or one of :data:`RENDER_MODES`."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")


def env_config(
    config: ConfigSource, overrides: dict | list[str] | None, max_cycles: int | None = None
) -> Config:
    """The checked config of an env: ``config`` with ``overrides`` and PettingZoo's
    ``max_cycles``, an alias of ``scenario.slots`` (T) applied like one more override; also
    applies ``MARL_ARIS_THREADS`` (:func:`~marl_aris.device.apply_thread_env`).

    Raises:
        ConfigError: as :func:`~marl_aris.config.load_config`; ``max_cycles`` not an integer
            >= 1; or ``max_cycles`` and ``scenario.slots`` given different values in the same call
            (in ``overrides`` or in a dict ``config``; a YAML file or Config is the base they
            override).
    """
    apply_thread_env()
    if max_cycles is None:
        return load_config(config, overrides)
    if (
        isinstance(max_cycles, (bool, np.bool_))
        or not isinstance(max_cycles, (int, np.integer))
        or max_cycles < 1
    ):
        raise ConfigError(f"max_cycles must be an integer >= 1 (slots per episode), got {max_cycles!r}")
    overrides = parse_overrides(list(overrides)) if isinstance(overrides, (list, tuple)) else overrides
    given = [(overrides or {}).get("scenario.slots")] if isinstance(overrides, dict) else []
    if isinstance(config, dict) and isinstance(config.get("scenario"), dict):
        given.append(config["scenario"].get("slots"))
    for slots in given:
        if slots is not None and slots != max_cycles:
            raise ConfigError(
                f"max_cycles={max_cycles} conflicts with scenario.slots={slots!r} "
                "(max_cycles is an alias of scenario.slots: give one of them)"
            )
    if overrides is not None and not isinstance(overrides, dict):
        return load_config(config, overrides)  # load_config names the wrong type
    return load_config(config, {**(overrides or {}), "scenario.slots": int(max_cycles)})


class SingleEnv:
    """One environment of ``cfg``: agents, spaces, checked actions, observations, infos.

    Args:
        cfg: a checked config; ``cfg.agents.mode`` picks the agents.
        device: torch device of the simulator.
        seed: seed of the noise stream until the first ``reset(seed=...)``.
        render_mode: ``"human"`` streams every slot to a rerun viewer
            (:class:`~marl_aris.record.live.LiveView`), ``"rgb_array"`` keeps what
            :meth:`render_frame` draws (:class:`~marl_aris.record.frame.FrameRenderer`);
            anything else renders nothing here.
        viewer, name: where the live view goes and the first part of its recording names.

    The simulator runs under ``torch.inference_mode`` (no autograd bookkeeping, which matters at
    one environment per step: ``marl-aris bench`` measures the env loop), so its tensors are
    inference tensors: read them freely, but step or reset the simulator only through this class.

    Attributes:
        sim: the simulator (``num_envs = 1``).
        agents: agent names: ``["joint"]``, or ``power_<i>`` for every clustered BS i (in BS
            order) followed by ``uav_<m>`` for every UAV.
        observation_spaces, action_spaces: agent -> space, built once (the adapters hand out
            these very objects).
        state_space: Box of :meth:`state`.
    """

    @torch.inference_mode()
    def __init__(
        self,
        cfg: Config,
        device: torch.device | str = "cpu",
        seed: int = 0,
        render_mode: str | None = None,
        viewer: str | None = None,
        name: str = "env",
    ):
        self.cfg = cfg
        self.sim = sim = BatchedSimulator(cfg, num_envs=1, device=device, seed=seed)
        self.live = self.frames = None
        if render_mode == "human":  # rerun's live view is only loaded for it
            from marl_aris.record.live import LiveView

            self.live = LiveView(sim, name, viewer)
        elif render_mode == "rgb_array":
            from marl_aris.record.frame import FrameRenderer

            self.frames = FrameRenderer(sim)
        self.mode = cfg.agents.mode
        self.sizes = LocalSizes.from_config(cfg.agents)
        self.task = task = Task(cfg, sim)
        self.mapper = ActionMapper(task)
        self._groups = task.groups
        self.power_agents = task.contract.power_agents
        self.uav_agents = task.contract.uav_agents
        P_phase = task.contract.phase_size
        self.state_space = joint_state_space(sim)
        if self.mode == "joint":
            self.agents = [JOINT_AGENT]
            self.observation_spaces = {JOINT_AGENT: self.state_space}
            self.action_spaces = {JOINT_AGENT: joint_action_space(sim.M, P_phase, len(self.power_agents))}
        else:
            ids = cfg.agents.agent_id_features
            uav_obs = uav_observation_space(sim, self.sizes, sim.M if ids else 0)
            pow_obs = power_observation_space(sim, self.sizes, len(self.power_agents) if ids else 0)
            self.agents = self.power_agents + self.uav_agents
            self.observation_spaces = {
                **dict.fromkeys(self.power_agents, pow_obs),
                **dict.fromkeys(self.uav_agents, uav_obs),
            }
            self.action_spaces = {
                **{a: power_action_space() for a in self.power_agents},
                **{a: uav_action_space(P_phase) for a in self.uav_agents},
            }
        self._user_names = sim.user_names
        self._edge_names = self._user_names[sim.I :]
        self._lam_index = list(sim.layout.clustered_bs)
        U, M, F = sim.U, sim.M, sim.F
        # slices of _values(): reward, truncated, sum_rate, then rates, lam, qos, safety, sic
        o = 3
        self._slices = {}
        for key, n in (("rates", U), ("lam", sim.I), ("qos", U), ("safety", M), ("sic", F)):
            self._slices[key] = slice(o, o + n)
            o += n
        self._fast_numpy = sim.device.type == "cpu" and sim.dtype == torch.float32
        self.last: StepOutput | None = None
        self._last_values: tuple[StepOutput, list] | None = None
        self._started = False  # reset() called: the Gymnasium / PettingZoo order

    # ---------------------------------------------------------------------------------------
    # observations
    # ---------------------------------------------------------------------------------------

    def _numpy32(self, x: torch.Tensor) -> np.ndarray:
        """Environment 0 of ``x`` ``[1, ...]`` as float32 numpy (a view where x is already
        float32 on the CPU: x is a fresh tensor)."""
        if self._fast_numpy:
            return x.numpy()[0]
        return x[0].to(torch.float32).cpu().numpy()

    @torch.inference_mode()
    def state(self) -> np.ndarray:
        """``[2M + M*O + I + U]`` float32, the paper's state (see :func:`joint_state_space`)."""
        return self._numpy32(self.task.state())

    @torch.inference_mode()
    def observations(self) -> dict[str, np.ndarray]:
        """agent -> float32 observation of the current state (the training vector env's
        :meth:`~marl_aris.task.Task.observations`, one environment)."""
        return self._per_agent(self.task.observations())

    def _per_agent(self, per_group: dict[str, torch.Tensor]) -> dict[str, np.ndarray]:
        """group -> ``[1, A, ...]`` -> agent -> float32 ``[...]`` (the agents of the groups
        given)."""
        out = {}
        for name, x in per_group.items():
            out.update(zip(self._groups[name].agents, self._numpy32(x)))
        return out

    @torch.inference_mode()
    def priors(self) -> dict[str, dict[str, np.ndarray]]:
        """agent -> ``{"prior_logits": [H, 5], "prior_means": [C]}`` float32, the priors of the
        next decision for the agents whose group has them (``agents.mask_illegal_moves``,
        ``agents.lam_prior``; :meth:`~marl_aris.task.Task.prior_logits`,
        :meth:`~marl_aris.task.Task.prior_means`); empty without priors."""
        out: dict[str, dict[str, np.ndarray]] = {}
        for key, values in (
            ("prior_logits", self.task.prior_logits()),
            ("prior_means", self.task.prior_means()),
        ):
            for agent, x in self._per_agent(values).items():
                out.setdefault(agent, {})[key] = x
        return out

    def rewards(self, out: StepOutput) -> dict[str, float]:
        """agent -> the slot's reward of that agent: its own (``agents.power_credit: served``,
        :meth:`~marl_aris.task.Task.agent_rewards`) where its group has one, else the team
        reward of eq. 12 (:meth:`reward`)."""
        team = self.reward(out)
        rewards = dict.fromkeys(self.agents, team)
        with torch.inference_mode():
            for name, r in self.task.agent_rewards(out).items():
                rewards.update(zip(self._groups[name].agents, r[0].tolist()))
        return rewards

    # ---------------------------------------------------------------------------------------
    # reset / step
    # ---------------------------------------------------------------------------------------

    @staticmethod
    def check_seed(seed) -> int | None:
        """``seed`` as a Python int (numpy integers accepted) or None.

        Raises:
            ValueError: not None and not an integer in 0..2**63-1 (a bool included).
        """
        if seed is not None and (
            isinstance(seed, (bool, np.bool_))
            or not isinstance(seed, (int, np.integer))
            or not 0 <= seed < 2**63
        ):
            raise ValueError(f"seed must be None or an integer in 0..2**63-1, got {seed!r}")
        return None if seed is None else int(seed)

    @staticmethod
    def check_options(options) -> None:
        """``reset(options=...)``: None or a dict; the env takes no options, so the keys of a
        non-empty dict are ignored with a ``UserWarning`` naming them (not an error:
        PettingZoo's own API test passes ``options={"options": 1}``).

        Raises:
            ValueError: ``options`` is neither None nor a dict.
        """
        if options is None:
            return
        if not isinstance(options, Mapping):
            raise ValueError(f"reset options must be None or a dict, got {type(options).__name__}")
        if options:
            warnings.warn(
                f"reset options {', '.join(map(repr, options))} ignored: this env takes "
                "no options (configure it with config / overrides)",
                UserWarning,
                stacklevel=4,
            )

    @torch.inference_mode()
    def reset(self, seed: int | None = None, options: Mapping | None = None) -> None:
        """Start a new episode (reseeding the noise stream when ``seed`` is given: an integer in
        0..2**63-1); ``options``: None or a dict, whose keys are ignored (:meth:`check_options`)."""
        seed = self.check_seed(seed)
        self.check_options(options)
        self.sim.reset(seed=seed)
        self.last = None
        self._started = True
        if self.live is not None:
            self.live.reset()
        if self.frames is not None:
            self.frames.reset()

    @torch.inference_mode()
    def step(self, actions: Mapping) -> StepOutput:
        """Check and apply one slot of actions (``{agent: action}`` for every agent)."""
        if not self._started:
            raise RuntimeError("call reset() before the first step")
        if self.done:
            raise RuntimeError(
                "the episode is over (truncated after scenario.slots slots); call reset() first"
            )
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        if len(actions) != len(self.agents) or any(a not in actions for a in self.agents):
            missing = [a for a in self.agents if a not in actions]
            unknown = [a for a in actions if a not in self.action_spaces]
            raise ValueError(
                f"actions: missing agents {missing}, unknown agents {unknown}; "
                f"every agent of {self.agents} acts every slot"
            )
        if self.mode == "joint":
            inputs = self.mapper.joint(actions[JOINT_AGENT])
        else:
            inputs = self.mapper.per_entity(actions, self.uav_agents, self.power_agents)
        self.last = self.sim.step(inputs)
        if self.live is not None:
            self.live.step(self.last)
        if self.frames is not None:
            self.frames.step(self.last)
        return self.last

    @property
    def done(self) -> bool:
        """Whether the episode has reached T slots."""
        return self.last is not None and self.truncated(self.last)

    def _values(self, out: StepOutput) -> list:
        """Every scalar of environment 0 that the adapters hand out, as one Python list (one
        tensor -> Python conversion per slot; see ``_slices``); cached for the last output."""
        cached = self._last_values
        if cached is not None and cached[0] is out:
            return cached[1]
        with torch.inference_mode():
            row = torch.cat(
                [
                    out.reward.view(-1, 1),
                    out.truncated.view(-1, 1),
                    out.sum_rate.view(-1, 1),
                    out.rates,
                    out.lam,
                    out.qos_violation,
                    out.safety_violation,
                    out.sic_ok,
                ],
                -1,
            )[0].tolist()
        self._last_values = (out, row)
        return row

    def reward(self, out: StepOutput) -> float:
        """The slot's reward (eq. 12) as a Python float."""
        return self._values(out)[0]

    def truncated(self, out: StepOutput) -> bool:
        """Whether the slot ended the episode (T slots)."""
        return self._values(out)[1] != 0.0

    # ---------------------------------------------------------------------------------------
    # infos and text rendering
    # ---------------------------------------------------------------------------------------

    @torch.inference_mode()
    def reset_info(self) -> dict:
        """:meth:`info`'s keys before the first slot of an episode: rates and sum rate 0, no
        QoS or safety violation, SIC holding, the initial lambdas, ``t = 0`` (TorchRL's
        ``PettingZooWrapper`` builds its info spec from ``reset()``'s infos)."""
        sim = self.sim
        lam = sim.lam[0].tolist()
        return {
            "rates": dict.fromkeys(self._user_names, 0.0),
            "sum_rate": 0.0,
            "qos_violation": dict.fromkeys(self._user_names, False),
            "safety_violation": dict.fromkeys(self.uav_agents, False),
            "sic_ok": dict.fromkeys(self._edge_names, True),
            "lambdas": {a: lam[i] for a, i in zip(self.power_agents, self._lam_index)},
            "t": int(sim.t[0]),
        }

    def info(self, out: StepOutput) -> dict:
        """What one slot produced, as plain Python values.

        Keys: ``rates`` {user: R_u bps/Hz}, ``sum_rate`` (bps/Hz), ``qos_violation`` {user:
        zeta_u}, ``safety_violation`` {uav_<m>: xi_m}, ``sic_ok`` {edge user: SIC holds at every
        centre user of its cluster}, ``lambdas`` {power_<i>: lambda_i applied}, ``t`` (slots
        elapsed).
        """
        users = self._user_names
        v, sl = self._values(out), self._slices
        lam = v[sl["lam"]]
        return {
            "rates": dict(zip(users, v[sl["rates"]])),
            "sum_rate": v[2],
            "qos_violation": dict(zip(users, [x != 0.0 for x in v[sl["qos"]]])),
            "safety_violation": dict(zip(self.uav_agents, [x != 0.0 for x in v[sl["safety"]]])),
            "sic_ok": dict(zip(self._edge_names, [x != 0.0 for x in v[sl["sic"]]])),
            "lambdas": {a: lam[i] for a, i in zip(self.power_agents, self._lam_index)},
            "t": int(out.t[0]),
        }

    @torch.inference_mode()
    def render_text(self) -> str:
        """A few lines describing the current slot (``render_mode="ansi"``)."""
        sim = self.sim
        lines = [f"slot {int(sim.t[0])}/{sim.T}"]
        out = self.last
        if out is not None:
            lines[0] += f"  reward {float(out.reward[0]):.3f}  sum rate {float(out.sum_rate[0]):.3f} bps/Hz"
        for m, (x, y) in enumerate(sim.uav_xy[0].tolist()):
            flag = ""
            if out is not None and bool(out.safety_violation[0, m]):
                flag = "  (move cancelled: safety)"
            lines.append(f"uav_{m} at ({x:.1f}, {y:.1f}) m{flag}")
        lam = sim.lam[0].tolist()
        lines.append("lambda " + "  ".join(f"BS{i} {lam[i]:.3f}" for i in sim.layout.clustered_bs))
        rates = sim.rates[0].tolist()
        lines.append(
            "rates  " + "  ".join(f"{u} {r:.3f}" for u, r in zip(self._user_names, rates)) + " bps/Hz"
        )
        if out is not None:
            bad = [u for u, z in zip(self._user_names, out.qos_violation[0].tolist()) if z]
            sic = [f for f, ok in zip(self._edge_names, out.sic_ok[0].tolist()) if not ok]
            lines.append(
                f"QoS violated: {', '.join(bad) or 'none'}   SIC fails at: {', '.join(sic) or 'none'}"
            )
        return "\n".join(lines) + "\n"

    @torch.inference_mode()
    def render_frame(self):
        """The current slot seen from above, ``[S, S, 3]`` uint8 RGB (``render_mode="rgb_array"``;
        :mod:`marl_aris.record.frame`)."""
        return self.frames.frame()

    def close(self) -> None:
        if self.live is not None:
            self.live.close()
        self.sim.close()
