"""Layout builders ``paper`` and ``explicit`` and the drawing helpers all builders share.

Random positions come from a numpy ``Generator`` (``layout_seed``, or the environment's RNG when
``resample_layout`` is on); any position list given in the config replaces the drawn one.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from marl_aris.config.schema import ScenarioConfig
from marl_aris.errors import ConfigError
from marl_aris.scenario.layout import Layout

PAPER_BS_XY = np.array([[-35.0, -35.0], [35.0, 35.0]])
"""BS positions of the paper's setup in metres (paper Sec. IV-A)."""
PAPER_UAV_START_XY = np.array([[0.0, 35.0]])
"""UAV start of the paper's setup in metres (paper Sec. IV-A)."""
MAX_DRAWS = 100_000
"""rejection-sampling attempts before a layout is declared infeasible"""


def given_positions(cfg: ScenarioConfig, key: str, count: int | None) -> np.ndarray | None:
    """The ``[n, 2]`` array of position list ``scenario.<key>``, None when not given."""
    value = getattr(cfg, key)
    if value is None:
        return None
    if any(len(p) != 2 for p in value):
        raise ConfigError(f"scenario.{key}: every position must be an [x, y] pair in metres")
    arr = np.asarray(value, dtype=float).reshape(-1, 2) if len(value) else np.zeros((0, 2))
    if count is not None and len(arr) != count:
        raise ConfigError(f"scenario.{key}: expected {count} positions, got {len(arr)}")
    return arr


def uniform_in_disk(rng: np.random.Generator, center: np.ndarray, radius_m: float) -> np.ndarray:
    """One point uniform over the disk of ``radius_m`` around ``center`` (area-uniform)."""
    rad = radius_m * np.sqrt(rng.uniform())
    ang = rng.uniform(-np.pi, np.pi)
    return center + rad * np.array([np.cos(ang), np.sin(ang)])


def rejection_sample(
    rng: np.random.Generator,
    draw: Callable[[], np.ndarray],
    accept: Callable[[np.ndarray], bool],
    what: str,
) -> np.ndarray:
    """Draw until ``accept`` holds; a ConfigError naming ``what`` when it never does."""
    for _ in range(MAX_DRAWS):
        p = draw()
        if accept(p):
            return p
    raise ConfigError(f"could not place {what}: the area is too crowded for the given geometry")


def draw_users_and_obstacles(
    cfg: ScenarioConfig,
    rng: np.random.Generator,
    area_m: float,
    bs_xy: np.ndarray,
    uav_xy: np.ndarray,
    num_edge: int,
    edge_near: Callable[[int], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre users, edge users and obstacles, each replaced by its config list when given.

    Centre user i is uniform in its cell's disk (and in A); edge user f is uniform in A outside
    every disk, or near ``edge_near(f)`` (within one cell radius) when given; obstacle centres are
    uniform in A (side ``area_m``) with every UAV start outside their forbidden disks. Draw order is
    fixed (centre users, edge users, obstacles), so a layout is a function of the seed.
    """
    half = area_m / 2.0
    r = cfg.cell_radius_m

    def in_area(p: np.ndarray) -> bool:
        return bool(np.all(np.abs(p) <= half))

    def outside_cells(p: np.ndarray) -> bool:
        return in_area(p) and bool(np.all(np.linalg.norm(bs_xy - p, axis=1) > r))

    center = given_positions(cfg, "center_users", len(bs_xy))
    if center is None:
        center = (
            np.stack(
                [
                    rejection_sample(rng, lambda c=c: uniform_in_disk(rng, c, r), in_area, f"centre user {i}")
                    for i, c in enumerate(bs_xy)
                ]
            )
            if len(bs_xy)
            else np.zeros((0, 2))
        )
    edge = given_positions(cfg, "edge_users", num_edge)
    if edge is None:

        def draw_edge(f: int) -> np.ndarray:
            if edge_near is None:
                return rng.uniform(-half, half, size=2)
            return uniform_in_disk(rng, edge_near(f), r)

        edge = (
            np.stack(
                [
                    rejection_sample(rng, lambda f=f: draw_edge(f), outside_cells, f"edge user {f}")
                    for f in range(num_edge)
                ]
            )
            if num_edge
            else np.zeros((0, 2))
        )
    obstacles = given_positions(cfg, "obstacles", None)
    if obstacles is None:
        d_min = cfg.forbidden_radius_m

        def clear_of_uavs(p: np.ndarray) -> bool:
            return bool(np.all(np.linalg.norm(uav_xy - p, axis=1) >= d_min))

        obstacles = (
            np.stack(
                [
                    rejection_sample(
                        rng, lambda: rng.uniform(-half, half, size=2), clear_of_uavs, f"obstacle {o}"
                    )
                    for o in range(cfg.num_obstacles)
                ]
            )
            if cfg.num_obstacles
            else np.zeros((0, 2))
        )
    return center, edge, obstacles


def make_layout(
    cfg: ScenarioConfig,
    area_m: float,
    bs_xy: np.ndarray,
    center: np.ndarray,
    edge: np.ndarray,
    clusters: list[list[int]] | tuple[tuple[int, ...], ...],
    obstacles: np.ndarray,
    uav_xy: np.ndarray,
) -> Layout:
    """Assemble a :class:`Layout` with the heights and radii of ``cfg``."""
    return Layout(
        area_m=float(area_m),
        bs_xy=np.asarray(bs_xy, dtype=float),
        center_xy=np.asarray(center, dtype=float),
        edge_xy=np.asarray(edge, dtype=float),
        clusters=tuple(tuple(int(i) for i in c) for c in clusters),
        obstacles_xy=np.asarray(obstacles, dtype=float).reshape(-1, 2),
        uav_start_xy=np.asarray(uav_xy, dtype=float),
        cell_radius_m=cfg.cell_radius_m,
        bs_height_m=cfg.bs_height_m,
        uav_height_m=cfg.uav_height_m,
        obstacle_height_m=cfg.obstacle_height_m,
        forbidden_radius_m=cfg.forbidden_radius_m,
    )


def paper_layout(cfg: ScenarioConfig, rng: np.random.Generator) -> Layout:
    """The paper's setup: I = 2 cells, one cluster {0, 1}, one edge user, M = 1 UAV at (0, 35)."""
    if cfg.num_cells != 2 or cfg.num_uavs != 1:
        raise ConfigError(
            f"scenario.layout 'paper' has 2 cells and 1 UAV (got num_cells={cfg.num_cells}, "
            f"num_uavs={cfg.num_uavs}); use layout explicit, line or hex for other sizes"
        )
    bs_xy = given_positions(cfg, "bs_positions", 2)
    bs_xy = PAPER_BS_XY.copy() if bs_xy is None else bs_xy
    uav_xy = given_positions(cfg, "uav_start", 1)
    uav_xy = PAPER_UAV_START_XY.copy() if uav_xy is None else uav_xy
    clusters = cfg.clusters if cfg.clusters is not None else [[0, 1]]
    center, edge, obstacles = draw_users_and_obstacles(cfg, rng, cfg.area_m, bs_xy, uav_xy, len(clusters))
    return make_layout(cfg, cfg.area_m, bs_xy, center, edge, clusters, obstacles, uav_xy)


def explicit_layout(cfg: ScenarioConfig, rng: np.random.Generator) -> Layout:
    """Every position from the config; clusters default to BS pairs (0, 1), (2, 3), ..."""
    missing = [
        k
        for k in ("bs_positions", "center_users", "edge_users", "obstacles", "uav_start")
        if getattr(cfg, k) is None
    ]
    if missing:
        raise ConfigError(
            "scenario.layout 'explicit' needs every position list; missing: "
            + ", ".join(f"scenario.{k}" for k in missing)
        )
    bs_xy = given_positions(cfg, "bs_positions", None)
    uav_xy = given_positions(cfg, "uav_start", None)
    if len(bs_xy) != cfg.num_cells:
        raise ConfigError(
            f"scenario.num_cells = {cfg.num_cells} does not match scenario.bs_positions "
            f"({len(bs_xy)} positions)"
        )
    if len(uav_xy) != cfg.num_uavs:
        raise ConfigError(
            f"scenario.num_uavs = {cfg.num_uavs} does not match scenario.uav_start ({len(uav_xy)} positions)"
        )
    edge = given_positions(cfg, "edge_users", None)
    if cfg.clusters is not None:
        clusters = cfg.clusters
    elif 2 * len(edge) <= len(bs_xy):
        clusters = [[2 * f, 2 * f + 1] for f in range(len(edge))]
    else:
        raise ConfigError(
            f"scenario.clusters: {len(edge)} edge users need clusters but only {len(bs_xy)} BSs "
            "can be paired; give scenario.clusters explicitly"
        )
    center, edge, obstacles = draw_users_and_obstacles(cfg, rng, cfg.area_m, bs_xy, uav_xy, len(edge))
    return make_layout(cfg, cfg.area_m, bs_xy, center, edge, clusters, obstacles, uav_xy)
