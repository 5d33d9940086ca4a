"""The data model of a scenario: where every BS, user, obstacle and UAV start lies.

A :class:`Layout` holds I cells (one BS and one centre user each), F CoMP clusters (one edge user
each), O obstacles, M UAV starts and B buildings (a city, :mod:`marl_aris.scenario.city`). Users
are indexed centre users first, in cell order, then edge users in cluster
order: ``u = 0..I-1`` is ``c<i>``, ``u = I..I+F-1`` is ``f<f>``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from marl_aris.errors import ConfigError
from marl_aris.scenario.city import conflicts, footprint_distance


@dataclass(frozen=True, eq=False)
class Layout:
    """Positions of one scenario (metres, ground-plane ``[x, y]``; heights are per entity type).

    Attributes:
        area_m: L, side of the square area A = [-L/2, L/2]^2.
        bs_xy: ``[I, 2]`` BS positions.
        center_xy: ``[I, 2]`` centre-user positions, user ``c<i>`` of cell i.
        edge_xy: ``[F, 2]`` edge-user positions, user ``f<f>`` of cluster f.
        clusters: F tuples of BS indices; cluster f serves edge user f by non-coherent JT.
        obstacles_xy: ``[O, 2]`` obstacle centres.
        uav_start_xy: ``[M, 2]`` UAV starts.
        cell_radius_m: r, radius of each cell's disk.
        bs_height_m: H_B. uav_height_m: H_R. obstacle_height_m: H_O.
        forbidden_radius_m: d_min, radius of each obstacle's forbidden disk.
        buildings: ``[B, 5]`` (x, y, width, depth, height) of every building, metres
            (:mod:`marl_aris.scenario.city`; ``[0, 5]`` without a city).
    """

    area_m: float
    bs_xy: np.ndarray
    center_xy: np.ndarray
    edge_xy: np.ndarray
    clusters: tuple[tuple[int, ...], ...]
    obstacles_xy: np.ndarray
    uav_start_xy: np.ndarray
    cell_radius_m: float
    bs_height_m: float
    uav_height_m: float
    obstacle_height_m: float
    forbidden_radius_m: float
    buildings: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))

    @property
    def num_cells(self) -> int:
        """I."""
        return len(self.bs_xy)

    @property
    def num_edge_users(self) -> int:
        """F, one per cluster."""
        return len(self.edge_xy)

    @property
    def num_users(self) -> int:
        """|U| = I + F."""
        return self.num_cells + self.num_edge_users

    @property
    def num_obstacles(self) -> int:
        """O."""
        return len(self.obstacles_xy)

    @property
    def num_buildings(self) -> int:
        """B."""
        return len(self.buildings)

    @property
    def num_uavs(self) -> int:
        """M."""
        return len(self.uav_start_xy)

    @cached_property
    def user_xy(self) -> np.ndarray:
        """``[U, 2]`` every user, centre users then edge users."""
        return np.concatenate([self.center_xy, self.edge_xy], axis=0)

    @cached_property
    def user_names(self) -> list[str]:
        """``c0..c<I-1>, f0..f<F-1>``."""
        return [f"c{i}" for i in range(self.num_cells)] + [f"f{f}" for f in range(self.num_edge_users)]

    @cached_property
    def membership(self) -> np.ndarray:
        """``[F, I]`` bool, True where BS i belongs to cluster f."""
        out = np.zeros((self.num_edge_users, self.num_cells), dtype=bool)
        for f, members in enumerate(self.clusters):
            out[f, list(members)] = True
        return out

    @cached_property
    def cluster_of_bs(self) -> np.ndarray:
        """``[I]`` int, the cluster of each BS, -1 for a BS outside every cluster."""
        out = np.full(self.num_cells, -1, dtype=np.int64)
        for f, members in enumerate(self.clusters):
            out[list(members)] = f
        return out

    @cached_property
    def clustered_bs(self) -> np.ndarray:
        """Indices of the BSs that belong to a cluster (the ones with a lambda to choose)."""
        return np.flatnonzero(self.cluster_of_bs >= 0)

    def check(self, uav_separation_m: float = 0.0) -> None:
        """Raise :class:`ConfigError` naming the config key of the first invalid position."""
        half = self.area_m / 2.0
        groups = [
            ("scenario.bs_positions", self.bs_xy),
            ("scenario.center_users", self.center_xy),
            ("scenario.edge_users", self.edge_xy),
            ("scenario.obstacles", self.obstacles_xy),
            ("scenario.uav_start", self.uav_start_xy),
        ]
        for key, xy in groups:
            for j, p in enumerate(xy):
                if not (np.all(np.isfinite(p)) and np.all(np.abs(p) <= half)):
                    raise ConfigError(
                        f"{key}[{j}] = {_fmt(p)} lies outside the area A = [-{half:g}, {half:g}]^2 m"
                    )
        r = self.cell_radius_m
        for i in range(self.num_cells):
            d = np.linalg.norm(self.center_xy[i] - self.bs_xy[i])
            if d > r:
                raise ConfigError(
                    f"scenario.center_users[{i}] = {_fmt(self.center_xy[i])} is {d:.1f} m from "
                    f"BS {i}: a centre user must lie inside its cell (radius {r:g} m)"
                )
        for f, p in enumerate(self.edge_xy):
            d = np.linalg.norm(self.bs_xy - p, axis=1)
            if np.any(d <= r):
                i = int(np.argmin(d))
                raise ConfigError(
                    f"scenario.edge_users[{f}] = {_fmt(p)} lies inside cell {i} ({d[i]:.1f} m from "
                    f"its BS, radius {r:g} m): edge users must lie outside every cell"
                )
        for m, p in enumerate(self.uav_start_xy):
            if self.num_obstacles:
                d = np.linalg.norm(self.obstacles_xy - p, axis=1)
                if np.any(d < self.forbidden_radius_m):
                    o = int(np.argmin(d))
                    raise ConfigError(
                        f"scenario.uav_start[{m}] = {_fmt(p)} lies inside the forbidden disk of "
                        f"obstacle {o} ({d[o]:.1f} m < d_min = {self.forbidden_radius_m:g} m)"
                    )
            for n in range(m):
                d = float(np.linalg.norm(self.uav_start_xy[n] - p))
                if d < uav_separation_m:
                    raise ConfigError(
                        f"scenario.uav_start[{m}] is {d:.1f} m from scenario.uav_start[{n}]: UAVs "
                        f"must start at least scenario.uav_separation_m = {uav_separation_m:g} m apart"
                    )
        if len(self.clusters) != self.num_edge_users:
            raise ConfigError(
                f"scenario.clusters: {len(self.clusters)} clusters for {self.num_edge_users} edge "
                "users; give exactly one cluster per edge user"
            )
        check_clusters(self.clusters, self.num_cells)
        self._check_buildings()

    def _check_buildings(self) -> None:
        """No building stands on a user or a BS, and none at or above the UAV altitude comes within
        d_min of a UAV start (:func:`~marl_aris.scenario.city.conflicts`)."""
        if not self.num_buildings:
            return
        sites = np.concatenate([self.user_xy, self.bs_xy])
        names = ["user " + n for n in self.user_names] + [f"BS {i}" for i in range(self.num_cells)]
        on_site = conflicts(self.buildings, sites, np.zeros((0, 2)), self.uav_height_m, 0.0)
        near_start = conflicts(
            self.buildings, np.zeros((0, 2)), self.uav_start_xy, self.uav_height_m, self.forbidden_radius_m
        )
        for b in np.flatnonzero(on_site | near_start)[:1]:  # name the first offender
            row = self.buildings[b]
            if on_site[b]:
                j = int(np.argmin(footprint_distance(row[None], sites)[0]))
                raise ConfigError(
                    f"scenario.buildings[{b}] = {_fmt(row)} stands on {names[j]} at "
                    f"{_fmt(sites[j])}: users and BSs stand in the streets"
                )
            raise ConfigError(
                f"scenario.buildings[{b}] = {_fmt(row)} rises to the UAV altitude "
                f"within d_min = {self.forbidden_radius_m:g} m of a UAV start"
            )


def check_clusters(clusters, num_cells: int) -> None:
    """Raise a ConfigError unless every cluster is a non-empty list of distinct BS indices in
    0..num_cells-1 and no BS is in two clusters (``scenario.clusters``)."""
    seen: dict[int, int] = {}
    for f, members in enumerate(clusters):
        if not members:
            raise ConfigError(f"scenario.clusters[{f}] is empty: a cluster needs >= 1 BS")
        for i in members:
            if not 0 <= i < num_cells:
                raise ConfigError(f"scenario.clusters[{f}] names BS {i}; BS indices are 0..{num_cells - 1}")
            if i in seen:
                raise ConfigError(
                    f"scenario.clusters: BS {i} is in clusters {seen[i]} and {f}; a BS serves "
                    "at most one cluster"
                )
            seen[i] = f


def _fmt(p: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:g}" for v in np.asarray(p).ravel()) + "]"
