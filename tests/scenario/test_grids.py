"""Scale-out layouts line and hex: lattice geometry, clusters, users, area, UAV starts."""

import numpy as np
import pytest

from marl_aris.config import load_config
from marl_aris.errors import ConfigError
from marl_aris.scenario import build_layout
from marl_aris.scenario.grids import hex_sites, line_sites, pair_adjacent

SIZES = [("line", 2, 1), ("line", 5, 2), ("hex", 7, 2), ("hex", 8, 3), ("hex", 16, 4), ("hex", 19, 4)]


def _layout(kind, I, M, **extra):
    over = {"scenario.layout": kind, "scenario.num_cells": I, "scenario.num_uavs": M, **extra}
    return build_layout(load_config(None, over).scenario)


def test_hex_sites_are_a_lattice_of_spacing_isd():
    sites = hex_sites(19, 70.0)
    d = np.linalg.norm(sites[:, None] - sites[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    assert np.allclose(d.min(1), 70.0)  # every site has a neighbour at exactly isd
    assert len(np.unique(np.round(sites, 6), axis=0)) == 19  # no duplicates
    # ring 1 holds the six neighbours of the origin, ring 2 sites lie farther out
    r = np.linalg.norm(sites, axis=1)
    assert np.allclose(r[1:7], 70.0) and np.all(r[7:] > 70.0 + 1e-6)


def test_line_sites_centred_and_spaced():
    sites = line_sites(4, 50.0)
    assert np.allclose(sites[:, 0], [-75, -25, 25, 75]) and np.allclose(sites[:, 1], 0)


def test_pairing_is_a_matching_of_neighbours():
    sites = hex_sites(16, 70.0)
    clusters = pair_adjacent(sites, 70.0)
    flat = [i for c in clusters for i in c]
    assert len(flat) == len(set(flat))  # each BS at most once
    assert len(clusters) == 8  # a perfect matching of the 16-cell patch
    for i, j in clusters:
        assert np.isclose(np.linalg.norm(sites[i] - sites[j]), 70.0)


@pytest.mark.parametrize("kind,I,M", SIZES)
def test_layout_invariants(kind, I, M):
    lay = _layout(kind, I, M)
    half = lay.area_m / 2
    assert lay.num_cells == I and lay.num_uavs == M
    # clusters partition (a subset of) the BSs, two adjacent BSs each
    members = [i for c in lay.clusters for i in c]
    assert len(members) == len(set(members)) and all(0 <= i < I for i in members)
    assert lay.num_edge_users == len(lay.clusters) >= I // 2 - 1
    # every position in the area; cells inside the area with margin
    for xy in (lay.bs_xy, lay.user_xy, lay.obstacles_xy, lay.uav_start_xy):
        assert np.all(np.abs(xy) <= half)
    assert np.all(np.abs(lay.bs_xy) + lay.cell_radius_m <= half)
    # centre users inside their own cell, edge users outside every cell and near their cluster
    d_c = np.linalg.norm(lay.center_xy - lay.bs_xy, axis=1)
    assert np.all(d_c <= lay.cell_radius_m)
    for f, c in enumerate(lay.clusters):
        d = np.linalg.norm(lay.bs_xy - lay.edge_xy[f], axis=1)
        assert np.all(d > lay.cell_radius_m)
        mid = lay.bs_xy[list(c)].mean(0)
        assert np.linalg.norm(lay.edge_xy[f] - mid) <= lay.cell_radius_m
    # UAV starts legal and separated
    for p in lay.uav_start_xy:
        assert np.all(np.linalg.norm(lay.obstacles_xy - p, axis=1) >= lay.forbidden_radius_m)
    if M > 1:
        d = np.linalg.norm(lay.uav_start_xy[:, None] - lay.uav_start_xy[None], axis=-1)
        assert d[~np.eye(M, dtype=bool)].min() >= 5.0


def test_line_with_two_cells_has_the_papers_structure():
    lay = _layout("line", 2, 1)  # isd 70 m: BSs at (-35, 0) and (35, 0)
    paper = build_layout(load_config(None).scenario)
    assert lay.area_m == paper.area_m == 150.0
    assert lay.clusters == paper.clusters == ((0, 1),)
    assert lay.num_users == paper.num_users == 3
    assert np.allclose(lay.bs_xy, [[-35.0, 0.0], [35.0, 0.0]])


def test_layout_seed_fixes_and_changes_draws():
    a = _layout("hex", 8, 3)
    b = _layout("hex", 8, 3)
    c = _layout("hex", 8, 3, **{"scenario.layout_seed": 1})
    assert np.array_equal(a.user_xy, b.user_xy) and not np.array_equal(a.user_xy, c.user_xy)


def test_isd_too_small_for_edge_users_is_a_config_error():
    with pytest.raises(ConfigError, match="scenario.isd_m"):
        _layout("line", 4, 1, **{"scenario.isd_m": 50.0})
