"""One episode on the ``slot`` timeline: what the simulator computed, slot by slot.

:class:`TraceCollector` copies each slot's :class:`~marl_aris.sim.simulator.StepOutput` into
buffers on the simulator's device (a handful of tensor copies per slot, no host sync), and hands
back one :class:`EpisodeTrace` per environment when the episode is over. :func:`log_episode` then
sends a whole trace with ``send_columns`` (one call per entity, vectorised over the T slots),
several times cheaper than logging slot by slot (``benchmarks/record_overhead.py`` measures it).

Slot ``s = 0..T-1`` on the ``slot`` timeline is the (s+1)-th step of the episode: the ARIS
positions after that step's move, the phases and lambdas applied in it, and its rates and reward.

Entity paths (temporal, ``slot`` timeline; m = 0..M-1):

============================== ============ ===================================================
path                           archetype    content
============================== ============ ===================================================
``world/uav/<m>``              Points3D     ARIS m at (x, y, H_R); red in a slot with xi_m = 1
``world/uav/<m>/trail``        LineStrips3D its trajectory from the start to this slot
``world/uav/<m>/links``        LineStrips3D BS -> ARIS m -> user for every served pair, coloured
                                            by the user's rate (:func:`style.rate_colors`);
                                            not with ``system.ris: false``
``world/uav/<m>/blocked``      LineStrips3D the hops of ARIS m (BS -> ARIS, ARIS -> user) a
                                            building blocks in this slot, dark and thick over
                                            the links (``channel.blockage`` only; the
                                            simulator's ``blocked_br`` / ``blocked_ru``)
``world/users/<kind>``         Points3D     moving users only (``scenario.user_mobility``),
                                            kind ``center`` or ``edge`` (standing users are
                                            static geometry)
``world/users/<name>/trail``   LineStrips3D a moving user's path from its start to this slot
``phases/uav_<m>``             BarChart     the K phases theta_mk applied (rad, [-pi, pi));
                                            not with ``system.ris: false``
``metrics/rates``              Scalars      R_u per user (bps/Hz), one series per user
``metrics/sum_rate``           Scalars      R_sum (bps/Hz)
``metrics/reward``             Scalars      r_t, eq. 12
``metrics/lambda``             Scalars      lambda_i of every clustered BS (NOMA only)
``metrics/qos_violation``      Scalars      zeta_u in {0, 1} per user
``metrics/safety_violation``   Scalars      xi_m in {0, 1} per ARIS
``metrics/sic_ok``             Scalars      1 where SIC holds for edge user f (F > 0)
============================== ============ ===================================================

Series names are logged once, static (``SeriesLines``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import rerun as rr
import torch

from marl_aris.record import style
from marl_aris.record.scene import Scene
from marl_aris.sim.simulator import BatchedSimulator, StepOutput

SLOT_TIMELINE = "slot"
"""name of the per-slot timeline"""


@dataclass
class EpisodeTrace:
    """What one episode produced, numpy, T slots.

    Attributes:
        uav_xy: ``[T, M, 2]`` metres, ARIS positions after each slot's move.
        user_xy: ``[T, U, 2]`` metres, user positions of each slot.
        theta: ``[T, M, K]`` rad, phases applied (after quantisation).
        rates: ``[T, U]`` bps/Hz, R_u.
        sum_rate: ``[T]`` bps/Hz, R_sum.
        reward: ``[T]``, eq. 12.
        lam: ``[T, I]``, lambdas applied (0 for BSs outside every cluster).
        qos_violation: ``[T, U]`` bool, zeta_u.
        safety_violation: ``[T, M]`` bool, xi_m.
        sic_ok: ``[T, F]`` bool, SIC holds for edge user f.
        blocked_br: ``[T, I, M]`` bool, BS -> ARIS hops blocked by a building.
        blocked_ru: ``[T, M, U]`` bool, ARIS -> user hops blocked by a building.
    """

    uav_xy: np.ndarray
    user_xy: np.ndarray
    theta: np.ndarray
    rates: np.ndarray
    sum_rate: np.ndarray
    reward: np.ndarray
    lam: np.ndarray
    qos_violation: np.ndarray
    safety_violation: np.ndarray
    sic_ok: np.ndarray
    blocked_br: np.ndarray
    blocked_ru: np.ndarray

    @property
    def slots(self) -> int:
        """T."""
        return len(self.reward)


_FIELDS = tuple(EpisodeTrace.__dataclass_fields__)
"""the StepOutput fields a trace keeps, by name"""


class TraceCollector:
    """Collects the T slots of the N episodes a simulator runs side by side.

    Args:
        sim: the simulator; its environments must all start a new episode before the first
            :meth:`add` (as :func:`~marl_aris.evaluation.run_episodes` does).
    """

    def __init__(self, sim: BatchedSimulator):
        self.slots = sim.T
        self.filled = 0
        self._buffers: dict[str, torch.Tensor] | None = None

    def add(self, out: StepOutput) -> None:
        """Copy one slot of every environment (fields ``[N, ...]``) into the buffers."""
        if self.filled >= self.slots:
            raise RuntimeError(f"TraceCollector: more than T = {self.slots} slots in an episode")
        if self._buffers is None:
            self._buffers = {
                k: getattr(out, k).new_empty((self.slots, *getattr(out, k).shape)) for k in _FIELDS
            }
        for k, buf in self._buffers.items():
            buf[self.filled] = getattr(out, k)
        self.filled += 1

    @property
    def done(self) -> bool:
        """All T slots are in."""
        return self.filled == self.slots

    def traces(self) -> list[EpisodeTrace]:
        """One :class:`EpisodeTrace` per environment (one device -> host copy per field)."""
        if not self.done or self._buffers is None:
            raise RuntimeError(f"TraceCollector: {self.filled} of {self.slots} slots collected")
        host = {k: v.detach().cpu().numpy() for k, v in self._buffers.items()}  # [T, N, ...]
        N = host["reward"].shape[1]
        return [EpisodeTrace(**{k: v[:, j] for k, v in host.items()}) for j in range(N)]


# ---------------------------------------------------------------------------------------------
# pure helpers
# ---------------------------------------------------------------------------------------------


def trails(uav_xyz: np.ndarray, start_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The trail of one ARIS at every slot: the start, then every position up to the slot.

    Args:
        uav_xyz: ``[T, 3]`` positions (metres) of slots 0..T-1.
        start_xyz: ``[3]`` the start, or ``[k, 3]`` the trail before slot 0 (k >= 1 points).

    Returns:
        ``(points, lengths)``: ``[sum_s (s + k + 1), 3]`` the T trails one after another, and
        ``[T]`` their lengths ``s + k + 1`` (k = 1 for a start).
    """
    prefix = np.reshape(start_xyz, (-1, 3))
    path = np.concatenate([prefix, uav_xyz], axis=0)
    lengths = np.arange(len(prefix) + 1, len(path) + 1)
    index = np.concatenate([np.arange(n) for n in lengths])
    return path[index], lengths


def link_strips(scene: Scene, uav_xyz: np.ndarray, user_xyz: np.ndarray | None = None) -> np.ndarray:
    """BS -> ARIS -> user polylines of one ARIS at every slot.

    Args:
        scene: the geometry (its :meth:`Scene.links` pairs).
        uav_xyz: ``[T, 3]`` the ARIS positions (metres).
        user_xyz: ``[T, U, 3]`` the users' positions of every slot (moving users); default the
            scene's.

    Returns:
        ``[T, P, 3, 3]`` metres: for each slot and served pair, (BS, ARIS, user).
    """
    bs, user = scene.links()
    T, P = len(uav_xyz), len(bs)
    return np.stack(
        [
            np.broadcast_to(scene.bs_xyz[bs], (T, P, 3)),
            np.broadcast_to(uav_xyz[:, None, :], (T, P, 3)),
            np.broadcast_to(scene.user_xyz[user], (T, P, 3)) if user_xyz is None else user_xyz[:, user],
        ],
        axis=2,
    )


def blocked_strips(
    scene: Scene,
    uav_xyz: np.ndarray,
    blocked_br: np.ndarray,
    blocked_ru: np.ndarray,
    user_xyz: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The blocked hops of one ARIS at every slot, as two-point strips.

    Args:
        scene: the geometry.
        uav_xyz: ``[T, 3]`` the ARIS positions (metres).
        blocked_br: ``[T, I]`` bool, its BS -> ARIS hops blocked; blocked_ru: ``[T, U]`` bool,
            its ARIS -> user hops blocked.
        user_xyz: ``[T, U, 3]`` the users' positions of every slot (default the scene's).

    Returns:
        ``points [n, 2, 3]`` metres (slot after slot: BS hops, then user hops) and ``[T]`` the
        number of blocked hops per slot.
    """
    T = len(uav_xyz)
    users = np.broadcast_to(scene.user_xyz, (T, *scene.user_xyz.shape)) if user_xyz is None else user_xyz
    far = np.concatenate([np.broadcast_to(scene.bs_xyz, (T, *scene.bs_xyz.shape)), users], 1)
    hops = np.stack([far, np.broadcast_to(uav_xyz[:, None], far.shape)], 2)  # [T, I + U, 2, 3]
    mask = np.concatenate([blocked_br, blocked_ru], 1)
    return hops[mask], mask.sum(1)


def bar_chart_values(values: np.ndarray) -> rr.ComponentColumn:
    """A ``BarChart:values`` column of T rows, the s-th row the 1-D tensor ``values[s]``.

    ``BarChart.columns`` rejects a ``[T, K]`` array in rerun-sdk 0.41 (it wants one 1-D tensor)
    and converting row by row dominates the recording's cost, so the Arrow array of T ``TensorData``
    structs (shape ``[K]``, no names, an F32 buffer) is assembled in one go, with the exact type
    rerun's own converter produces.

    Args:
        values: ``[T, K]`` float32.
    """
    values = np.ascontiguousarray(values, dtype=np.float32)
    T, K = values.shape
    struct = _arrow_type(
        rr.components.TensorDataBatch, rr.components.TensorData(array=np.zeros(1, dtype=np.float32))
    )
    shape_f, names_f, buffer_f = (struct.field(n) for n in ("shape", "names", "buffer"))
    union = buffer_f.type
    rows = np.arange(T + 1, dtype=np.int32)
    shape = pa.ListArray.from_arrays(
        pa.array(rows), pa.array(np.full(T, K, dtype=np.uint64)), type=shape_f.type
    )
    children = [
        pa.ListArray.from_arrays(pa.array(rows * K), pa.array(values.ravel()), type=f.type)
        if f.name == "F32"
        else pa.array([], type=f.type)
        for f in union
    ]
    f32 = union.type_codes[[f.name for f in union].index("F32")]
    type_ids = pa.array(np.full(T, f32, dtype=np.int8)).buffers()[1]
    offsets = pa.array(rows[:-1]).buffers()[1]
    buffer = pa.Array.from_buffers(union, T, [None, type_ids, offsets], children=children)
    tensors = pa.StructArray.from_arrays(
        [shape, pa.nulls(T, names_f.type), buffer], fields=[shape_f, names_f, buffer_f]
    )
    return rr.ComponentColumn(rr.BarChart.descriptor_values(), _ArrowBatch(tensors))


def line_strips(points: np.ndarray, strip_lengths: np.ndarray, row_lengths: np.ndarray) -> rr.ComponentColumn:
    """A ``LineStrips3D:strips`` column built in one go (rerun converts strip by strip).

    Args:
        points: ``[n, 3]`` metres, the points of every strip, strip after strip.
        strip_lengths: ``[S]`` points per strip (sum n).
        row_lengths: ``[T]`` strips per row (sum S).
    """
    strip_type = _arrow_type(rr.components.LineStrip3DBatch, [np.zeros((2, 3))])
    offsets = np.concatenate([[0], np.cumsum(strip_lengths)]).astype(np.int32)
    xyz = pa.FixedSizeListArray.from_arrays(
        pa.array(np.ravel(points).astype(np.float32)), type=strip_type.value_type
    )
    strips = pa.ListArray.from_arrays(pa.array(offsets), xyz, type=strip_type)
    return rr.ComponentColumn(rr.LineStrips3D.descriptor_strips(), _ArrowBatch(strips), lengths=row_lengths)


_ARROW_TYPES: dict[type, pa.DataType] = {}


def _arrow_type(batch: type, example) -> pa.DataType:
    """The Arrow type rerun's own converter gives the component ``batch(example)`` (cached)."""
    if batch not in _ARROW_TYPES:
        _ARROW_TYPES[batch] = batch(example).as_arrow_array().type
    return _ARROW_TYPES[batch]


class _ArrowBatch:
    """A prebuilt Arrow array in rerun's ``ComponentBatchLike`` interface."""

    def __init__(self, array: pa.Array):
        self._array = array

    def as_arrow_array(self) -> pa.Array:
        return self._array


# ---------------------------------------------------------------------------------------------
# logging
# ---------------------------------------------------------------------------------------------


def log_series_styles(rec: rr.RecordingStream, scene: Scene) -> None:
    """Name every time series once, static (``SeriesLines``)."""
    users = scene.user_names
    uavs = [f"uav_{m}" for m in range(scene.num_uavs)]
    edge = users[scene.num_cells :]
    series = {
        "metrics/rates": users,
        "metrics/sum_rate": ["sum rate"],
        "metrics/reward": ["reward"],
        "metrics/lambda": [f"BS{i}" for i in scene.clustered_bs] if scene.noma else [],
        "metrics/qos_violation": users,
        "metrics/safety_violation": uavs,
        "metrics/sic_ok": edge,
    }
    for path, names in series.items():
        if names:
            rec.log(path, rr.SeriesLines(names=names), static=True)


def log_users(
    rec: rr.RecordingStream,
    scene: Scene,
    slot: list,
    users_xyz: np.ndarray,
    trail_before: list[np.ndarray] | None = None,
) -> None:
    """Moving users on the ``slot`` timeline: centre and edge users as points, each user's trail
    from its start (``scene.user_xyz``) to the slot.

    Args:
        users_xyz: ``[T, U, 3]`` metres, the users' positions of every slot.
        trail_before: per user ``[k, 3]`` metres, its trail before the first slot logged
            (default: its start).
    """
    T, U = users_xyz.shape[:2]
    I = scene.num_cells
    groups = [("center", slice(0, I), style.CENTER_USER_COLOR), ("edge", slice(I, U), style.EDGE_USER_COLOR)]
    for kind, rows, color in groups:
        names = scene.user_names[rows]
        n = len(names)
        if not n:
            continue
        rows_n = np.full(T, n)
        rec.send_columns(
            f"world/users/{kind}",
            slot,
            rr.Points3D.columns(
                positions=users_xyz[:, rows].reshape(T * n, 3),
                colors=np.tile(np.asarray(color, dtype=np.uint8), (T * n, 1)),
                radii=np.full(T * n, style.USER_RADIUS_M),
                labels=names * T,
            ).partition(rows_n),
        )
    for u, name in enumerate(scene.user_names):
        before = scene.user_xyz[u] if trail_before is None else trail_before[u]
        points, lengths = trails(users_xyz[:, u], before)
        rec.send_columns(
            f"world/users/{name}/trail",
            slot,
            [
                line_strips(points, lengths, np.ones(T, dtype=np.int64)),
                *rr.LineStrips3D.columns(
                    colors=np.tile(style.TRAIL_COLOR, (T, 1)).astype(np.uint8),
                    radii=np.full(T, style.TRAIL_RADIUS_M),
                ),
            ],
        )


def log_episode(
    rec: rr.RecordingStream,
    scene: Scene,
    trace: EpisodeTrace,
    first_slot: int = 0,
    trail_before: list[np.ndarray] | None = None,
    user_trail_before: list[np.ndarray] | None = None,
) -> None:
    """Log one episode on the ``slot`` timeline (static geometry is :func:`log_scene`'s job).

    Args:
        rec: the recording.
        scene: its geometry.
        trace: the slots to log (a whole episode, or the latest slots of a live one).
        first_slot: the ``slot`` of ``trace``'s first row (> 0 for a live view, which logs
            slot by slot).
        trail_before: per ARIS ``[k, 3]`` metres, its trail before ``first_slot`` (default: the
            start).
        user_trail_before: the same per user, with moving users (default: their starts).
    """
    T = trace.slots
    slot = [rr.TimeColumn(SLOT_TIMELINE, sequence=first_slot + np.arange(T))]
    _, user = scene.links()
    P = len(user)
    users_xyz = None
    if scene.users_move:
        users_xyz = np.concatenate([trace.user_xy, np.zeros((T, trace.user_xy.shape[1], 1))], -1)
        log_users(rec, scene, slot, users_xyz, user_trail_before)
    for m in range(scene.num_uavs):
        xyz = np.concatenate([trace.uav_xy[:, m], np.full((T, 1), scene.uav_height_m)], axis=1)
        color = np.where(
            trace.safety_violation[:, m, None], style.UAV_VIOLATION_COLOR, style.UAV_COLOR
        ).astype(np.uint8)
        rec.send_columns(
            f"world/uav/{m}",
            slot,
            rr.Points3D.columns(
                positions=xyz, colors=color, radii=np.full(T, style.UAV_RADIUS_M), labels=[f"ARIS {m}"] * T
            ),
        )
        start = np.append(scene.uav_start_xy[m], scene.uav_height_m)
        points, lengths = trails(xyz, start if trail_before is None else trail_before[m])
        rec.send_columns(
            f"world/uav/{m}/trail",
            slot,
            [
                line_strips(points, lengths, np.ones(T, dtype=np.int64)),
                *rr.LineStrips3D.columns(
                    colors=np.tile(style.TRAIL_COLOR, (T, 1)).astype(np.uint8),
                    radii=np.full(T, style.TRAIL_RADIUS_M),
                ),
            ],
        )
        if P and scene.ris:  # no reflected path without a RIS
            rows = np.full(T, P)
            rec.send_columns(
                f"world/uav/{m}/links",
                slot,
                [
                    line_strips(link_strips(scene, xyz, users_xyz), np.full(T * P, 3), rows),
                    *rr.LineStrips3D.columns(
                        colors=style.rate_colors(trace.rates[:, user]).reshape(T * P, 3),
                        radii=np.full(T * P, style.LINK_RADIUS_M),
                    ).partition(rows),
                ],
            )
        if scene.ris and scene.blockage:
            hops, rows = blocked_strips(
                scene, xyz, trace.blocked_br[:, :, m], trace.blocked_ru[:, m], users_xyz
            )
            n = len(hops)
            rec.send_columns(
                f"world/uav/{m}/blocked",
                slot,
                [
                    line_strips(hops.reshape(-1, 3), np.full(n, 2), rows),
                    *rr.LineStrips3D.columns(
                        colors=np.tile(np.asarray(style.BLOCKED_COLOR, np.uint8), (n, 1)),
                        radii=np.full(n, style.BLOCKED_RADIUS_M),
                    ).partition(rows),
                ],
            )
        if scene.ris:
            rec.send_columns(f"phases/uav_{m}", slot, [bar_chart_values(trace.theta[:, m])])

    scalars = {
        "metrics/rates": trace.rates,
        "metrics/sum_rate": trace.sum_rate[:, None],
        "metrics/reward": trace.reward[:, None],
        "metrics/lambda": trace.lam[:, scene.clustered_bs if scene.noma else []],
        "metrics/qos_violation": trace.qos_violation,
        "metrics/safety_violation": trace.safety_violation,
        "metrics/sic_ok": trace.sic_ok,
    }
    for path, values in scalars.items():
        if values.shape[1]:
            rec.send_columns(path, slot, rr.Scalars.columns(scalars=values.astype(np.float64)))
