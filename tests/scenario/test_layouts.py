"""Layouts ``paper`` and ``explicit`` (docs/design.md) and Layout.check's errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference_model import LAYOUT_A, LAYOUT_C, layout_overrides

from marl_aris.config import load_config
from marl_aris.errors import ConfigError
from marl_aris.scenario import build_layout


def layout_of(overrides: dict | None = None):
    return build_layout(load_config(None, overrides or {}).scenario)


def layout_error(overrides: dict) -> str:
    with pytest.raises(ConfigError) as info:
        layout_of(overrides)
    assert "\n" not in str(info.value)
    return str(info.value)


# ---------------------------------------------------------------------------------------------
# paper
# ---------------------------------------------------------------------------------------------


def test_paper_layout_fixed_positions_and_cluster():
    lay = layout_of()
    np.testing.assert_array_equal(lay.bs_xy, [[-35.0, -35.0], [35.0, 35.0]])
    np.testing.assert_array_equal(lay.uav_start_xy, [[0.0, 35.0]])
    assert lay.clusters == ((0, 1),)
    assert (lay.num_cells, lay.num_edge_users, lay.num_users, lay.num_obstacles, lay.num_uavs) == (
        2,
        1,
        3,
        2,
        1,
    )
    assert lay.user_names == ["c0", "c1", "f0"]
    np.testing.assert_array_equal(lay.membership, [[True, True]])
    assert (lay.area_m, lay.cell_radius_m, lay.forbidden_radius_m) == (150.0, 30.0, 10.0)
    assert (lay.bs_height_m, lay.uav_height_m) == (25.0, 50.0)


@pytest.mark.parametrize("seed", range(20))
def test_paper_layout_draws_satisfy_the_model(seed):
    lay = layout_of({"scenario.layout_seed": seed})
    for i in range(2):  # centre user c_i inside its own cell
        assert np.linalg.norm(lay.center_xy[i] - lay.bs_xy[i]) <= 30.0
    # edge user outside every cell, inside A
    assert np.all(np.linalg.norm(lay.bs_xy - lay.edge_xy[0], axis=1) > 30.0)
    assert np.all(np.abs(lay.user_xy) <= 75.0) and np.all(np.abs(lay.obstacles_xy) <= 75.0)
    # UAV start clear of every forbidden disk
    assert np.all(np.linalg.norm(lay.obstacles_xy - lay.uav_start_xy[0], axis=1) >= 10.0)


def test_paper_layout_is_a_function_of_layout_seed():
    a, b = layout_of({"scenario.layout_seed": 4}), layout_of({"scenario.layout_seed": 4})
    c = layout_of({"scenario.layout_seed": 5})
    np.testing.assert_array_equal(a.user_xy, b.user_xy)
    np.testing.assert_array_equal(a.obstacles_xy, b.obstacles_xy)
    assert not np.array_equal(a.user_xy, c.user_xy)


def test_centre_users_are_area_uniform_in_their_disk():
    # uniform over the disk: (d / r)^2 ~ U(0, 1), mean 1/2, SE sqrt(1/12 / n)
    n = 300
    d2 = []
    for seed in range(n):
        lay = layout_of({"scenario.layout_seed": 1000 + seed})
        d2.append(np.sum((lay.center_xy[0] - lay.bs_xy[0]) ** 2) / 30.0**2)
    assert abs(np.mean(d2) - 0.5) < 4 * math.sqrt(1 / 12 / n)


def test_paper_layout_given_lists_replace_draws():
    lay = layout_of(
        {
            "scenario.edge_users": [[60.0, -60.0]],
            "scenario.obstacles": [[0.0, 0.0]],
            "scenario.center_users": [[-30.0, -30.0], [30.0, 30.0]],
        }
    )
    np.testing.assert_array_equal(lay.edge_xy, [[60.0, -60.0]])
    np.testing.assert_array_equal(lay.obstacles_xy, [[0.0, 0.0]])
    np.testing.assert_array_equal(lay.center_xy, [[-30.0, -30.0], [30.0, 30.0]])


def test_paper_layout_needs_two_cells_one_uav():
    assert "num_cells" in layout_error({"scenario.num_cells": 3})


# ---------------------------------------------------------------------------------------------
# explicit
# ---------------------------------------------------------------------------------------------


def test_explicit_layout_takes_every_position():
    lay = layout_of(layout_overrides(LAYOUT_C))
    np.testing.assert_array_equal(lay.bs_xy, LAYOUT_C["bs_positions"])
    np.testing.assert_array_equal(lay.center_xy, LAYOUT_C["center_users"])
    np.testing.assert_array_equal(lay.edge_xy, LAYOUT_C["edge_users"])
    np.testing.assert_array_equal(lay.obstacles_xy, LAYOUT_C["obstacles"])
    np.testing.assert_array_equal(lay.uav_start_xy, LAYOUT_C["uav_start"])
    assert lay.clusters == ((0, 1),)  # BSs paired in index order; BS 2 outside every cluster
    np.testing.assert_array_equal(lay.cluster_of_bs, [0, 0, -1])
    np.testing.assert_array_equal(lay.clustered_bs, [0, 1])
    assert lay.user_names == ["c0", "c1", "c2", "f0"]


def test_explicit_layout_ignores_layout_seed():
    a = layout_of({**layout_overrides(LAYOUT_A), "scenario.layout_seed": 1})
    b = layout_of({**layout_overrides(LAYOUT_A), "scenario.layout_seed": 2})
    np.testing.assert_array_equal(a.user_xy, b.user_xy)


def test_explicit_layout_with_given_clusters_and_no_obstacles():
    over = {**layout_overrides(LAYOUT_C), "scenario.clusters": [[0, 2]], "scenario.obstacles": []}
    lay = layout_of(over)
    assert lay.clusters == ((0, 2),) and lay.num_obstacles == 0


def test_explicit_layout_missing_list_names_key():
    over = layout_overrides(LAYOUT_A)
    del over["scenario.obstacles"]
    over["scenario.obstacles"] = None
    assert "scenario.obstacles" in layout_error(over)


def test_explicit_layout_count_mismatch_names_key():
    over = {**layout_overrides(LAYOUT_A), "scenario.num_cells": 3}
    msg = layout_error(over)
    assert "scenario.num_cells" in msg or "scenario.bs_positions" in msg
    over = {**layout_overrides(LAYOUT_A), "scenario.center_users": [[-40.0, -20.0]]}
    assert "scenario.center_users" in layout_error(over)
    over = {**layout_overrides(LAYOUT_A), "scenario.bs_positions": [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]}
    assert "scenario.bs_positions" in layout_error(over)


# ---------------------------------------------------------------------------------------------
# Layout.check, exact boundaries
# ---------------------------------------------------------------------------------------------


def with_(key: str, value) -> dict:
    return {**layout_overrides(LAYOUT_A), f"scenario.{key}": value}


def test_positions_on_area_boundary_are_legal_beyond_are_not():
    layout_of(with_("uav_start", [[75.0, -75.0]]))
    assert "scenario.uav_start[0]" in layout_error(with_("uav_start", [[75.5, 0.0]]))
    assert "scenario.obstacles[1]" in layout_error(with_("obstacles", [[-10.0, 10.0], [0.0, -80.0]]))
    assert "scenario.edge_users[0]" in layout_error(with_("edge_users", [[76.0, -40.0]]))
    msg = layout_error(with_("bs_positions", [[-35.0, -35.0], [35.0, 90.0]]))
    assert "scenario.bs_positions[1]" in msg


def test_centre_user_on_cell_edge_is_legal_outside_is_not():
    layout_of(with_("center_users", [[-35.0, -5.0], [30.0, 50.0]]))  # exactly r = 30 m
    msg = layout_error(with_("center_users", [[-35.0, -4.0], [30.0, 50.0]]))
    assert "scenario.center_users[0]" in msg


def test_edge_user_inside_or_on_a_cell_is_rejected():
    # outside every disk means strictly farther than r
    layout_of(with_("edge_users", [[35.0, 4.0]]))  # 31 m from BS 1
    assert "scenario.edge_users[0]" in layout_error(with_("edge_users", [[35.0, 5.0]]))  # 30 m
    assert "scenario.edge_users[0]" in layout_error(with_("edge_users", [[-30.0, -30.0]]))


def test_uav_start_at_d_min_is_legal_inside_is_not():
    layout_of(with_("uav_start", [[0.0, 10.0]]))  # 10 m from the obstacle at (-10, 10)
    msg = layout_error(with_("uav_start", [[-1.0, 10.0]]))
    assert "scenario.uav_start[0]" in msg and "forbidden" in msg


def test_uav_starts_closer_than_separation_are_rejected():
    over = {**layout_overrides(LAYOUT_C), "scenario.uav_start": [[-20.0, 30.0], [-16.0, 30.0]]}
    msg = layout_error(over)
    assert "scenario.uav_start[1]" in msg and "scenario.uav_separation_m" in msg
    over["scenario.uav_start"] = [[-20.0, 30.0], [-15.0, 30.0]]  # exactly 5 m
    layout_of(over)


@pytest.mark.parametrize("clusters", [[[0, 5]], [[0, 1], [1, 2]], [[]], [[0], [1]]])
def test_bad_clusters_name_scenario_clusters(clusters):
    over = {**layout_overrides(LAYOUT_C), "scenario.clusters": clusters}
    assert "scenario.clusters" in layout_error(over)


def test_too_many_edge_users_for_default_pairing():
    over = {**layout_overrides(LAYOUT_A), "scenario.edge_users": [[40.0, -40.0], [-40.0, 40.0]]}
    assert "scenario.clusters" in layout_error(over)


@pytest.mark.parametrize("layout", ["line", "hex"])
@pytest.mark.parametrize(
    "clusters, says",
    [([[0, 9]], "names BS 9"), ([[]], "is empty"), ([[0, 1], [1, 2]], "BS 1 is in clusters 0 and 1")],
)
def test_grid_layouts_check_given_clusters_before_placing_edge_users(layout, clusters, says):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the edge users used to be placed from a bad cluster
        msg = layout_error(
            {"scenario.layout": layout, "scenario.num_cells": 4, "scenario.clusters": clusters}
        )
    assert msg.startswith("scenario.clusters") and says in msg
