"""Cities: buildings drawn by the ITU-R P.1410 construction (``scenario.city``) or given
(``scenario.buildings``).

ITU-R Recommendation P.1410-5 (2012), "Propagation data and prediction methods required for the
design of terrestrial broadband radio access systems", Sec. 3.1.1, describes a built-up area by
three parameters: alpha, the ratio of built-up land area to total land area; beta, the mean
number of buildings per km^2; gamma, the scale of the Rayleigh distribution of building heights,
``P(h) = h / gamma^2 exp(-h^2 / (2 gamma^2))``. Its geometric construction, followed here, puts
square buildings of side ``W = 1000 sqrt(alpha / beta)`` m on a regular grid of pitch
``S = 1000 / sqrt(beta)`` m (so that a fraction ``W^2 / S^2 = alpha`` of the ground is built
up), each with an independent Rayleigh(gamma) height. The grid's offset is uniform over one
pitch per drawn layout, so that no point of the area is favoured.

The four environments and their (alpha, beta, gamma) are those of Al-Hourani, Kandeepan and
Lardner, "Optimal LAP altitude for maximum coverage", IEEE WCL 3(6), 2014 (:data:`CITIES`),
whose LoS-probability S-curves were fitted to ray tracing in exactly such cities
(:mod:`marl_aris.reproduce.urban` compares the two).

A building is ``(x, y, width, depth, height)``: its footprint centre, its extent along x and along
y, and its height, in metres. No building stands on a user or a BS: a drawn building whose
footprint contains one is not built (the sites are kept clear: street-level users, BS masts on
open ground at their own height ``H_B``); neither is a building at or above the UAV altitude within
``forbidden_radius_m`` of a UAV start (a UAV must be able to start there). Given buildings
(``scenario.buildings``) that break these rules are a config error instead
(:meth:`~marl_aris.scenario.Layout.check`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from marl_aris.config.schema import BUILDING_FIELDS
from marl_aris.errors import ConfigError


@dataclass(frozen=True)
class CityParams:
    """The ITU-R P.1410 parameters of one built-up environment."""

    alpha: float
    """ratio of built-up land area to total land area"""
    beta: float
    """mean number of buildings per km^2"""
    gamma_m: float
    """scale of the Rayleigh distribution of building heights, metres"""

    @property
    def width_m(self) -> float:
        """W = 1000 sqrt(alpha / beta), the side of every building's square footprint."""
        return 1000.0 * math.sqrt(self.alpha / self.beta)

    @property
    def pitch_m(self) -> float:
        """S = 1000 / sqrt(beta), the spacing of the building grid."""
        return 1000.0 / math.sqrt(self.beta)


CITIES = {
    "suburban": CityParams(0.1, 750.0, 8.0),
    "urban": CityParams(0.3, 500.0, 15.0),
    "dense_urban": CityParams(0.5, 300.0, 20.0),
    "highrise_urban": CityParams(0.5, 300.0, 50.0),
}
"""``scenario.city`` name -> its (alpha, beta, gamma) (Al-Hourani et al. 2014, Sec. III)"""

MAX_BUILDINGS = 20_000
"""most buildings a city may hold (every slot tests every hop against every building: a city of
20,000 is a 7 km suburban square, far beyond the cells of tens to hundreds of metres here)"""


def grid_count(params: CityParams, area_m: float) -> int:
    """The largest number of buildings :func:`draw_city` can draw over a square of side
    ``area_m`` (before any is removed), for any grid offset."""
    per_axis = math.floor((area_m + params.width_m) / params.pitch_m) + 1
    return per_axis**2


def draw_city(params: CityParams, area_m: float, rng: np.random.Generator) -> np.ndarray:
    """The buildings of one city over the square ``[-area_m / 2, area_m / 2]^2``.

    Every building of the grid (pitch S, side W, offset uniform over one pitch) whose footprint
    overlaps the square, each with a Rayleigh(gamma) height; draws: the offset (2 uniforms), then
    one height per building in row-major order.

    Returns:
        ``[B, 5]`` float, (x, y, W, W, height) per building, metres.
    """
    S, W, half = params.pitch_m, params.width_m, area_m / 2.0
    offset = rng.uniform(0.0, S, size=2)
    # centres -half - W/2 + offset + k S, kept while the footprint overlaps [-half, half]
    per_axis = [np.arange(-half - W / 2 + o, half + W / 2, S) for o in offset]
    per_axis = [c[np.abs(c) < half + W / 2] for c in per_axis]
    cx, cy = np.meshgrid(per_axis[0], per_axis[1], indexing="xy")
    cx, cy = cx.ravel(), cy.ravel()
    h = rng.rayleigh(params.gamma_m, size=cx.size)
    w = np.full(cx.size, W)
    return np.stack([cx, cy, w, w, h], -1)


def footprint_distance(buildings: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """``[B, P]`` horizontal distance (metres) from every point ``xy [P, 2]`` to every building
    footprint (0 on or inside it)."""
    lo = buildings[:, None, :2] - buildings[:, None, 2:4] / 2
    hi = buildings[:, None, :2] + buildings[:, None, 2:4] / 2
    gap = np.maximum(lo - xy[None], 0.0) + np.maximum(xy[None] - hi, 0.0)
    return np.sqrt(np.square(gap).sum(-1))


def conflicts(
    buildings: np.ndarray,
    sites_xy: np.ndarray,
    uav_xy: np.ndarray,
    uav_height_m: float,
    forbidden_radius_m: float,
) -> np.ndarray:
    """``[B]`` bool: buildings that stand on a site (a user or BS ``sites_xy [P, 2]`` on or inside
    the footprint) or that rise to the UAV altitude within ``forbidden_radius_m`` of a UAV
    start ``uav_xy [M, 2]``."""
    bad = np.zeros(len(buildings), dtype=bool)
    if not len(buildings):
        return bad
    if len(sites_xy):
        bad |= (footprint_distance(buildings, sites_xy) <= 0.0).any(1)
    if len(uav_xy):
        tall = buildings[:, 4] >= uav_height_m
        bad |= tall & (footprint_distance(buildings, uav_xy) < forbidden_radius_m).any(1)
    return bad


def given_buildings(value: list[list[float]]) -> np.ndarray:
    """``scenario.buildings`` (checked by the config loader) as a ``[B, 5]`` array."""
    return np.asarray(value, dtype=float).reshape(-1, BUILDING_FIELDS)


def city_buildings(
    city: str,
    given: list[list[float]] | None,
    area_m: float,
    rng: np.random.Generator,
    sites_xy: np.ndarray,
    uav_xy: np.ndarray,
    uav_height_m: float,
    forbidden_radius_m: float,
) -> np.ndarray:
    """The buildings of a layout: ``given`` when set, else a city of environment ``city`` drawn
    over the area without the buildings that :func:`conflicts` names; ``[0, 5]`` for ``none``."""
    if given is not None:
        out = given_buildings(given)
        if len(out) > MAX_BUILDINGS:
            raise ConfigError(f"scenario.buildings: {len(out):,} buildings, more than {MAX_BUILDINGS:,}")
        return out
    if city == "none":
        return np.zeros((0, BUILDING_FIELDS))
    if grid_count(CITIES[city], area_m) > MAX_BUILDINGS:
        raise ConfigError(
            f"scenario.city {city!r} over a {area_m:g} m area holds up to "
            f"{grid_count(CITIES[city], area_m):,} buildings, more than "
            f"{MAX_BUILDINGS:,}; use a smaller area"
        )
    drawn = draw_city(CITIES[city], area_m, rng)
    return drawn[~conflicts(drawn, sites_xy, uav_xy, uav_height_m, forbidden_radius_m)]
