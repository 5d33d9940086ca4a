"""Scale-out layouts ``line`` and ``hex`` (docs/scale.md).

I BSs at inter-site distance ``isd_m``: on a line along x, or on a hexagonal lattice filled ring by
ring around the origin. Adjacent cells are paired into CoMP clusters (greedily, in BS order, each
BS with its nearest unpaired neighbour at distance ``isd_m``; a BS left without a partner serves
only its centre user). Each cluster's edge user is drawn near the midpoint of its two BSs (within
one cell radius, outside every cell). The square area grows to hold every cell with a margin, the
obstacles are drawn over it, and the M UAVs start spread on a circle of radius L/4.
"""

from __future__ import annotations

import math

import numpy as np

from marl_aris.config.schema import ScenarioConfig
from marl_aris.errors import ConfigError
from marl_aris.scenario.layout import Layout, check_clusters
from marl_aris.scenario.layouts import draw_users_and_obstacles, given_positions, make_layout

EDGE_MARGIN_M = 10.0
"""clearance between the outermost cell disk and the border of the area, metres"""


def line_sites(num_cells: int, isd_m: float) -> np.ndarray:
    """``[I, 2]`` BSs on the x axis, centred on the origin, ``isd_m`` apart."""
    x = (np.arange(num_cells) - (num_cells - 1) / 2.0) * isd_m
    return np.stack([x, np.zeros(num_cells)], -1)


def hex_sites(num_cells: int, isd_m: float) -> np.ndarray:
    """``[I, 2]`` the first I sites of a hexagonal lattice of spacing ``isd_m``, ring by ring.

    Ring 0 is the origin; ring n holds 6n sites, walked counter-clockwise from angle 0.
    """
    sites = [(0.0, 0.0)]
    directions = [(math.cos(math.pi / 3 * (k + 2)), math.sin(math.pi / 3 * (k + 2))) for k in range(6)]
    ring = 1
    while len(sites) < num_cells:
        x, y = ring * isd_m, 0.0  # corner at angle 0, then walk the six sides
        for dx, dy in directions:
            for _ in range(ring):
                sites.append((x, y))
                x, y = x + dx * isd_m, y + dy * isd_m
        ring += 1
    return np.asarray(sites[:num_cells], dtype=float)


def pair_adjacent(bs_xy: np.ndarray, isd_m: float) -> list[list[int]]:
    """Pair neighbouring BSs (distance ``isd_m``) into two-BS clusters.

    Minimum-degree greedy matching: repeatedly take the unpaired BS with the fewest unpaired
    neighbours and pair it with its unpaired neighbour that has the fewest (ties: lowest index).
    On hexagonal patches this pairs every BS but at most one or two at the rim.
    """
    d = np.linalg.norm(bs_xy[:, None] - bs_xy[None], axis=-1)
    adjacent = np.isclose(d, isd_m, rtol=1e-6)
    free = np.ones(len(bs_xy), dtype=bool)
    clusters = []
    while True:
        degree = (adjacent & free[None, :]).sum(1)
        candidates = np.flatnonzero(free & (degree > 0))
        if not len(candidates):
            return sorted(clusters)
        i = int(candidates[np.argmin(degree[candidates])])
        partners = np.flatnonzero(adjacent[i] & free)
        j = int(partners[np.argmin(degree[partners])])
        free[[i, j]] = False
        clusters.append(sorted([i, j]))


def _grid_layout(cfg: ScenarioConfig, rng: np.random.Generator, sites: np.ndarray) -> Layout:
    if cfg.isd_m <= 2 * cfg.cell_radius_m:
        raise ConfigError(
            f"scenario.isd_m = {cfg.isd_m:g} m must exceed twice scenario.cell_radius_m "
            f"({2 * cfg.cell_radius_m:g} m) so that edge users fit between cells"
        )
    bs_xy = given_positions(cfg, "bs_positions", cfg.num_cells)
    bs_xy = sites if bs_xy is None else bs_xy
    clusters = cfg.clusters if cfg.clusters is not None else pair_adjacent(bs_xy, cfg.isd_m)
    check_clusters(clusters, len(bs_xy))  # before the edge users are placed from them
    extent = float(np.abs(bs_xy).max()) if len(bs_xy) else 0.0
    area = max(cfg.area_m, math.ceil(2.0 * (extent + cfg.cell_radius_m + EDGE_MARGIN_M) - 1e-9))
    uav_xy = given_positions(cfg, "uav_start", cfg.num_uavs)
    if uav_xy is None:
        ang = math.pi / 2 + 2 * math.pi * np.arange(cfg.num_uavs) / cfg.num_uavs
        uav_xy = area / 4.0 * np.stack([np.cos(ang), np.sin(ang)], -1)
        uav_xy = np.round(uav_xy / cfg.step_m) * cfg.step_m  # on the move grid
    midpoints = [bs_xy[list(c)].mean(0) for c in clusters]
    center, edge, obstacles = draw_users_and_obstacles(
        cfg, rng, area, bs_xy, uav_xy, len(clusters), edge_near=lambda f: midpoints[f]
    )
    return make_layout(cfg, area, bs_xy, center, edge, clusters, obstacles, uav_xy)


def line_layout(cfg: ScenarioConfig, rng: np.random.Generator) -> Layout:
    """I cells on a line (``isd_m`` apart), pairs (0, 1), (2, 3), ... as CoMP clusters."""
    return _grid_layout(cfg, rng, line_sites(cfg.num_cells, cfg.isd_m))


def hex_layout(cfg: ScenarioConfig, rng: np.random.Generator) -> Layout:
    """I cells on a hexagonal lattice, adjacent cells paired into CoMP clusters."""
    return _grid_layout(cfg, rng, hex_sites(cfg.num_cells, cfg.isd_m))
