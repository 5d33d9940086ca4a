"""The Gymnasium env of the paper's single agent (docs/design.md, "The task", ``agents.mode: joint``)."""

from __future__ import annotations

import gymnasium
import numpy as np
import torch

from marl_aris.config.loader import ConfigSource
from marl_aris.envs.single import (
    JOINT_AGENT,
    RENDER_FPS,
    RENDER_MODES,
    SingleEnv,
    check_render_mode,
    env_config,
)
from marl_aris.errors import ConfigError


class ArisCompNomaEnv(gymnasium.Env):
    """Aerial RIS in a CoMP-NOMA network: the paper's single-agent MDP (Sec. III-A).

    ## Description

    One agent (the CPU of the paper) flies M UAV-mounted RIS, sets their K phases and splits the
    power of every clustered BS between its centre and edge user, to maximise the sum rate under
    QoS and safety constraints. The same environment as the ``joint`` mode of
    :class:`~marl_aris.envs.parallel_env.ArisCompNomaParallelEnv`, without the agent dicts.

    ## Action Space

    ``Dict(move, phase, power)``; with M = 1 ``move = Discrete(5)`` (0 left, 1 right, 2 down,
    3 up, 4 hover; ``scenario.step_m`` metres) and ``phase = Box(-pi, pi, (K,))`` radians, with
    M > 1 ``MultiDiscrete([5] * M)`` and ``Box(-pi, pi, (M, K))``; ``power = Box(0.5, 1, (P,))``,
    lambda_i of each clustered BS (P = 2 in the paper). Finite phases are wrapped into
    [-pi, pi); NaN, a lambda outside [0.5, 1], a move outside 0..4, a boolean or numpy masked
    array in any part or an unknown key raise ``ValueError`` (the ParallelEnv's codec).
    ``trajectory: hover`` ignores the moves, ``phase_mode: random | closed_form | los`` and
    ``ris: false`` the phases, ``access: oma`` the lambdas. The phase values are those of
    ``agents.phase_param`` (absolute phases by default; see the ParallelEnv).

    ## Observation Space
    The paper's state, float32, 9 values for the paper's setup (in a city with
    ``agents.obs_buildings`` / ``agents.state_city_grid`` the UAV's nearest buildings and the
    city grid follow): the ``joint`` observation of
    :class:`~marl_aris.envs.parallel_env.ArisCompNomaParallelEnv`, value for value (with
    ``agents.actor_rates`` / ``actor_lambdas`` false, as in ``configs/default.yaml``, the last
    slot's rates read 0 / its lambdas 0.75 there, as the actors see them), whose docstring has
    the table of indices and bounds.

    ## Rewards

    Paper eq. 12: ``r = R_sum (1 - sum_u zeta_u / |U|) - K_viol sum_m xi_m``, zeta_u =
    1{R_u <= R_u^min}, xi_m = 1 for a cancelled (unsafe) move, K_viol = 7; r in [-K_viol M, R_sum].

    ## Starting State

    UAVs at ``scenario.uav_start`` ((0, 35) m in the paper), lambdas ``system.initial_lam``,
    rates 0; the layout is fixed by ``scenario.layout_seed`` unless ``resample_layout``.

    ## Episode End

    Truncation after T = ``scenario.slots`` (250) slots; never terminated.

    ## Arguments

    ``marl_aris.gym_env(config=None, overrides=None, render_mode=None, device="cpu",
    max_cycles=None, viewer=None)`` or ``gymnasium.make("marl_aris/ArisCompNoma-v0",
    config=..., overrides=...)`` after ``import marl_aris`` (``gymnasium.make`` adds a
    ``TimeLimit`` at ``spec.max_episode_steps`` = 250 slots, the paper's T: an episode lasts
    min(T, max_episode_steps) slots, so for a longer T pass ``max_episode_steps=T`` too).
    ``config`` is a YAML path, dict or Config with ``agents.mode: joint``; ``render_mode`` None,
    ``"ansi"``, ``"human"`` (live rerun view, ``viewer`` as the ParallelEnv's) or
    ``"rgb_array"`` (a top-down frame, ``metadata["render_fps"]`` slots per second in a video);
    ``max_cycles`` an alias of ``scenario.slots``. ``info`` after a step (and,
    with the values before the first slot, after ``reset``): ``rates``, ``sum_rate``,
    ``qos_violation``, ``safety_violation``, ``sic_ok``, ``lambdas``, ``t`` (see the
    ParallelEnv), and with priors in the config ``prior_logits`` / ``prior_means`` of the next
    decision.

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": RENDER_FPS}

    def __init__(
        self,
        config: ConfigSource = None,
        overrides: dict | list[str] | None = None,
        render_mode: str | None = None,
        device: torch.device | str = "cpu",
        max_cycles: int | None = None,
        viewer: str | None = None,
    ):
        check_render_mode(render_mode)
        cfg = env_config(config, overrides, max_cycles)
        if cfg.agents.mode != "joint":
            raise ConfigError(
                f"agents.mode: the Gymnasium env is the single (joint) agent; got "
                f"{cfg.agents.mode!r} (use marl_aris.parallel_env for per_entity)"
            )
        self.cfg = cfg
        self.render_mode = render_mode
        self._env = SingleEnv(
            cfg, device, seed=cfg.train.seed, render_mode=render_mode, viewer=viewer, name="ArisCompNoma-v0"
        )
        self.observation_space = self._env.observation_spaces[JOINT_AGENT]
        self.action_space = self._env.action_spaces[JOINT_AGENT]

    @property
    def sim(self):
        """The underlying :class:`~marl_aris.sim.BatchedSimulator` (one environment), to read:
        step and reset it through this env (its tensors are inference tensors)."""
        return self._env.sim

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; returns ``(observation, info)``, info with the keys of
        :meth:`step`'s (:meth:`~marl_aris.envs.single.SingleEnv.reset_info`). ``seed``: None or an integer in
        0..2**63-1 (numpy integers too, as the ParallelEnv); ``options``: None
        or a dict (the env takes no options: any keys are ignored with a UserWarning naming them)."""
        seed = self._env.check_seed(seed)
        self._env.check_options(options)
        super().reset(seed=seed)
        self._env.reset(seed)
        return self._observation(), {**self._env.reset_info(), **self._env.priors().get(JOINT_AGENT, {})}

    def _observation(self) -> np.ndarray:
        """The ``joint`` agent's observation (the task's actor view: with ``agents.actor_rates``
        / ``actor_lambdas`` false its rates / lambdas read as the ParallelEnv's do), not the
        critic's :meth:`~marl_aris.envs.single.SingleEnv.state`."""
        return self._env.observations()[JOINT_AGENT]

    def step(self, action):
        out = self._env.step({JOINT_AGENT: action})
        return (
            self._observation(),
            self._env.reward(out),
            False,
            self._env.truncated(out),
            {**self._env.info(out), **self._env.priors().get(JOINT_AGENT, {})},
        )

    def render(self):
        """``"ansi"``: a text summary of the slot; ``"rgb_array"``: the slot seen from above,
        ``[512, 512, 3]`` uint8 (:mod:`marl_aris.record.frame`); ``"human"``: None (every slot
        is streamed to the viewer by itself)."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without a render_mode; use gym_env(..., render_mode='rgb_array') or 'ansi'"
            )
            return None
        if self.render_mode == "rgb_array":
            return self._env.render_frame()
        return self._env.render_text() if self.render_mode == "ansi" else None

    def close(self) -> None:
        self._env.close()


def gym_env(
    config: ConfigSource = None,
    overrides: dict | list[str] | None = None,
    render_mode: str | None = None,
    device: torch.device | str = "cpu",
    max_cycles: int | None = None,
    viewer: str | None = None,
) -> ArisCompNomaEnv:
    """The Gymnasium env of ``config`` (joint mode; see :class:`ArisCompNomaEnv`).

    Args:
        config: a YAML path, a nested dict or a Config; None for the paper's defaults.
        overrides: ``{"dotted.key": value}`` (or ``["key=value", ...]``), as ``--set``.
        render_mode: None, ``"ansi"``, ``"human"`` or ``"rgb_array"``.
        device: torch device of the simulator.
        max_cycles: an alias of ``scenario.slots`` (T).
        viewer: where ``"human"`` streams (:class:`~marl_aris.record.live.LiveView`).
    """
    return ArisCompNomaEnv(
        config, overrides, render_mode=render_mode, device=device, max_cycles=max_cycles, viewer=viewer
    )
