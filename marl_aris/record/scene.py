"""The static 3-D scene of an episode: area, BSs, cells, users, obstacles and forbidden disks.

Geometry is read from the simulator (its per-environment position tensors and its layout's
heights and radii), turned into plain numpy arrays by pure helpers, and logged once, static, by
:func:`log_scene`. The scene frame is metres, z up, with the ground plane at z = 0.

Entity paths (all static):

============================= =============== ==================================================
path                          archetype       content
============================= =============== ==================================================
``world``                     ViewCoordinates right-handed, z up
``world/area``                LineStrips3D    outline of A = [-L/2, L/2]^2 on the ground
``world/bs``                  Points3D        BS i at (x_i, y_i, H_B), label ``BS<i>``
``world/bs/masts``            LineStrips3D    a mast from the ground to each BS
``world/cells``               LineStrips3D    cell disk of radius r around each BS, on the ground
``world/users/center``        Points3D        centre users ``c<i>`` on the ground
``world/users/edge``          Points3D        edge users ``f<f>`` on the ground (F > 0)
``world/obstacles``           Cylinders3D     obstacle bodies of height H_O (O > 0)
``world/obstacles/forbidden`` LineStrips3D    forbidden disk of radius d_min at the flight
                                              altitude H_R, where it constrains the UAVs
``world/buildings``           Boxes3D         the city's buildings (B > 0), darker where they
                                              reach the flight altitude (no-fly)
============================= =============== ==================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from marl_aris.record import style
from marl_aris.sim.simulator import BatchedSimulator

if TYPE_CHECKING:  # rerun loads with log_scene, so the top-down frames (record.frame) do without it
    import rerun as rr


@dataclass(frozen=True)
class Scene:
    """The geometry of one environment, numpy, metres.

    Attributes:
        area_m: L, side of the square area A.
        bs_xyz: ``[I, 3]`` BS antenna positions (z = H_B).
        cell_radius_m: r, radius of each cell's disk.
        user_xyz: ``[U, 3]`` users, centre users ``c0..`` then edge users ``f0..`` (z = 0).
        user_names: the U user names.
        num_cells: I (the first I users are the centre users).
        clusters: F tuples of BS indices; cluster f serves edge user ``f<f>`` (user I + f).
        obstacles_xy: ``[O, 2]`` obstacle centres.
        obstacle_height_m: H_O.
        forbidden_radius_m: d_min.
        uav_height_m: H_R, the flight altitude of every ARIS.
        uav_start_xy: ``[M, 2]`` UAV starts.
        ris: the ARIS reflect (``system.ris``); without, no links or phases are drawn.
        noma: the BSs split their power (``system.access: noma``); with OMA no lambda is logged.
        users_move: users move (``scenario.user_mobility``): they are logged per slot with
            trails (:func:`~marl_aris.record.episode.log_episode`), ``user_xyz`` is their start.
        buildings: ``[B, 5]`` (x, y, width, depth, height) of every building, metres.
        blockage: buildings block the RIS hops (``channel.blockage``): blocked hops are drawn
            per slot (:func:`~marl_aris.record.episode.log_episode`).
    """

    area_m: float
    bs_xyz: np.ndarray
    cell_radius_m: float
    user_xyz: np.ndarray
    user_names: list[str]
    num_cells: int
    clusters: tuple[tuple[int, ...], ...]
    obstacles_xy: np.ndarray
    obstacle_height_m: float
    forbidden_radius_m: float
    uav_height_m: float
    uav_start_xy: np.ndarray
    ris: bool = True
    noma: bool = True
    users_move: bool = False
    buildings: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))
    blockage: bool = False

    @property
    def num_uavs(self) -> int:
        """M."""
        return len(self.uav_start_xy)

    @property
    def clustered_bs(self) -> list[int]:
        """The BSs in a cluster (the ones with a lambda), ascending."""
        return sorted({i for c in self.clusters for i in c})

    def links(self) -> tuple[np.ndarray, np.ndarray]:
        """The BS -> user pairs that carry a signal: BS i to its centre user ``c<i>`` and, if BS i
        is in cluster f, to edge user ``f<f>`` (non-coherent JT).

        Returns:
            ``(bs, user)``, two ``[P]`` int arrays of BS and user indices, BS by BS.
        """
        pairs = [(i, i) for i in range(self.num_cells)]
        for f, members in enumerate(self.clusters):
            pairs += [(i, self.num_cells + f) for i in members]
        pairs.sort()
        bs, user = np.array(pairs, dtype=np.int64).reshape(-1, 2).T
        return bs, user


def scenes_from_sim(sim: BatchedSimulator) -> list[Scene]:
    """The :class:`Scene` of every environment of ``sim`` as it is now (call after reset, so a
    resampled layout is the episode's)."""
    lay = sim.layout
    bs = sim.bs_xy.detach().cpu().double().numpy()
    users = sim.user_xy.detach().cpu().double().numpy()
    obstacles = sim.obstacles_xy.detach().cpu().double().numpy()
    starts = sim.uav_start_xy.detach().cpu().double().numpy()
    boxes = sim.boxes.detach().cpu().double().numpy()
    return [
        Scene(
            area_m=lay.area_m,
            bs_xyz=_lift(bs[j], lay.bs_height_m),
            cell_radius_m=lay.cell_radius_m,
            user_xyz=_lift(users[j], 0.0),
            user_names=list(lay.user_names),
            num_cells=lay.num_cells,
            clusters=lay.clusters,
            obstacles_xy=obstacles[j],
            obstacle_height_m=lay.obstacle_height_m,
            forbidden_radius_m=lay.forbidden_radius_m,
            uav_height_m=lay.uav_height_m,
            uav_start_xy=starts[j],
            ris=sim.use_ris,
            noma=sim.cfg.system.access == "noma",
            users_move=sim.mobile,
            buildings=buildings_of(boxes[j]),
            blockage=sim.blockage,
        )
        for j in range(sim.num_envs)
    ]


# ---------------------------------------------------------------------------------------------
# pure helpers
# ---------------------------------------------------------------------------------------------


def buildings_of(boxes: np.ndarray) -> np.ndarray:
    """``[B', 5]`` (x, y, width, depth, height) of the real buildings among the simulator's
    boxes ``[B, 6]`` (x0, y0, 0, x1, y1, height; padding has no volume)."""
    real = boxes[(boxes[:, 3] > boxes[:, 0]) & (boxes[:, 5] > 0)]
    size = real[:, 3:5] - real[:, 0:2]
    return np.concatenate([real[:, 0:2] + size / 2, size, real[:, 5:6]], axis=1)


def _lift(xy: np.ndarray, z: float) -> np.ndarray:
    """``[n, 2]`` ground positions -> ``[n, 3]`` at height ``z`` metres."""
    return np.concatenate([xy, np.full((len(xy), 1), z)], axis=1)


def circles(centers_xy: np.ndarray, radius_m: float, z: float) -> np.ndarray:
    """Closed polylines of circles of ``radius_m`` around ``centers_xy`` ``[n, 2]`` at height z.

    Returns:
        ``[n, CIRCLE_SEGMENTS + 1, 3]`` metres (first point repeated at the end).
    """
    a = np.linspace(0.0, 2.0 * np.pi, style.CIRCLE_SEGMENTS + 1)
    ring = radius_m * np.stack([np.cos(a), np.sin(a)], axis=-1)  # [S+1, 2]
    xy = centers_xy[:, None, :] + ring[None]
    return np.concatenate([xy, np.full(xy.shape[:2] + (1,), z)], axis=-1)


def area_outline(area_m: float) -> np.ndarray:
    """``[5, 3]`` closed outline of A = [-L/2, L/2]^2 on the ground."""
    h = area_m / 2.0
    return np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0], [-h, -h, 0.0]])


def masts(bs_xyz: np.ndarray) -> np.ndarray:
    """``[I, 2, 3]`` vertical segments from the ground to each BS."""
    ground = bs_xyz.copy()
    ground[:, 2] = 0.0
    return np.stack([ground, bs_xyz], axis=1)


# ---------------------------------------------------------------------------------------------
# logging
# ---------------------------------------------------------------------------------------------


def log_scene(rec: rr.RecordingStream, scene: Scene) -> None:
    """Log the static geometry of ``scene`` (once per recording, ``static=True``)."""
    import rerun as rr

    I = scene.num_cells
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        "world/area",
        rr.LineStrips3D([area_outline(scene.area_m)], colors=style.AREA_COLOR, radii=style.OUTLINE_RADIUS_M),
        static=True,
    )
    rec.log(
        "world/bs",
        rr.Points3D(
            scene.bs_xyz, labels=[f"BS{i}" for i in range(I)], colors=style.BS_COLOR, radii=style.BS_RADIUS_M
        ),
        static=True,
    )
    rec.log(
        "world/bs/masts",
        rr.LineStrips3D(masts(scene.bs_xyz), colors=style.BS_COLOR, radii=style.OUTLINE_RADIUS_M),
        static=True,
    )
    rec.log(
        "world/cells",
        rr.LineStrips3D(
            circles(scene.bs_xyz[:, :2], scene.cell_radius_m, 0.0),
            labels=[f"cell {i}" for i in range(I)],
            colors=style.CELL_COLOR,
            radii=style.OUTLINE_RADIUS_M,
        ),
        static=True,
    )
    if not scene.users_move:  # moving users are logged per slot by log_episode
        rec.log(
            "world/users/center",
            rr.Points3D(
                scene.user_xyz[:I],
                labels=scene.user_names[:I],
                colors=style.CENTER_USER_COLOR,
                radii=style.USER_RADIUS_M,
            ),
            static=True,
        )
    if len(scene.user_xyz) > I and not scene.users_move:
        rec.log(
            "world/users/edge",
            rr.Points3D(
                scene.user_xyz[I:],
                labels=scene.user_names[I:],
                colors=style.EDGE_USER_COLOR,
                radii=style.USER_RADIUS_M,
            ),
            static=True,
        )
    O = len(scene.obstacles_xy)
    if O:
        h = scene.obstacle_height_m
        rec.log(
            "world/obstacles",
            rr.Cylinders3D(
                centers=_lift(scene.obstacles_xy, h / 2.0),
                lengths=np.full(O, h),
                radii=np.full(O, style.OBSTACLE_RADIUS_M),
                labels=[f"obstacle {o}" for o in range(O)],
                colors=style.OBSTACLE_COLOR,
            ),
            static=True,
        )
        rec.log(
            "world/obstacles/forbidden",
            rr.LineStrips3D(
                circles(scene.obstacles_xy, scene.forbidden_radius_m, scene.uav_height_m),
                colors=style.FORBIDDEN_COLOR,
                radii=style.OUTLINE_RADIUS_M,
            ),
            static=True,
        )
    b = scene.buildings
    if len(b):
        no_fly = b[:, 4:5] >= scene.uav_height_m
        rec.log(
            "world/buildings",
            rr.Boxes3D(
                centers=np.concatenate([b[:, :2], b[:, 4:5] / 2], 1),
                half_sizes=np.concatenate([b[:, 2:4], b[:, 4:5]], 1) / 2,
                colors=np.where(no_fly, style.NO_FLY_BUILDING_COLOR, style.BUILDING_COLOR).astype(np.uint8),
                fill_mode="solid",
            ),
            static=True,
        )
