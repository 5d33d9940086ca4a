"""Top-down RGB frames of one environment (``render_mode="rgb_array"``), drawn with numpy.

A frame looks straight down on the area A = [-L/2, L/2]^2 (x to the right, y up, metres mapped
linearly onto :data:`~marl_aris.record.style.FRAME_SIZE_PX` pixels less a margin), with the
colours of the rerun recordings (:mod:`marl_aris.record.style`). Layers, bottom to top:

* static, drawn once per episode (:meth:`FrameRenderer.reset`): the area, the buildings'
  footprints (darker where they reach the flight altitude), the cell disks of
  radius r, the obstacle bodies with their forbidden disks of radius d_min, the BSs (squares)
  and the standing users (centre users green, edge users orange);
* per frame: the links BS -> ARIS -> user of every served pair, coloured by the user's rate in
  the last slot (red 0, yellow 5, green 10 bps/Hz, :func:`~marl_aris.record.style.rate_colors`;
  none before the first slot or with ``system.ris: false``), each ARIS's trail since the
  episode began, moving users, the ARIS (red in a slot whose move was cancelled, xi_m = 1), and
  a bar along the bottom edge filled to t/T.

The frame shows environment 0 of the simulator. The static layers are cached, so a frame costs
one image copy plus the moving parts (a few milliseconds on the paper config:
``tests/envs/test_render.py`` checks the content, not the time).
"""

from __future__ import annotations

import numpy as np

from marl_aris.record import style
from marl_aris.record.scene import Scene, scenes_from_sim
from marl_aris.sim.simulator import BatchedSimulator, StepOutput


def _disc_offsets(radius_px: int, square: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``(drow, dcol)`` of the pixels of a filled disc (or square) of ``radius_px``."""
    r = int(radius_px)
    drow, dcol = np.mgrid[-r : r + 1, -r : r + 1]
    keep = np.ones_like(drow, dtype=bool) if square else drow**2 + dcol**2 <= r * r + r
    return drow[keep], dcol[keep]


class Canvas:
    """An RGB image ``[S, S, 3]`` uint8 over the area A, with vectorised drawing primitives.

    Args:
        area_m: L, side of A (metres).
        size_px: S.
        margin_px: blank border around A.
    """

    def __init__(
        self, area_m: float, size_px: int = style.FRAME_SIZE_PX, margin_px: int = style.FRAME_MARGIN_PX
    ):
        self.size = int(size_px)
        self.margin = int(margin_px)
        self.scale = (self.size - 2 * self.margin) / float(area_m)
        """pixels per metre"""
        self.half_m = area_m / 2.0
        self.image = np.empty((self.size, self.size, 3), dtype=np.uint8)
        self.image[:] = style.FRAME_BACKGROUND

    def to_px(self, xy_m: np.ndarray) -> np.ndarray:
        """``[..., 2]`` metres -> ``[..., 2]`` float (column, row) pixels (row 0 at the top)."""
        xy = np.asarray(xy_m, dtype=np.float64)
        col = self.margin + (xy[..., 0] + self.half_m) * self.scale
        row = self.margin + (self.half_m - xy[..., 1]) * self.scale
        return np.stack([col, row], axis=-1)

    def points(self, px: np.ndarray, colors, radius_px: int = 0, square: bool = False) -> None:
        """Fill a disc (or square) of ``radius_px`` around each of the ``[n, 2]`` pixel points
        ``px``, in one colour ``(3,)`` or one per point ``[n, 3]``; what falls outside is cut."""
        px = np.rint(np.asarray(px).reshape(-1, 2)).astype(np.intp)
        if not len(px):
            return
        colors = np.asarray(colors, dtype=np.uint8)
        if radius_px < 1:  # one pixel per point (lines and rings): no stencil
            rows, cols = px[:, 1], px[:, 0]
        else:
            drow, dcol = _disc_offsets(radius_px, square)
            rows = (px[:, 1:2] + drow[None]).reshape(-1)
            cols = (px[:, 0:1] + dcol[None]).reshape(-1)
            if colors.ndim == 2:
                colors = np.repeat(colors, len(drow), axis=0)
        inside = (rows >= 0) & (rows < self.size) & (cols >= 0) & (cols < self.size)
        flat = self.image.reshape(-1, 3)  # a view: one index per pixel
        flat[rows[inside] * self.size + cols[inside]] = colors[inside] if colors.ndim == 2 else colors

    def segments(self, a_px: np.ndarray, b_px: np.ndarray, colors, radius_px: int = 0) -> None:
        """Straight segments from ``a_px`` to ``b_px`` (``[n, 2]`` pixels each), one colour or
        one per segment ``[n, 3]``, sampled at every pixel along their longer axis."""
        a = np.asarray(a_px, dtype=np.float32).reshape(-1, 2)
        b = np.asarray(b_px, dtype=np.float32).reshape(-1, 2)
        if not len(a):
            return
        d = b - a
        steps = np.ceil(np.abs(d).max(axis=1)).astype(np.intp) + 1  # samples per segment
        seg = np.repeat(np.arange(len(a)), steps)
        first = np.cumsum(steps) - steps
        t = ((np.arange(seg.size) - first[seg]) / np.maximum(steps - 1, 1)[seg]).astype(np.float32)
        pts = a[seg] + t[:, None] * d[seg]
        colors = np.asarray(colors, dtype=np.uint8)
        self.points(pts, colors[seg] if colors.ndim == 2 else colors, radius_px)

    def rings(self, centers_px: np.ndarray, radius_px: float, color) -> None:
        """One-pixel circles of ``radius_px`` around ``centers_px`` ``[n, 2]``."""
        n = max(16, int(np.ceil(2.0 * np.pi * radius_px)) + 1)  # about one point per pixel
        a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        ring = radius_px * np.stack([np.cos(a), np.sin(a)], axis=-1)  # [n, 2]
        self.points(np.asarray(centers_px, dtype=np.float64).reshape(-1, 1, 2) + ring[None], color)

    def polyline(self, px: np.ndarray, color, closed: bool = False) -> None:
        """One-pixel segments through the ``[k, 2]`` pixel points ``px`` (and back to the
        first with ``closed``)."""
        px = np.asarray(px, dtype=np.float64).reshape(-1, 2)
        ends = np.concatenate([px[1:], px[:1]]) if closed else px[1:]
        self.segments(px[: len(ends)], ends, color)


def static_layers(canvas: Canvas, scene: Scene) -> None:
    """Draw what does not move in an episode (module docstring) onto ``canvas``."""
    h = scene.area_m / 2.0
    corners = canvas.to_px(np.array([[-h, -h], [h, -h], [h, h], [-h, h]]))
    (c0, r0), (c1, r1) = np.rint(corners.min(0)).astype(int), np.rint(corners.max(0)).astype(int)
    canvas.image[r0 : r1 + 1, c0 : c1 + 1] = style.FRAME_AREA_FILL
    canvas.polyline(corners, style.AREA_COLOR, closed=True)
    footprints(canvas, scene)
    bs_px = canvas.to_px(scene.bs_xyz[:, :2])
    canvas.rings(bs_px, scene.cell_radius_m * canvas.scale, style.CELL_COLOR)
    if len(scene.obstacles_xy):
        obstacles_px = canvas.to_px(scene.obstacles_xy)
        radius = max(style.OBSTACLE_MIN_PX, round(style.OBSTACLE_RADIUS_M * canvas.scale))
        canvas.points(obstacles_px, style.OBSTACLE_COLOR, radius)
        canvas.rings(obstacles_px, scene.forbidden_radius_m * canvas.scale, style.FORBIDDEN_COLOR)
    canvas.points(bs_px, style.BS_COLOR, style.BS_MARKER_PX, square=True)
    if not scene.users_move:
        users(canvas, scene, scene.user_xyz[:, :2])


def footprints(canvas: Canvas, scene: Scene) -> None:
    """Fill every building's footprint, in the no-fly colour where it reaches the flight
    altitude (once per episode: one slice per building)."""
    b = scene.buildings
    if not len(b):
        return
    lo = np.rint(canvas.to_px(b[:, :2] + b[:, 2:4] * [-0.5, 0.5])).astype(int)  # top left
    hi = np.rint(canvas.to_px(b[:, :2] + b[:, 2:4] * [0.5, -0.5])).astype(int)  # bottom right
    lo, hi = lo.clip(0, canvas.size), hi.clip(0, canvas.size - 1)
    for (c0, r0), (c1, r1), h in zip(lo, hi, b[:, 4]):
        color = style.NO_FLY_BUILDING_COLOR if h >= scene.uav_height_m else style.BUILDING_COLOR
        canvas.image[r0 : r1 + 1, c0 : c1 + 1] = color


def users(canvas: Canvas, scene: Scene, user_xy: np.ndarray) -> None:
    """The U users at ``user_xy`` ``[U, 2]`` metres: centre users, then edge users."""
    I = scene.num_cells
    px = canvas.to_px(user_xy)
    canvas.points(px[:I], style.CENTER_USER_COLOR, style.USER_MARKER_PX)
    canvas.points(px[I:], style.EDGE_USER_COLOR, style.USER_MARKER_PX)


class FrameRenderer:
    """Top-down frames of environment 0 of ``sim`` (module docstring).

    Call :meth:`reset` after the simulator's reset and :meth:`step` after each of its steps
    (the trails and the cancelled-move flags come from them); :meth:`frame` draws the current
    state at any time.

    Args:
        sim: the simulator.
        size_px: side of the square frame.
    """

    def __init__(self, sim: BatchedSimulator, size_px: int = style.FRAME_SIZE_PX):
        self.sim, self.size_px = sim, size_px
        self.scene: Scene | None = None

    def reset(self) -> None:
        """A new episode: redraw the static layers (the layout may have been resampled) and
        start the trails at the ARIS's current positions."""
        self.scene = scenes_from_sim(self.sim)[0]
        canvas = Canvas(self.scene.area_m, self.size_px)
        static_layers(canvas, self.scene)
        self._canvas, self._background = canvas, canvas.image.copy()
        self._trail = [self._uav_xy()]  # [M, 2] per slot
        self._violation = np.zeros(self.sim.M, dtype=bool)

    def _uav_xy(self) -> np.ndarray:
        return self.sim.uav_xy[0].detach().cpu().double().numpy()

    def step(self, out: StepOutput) -> None:
        """Note slot ``out`` of environment 0 (its ARIS positions and cancelled moves)."""
        if self.scene is None:
            self.reset()
        self._trail.append(out.uav_xy[0].detach().cpu().double().numpy())
        self._violation = out.safety_violation[0].detach().cpu().numpy().astype(bool)

    def frame(self) -> np.ndarray:
        """The current state as ``[S, S, 3]`` uint8 RGB (a new array)."""
        if self.scene is None:
            self.reset()
        sim, scene, canvas = self.sim, self.scene, self._canvas
        canvas.image = self._background.copy()
        uav_px = canvas.to_px(self._uav_xy())  # [M, 2]
        user_xy = (
            sim.user_xy[0].detach().cpu().double().numpy() if scene.users_move else scene.user_xyz[:, :2]
        )
        t = int(sim.t[0])
        if scene.ris and t > 0:
            bs, user = scene.links()
            rates = sim.rates[0].detach().cpu().double().numpy()
            colors = np.tile(style.rate_colors(rates[user]), (scene.num_uavs, 1))  # [M P, 3]
            P = len(bs)
            uav = np.repeat(uav_px, P, axis=0)  # [M P, 2], ARIS by ARIS
            canvas.segments(np.tile(canvas.to_px(scene.bs_xyz[bs, :2]), (scene.num_uavs, 1)), uav, colors)
            canvas.segments(uav, np.tile(canvas.to_px(user_xy[user]), (scene.num_uavs, 1)), colors)
        if len(self._trail) > 1:
            trail = canvas.to_px(np.stack(self._trail))  # [k, M, 2]
            canvas.segments(trail[:-1].reshape(-1, 2), trail[1:].reshape(-1, 2), style.TRAIL_COLOR)
        if scene.users_move:
            users(canvas, scene, user_xy)
        colors = np.where(
            self._violation[:, None],
            np.array(style.UAV_VIOLATION_COLOR, np.uint8),
            np.array(style.UAV_COLOR, np.uint8),
        )
        canvas.points(uav_px, colors, style.UAV_MARKER_PX)
        done = round(canvas.size * min(t / sim.T, 1.0))
        canvas.image[canvas.size - style.PROGRESS_BAR_PX :, :done] = style.BS_COLOR
        return canvas.image
