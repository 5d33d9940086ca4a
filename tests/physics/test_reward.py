"""The shared reward of paper eq. 12 and its QoS indicator, on hand-picked rates.

r = R_sum (1 - sum_u zeta_u / |U|) - K_viol sum_m xi_m,  zeta_u = 1{R_u <= R_u^min}.
"""

from __future__ import annotations

import pytest
import torch

from marl_aris.physics.reward import qos_violations, reward

RATE_MIN = torch.tensor([0.5, 0.5, 0.2], dtype=torch.float64)  # c0, c1, f (paper Table I)


def r(x):
    return torch.tensor(x, dtype=torch.float64)


def test_qos_indicator_is_less_or_equal():
    # R_u = R_u^min counts as a violation (eq. 12 uses <=)
    rates = r([[0.5, 0.50001, 0.2], [0.49, 3.0, 0.19], [1.0, 1.0, 1.0]])
    assert qos_violations(rates, RATE_MIN).tolist() == [
        [True, False, True],
        [True, False, True],
        [False, False, False],
    ]


@pytest.mark.parametrize(
    "rates, xi, expected",
    [
        ([1.0, 2.0, 0.3], [False], 3.3),  # no violation: the sum rate
        ([1.0, 0.5, 0.3], [False], 1.8 * (1 - 1 / 3)),  # c1 at its limit: 1.2
        ([0.4, 0.5, 0.3], [False], 1.2 * (1 - 2 / 3)),  # two violations: 0.4
        ([0.1, 0.2, 0.1], [False], 0.0),  # every user violated
        ([1.0, 2.0, 0.3], [True], 3.3 - 7.0),  # safety penalty K_viol = 7
        ([1.0, 0.5, 0.3], [True], 1.2 - 7.0),
    ],
)
def test_reward_eq12_by_hand(rates, xi, expected):
    value, zeta = reward(r(rates), RATE_MIN, torch.tensor(xi), 7.0)
    assert value.item() == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert zeta.tolist() == [x <= m for x, m in zip(rates, RATE_MIN.tolist())]


def test_reward_penalty_per_uav_and_batched():
    rates = r([[1.0, 2.0, 0.3], [1.0, 2.0, 0.3], [1.0, 2.0, 0.3]])
    xi = torch.tensor([[False, False], [True, False], [True, True]])
    value, _ = reward(rates, RATE_MIN, xi, 7.0)
    torch.testing.assert_close(value, r([3.3, 3.3 - 7.0, 3.3 - 14.0]))
    value, _ = reward(rates, RATE_MIN, xi, 2.5)
    torch.testing.assert_close(value, r([3.3, 0.8, -1.7]))


def test_reward_with_more_users_uses_fraction_of_users():
    # I = 3, F = 2: |U| = 5; two violations -> factor 3/5
    rates = r([2.0, 0.3, 1.0, 0.1, 0.6])
    rate_min = r([0.5, 0.5, 0.5, 0.2, 0.2])
    value, zeta = reward(rates, rate_min, torch.tensor([False]), 7.0)
    assert zeta.tolist() == [False, True, False, True, False]
    assert value.item() == pytest.approx(4.0 * 3 / 5)
