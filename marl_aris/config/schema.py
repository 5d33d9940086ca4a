"""Typed configuration of a marl_aris run.

Each section is a dataclass with a docstring under every field. The defaults reproduce the paper's
single-agent setup (``../shared/paper.tex`` Sec. IV and Table I); every departure from the paper is
a switch below. Keys are addressed as ``section.field`` (``channel.tx_power_dbm``), both in YAML and
in ``--set`` overrides. Positions are ``[x, y]`` pairs in metres on the ground plane; heights come
from the ``*_height_m`` keys.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from marl_aris.config.train import TrainConfig

Position = list[float]
"""An ``[x, y]`` pair in metres."""


BUILDING_FIELDS = 5
"""values per entry of ``scenario.buildings``: (x, y, width, depth, height), metres"""


@dataclass
class ScenarioConfig:
    """Geometry: area, base stations, users, obstacles and UAVs (docs/design.md, "What is
    simulated"; the scale-out layouts in docs/scale.md)."""

    layout: Literal["paper", "explicit", "line", "hex"] = "paper"
    """how positions are made: ``paper`` (two BSs at (-35,-35) and (35,35), UAV start (0,35),
    users and obstacles drawn from ``layout_seed``), ``explicit`` (every position given below),
    ``line`` / ``hex`` (scale-out grids at ``isd_m``)"""
    num_cells: int = 2
    """I, the number of cells (one BS and one centre user per cell)"""
    num_uavs: int = 1
    """M, the number of UAV-mounted RIS (ARIS)"""
    ris_elements: int = 120
    """K, reflecting elements per ARIS (uniform linear array along x, half-wavelength spacing)"""
    num_obstacles: int = 2
    """O, obstacles drawn by the ``paper``, ``line`` and ``hex`` layouts (paper: O = 2)"""
    bs_positions: list[Position] | None = None
    """one ``[x, y]`` per BS; required by ``explicit``, replaces the generated ones otherwise"""
    center_users: list[Position] | None = None
    """one ``[x, y]`` per cell, in cell order; each must lie inside its own cell's disk"""
    edge_users: list[Position] | None = None
    """one ``[x, y]`` per CoMP cluster; each must lie outside every cell's disk"""
    obstacles: list[Position] | None = None
    """``[x, y]`` of each obstacle centre (its forbidden disk has radius ``forbidden_radius_m``)"""
    uav_start: list[Position] | None = None
    """one ``[x, y]`` start per UAV; must lie in the area and outside every forbidden disk"""
    clusters: list[list[int]] | None = None
    """CoMP clusters as lists of BS indices, one per edge user (``explicit`` default: BSs paired
    in index order, (0, 1), (2, 3), ...; paper: a single cluster {0, 1})"""
    layout_seed: int = 0
    """seed of the random draws of the layout (users, obstacles)"""
    resample_layout: bool = False
    """draw a new layout every episode from the environment's RNG (paper: keep one layout)"""
    slots: int = 250
    """T, time slots per episode; the episode is truncated after T slots"""
    step_m: float = 1.0
    """distance a UAV moves per slot in metres (paper: unit moves)"""
    area_m: float = 150.0
    """L, side of the square area A = [-L/2, L/2]^2 in metres (``line`` / ``hex`` grow it)"""
    cell_radius_m: float = 30.0
    """r, radius of each cell's disk in metres (not given in the paper: our assumption)"""
    bs_height_m: float = 25.0
    """H_B, BS antenna height in metres"""
    uav_height_m: float = 50.0
    """H_R, ARIS flight altitude in metres"""
    obstacle_height_m: float = 30.0
    """H_O, obstacle height in metres (not given in the paper; drawn only, the forbidden zone is a
    disk on the ground plane)"""
    forbidden_radius_m: float = 10.0
    """d_min, radius of each obstacle's forbidden disk in metres"""
    uav_separation_m: float = 5.0
    """minimum horizontal distance between two UAVs in metres (M > 1)"""
    isd_m: float = 70.0
    """inter-site distance of the ``line`` and ``hex`` layouts in metres"""
    user_mobility: Literal["none", "random_walk"] = "none"
    """how users move every slot (beyond the paper, whose users stand still): ``none``, or
    ``random_walk``, a fresh uniform heading each slot at ``user_speed_mps``, a step that would
    leave the user's region (centre user: its cell's disk; edge user: the area outside every
    disk) cancelled (:func:`marl_aris.physics.mobility.move_users`)"""
    user_speed_mps: float = 1.0
    """speed of a moving user in m/s (pedestrian: 1-2 m/s); used only with ``user_mobility``"""
    slot_duration_s: float = 1.0
    """duration of one slot in seconds (not in the paper: our assumption, so that a UAV's unit
    move of ``step_m`` = 1 m is 1 m/s); a user moves ``user_speed_mps * slot_duration_s`` m
    per slot"""
    city: Literal["none", "suburban", "urban", "dense_urban", "highrise_urban"] = "none"
    """buildings drawn over the area by the ITU-R P.1410 construction with that environment's
    (alpha, beta, gamma) (:mod:`marl_aris.scenario.city`), from ``layout_seed`` after every
    other position (redrawn per episode with ``resample_layout``); a building over a user or a
    BS is not built. ``none``: no buildings (the paper). Buildings at or above ``uav_height_m``
    forbid flight over their footprint plus ``forbidden_radius_m``; with
    ``channel.blockage`` they block radio paths"""
    buildings: list[list[float]] | None = None
    """``[x, y, width, depth, height]`` of every building in metres (footprint centre, extent
    along x and y, height); replaces the drawn city (each must stand clear of the users and BSs)"""


@dataclass
class ChannelConfig:
    """Radio channel (paper eqs. 1-3, Table I)."""

    tx_power_dbm: float = 20.0
    """P_t, transmit power of every BS in dBm (the paper's figures sweep it)"""
    bandwidth_hz: float = 10e6
    """BW, system bandwidth in Hz"""
    noise_psd_dbm_hz: float = -174.0
    """thermal noise density in dBm/Hz; sigma^2 = noise_psd_dbm_hz + 10 log10(BW) dBm"""
    rho0_db: float = -30.0
    """rho_0, path gain at the 1 m reference distance in dB"""
    kappa_db: float = 3.0
    """kappa, Rician factor of the BS -> ARIS and ARIS -> user links in dB"""
    alpha_direct: float = 3.0
    """path-loss exponent of BS i -> its own centre user"""
    alpha_interference: float = 3.5
    """path-loss exponent of BS i -> another cell's centre user (inter-cell interference)"""
    alpha_ris: float = 2.2
    """path-loss exponent of the BS -> ARIS and ARIS -> user links"""
    alpha_edge_direct: float = 3.5
    """path-loss exponent of BS -> edge user, used only when ``edge_direct_blocked`` is false
    (not in the paper: our assumption, the interference exponent)"""
    edge_direct_blocked: bool = True
    """BS -> edge user direct links are blocked, h = 0 (the paper's special case)"""
    phase_bits: int | None = None
    """b: quantise every RIS phase to 2^b uniform levels in [-pi, pi) (null: continuous phases)"""
    dtype: Literal["complex64", "complex128"] = "complex64"
    """precision of the simulated channels"""
    blockage: bool = False
    """test every BS -> ARIS and ARIS -> user path against the buildings each slot
    (:mod:`marl_aris.physics.blockage`): a blocked hop loses its line-of-sight component
    (Rician -> Rayleigh) and takes the NLoS excess loss ``nlos_excess_db``; an unblocked hop is
    eq. 2's. Direct BS -> user links keep their model (beyond the paper, which assumes every
    RIS hop in line of sight)"""
    nlos_excess_db: float | None = None
    """eta_NLoS, excess loss in dB of a blocked RIS hop; null: the ``scenario.city``
    environment's (Al-Hourani et al., IEEE WCL 2014: 21 / 20 / 23 / 34 dB suburban / urban /
    dense urban / high-rise, :data:`~marl_aris.physics.blockage.NLOS_EXCESS_DB`)"""
    csi_nmse_db: float | None = None
    """imperfect CSI (beyond the paper): normalised MSE e of the channel estimates the CSI-aware
    methods (closed form, exhaustive search, no RIS's lambda search, ``phase_mode:
    closed_form``) see, in dB, one value for the direct and the cascaded BS -> ARIS -> user
    links (``h_hat = sqrt(1 - e) h + sqrt(e) w``, :mod:`marl_aris.physics.csi`); rates are
    always computed on the true channel. null: perfect CSI (the paper)"""


@dataclass
class SystemConfig:
    """Multiple access, RIS switch, QoS and reward (paper eqs. 5-12)."""

    access: Literal["noma", "oma"] = "noma"
    """``noma``: CoMP-NOMA with SIC (the paper); ``oma``: each BS time-shares the slot equally"""
    ris: bool = True
    """false removes every reflected term (the no-RIS baseline)"""
    enforce_sic: bool = False
    """cap the edge user's SINR by the SIC SINR at every centre user of its cluster"""
    interference_via_ris: bool = False
    """inter-cell interference at centre users goes through the full effective channel H, not
    only the direct link (the paper uses the direct link)"""
    interference_radius_m: float | None = None
    """opt-in locality (beyond the paper): interference, direct and reflected, from a BS farther
    than this horizontal distance (metres) from a user is ignored at that user (its own BS and
    its cluster's BSs always count); null: the exact model, every BS interferes everywhere.
    ``docs/performance.md`` gives its error against the exact model"""
    rate_min_center_bps_hz: float = 0.5
    """R_c^min, QoS rate of a centre user in bps/Hz"""
    rate_min_edge_bps_hz: float = 0.2
    """R_f^min, QoS rate of an edge user in bps/Hz"""
    k_viol: float = 7.0
    """K_viol, reward penalty per UAV safety violation (eq. 12)"""
    initial_lam: float = 0.75
    """lambda reported in the observation before the first action (midpoint of (0.5, 1))"""
    cophase_targets: int = 1
    """J, the edge users each ARIS co-phases toward, nearest first, wherever phases are
    co-phased: the learner's ``agents.phase_param: los_residual`` (its residual 0), the ``los``
    baseline (line of sight, no CSI), the ``closed_form`` baseline and ``agents.phase_mode:
    closed_form`` (CSI). 1: toward the nearest edge user's cluster; J > 1: the superposition
    of the co-phasings toward the J nearest (:func:`~marl_aris.physics.ris.superpose_phases`),
    so that an ARIS between two clusters' edge users serves both (at hex-16/4, 4 ARIS and 8
    edge users)"""


MAX_CITY_GRID = 64
"""largest ``agents.state_city_grid`` (4,096 state values; a 150 m area in 2.3 m cells)"""


@dataclass
class AgentsConfig:
    """Who acts, and which variant of the problem they face (docs/design.md, "The task")."""

    mode: Literal["joint", "per_entity"] = "joint"
    """``joint``: one agent, the paper's state and action; ``per_entity``: agents ``power_<i>``
    and ``uav_<m>`` with local observations"""
    phase_mode: Literal["learned", "random", "closed_form", "los"] = "learned"
    """RIS phases from the agent, drawn uniformly each slot, CSI-aware co-phasing, or ``los``:
    line-of-sight co-phasing of the positions after the move (no CSI; what ``phase_param:
    los_residual`` gives with residual 0), so that a learner decides only the moves and the
    lambdas"""
    trajectory: Literal["learned", "hover"] = "learned"
    """``hover`` keeps every UAV at its start (the H-PPO baseline)"""
    phase_param: Literal["elementwise", "linear", "los_residual"] = "elementwise"
    """how a trained policy parametrises learned phases: ``elementwise``, one action per element
    (the paper's K phases per ARIS); ``linear``, two actions per ARIS, an offset and a
    per-element increment, ``theta_k = wrap(offset + k * increment)``: the linear phase front of
    a ULA's line-of-sight co-phasing, whatever K is; or ``los_residual``, K actions per ARIS
    added to the line-of-sight co-phasing of its position after the move,
    ``theta = wrap(theta_LOS + residual)`` (:meth:`BatchedSimulator.los_phases`, no CSI: a
    policy with residual 0 co-phases like the ``los`` baseline). Training-side only; the
    PettingZoo and Gymnasium envs always take K phases"""
    obs_users: int = 3
    """per-entity observations: nearest users seen by each agent"""
    obs_obstacles: int = 2
    """per-entity observations: nearest obstacles seen by each UAV agent"""
    obs_uavs: int = 2
    """per-entity observations: nearest UAVs seen by each agent (other UAVs for a UAV agent)"""
    obs_bs: int = 2
    """per-entity observations: nearest BSs seen by each UAV agent"""
    obs_buildings: int = 0
    """nearest buildings seen by each UAV (every UAV agent, and per UAV in the joint agent's
    observation and the critic's state), nearest footprint first: centre offset, footprint,
    height above the flight altitude and a present flag per building
    (:func:`~marl_aris.task.buildings.nearest_buildings`); slots beyond the city's buildings
    (all of them with ``scenario.city: none``) are zeros with present 0. 0: none (the
    observations without a city, value for value)"""
    state_city_grid: int = 0
    """G, the critic's state (and the joint agent's observation) holds the whole city as a
    G x G grid over the area of the tallest building height per cell
    (:func:`~marl_aris.task.buildings.city_grid`): G^2 values whatever the area and the number
    of buildings. 0: none; at most :data:`MAX_CITY_GRID`"""
    lam_param: Literal["sigmoid", "fold"] = "sigmoid"
    """how a trained policy's unbounded pre-action u becomes lambda in (0.5, 1): ``sigmoid``,
    ``0.5 + 0.5 sigmoid(u)``, or ``fold``, a triangle wave with slope 1/8 everywhere that reaches
    the bounds (to within 0.0005) at finite u, where the sigmoid's slope vanishes
    (:data:`marl_aris.spec.BOUNDED_MAPS`). Training-side only, as ``phase_param``"""
    actor_rates: bool = True
    """the actors' observations hold the last slot's rates (the paper's state); false reads them
    as 0 there (they are the last slot's fading, noise to a decision about the next slot), while
    the centralised critic's state keeps them. Training-side only, as ``phase_param``"""
    actor_lambdas: bool = True
    """the actors' observations hold the lambdas applied in the last slot (the paper's state);
    false reads them as 0.75 there: during training they are the policy's own exploration
    noise, and a deterministic policy that reads them feeds its lambda back into the next one.
    The centralised critic's state keeps them. Training-side only, as ``phase_param``"""
    agent_id_features: bool = False
    """append a one-hot agent index to per-entity observations (breaks size transfer if on)"""
    move_prior: Literal["none", "edge_users", "hover"] = "none"
    """prior logits added to the learned move logits of every UAV (the actor learns a residual
    on them, :class:`~marl_aris.spec.GroupSpec` ``prior_logits``): ``none``; ``edge_users``,
    ``move_prior_logit`` on the greedy legal unit move toward the UAV's assigned edge user
    (:meth:`~marl_aris.sim.BatchedSimulator.edge_targets`, from the positions only, no CSI), so
    that an untrained policy flies the ``los`` baseline's ``edge_users`` path; or ``hover``, that
    logit on hovering, so that it starts as ``los``'s default path and moves only where the
    moves' advantage says it pays. Training-side only, as ``phase_param``"""
    move_prior_logit: float = 2.0
    """``move_prior``: the logit (nats) added to the prior move, in [0, 100]; 2 gives it
    probability e^2 / (e^2 + 4) = 0.65 under a uniform learned part (the other four moves 0.09
    each)"""
    mask_illegal_moves: bool = False
    """the moves that would be cancelled (leaving the area, entering a forbidden disk, closer
    than the separation to another UAV's current position:
    :func:`~marl_aris.physics.mobility.legal_moves`) get prior logit
    :data:`~marl_aris.task.observations.MASK_LOGIT` (an action mask, with or without
    ``move_prior``: the actor adds it to its own move logits, :class:`~marl_aris.spec.GroupSpec`
    ``prior_logits``),
    so that a deterministic policy cannot keep pushing against the area's edge. Training-side
    only, as ``phase_param``"""
    lam_prior: Literal["none", "los"] = "none"
    """prior means of the lambdas: ``none``, or ``los``, each lambda's Gaussian mean is a learned
    residual on the pre-action of the constant that the ``los`` baseline searches for that
    agent's own BS (on its own noise stream ``baseline.los_search_seed``, never an evaluation
    episode; no CSI), so that per-BS optima survive a power policy shared by every BS (with
    ``train.lam_init: los`` the shared policy starts at their mean instead). Training-side only,
    as ``phase_param``"""
    power_credit: Literal["team", "served"] = "team"
    """what each power agent's lambda is credited with in training (``per_entity`` mode):
    ``team``, the team advantage of eq. 12's shared reward; ``served``, its own reward, the
    shares of eq. 12 of the two users its BS serves (its centre user and its cluster's edge user,
    :func:`~marl_aris.physics.reward.user_shares`), as a one-slot advantage against the mean of
    the other samples of the segment (:func:`~marl_aris.algo.advantages.own_advantages`): a
    lambda changes only its own users' rates in its own slot, so the other clusters' fading is
    noise in its team advantage. The environments' rewards stay eq. 12's. Training-side only,
    as ``phase_param``"""


@dataclass
class BaselineConfig:
    """Settings of the non-learning policies (docs/baselines.md)."""

    lam: float = 0.8
    """fixed lambda of ``hover_random_ps``, in (0.5, 1)"""
    lam_grid_step: float = 0.005
    """step of the fine lambda grid searched by ``closed_form`` and ``exhaustive``"""
    grid_m: float = 1.0
    """exhaustive search: spacing of the position grid in metres"""
    mc_samples: int = 32
    """exhaustive search: fading draws per grid cell for the expected reward (shared by all
    cells: common random numbers)"""
    los_search_episodes: int = 16
    """``los``: episodes simulated to choose its constant lambdas (:mod:`marl_aris.task.los`)"""
    los_search_cells_slots: int | None = 64_000
    """``los``: budget of the search in cell-slots (episodes x ``scenario.slots`` x
    ``scenario.num_cells``): with I cells and T slots it simulates
    ``min(los_search_episodes, max(1, los_search_cells_slots // (I T)))`` episodes
    (:func:`~marl_aris.task.los.search_episodes`), so that its cost stops growing with the
    number of cells times the cost of a slot (I M K); null: always ``los_search_episodes``. The
    default, 16 episodes of 250 slots at 16 cells, leaves every config up to hex-16/4 (the paper
    config, hex-8/3) at 16 episodes and gives hex-32/8 8, hex-64/16 4, hex-128/32 2; the
    constants' change against 16 episodes is measured in docs/performance.md"""
    los_search_seed: int = 1
    """``los``: seed of those episodes (a stream of its own: never an evaluation's episodes)"""
    los_path: Literal["hover", "edge_users"] = "hover"
    """``los``: ``hover`` at the start (the issue's reference), or ``edge_users``: each UAV flies
    greedy legal unit moves toward the edge user assigned to it (one-to-one, nearest first) and
    hovers above it (:meth:`~marl_aris.sim.BatchedSimulator.edge_targets`)"""


@dataclass
class Config:
    """A whole run: scenario, channel, system, agents, training and baselines."""

    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    """geometry and episode length"""
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    """radio channel"""
    system: SystemConfig = field(default_factory=SystemConfig)
    """access scheme, RIS switch, QoS and reward"""
    agents: AgentsConfig = field(default_factory=AgentsConfig)
    """agent mode and problem variants"""
    train: TrainConfig = field(default_factory=TrainConfig)
    """MO-PPO hyperparameters (paper Table I)"""
    baseline: BaselineConfig = field(default_factory=BaselineConfig)
    """non-learning policies"""
