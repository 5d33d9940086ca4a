"""The PettingZoo ParallelEnv of an aerial-RIS-assisted CoMP-NOMA network (docs/design.md, "The task")."""

from __future__ import annotations

from collections.abc import Mapping

import gymnasium
import numpy as np
import torch
from pettingzoo import ParallelEnv

from marl_aris.config.loader import ConfigSource
from marl_aris.envs.single import RENDER_FPS, RENDER_MODES, SingleEnv, check_render_mode, env_config

ENV_NAME = "aris_comp_noma_v0"
"""PettingZoo's versioned environment name"""


class ArisCompNomaParallelEnv(ParallelEnv):
    """Aerial RIS in a CoMP-NOMA network, as a PettingZoo ParallelEnv.

    ## Description

    I cells, each a BS serving its centre user and (when the BS is in a CoMP cluster) the
    cluster's edge user by two-user downlink NOMA; M UAVs each carry a K-element RIS (ARIS) that
    reflects every BS signal to every user (paper Sec. II, generalised to I cells and M ARIS).
    Every slot each UAV moves one step, every RIS sets its K phases and every clustered BS splits
    its power with lambda_i (the edge user's share); fading is redrawn i.i.d. every slot. The
    physics run in :class:`~marl_aris.sim.BatchedSimulator` (one environment).

    Two agent modes (``agents.mode``):

    * ``joint`` (the paper, Sec. III-A): one agent ``"joint"`` decides everything and observes the
      paper's state.
    * ``per_entity``: agents ``power_<i>`` (one per clustered BS i, in BS order) then ``uav_<m>``
      (one per UAV), each with a fixed-size local observation whose size does not depend on I,
      M, O or F, so one shared policy per agent type transfers across layouts.

    ## Action Space

    ``joint``: ``Dict(move, phase, power)``; with M = 1 ``move = Discrete(5)`` and
    ``phase = Box(-pi, pi, (K,))``, with M > 1 ``move = MultiDiscrete([5] * M)`` and
    ``phase = Box(-pi, pi, (M, K))``; ``power = Box(0.5, 1, (P,))``, one lambda per clustered BS
    in BS order (P = I for the paper). The phase values are those of ``agents.phase_param``, as
    in every face of the package: the K absolute phases per ARIS by default (``elementwise``,
    the paper's), K residuals on the line-of-sight co-phasing with ``los_residual``, and
    ``(offset, increment)`` (shape 2 instead of K) with ``linear``.

    ``power_<i>``: ``Box(0.5, 1, (1,))`` -> lambda_i.
    ``uav_<m>``: ``Dict(move=Discrete(5), phase=Box(-pi, pi, (K,)))``.

    Moves: 0 left (-1, 0), 1 right (1, 0), 2 down (0, -1), 3 up (0, 1), 4 hover, times
    ``scenario.step_m`` metres. Phases in radians; any finite value is wrapped into [-pi, pi)
    (quantised to 2^b levels with ``channel.phase_bits``). A lambda outside [0.5, 1], a move
    outside 0..4, a NaN anywhere, a wrong shape, a boolean (``move=True``) or numpy masked
    array in any part, or an unknown key in a dict action raises ``ValueError`` naming the agent.
    Variants ignore parts of the (always complete, always checked) action: ``trajectory: hover``
    the moves, ``phase_mode: random | closed_form | los`` and ``ris: false`` the phases,
    ``access: oma`` the lambdas.

    ## Observation Space

    ``joint`` (the paper's state, eq. 11; 9 values for I = 2, M = 1, O = 2, one edge user),
    float32:

    ====================  ======  ==============================================  =====  ======
    index                 count   observation                                     min    max
    ====================  ======  ==============================================  =====  ======
    0 .. 2M-1             2M      UAV position x_m/(L/2), y_m/(L/2)               -1     1
    next                  M*O     horizontal UAV-obstacle distance / L            0      sqrt 2
    next                  I       lambda_i applied (0 for an unclustered BS)      0      1
    next                  U       R_u of the last slot (c0.., f0..), bps/Hz       0      inf
    ====================  ======  ==============================================  =====  ======

    Before the first slot the rates are 0 and the lambdas ``system.initial_lam``. With moving
    users (``scenario.user_mobility``) 2U values follow: every user's x_u/(L/2), y_u/(L/2) in
    [-1, 1]; the local views below always hold the users' current offsets. Then, with
    ``agents.obs_buildings`` = n_k > 0, every UAV's n_k nearest buildings (6 values each, as in
    the ``uav_<m>`` table below; UAV by UAV), and with ``agents.state_city_grid`` = G > 0 the
    city as G x G cells over the area, row-major from the south-west corner, each the built
    volume over the cell per unit of its area divided by s = 75 m (its mean building height;
    0 over open ground, [0, inf)): :mod:`marl_aris.task.buildings`.

    ``uav_<m>`` (``3 + 4 n_o + 5 n_u + 4 n_b + 3 n_v + 6 n_k`` values with ``n_o, n_u, n_b,
    n_v, n_k`` = ``agents.obs_obstacles, obs_users, obs_bs, obs_uavs, obs_buildings``; 40 by
    default, 88 in ``configs/urban*.yaml``), offsets divided by s = 75 m:

    ====================  ==============================================  =========  =========
    block                 observation                                     min        max
    ====================  ==============================================  =========  =========
    3                     own x/(L/2), y/(L/2), slot fraction t/T         -1 / 0     1
    4 per obstacle        dx, dy, clearance (d - d_min)/s, present        -L/s       L/s
    5 per user            dx, dy, last rate (bps/Hz), is-edge, present    -L/s / 0   L/s / inf
    4 per BS              dx, dy, last lambda, present                    -L/s / 0   L/s / 1
    3 per other UAV       dx, dy, present                                 -L/s       L/s
    6 per building        centre dx, dy, width, depth, (h - H_R)/s,       -R'/s      R'/s
                          present (nearest footprint first)
    ====================  ==============================================  =========  =========

    (R' = L/2 + the farthest a footprint centre can lie from the origin; sides in [0, the
    largest side / s], heights in [-H_R/s, inf) for a drawn city.)

    ``power_<i>`` (``9 + 3 n_v`` values; 15 by default): own lambda, the mean lambda of the rest
    of its cluster, last R_ci and R_f (bps/Hz, [0, inf)), offsets BS -> own centre user
    ([-r/s, r/s]) and BS -> edge user ([-L/s, L/s]), t/T, then the nearest UAVs (dx, dy,
    present). Neighbours are sorted nearest first; missing ones are zeros with present = 0.
    With ``agents.agent_id_features`` a one-hot agent index is appended (the size then depends
    on M or P). Exact bounds: :mod:`marl_aris.envs.spaces`.

    ``state()`` returns the joint observation (the global state of a centralised critic) in both
    modes, with ``state_space`` its Box.

    ## Rewards

    Every agent gets the team reward of paper eq. 12 (with ``agents.power_credit: served`` each
    ``power_<i>`` gets its own BS's part of it instead, the eq.-12 shares of the two users BS i
    serves, as the trainer credits it; :meth:`~marl_aris.task.Task.agent_rewards`),
    ``r = R_sum (1 - sum_u zeta_u / |U|) - K_viol sum_m xi_m``, with zeta_u = 1{R_u <= R_u^min}
    (R_c^min = 0.5, R_f^min = 0.2 bps/Hz) and xi_m = 1 when UAV m's move was cancelled
    (K_viol = 7). It lies in [-K_viol M, R_sum].

    ## Starting State

    Every UAV at ``scenario.uav_start`` (paper: (0, 35) m), lambdas at ``system.initial_lam``,
    rates 0. The layout is drawn once from ``scenario.layout_seed`` and kept
    (``resample_layout: true`` draws a new one per episode from the env's seeded RNG).

    ## Episode End

    No termination. The episode is truncated after T = ``scenario.slots`` slots (250): every
    agent then gets ``truncated = True`` (treat it as a time limit: bootstrap the value) and
    ``agents`` becomes empty; call ``reset()`` for a new episode.

    ## Arguments

    ``marl_aris.parallel_env(config=None, overrides=None, render_mode=None, device="cpu",
    max_cycles=None, viewer=None)``: ``config`` a YAML path, a dict or a
    :class:`~marl_aris.config.Config` (None: the paper's defaults); ``overrides``
    ``{"dotted.key": value}`` as ``--set``; ``render_mode`` None, ``"ansi"`` (``render()``
    returns a text summary of the slot), ``"human"`` (every slot streamed live to a rerun
    viewer: spawned on 127.0.0.1, or ``viewer`` a ``rerun+http://`` URL of a running one or a
    ``.rrd`` path; with no display a file, :class:`~marl_aris.record.live.LiveView`) or
    ``"rgb_array"`` (``render()`` returns the slot seen from above, ``[512, 512, 3]`` uint8,
    :mod:`marl_aris.record.frame`; ``metadata["render_fps"]`` for videos); ``device`` the torch
    device; ``max_cycles`` PettingZoo's alias of ``scenario.slots`` (giving both with different values is a
    ``ConfigError``). ``reset()`` infos have the keys of ``step()`` infos. Threads: the env sets
    none, except from ``MARL_ARIS_THREADS`` (:func:`~marl_aris.device.apply_thread_env`); on a
    busy CPU call ``torch.set_num_threads(1)`` or set ``MARL_ARIS_THREADS=1``.
    ``reset(seed=s)`` reseeds every random draw (fading, random phases, layout resampling);
    without a seed the stream continues (it starts from ``train.seed``). ``infos[agent]`` after a
    step: ``rates`` {user: bps/Hz}, ``sum_rate``, ``qos_violation`` {user: bool},
    ``safety_violation`` {uav: bool}, ``sic_ok`` {edge user: bool}, ``lambdas`` {power agent:
    lambda}, ``t``; and, for the agents whose group has priors (``agents.mask_illegal_moves``,
    ``agents.lam_prior``), the priors of the next decision:
    ``prior_logits`` float32 ``[H, 5]`` (added to a policy's move logits) and ``prior_means``
    float32 ``[C]`` (added to its Gaussian means), as :meth:`~marl_aris.task.Task.prior_logits`
    and :meth:`~marl_aris.task.Task.prior_means` give them to the trainer.

    ## Version History

    * v0: initial version.
    """

    metadata = {
        "name": ENV_NAME,
        "render_modes": RENDER_MODES,
        "render_fps": RENDER_FPS,
        "is_parallelizable": True,
    }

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
        self.cfg = cfg = env_config(config, overrides, max_cycles)
        self.max_cycles = cfg.scenario.slots
        """T, slots per episode (PettingZoo's name for ``scenario.slots``)"""
        self.render_mode = render_mode
        self._env = SingleEnv(
            cfg, device, seed=cfg.train.seed, render_mode=render_mode, viewer=viewer, name=ENV_NAME
        )
        self.possible_agents = list(self._env.agents)
        self.agents: list[str] = []
        self.state_space = self._env.state_space

    @property
    def sim(self):
        """The underlying :class:`~marl_aris.sim.BatchedSimulator` (one environment), to read:
        step and reset it through this env (its tensors are inference tensors)."""
        return self._env.sim

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """The observation Box of ``agent`` (the same object on every call)."""
        return self._env.observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Space:
        """The action space of ``agent`` (the same object on every call)."""
        return self._env.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode; returns ``(observations, infos)``, the infos with the keys of
        :meth:`step`'s (values before the first slot: :meth:`~marl_aris.envs.single.SingleEnv.reset_info`).

        ``seed``: None or an integer in 0..2**63-1 (numpy integers too); ``options``: None or
        a dict (the env takes no options: any keys are ignored with a UserWarning naming them)."""
        self._env.reset(seed, options)
        self.agents = list(self.possible_agents)
        info = self._env.reset_info()
        priors = self._env.priors()
        return self._env.observations(), {a: {**info, **priors.get(a, {})} for a in self.agents}

    def step(self, actions: Mapping):
        """One slot for every agent: ``(obs, rewards, terminations, truncations, infos)``."""
        out = self._env.step(actions)
        truncated = self._env.truncated(out)
        info = self._env.info(out)
        agents = self.agents
        obs = self._env.observations()
        rewards = self._env.rewards(out)
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, truncated)
        priors = self._env.priors()
        infos = {a: {**info, **priors.get(a, {})} for a in agents}
        if truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The global state (the paper's state, eq. 11), float32 ``[2M + M*O + I + U]``."""
        return self._env.state()

    def render(self):
        """``render_mode="ansi"``: a text summary of the current slot; ``"rgb_array"``: the slot
        seen from above, ``[512, 512, 3]`` uint8 (:mod:`marl_aris.record.frame`); None with
        ``"human"`` (it streams every slot to the viewer by itself, in :meth:`reset` and
        :meth:`step`)."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without a render_mode; "
                "use parallel_env(..., render_mode='rgb_array') or 'ansi'"
            )
            return None
        if self.render_mode == "rgb_array":
            return self._env.render_frame()
        return self._env.render_text() if self.render_mode == "ansi" else None

    def close(self) -> None:
        self._env.close()


def parallel_env(
    config: ConfigSource = None,
    overrides: dict | list[str] | None = None,
    render_mode: str | None = None,
    device: torch.device | str = "cpu",
    max_cycles: int | None = None,
    viewer: str | None = None,
) -> ArisCompNomaParallelEnv:
    """The PettingZoo ParallelEnv of ``config`` (see :class:`ArisCompNomaParallelEnv`).

    Args:
        config: a YAML path, a nested dict or a :class:`~marl_aris.config.Config`; None for the
            paper's defaults (``configs/paper.yaml``).
        overrides: ``{"dotted.key": value}`` (or ``["key=value", ...]``), as ``--set``.
        render_mode: None, ``"ansi"``, ``"human"`` or ``"rgb_array"``.
        device: torch device of the simulator.
        max_cycles: PettingZoo's alias of ``scenario.slots`` (T).
        viewer: where ``"human"`` streams (:class:`~marl_aris.record.live.LiveView`).
    """
    return ArisCompNomaParallelEnv(
        config, overrides, render_mode=render_mode, device=device, max_cycles=max_cycles, viewer=viewer
    )


def env(
    config: ConfigSource = None,
    overrides: dict | list[str] | None = None,
    render_mode: str | None = None,
    device: torch.device | str = "cpu",
    max_cycles: int | None = None,
    viewer: str | None = None,
):
    """The same environment as PettingZoo's AEC env (agents act in turn, in
    ``possible_agents`` order; the slot is simulated once the last agent has acted), built with
    PettingZoo's ``parallel_to_aec`` over :func:`parallel_env` (same arguments)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(
        parallel_env(
            config, overrides, render_mode=render_mode, device=device, max_cycles=max_cycles, viewer=viewer
        )
    )
