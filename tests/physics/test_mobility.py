"""UAV moves and safety constraints on exact geometric cases (paper constraints 10b-10c, Alg. 1).

A = [-L/2, L/2]^2 is closed (|x| = L/2 is legal); the forbidden disk is open (distance exactly
d_min is legal); for M > 1 UAVs keep at least ``uav_separation_m`` apart. A cancelled move leaves
the UAV in place and sets xi_m = 1; hover is never flagged.
"""

from __future__ import annotations

import pytest
import torch
from reference_model import LAYOUT_A, LAYOUT_C, layout_overrides

from marl_aris.config import load_config
from marl_aris.physics.mobility import HOVER, MOVES, apply_moves
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator

LEFT, RIGHT, DOWN, UP = 0, 1, 2, 3
NO_OBSTACLES = torch.zeros(1, 0, 2)


def move(pos, action, obstacles=NO_OBSTACLES, step=1.0, half=75.0, d_min=10.0, sep=5.0, dtype=torch.float32):
    """One UAV set in one environment: ``pos`` [[x, y], ...], ``action`` [a, ...]."""
    p = torch.tensor([pos], dtype=dtype)
    a = torch.tensor([action], dtype=torch.long)
    new, violated = apply_moves(p, a, step, half, obstacles.to(dtype), d_min, sep)
    return new[0].tolist(), violated[0].tolist()


def obstacles(*xy):
    return torch.tensor([list(xy)], dtype=torch.float32)


def test_move_table_is_papers_left_right_down_up_hover():
    assert MOVES == ((-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0), (0.0, 0.0))
    assert HOVER == 4


@pytest.mark.parametrize(
    "action, expected",
    [
        (LEFT, [9.0, -3.0]),
        (RIGHT, [11.0, -3.0]),
        (DOWN, [10.0, -4.0]),
        (UP, [10.0, -2.0]),
        (HOVER, [10.0, -3.0]),
    ],
)
def test_free_moves(action, expected):
    assert move([[10.0, -3.0]], [action]) == ([expected], [False])


def test_step_m_scales_the_move():
    assert move([[0.0, 0.0]], [UP], step=2.5) == ([[0.0, 2.5]], [False])


@pytest.mark.parametrize(
    "start, action", [([74.0, 0.0], RIGHT), ([-74.0, 5.0], LEFT), ([3.0, 74.0], UP), ([3.0, -74.0], DOWN)]
)
def test_move_onto_area_boundary_is_legal(start, action):
    new, flag = move([start], [action])
    assert flag == [False]
    assert max(abs(v) for v in new[0]) == 75.0


@pytest.mark.parametrize(
    "start, action",
    [
        ([75.0, 0.0], RIGHT),
        ([-75.0, 5.0], LEFT),
        ([3.0, 75.0], UP),
        ([3.0, -75.0], DOWN),
        ([74.5, 75.0], RIGHT),
    ],
)
def test_move_out_of_area_is_cancelled_and_flagged(start, action):
    assert move([start], [action]) == ([start], [True])


def test_moves_along_the_boundary_stay_legal():
    assert move([[75.0, 75.0]], [LEFT]) == ([[74.0, 75.0]], [False])
    assert move([[75.0, 75.0]], [DOWN]) == ([[75.0, 74.0]], [False])


def test_move_to_exactly_d_min_from_obstacle_is_legal():
    obs = obstacles((0.0, 0.0))
    assert move([[11.0, 0.0]], [LEFT], obs) == ([[10.0, 0.0]], [False])
    # 6^2 + 8^2 = 10^2: the diagonal case, exact in float32
    assert move([[6.0, 9.0]], [DOWN], obs) == ([[6.0, 8.0]], [False])


def test_move_into_forbidden_disk_is_cancelled_and_flagged():
    obs = obstacles((0.0, 0.0))
    assert move([[10.0, 0.0]], [LEFT], obs) == ([[10.0, 0.0]], [True])
    # (5, 8) is sqrt(89) < 10 m from the obstacle
    assert move([[6.0, 8.0]], [LEFT], obs) == ([[6.0, 8.0]], [True])
    # a second obstacle elsewhere: the nearest one decides
    two = torch.tensor([[[40.0, 40.0], [0.0, -20.0]]])
    assert move([[0.0, -9.0]], [DOWN], two) == ([[0.0, -10.0]], [False])  # exactly d_min
    assert move([[0.0, -10.0]], [DOWN], two) == ([[0.0, -10.0]], [True])
    assert move([[0.0, -10.0]], [UP], two) == ([[0.0, -9.0]], [False])


def test_forbidden_disk_is_horizontal_whatever_the_heights():
    # d_min applies to the ground-plane distance (the zone is a disk), not the 3-D one
    obs = obstacles((30.0, 30.0))
    assert move([[30.0, 41.0]], [DOWN], obs) == ([[30.0, 40.0]], [False])
    assert move([[30.0, 40.0]], [DOWN], obs) == ([[30.0, 40.0]], [True])


def test_hover_is_never_flagged_even_in_illegal_places():
    obs = obstacles((0.0, 0.0))
    assert move([[0.0, 3.0]], [HOVER], obs) == ([[0.0, 3.0]], [False])
    assert move([[80.0, 0.0]], [HOVER]) == ([[80.0, 0.0]], [False])


def test_leaving_forbidden_disk_is_still_checked_at_the_new_position():
    # a UAV already inside (only possible by construction) may not make a move that stays inside
    obs = obstacles((0.0, 0.0))
    assert move([[0.0, 3.0]], [UP], obs) == ([[0.0, 3.0]], [True])


# ---------------------------------------------------------------------------------------------
# M = 2: separation
# ---------------------------------------------------------------------------------------------


def test_two_uavs_move_to_exactly_separation_is_legal():
    assert move([[0.0, 0.0], [6.0, 0.0]], [RIGHT, HOVER]) == ([[1.0, 0.0], [6.0, 0.0]], [False, False])


def test_two_uavs_move_closer_than_separation_is_cancelled():
    assert move([[0.0, 0.0], [5.0, 0.0]], [RIGHT, HOVER]) == ([[0.0, 0.0], [5.0, 0.0]], [True, False])


def test_two_uavs_moving_toward_each_other():
    # 7 m apart, both close in: proposals 5 m apart -> legal
    assert move([[0.0, 0.0], [7.0, 0.0]], [RIGHT, LEFT]) == ([[1.0, 0.0], [6.0, 0.0]], [False, False])
    # 6 m apart: proposals 4 m apart -> both cancelled
    assert move([[0.0, 0.0], [6.0, 0.0]], [RIGHT, LEFT]) == ([[0.0, 0.0], [6.0, 0.0]], [True, True])


def test_separation_rule_does_not_depend_on_uav_order():
    cases = [
        ([[0.0, 0.0], [6.0, 0.0]], [RIGHT, LEFT]),
        ([[0.0, 0.0], [5.0, 0.0]], [RIGHT, HOVER]),
        ([[0.0, 0.0], [0.0, 6.0]], [UP, RIGHT]),
        ([[0.0, 0.0], [7.0, 0.0]], [RIGHT, RIGHT]),
    ]
    for pos, act in cases:
        new, flag = move(pos, act)
        new_r, flag_r = move(pos[::-1], act[::-1])
        assert new_r == new[::-1] and flag_r == flag[::-1]


def test_following_uav_keeps_separation():
    # leader moves away, follower moves into the gap: 5 m from the leader's current position -> ok
    assert move([[0.0, 0.0], [6.0, 0.0]], [RIGHT, RIGHT]) == ([[1.0, 0.0], [7.0, 0.0]], [False, False])


def test_batched_environments_are_independent():
    pos = torch.tensor([[[74.0, 0.0]], [[75.0, 0.0]], [[11.0, 0.0]], [[10.0, 0.0]]])
    act = torch.tensor([[RIGHT], [RIGHT], [LEFT], [LEFT]])
    obs = torch.tensor([[[0.0, 0.0]]]).expand(4, 1, 2)
    new, violated = apply_moves(pos, act, 1.0, 75.0, obs, 10.0, 5.0)
    assert violated[:, 0].tolist() == [False, True, False, True]
    assert new[:, 0].tolist() == [[75.0, 0.0], [75.0, 0.0], [10.0, 0.0], [10.0, 0.0]]


# ---------------------------------------------------------------------------------------------
# through the simulator: the flag reaches the reward
# ---------------------------------------------------------------------------------------------


def test_simulator_cancels_flags_and_penalises_a_move_into_forbidden_disk():
    # LAYOUT_A obstacle at (-10, 10); put the UAV 10 m east of it and move left
    cfg = load_config(
        None, {**layout_overrides(LAYOUT_A), "scenario.uav_start": [[0.0, 10.0]], "scenario.ris_elements": 4}
    )
    sim = BatchedSimulator(cfg, num_envs=2, seed=0, prefetch=False)
    theta = torch.zeros(2, 1, 4)
    lam = torch.full((2, 2), 0.8)
    out = sim.step(Action(torch.tensor([[LEFT], [RIGHT]]), theta, lam))
    assert out.safety_violation[:, 0].tolist() == [True, False]
    assert out.uav_xy[:, 0].tolist() == [[0.0, 10.0], [1.0, 10.0]]
    qos = 1 - out.qos_violation.float().mean(-1)
    torch.testing.assert_close(out.reward, out.sum_rate * qos - 7.0 * torch.tensor([1.0, 0.0]))
    # the flag is per slot: hovering next slot clears it
    out = sim.step(Action(sim.hover(), theta, lam))
    assert not out.safety_violation.any()


def test_simulator_two_uavs_separation_and_trajectory_hover():
    cfg = load_config(
        None,
        {
            **layout_overrides(LAYOUT_C),
            "scenario.ris_elements": 2,
            "scenario.uav_start": [[0.0, 30.0], [5.0, 30.0]],
        },
    )
    sim = BatchedSimulator(cfg, num_envs=1, seed=0, prefetch=False)
    out = sim.step(Action(torch.tensor([[RIGHT, LEFT]]), torch.zeros(1, 2, 2), torch.full((1, 3), 0.8)))
    assert out.safety_violation.tolist() == [[True, True]]
    # reward penalty counts each UAV: 2 K_viol
    qos = 1 - out.qos_violation.float().mean(-1)
    torch.testing.assert_close(out.reward, out.sum_rate * qos - 14.0)
    cfg_h = load_config(cfg, {"agents.trajectory": "hover"})
    sim_h = BatchedSimulator(cfg_h, num_envs=1, seed=0, prefetch=False)
    out = sim_h.step(Action(torch.tensor([[RIGHT, LEFT]]), torch.zeros(1, 2, 2), torch.full((1, 3), 0.8)))
    assert not out.safety_violation.any()
    assert out.uav_xy[0].tolist() == [[0.0, 30.0], [5.0, 30.0]]
