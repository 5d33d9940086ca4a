"""Turn the ``scenario`` config section into a checked :class:`~marl_aris.scenario.Layout`."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from marl_aris.config.schema import ScenarioConfig
from marl_aris.errors import ConfigError
from marl_aris.scenario.city import city_buildings
from marl_aris.scenario.grids import hex_layout, line_layout
from marl_aris.scenario.layout import Layout
from marl_aris.scenario.layouts import explicit_layout, paper_layout
from marl_aris.seeding import layout_rng

LAYOUT_BUILDERS: dict[str, Callable[[ScenarioConfig, np.random.Generator], Layout]] = {
    "paper": paper_layout,
    "explicit": explicit_layout,
    "line": line_layout,
    "hex": hex_layout,
}
"""``scenario.layout`` name -> builder"""


def build_layout(cfg: ScenarioConfig, rng: np.random.Generator | None = None) -> Layout:
    """Build and check the layout that ``cfg`` describes.

    Args:
        cfg: the ``scenario`` config section.
        rng: source of the random positions; default :func:`~marl_aris.seeding.layout_rng` of
            ``cfg.layout_seed``. A city (``scenario.city``) is drawn from it after every other
            position, so the users, obstacles and UAV starts of a seed are those of ``city: none``.
    """
    rng = layout_rng(None, cfg.layout_seed) if rng is None else rng
    try:
        builder = LAYOUT_BUILDERS[cfg.layout]
    except KeyError:
        raise ConfigError(
            f"scenario.layout: {cfg.layout!r} is not available; use one of "
            + ", ".join(sorted(LAYOUT_BUILDERS))
        ) from None
    layout = builder(cfg, rng)
    if cfg.city != "none" or cfg.buildings is not None:  # drawn after every other position
        sites = np.concatenate([layout.user_xy, layout.bs_xy], 0)
        buildings = city_buildings(
            cfg.city,
            cfg.buildings,
            layout.area_m,
            rng,
            sites,
            layout.uav_start_xy,
            cfg.uav_height_m,
            cfg.forbidden_radius_m,
        )
        layout = dataclasses.replace(layout, buildings=buildings)
    layout.check(cfg.uav_separation_m)
    return layout
