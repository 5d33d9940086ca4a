"""Spaces of the PettingZoo and Gymnasium environments, and the checked mapping of their actions.

Observation spaces are honest Boxes: each bound is what the simulator can produce (positions lie
in the area A, lambdas in [0, 1]), and the rates of the last slot have no finite upper bound (a
deep fade-free slot can give any SINR), so their upper bound is ``inf``. Bounds that are not
integers are rounded up to the next float32 so that float32 observations computed at the very
edge of A stay inside.

Action spaces always hold every part of the paper's action; variants that do not use a part
(``trajectory: hover``, ``phase_mode`` random / closed_form / los, ``ris: false``, ``access: oma``)
ignore it, exactly as the training vector env does, but every part is still checked.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import torch
from gymnasium import spaces

from marl_aris.physics.mobility import NUM_MOVES
from marl_aris.physics.power import LAM_HIGH, LAM_LOW
from marl_aris.sim.action import Action
from marl_aris.sim.observations import LOCAL_SCALE_M, LocalSizes, joint_state_dim
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.task import Task
from marl_aris.task.buildings import CityView, building_limits, city_dims

INF = np.float32(np.inf)


def _up(x: float) -> np.float32:
    """``x`` rounded up to the next float32 (a bound that float32 rounding cannot cross)."""
    return np.nextafter(np.float32(x), INF)


def _box(low: list[float], high: list[float]) -> spaces.Box:
    return spaces.Box(np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32), dtype=np.float32)


# ---------------------------------------------------------------------------------------------
# observation spaces
# ---------------------------------------------------------------------------------------------


CORNER_ROUNDING = 1e-6
"""relative slack of the building bounds: a footprint's side and centre are read back from its
corners as the simulator stores them (float32: a relative rounding of 6e-8 each)"""


def _height_bounds(sim: BatchedSimulator, height_m: float) -> tuple[float, float]:
    """Bounds of a height seen as ``(h - H_R) / s`` for ``h`` in [0, ``height_m``] (and the 0
    of padding)."""
    s, H = LOCAL_SCALE_M, sim.cfg.scenario.uav_height_m
    top = INF if math.isinf(height_m) else max(_up((height_m - H) / s), np.float32(0.0))
    return -_up(H / s), top


def building_bounds(sim: BatchedSimulator) -> tuple[list[float], list[float]]:
    """``(low, high)`` of one building of :func:`~marl_aris.task.buildings.nearest_buildings`
    (:data:`~marl_aris.task.buildings.BUILDING_FEATURES` values): a footprint centre lies within
    ``reach`` of the origin per axis and a UAV within L/2, so ``dx, dy`` lie in
    [-(L/2 + reach)/s, (L/2 + reach)/s]; sides in [0, side/s]; heights ``(h - H_R)/s`` in
    [-H_R/s, (h_max - H_R)/s] (unbounded above for a drawn city;
    :func:`~marl_aris.task.buildings.building_limits`), each widened by
    :data:`CORNER_ROUNDING`; present 0 or 1. Padding (zeros) lies inside."""
    reach, side, height = building_limits(sim)
    s, L = LOCAL_SCALE_M, sim.layout.area_m
    tol = CORNER_ROUNDING * (L / 2.0 + reach + side)  # metres
    off, size = _up((L / 2.0 + reach + tol) / s), _up((side + tol) / s)
    h_lo, h_hi = _height_bounds(sim, height + tol)
    return [-off, -off, 0.0, 0.0, h_lo, 0.0], [off, off, size, size, h_hi, 1.0]


def joint_state_space(sim: BatchedSimulator) -> spaces.Box:
    """Box of :func:`~marl_aris.task.observations.joint_view` (the paper's state, with
    ``agents.obs_buildings`` every UAV's nearest buildings, with ``agents.state_city_grid`` the
    city grid); its index table with the bounds is the ``joint`` Observation Space of
    :class:`~marl_aris.envs.parallel_env.ArisCompNomaParallelEnv`."""
    M, O, I, U = sim.M, sim.O, sim.I, sim.U
    low = [-1.0] * (2 * M) + [0.0] * (M * O) + [0.0] * I + [0.0] * U
    high = [1.0] * (2 * M) + [_up(math.sqrt(2.0))] * (M * O) + [1.0] * I + [INF] * U
    if sim.mobile:  # user positions / (L/2)
        low += [-1.0] * (2 * U)
        high += [1.0] * (2 * U)
    a = sim.cfg.agents
    if a.obs_buildings:
        b_low, b_high = building_bounds(sim)
        low += b_low * (M * a.obs_buildings)
        high += b_high * (M * a.obs_buildings)
    G = a.state_city_grid
    if G:  # built volume per cell area / s: unbounded for drawn cities, else the layout's own
        top = INF if math.isinf(building_limits(sim)[2]) else _up(float(CityView(sim).grid()[0].max()))
        low += [0.0] * G**2
        high += [top] * G**2
    assert len(low) == joint_state_dim(M, O, I, U, sim.mobile) + city_dims(sim.cfg, M)[1]
    return _box(low, high)


def uav_observation_space(sim: BatchedSimulator, sizes: LocalSizes, id_features: int) -> spaces.Box:
    """Box of one row of :func:`~marl_aris.sim.observations.uav_observations`.

    Offsets between two points of A are at most L per axis, so ``dx, dy`` (divided by
    ``LOCAL_SCALE_M`` = s) lie in [-L/s, L/s]; a clearance ``(d - d_min) / s`` lies in
    [-d_min/s, sqrt(2) L/s] (moves never enter a forbidden disk, so it is >= 0 up to rounding).
    ``present`` and ``is_edge`` flags are 0 or 1. With ``agents.obs_buildings`` the nearest
    buildings follow (:func:`building_bounds`), then ``id_features`` one-hot entries.
    """
    s, L = LOCAL_SCALE_M, sim.layout.area_m
    off = _up(L / s)
    clear_lo = -_up(sim.cfg.scenario.forbidden_radius_m / s)
    low = [-1.0, -1.0, 0.0]  # x, y, t/T
    high = [1.0, 1.0, 1.0]
    low += [-off, -off, clear_lo, 0.0] * sizes.obstacles
    high += [off, off, _up(math.sqrt(2.0) * L / s), 1.0] * sizes.obstacles
    low += [-off, -off, 0.0, 0.0, 0.0] * sizes.users  # dx, dy, rate, is_edge, present
    high += [off, off, INF, 1.0, 1.0] * sizes.users
    low += [-off, -off, 0.0, 0.0] * sizes.bs  # dx, dy, lambda, present
    high += [off, off, 1.0, 1.0] * sizes.bs
    low += [-off, -off, 0.0] * sizes.uavs
    high += [off, off, 1.0] * sizes.uavs
    k = sim.cfg.agents.obs_buildings
    if k:
        b_low, b_high = building_bounds(sim)
        low += b_low * k
        high += b_high * k
    low += [0.0] * id_features
    high += [1.0] * id_features
    assert len(low) == sizes.uav_dim + city_dims(sim.cfg, sim.M)[0] + id_features
    return _box(low, high)


def power_observation_space(sim: BatchedSimulator, sizes: LocalSizes, id_features: int) -> spaces.Box:
    """Box of one row of :func:`~marl_aris.sim.observations.power_observations`.

    Own and partner lambda in [0, 1]; rates R_ci, R_f in [0, inf) bps/Hz; the offset to the own
    centre user lies in the cell disk ([-r/s, r/s]), the one to the edge user in [-L/s, L/s];
    t/T in [0, 1]; nearest UAVs ``dx, dy`` in [-L/s, L/s] and ``present``; then ``id_features``
    one-hot entries.
    """
    s, L = LOCAL_SCALE_M, sim.layout.area_m
    off = _up(L / s)
    cell = _up(sim.layout.cell_radius_m / s)
    low = [0.0, 0.0, 0.0, 0.0, -cell, -cell, -off, -off, 0.0]
    high = [1.0, 1.0, INF, INF, cell, cell, off, off, 1.0]
    low += [-off, -off, 0.0] * sizes.uavs
    high += [off, off, 1.0] * sizes.uavs
    low += [0.0] * id_features
    high += [1.0] * id_features
    assert len(low) == sizes.power_dim + id_features
    return _box(low, high)


# ---------------------------------------------------------------------------------------------
# action spaces
# ---------------------------------------------------------------------------------------------


def phase_box(shape: tuple[int, ...]) -> spaces.Box:
    """RIS phases in radians; any finite value is accepted and wrapped into [-pi, pi)."""
    return spaces.Box(-np.pi, np.pi, shape, dtype=np.float32)


def uav_action_space(P: int) -> spaces.Dict:
    """``Dict(move=Discrete(5), phase=Box(-pi, pi, (P,)))`` of one UAV agent, P the phase
    parameters of its ARIS (``agents.phase_param``: the K phases by default)."""
    return spaces.Dict({"move": spaces.Discrete(NUM_MOVES), "phase": phase_box((P,))})


def power_action_space() -> spaces.Box:
    """``Box(0.5, 1, (1,))``: lambda_i of one power agent."""
    return spaces.Box(LAM_LOW, LAM_HIGH, (1,), dtype=np.float32)


def joint_action_space(M: int, K: int, P: int) -> spaces.Dict:
    """The paper's action (Sec. III-A): move, phases and one lambda per clustered BS.

    With M = 1: ``move=Discrete(5)``, ``phase=Box(-pi, pi, (K,))`` (the paper's shapes); with
    M > 1: ``move=MultiDiscrete([5] * M)``, ``phase=Box(-pi, pi, (M, K))``, K here the phase
    parameters per ARIS of ``agents.phase_param`` (the K phases by default). ``power`` is
    ``Box(0.5, 1, (P,))``, P the number of clustered BSs, in BS index order.
    """
    if M == 1:
        move: spaces.Space = spaces.Discrete(NUM_MOVES)
        phase = phase_box((K,))
    else:
        move = spaces.MultiDiscrete([NUM_MOVES] * M)
        phase = phase_box((M, K))
    return spaces.Dict(
        {"move": move, "phase": phase, "power": spaces.Box(LAM_LOW, LAM_HIGH, (P,), dtype=np.float32)}
    )


# ---------------------------------------------------------------------------------------------
# actions -> simulator inputs
# ---------------------------------------------------------------------------------------------


_NOT_NUMBERS = (bool, np.bool_, np.ma.MaskedArray)
"""values no action part takes: a boolean is not a move, phase or lambda (``True`` would read as
1), and a masked array's mask would be dropped silently"""


class ActionMapper:
    """Checks agents' actions and turns them into one slot's simulator action, through the
    task's codec (:meth:`~marl_aris.task.Task.sim_action`, which the training vector env's
    :meth:`~marl_aris.task.Task.decode` ends in too).

    Every part of every action is checked, with a ``ValueError`` naming the agent: a NaN
    anywhere, a move outside 0..4 or not an integer, a lambda outside [0.5, 1], a wrong shape, a
    boolean (``move=True``, ``power=True``, boolean phases) or a numpy masked array in any part,
    a dict action with keys other than its space's. Phases may be any finite value and are
    wrapped into [-pi, pi).
    """

    def __init__(self, task: Task):
        self.task = task
        self.sim = sim = task.sim
        self.contract = task.contract
        self.clustered_bs = self.contract.clustered_bs  # BS index of each power agent
        self.phase_size = self.contract.phase_size  # P_phase per ARIS (agents.phase_param)
        self.np_dtype = np.float32 if sim.dtype == torch.float32 else np.float64

    # -- parts: each checks one part for a list of agents (stacked along the first axis) ----
    #    and names the first agent at fault

    @staticmethod
    def _mapping(agent: str, action, keys: tuple[str, ...]) -> Mapping:
        if not isinstance(action, Mapping):
            raise ValueError(
                f"agent {agent!r}: the action must be a dict with keys "
                f"{', '.join(keys)}, got {type(action).__name__}"
            )
        missing = [k for k in keys if k not in action]
        if missing:
            raise ValueError(f"agent {agent!r}: the action misses {', '.join(missing)}")
        if len(action) != len(keys):
            extra = [repr(k) for k in action if k not in keys]
            raise ValueError(
                f"agent {agent!r}: unknown action keys {', '.join(extra)} (the "
                f"action has keys {', '.join(keys)})"
            )
        return action

    @staticmethod
    def _stack(agents: list[str], values: list, key: str, shape: tuple[int, ...], dtype=None) -> np.ndarray:
        """``[A, *shape]`` array of the agents' ``values``, each exactly of its space's ``shape``
        (a plain number stands for a ``(1,)`` part, as gymnasium samples a Discrete move).

        Raises:
            ValueError: naming the first agent whose value is ragged, not real numbers, or of
                another shape (a transposed ``(K, M)`` phase array is not silently reordered).
        """
        full = (len(agents), *shape)
        if not agents:  # e.g. no power agents in a layout without clusters
            return np.empty(full, dtype=dtype)
        arr = None
        if not any(isinstance(v, _NOT_NUMBERS) for v in values):
            try:
                arr = np.asarray(values)
            except (ValueError, TypeError):  # ragged across agents
                pass
        if arr is not None and shape == (1,) and arr.shape == full[:1]:
            arr = arr.reshape(full)  # one plain number per agent (a Discrete sample, a float)
        if arr is None or arr.shape != full or arr.dtype.kind not in "iuf":
            arr = np.stack([ActionMapper._check_one(a, v, key, shape) for a, v in zip(agents, values)])
        return arr if dtype is None else arr.astype(dtype, copy=False)

    @staticmethod
    def _check_one(agent: str, value, key: str, shape: tuple[int, ...]) -> np.ndarray:
        """One agent's value of ``shape`` as an array of real numbers, or a ValueError naming it."""
        if isinstance(value, np.ma.MaskedArray):
            raise ValueError(
                f"agent {agent!r}: {key} is a numpy masked array; pass a plain array "
                "(np.ma.filled chooses what masked entries become)"
            )
        try:
            arr = np.asarray(value)
        except (ValueError, TypeError):
            arr = None
        if arr is not None and arr.dtype.kind == "b":
            raise ValueError(
                f"agent {agent!r}: {key} must be real numbers of shape {shape}, got booleans ({value!r})"
            )
        if arr is None or arr.dtype.kind not in "iuf":
            what = "complex numbers" if arr is not None and arr.dtype.kind == "c" else "ragged or not numbers"
            raise ValueError(
                f"agent {agent!r}: {key} must be real numbers of shape {shape}, got {what}"
            ) from None
        if arr.shape == () and shape == (1,):
            return arr.reshape(1)
        if arr.shape != shape:
            raise ValueError(f"agent {agent!r}: {key} needs shape {shape}, got {arr.shape}")
        return arr

    @staticmethod
    def _first_bad(agents: list[str], bad: np.ndarray) -> str:
        """The agent of the first True row of ``bad`` ``[A, ...]``."""
        return agents[int(np.argmax(bad.reshape(len(agents), -1).any(-1)))]

    def moves(self, agents: list[str], values: list, shape: tuple[int, ...]) -> np.ndarray:
        """``[A * prod(shape)]`` int64 move indices in 0..4 (``shape`` per agent: ``(1,)`` for a
        Discrete move, ``(M,)`` for a MultiDiscrete one)."""
        arr = self._stack(agents, values, "'move'", shape)
        if arr.dtype.kind in "iu":
            moves = arr.astype(np.int64).reshape(-1)
            if moves.min() >= 0 and moves.max() < NUM_MOVES:
                return moves
        for agent, v in zip(agents, values):  # name the agent at fault from its own value
            own = np.asarray(v)
            if own.dtype.kind == "f" and np.isnan(own).any():
                raise ValueError(f"agent {agent!r}: NaN in 'move'")
            if own.dtype.kind not in "iu" or own.min() < 0 or own.max() >= NUM_MOVES:
                raise ValueError(
                    f"agent {agent!r}: 'move' must be an integer in 0..4 (left, "
                    f"right, down, up, hover), got {own.tolist()}"
                )
        raise AssertionError("unreachable: some move was out of range")  # pragma: no cover

    def phases(self, agents: list[str], values: list, shape: tuple[int, ...]) -> np.ndarray:
        """``[A, *shape]`` phases wrapped into [-pi, pi) (computed in float64, stored in the
        simulator's float dtype)."""
        arr = self._stack(agents, values, "'phase'", shape, np.float64)
        if not math.isfinite(arr.sum()):  # a NaN or inf anywhere (or an overflowing sum)
            for bad, kind in ((np.isnan(arr), "NaN"), (np.isinf(arr), "an infinite value")):
                if bad.any():
                    raise ValueError(f"agent {self._first_bad(agents, bad)!r}: {kind} in 'phase'")
        wrapped = arr + math.pi
        np.remainder(wrapped, 2.0 * math.pi, out=wrapped)
        out = np.empty(arr.shape, dtype=self.np_dtype)
        np.subtract(wrapped, math.pi, out=out, casting="same_kind")
        return out

    def lambdas(self, agents: list[str], values: list, count: int, key: str) -> np.ndarray:
        """``[A * count]`` lambdas in [0.5, 1]."""
        arr = self._stack(agents, values, key, (count,), np.float64).reshape(-1)
        if arr.size == 0 or (arr.min() >= LAM_LOW and arr.max() <= LAM_HIGH):
            return arr
        per = arr.reshape(len(agents), count)
        if np.isnan(arr).any():
            raise ValueError(f"agent {self._first_bad(agents, np.isnan(per))!r}: NaN in {key}")
        agent = self._first_bad(agents, (per < LAM_LOW) | (per > LAM_HIGH))
        raise ValueError(
            f"agent {agent!r}: {key} must lie in [{LAM_LOW:g}, {LAM_HIGH:g}] (paper "
            "constraint 9g), "
            f"got {per[agents.index(agent)].tolist()}"
        )

    # -- whole actions -----------------------------------------------------------------------

    def joint(self, action) -> tuple:
        """The joint agent's Dict action -> ``(move [1, M], theta [1, M, K] | None, lam)``."""
        s = self.sim
        a = self._mapping("joint", action, ("move", "phase", "power"))
        agent = ["joint"]  # the shapes of joint_action_space
        move = self.moves(agent, [a["move"]], (s.M,))
        P = self.phase_size
        theta = self.phases(agent, [a["phase"]], (P,) if s.M == 1 else (s.M, P))
        lam = self.lambdas(agent, [a["power"]], len(self.clustered_bs), "'power'")
        return self._inputs(move, theta, lam)

    def per_entity(self, actions: Mapping, uav_agents: list[str], power_agents: list[str]) -> tuple:
        """``{uav_<m>: Dict, power_<i>: Box}`` -> the simulator's inputs."""
        uav = [self._mapping(agent, actions[agent], ("move", "phase")) for agent in uav_agents]
        move = self.moves(uav_agents, [a["move"] for a in uav], (1,))
        theta = self.phases(uav_agents, [a["phase"] for a in uav], (self.phase_size,))
        lam = self.lambdas(power_agents, [actions[agent] for agent in power_agents], 1, "the power split")
        return self._inputs(move, theta, lam)

    def _inputs(self, move: np.ndarray, phase: np.ndarray, lam_clustered: np.ndarray) -> Action:
        """The checked parts of one environment -> the simulator's :class:`Action` (the task's
        :meth:`~marl_aris.task.Task.sim_action`: phase parameters decoded by
        ``agents.phase_param`` as in every face, inactive parts dropped, lambdas scattered into
        BS order)."""
        s = self.sim
        lam = lam_clustered.astype(self.np_dtype, copy=False)
        return self.task.sim_action(
            self._tensor(move, (1, s.M)),
            self._tensor(phase, (1, s.M, self.phase_size)),
            self._tensor(lam, (1, lam.size)),
        )

    def _tensor(self, arr: np.ndarray, shape: tuple[int, ...]) -> torch.Tensor:
        t = torch.from_numpy(arr.reshape(shape))
        return t if self.sim.device.type == "cpu" else t.to(self.sim.device)
