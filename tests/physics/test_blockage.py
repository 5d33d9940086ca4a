"""Cities and blockage: the slab test on hand-built cases, the ITU-R P.1410 city draw, blocked hop
statistics, no-fly buildings, and that without a city the simulator is what it was."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from reference_model import LAYOUT_A, layout_overrides

from marl_aris.config import load_config
from marl_aris.errors import ConfigError
from marl_aris.physics.blockage import (
    boxes_from_buildings,
    footprint_clearance2,
    pad_boxes,
    segments_blocked,
)
from marl_aris.physics.fading import steering_vector
from marl_aris.scenario.build import build_layout
from marl_aris.scenario.city import CITIES, draw_city, footprint_distance
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator

BOX = boxes_from_buildings(torch.tensor([[[0.0, 0.0, 10.0, 10.0, 20.0]]], dtype=torch.float64))
"""one building: footprint [-5, 5]^2, 20 m tall"""


def blocked(p0, p1, boxes=BOX) -> bool:
    t = lambda p: torch.tensor([[p]], dtype=torch.float64)  # noqa: E731
    return bool(segments_blocked(t(p0), t(p1), boxes)[0, 0])


@pytest.mark.parametrize(
    "p0, p1, expect",
    [
        ((-20, 0, 1), (20, 0, 1), True),  # through the walls at 1 m
        ((-20, 0, 30), (20, 0, 30), False),  # over the roof
        ((-20, 0, 0), (20, 0, 40), True),  # rising through the box
        ((-20, 0, 10), (20, 0, 30), True),  # enters a wall below the roof, leaves through it
        ((-20, 8, 1), (20, 8, 1), False),  # beside it
        ((-20, 5, 1), (20, 5, 1), False),  # grazing a wall is not blocked
        ((-20, -20, 0), (20, 20, 50), True),  # diagonal through the centre
        ((-30, 0, 0), (-6, 0, 50), False),  # ends before the wall
        ((0, 0, 50), (0, 0, 25), False),  # vertical, above the roof
        ((0, 0, 50), (0, 0, 10), True),  # vertical, down into the roof
        ((7, 0, 50), (7, 0, 0), False),  # vertical, beside the wall
        ((-20, 0, 20), (20, 0, 20), False),  # level with the roof (grazing)
        ((10, -20, 0), (-30, 40, 40), True),  # oblique, crosses the box low
    ],
)
def test_segment_against_one_box(p0, p1, expect):
    assert blocked(p0, p1) is expect
    assert blocked(p1, p0) is expect  # the test is symmetric


def test_padding_never_blocks_and_batches_are_independent():
    boxes = torch.stack([pad_boxes(BOX[0], 3), pad_boxes(BOX[0, :0], 3)])  # env 1: no building
    p0 = torch.tensor([[-20.0, 0.0, 1.0], [0.0, 0.0, 50.0]], dtype=torch.float64)
    p1 = torch.tensor([[20.0, 0.0, 1.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
    out = segments_blocked(p0.expand(2, 2, 3), p1.expand(2, 2, 3), boxes)
    assert out.tolist() == [[True, True], [False, False]]
    far = footprint_clearance2(torch.zeros(2, 1, 2, dtype=torch.float64), boxes)
    assert far[0, 0, 0] == 0 and far[:, :, 1:].min() > 1e12  # padding is far from everything


def test_footprint_clearance_is_the_distance_to_the_rectangle():
    xy = torch.tensor([[[0.0, 0.0], [8.0, 0.0], [8.0, 9.0], [-5.0, 2.0]]], dtype=torch.float64)
    d = footprint_clearance2(xy, BOX).sqrt()[0, :, 0]
    torch.testing.assert_close(d, torch.tensor([0.0, 3.0, 5.0, 0.0], dtype=torch.float64))


@pytest.mark.parametrize("name", sorted(CITIES))
def test_city_draw_follows_itu_p1410(name):
    """Over a large square the built-up fraction is alpha, the density beta per km^2, the
    heights Rayleigh(gamma) (mean gamma sqrt(pi / 2))."""
    p = CITIES[name]
    side = 3000.0
    b = draw_city(p, side, np.random.default_rng(3))
    inside = np.all(np.abs(b[:, :2]) < side / 2, axis=1)
    assert abs(inside.sum() / (side / 1000) ** 2 - p.beta) < 0.03 * p.beta
    lo = np.clip(b[:, :2] - b[:, 2:4] / 2, -side / 2, side / 2)
    hi = np.clip(b[:, :2] + b[:, 2:4] / 2, -side / 2, side / 2)
    built = np.prod(hi - lo, axis=1).sum() / side**2  # footprints clipped to the square
    assert abs(built - p.alpha) < 0.03 * p.alpha
    assert abs(b[:, 4].mean() - p.gamma_m * math.sqrt(math.pi / 2)) < 0.05 * p.gamma_m
    gaps = np.diff(np.unique(b[:, 0]))
    np.testing.assert_allclose(gaps, p.pitch_m)  # a regular grid
    # the offset is drawn: another seed shifts the grid
    assert not np.allclose(draw_city(p, side, np.random.default_rng(4))[0, :2], b[0, :2])


URBAN = {**layout_overrides(LAYOUT_A), "scenario.ris_elements": 8, "scenario.slots": 20}


def test_city_keeps_users_and_sites_clear_and_leaves_the_other_draws_alone():
    cfg = load_config("configs/default.yaml", {"scenario.city": "dense_urban"})
    plain = build_layout(load_config("configs/default.yaml").scenario)
    for seed in range(5):
        c = load_config(cfg, {"scenario.layout_seed": seed})
        lay = build_layout(c.scenario)
        ref = build_layout(load_config("configs/default.yaml", {"scenario.layout_seed": seed}).scenario)
        np.testing.assert_array_equal(lay.user_xy, ref.user_xy)
        np.testing.assert_array_equal(lay.obstacles_xy, ref.obstacles_xy)
        sites = np.concatenate([lay.user_xy, lay.bs_xy])
        assert lay.num_buildings > 0 and (footprint_distance(lay.buildings, sites) > 0).all()
    assert plain.num_buildings == 0


def test_given_buildings_are_checked():
    with pytest.raises(ConfigError, match=r"scenario.buildings\[0\].*stands on user f0"):
        build_layout(load_config(None, {**URBAN, "scenario.buildings": [[40, -40, 4, 4, 10]]}).scenario)
    with pytest.raises(ConfigError, match=r"scenario.buildings\[1\]: expected \[x, y, width"):
        load_config(None, {**URBAN, "scenario.buildings": [[20, 0, 4, 4, 10], [1, 2, 3]]})
    with pytest.raises(ConfigError, match=r"scenario.buildings\[0\].*must be finite and > 0"):
        load_config(None, {**URBAN, "scenario.buildings": [[20, 0, 4, -4, 10]]})
    with pytest.raises(ConfigError, match="UAV start"):
        build_layout(load_config(None, {**URBAN, "scenario.buildings": [[0, 40, 4, 4, 60]]}).scenario)
    with pytest.raises(ConfigError, match="channel.nlos_excess_db"):
        load_config(None, {**URBAN, "scenario.buildings": [[20, 0, 4, 4, 10]], "channel.blockage": True})


WALL = [20.0, -2.5, 6.0, 6.0, 40.0]
"""a 40 m building halfway between the UAV start (0, 35, 50) and edge user f0 (40, -40, 0)"""


def test_a_building_blocks_the_hop_behind_it():
    cfg = load_config(
        None, {**URBAN, "scenario.buildings": [WALL], "scenario.city": "urban", "channel.blockage": True}
    )
    sim = BatchedSimulator(cfg, 2, seed=0)
    out = sim.step(Action(sim.hover(), torch.zeros(2, 1, 8), torch.full((2, 2), 0.7)))
    ch = out.channels
    assert ch.blocked_ru[:, 0].tolist() == [[False, False, True]] * 2  # c0, c1 clear, f0 blocked
    assert not ch.blocked_br.any()
    # the blocked hop's scale: sqrt(eta rho0 d^-alpha), eta = 20 dB for urban
    d = math.dist((0, 35, 50), (40, -40, 0))
    want = math.sqrt(1e-3 * d**-2.2 * 10 ** (-20 / 10))
    assert ch.scale_ru[0, 0, 2].item() == pytest.approx(want, rel=1e-5)


def test_blocked_hop_is_rayleigh_with_the_nlos_loss():
    """E h = 0 on the blocked hop (no line-of-sight mean), E|h_k|^2 = rho0 d^-alpha eta; the
    clear hop keeps eq. 2's mean sqrt(beta kappa / (1 + kappa)) a(w)."""
    n = 20_000
    cfg = load_config(
        None,
        {
            **URBAN,
            "scenario.buildings": [WALL],
            "channel.blockage": True,
            "channel.nlos_excess_db": 10.0,
            "channel.dtype": "complex128",
        },
    )
    sim = BatchedSimulator(cfg, n, seed=1)
    ch = sim.step(
        Action(sim.hover(), torch.zeros(n, 1, 8, dtype=torch.float64), torch.full((n, 2), 0.7))
    ).channels
    h = ch.g_ru * ch.scale_ru.unsqueeze(-1)  # [n, M, U, K]
    beta = (
        1e-3
        * torch.tensor(
            [math.dist((0, 35, 50), p) for p in [(-40, -20, 0), (30, 50, 0), (40, -40, 0)]],
            dtype=torch.float64,
        )
        ** -2.2
    )
    power = h.abs().square().mean(0)[0].mean(-1)  # [U]
    assert power[2].item() == pytest.approx(0.1 * beta[2].item(), rel=0.03)
    assert power[0].item() == pytest.approx(beta[0].item(), rel=0.03)
    mean = h.mean(0)[0]  # [U, K]
    assert mean[2].abs().max() < 4 * math.sqrt(0.1 * beta[2] / n)
    kappa = 10**0.3
    sin_w = ch.link_geometry[0][0, 0, sim.I :]
    los = math.sqrt(kappa / (1 + kappa)) * beta.sqrt().unsqueeze(-1) * steering_vector(sin_w, 8)
    assert (mean[0] - los[0]).abs().max() < 4 * math.sqrt(beta[0] / n)


def test_imperfect_csi_and_moving_users_work_with_blockage():
    cfg = load_config(
        None,
        {
            **URBAN,
            "scenario.buildings": [WALL],
            "channel.blockage": True,
            "scenario.city": "urban",
            "channel.csi_nmse_db": -10.0,
            "scenario.user_mobility": "random_walk",
            "scenario.user_speed_mps": 3.0,
        },
    )
    sim = BatchedSimulator(cfg, 3, seed=2)
    seen = []
    for _ in range(15):
        out = sim.step(Action(sim.hover(), sim.cophase, sim.lambda_search))
        est = out.channels.estimate
        assert est is not None and torch.equal(est.blocked_ru, out.channels.blocked_ru)
        assert torch.isfinite(out.rates).all()
        # re-tested at the users' current positions every slot
        torch.testing.assert_close(out.channels.blocked_ru, sim.blocked_hops(out.uav_xy)[..., sim.I :])
        seen.append(out.channels.blocked_ru[..., 2])
        # a walking user never enters a footprint
        assert (footprint_clearance2(out.user_xy, sim.boxes) > 0).all()
    assert torch.stack(seen).any()


def test_moves_into_a_tall_building_are_cancelled_and_flagged():
    tall = [0.0, 25.0, 6.0, 6.0, 80.0]  # footprint y in [22, 28]; d_min = 10 m: y >= 38 is clear
    cfg = load_config(
        None,
        {**URBAN, "scenario.buildings": [tall], "scenario.uav_start": [[0, 38.5]], "scenario.obstacles": []},
    )
    sim = BatchedSimulator(cfg, 1, seed=0)
    down = torch.tensor([[2]])
    out = sim.step(Action(down, torch.zeros(1, 1, 8), torch.full((1, 2), 0.7)))
    assert out.safety_violation.item() and out.uav_xy[0, 0].tolist() == [0.0, 38.5]
    assert not sim.legal_moves()[0, 0, 2] and sim.legal_moves()[0, 0, 3]
    low = load_config(cfg, {"scenario.buildings": [[0.0, 25.0, 6.0, 6.0, 30.0]]})
    sim = BatchedSimulator(low, 1, seed=0)  # below the UAV altitude: flown over
    out = sim.step(Action(down, torch.zeros(1, 1, 8), torch.full((1, 2), 0.7)))
    assert not out.safety_violation.item() and out.uav_xy[0, 0].tolist() == [0.0, 37.5]


def test_no_blockage_draws_what_no_city_draws():
    """A city without ``channel.blockage`` (and no building as tall as the UAV altitude) changes
    no channel: the same draws, rates and reward as ``city: none``."""
    base = load_config("configs/default.yaml", {"scenario.ris_elements": 8, "scenario.slots": 5})
    city = load_config(base, {"scenario.city": "urban"})
    outs = []
    for c in (base, city):
        sim = BatchedSimulator(c, 3, seed=5)
        assert (sim.no_fly[..., 5] == 0).all()  # no building as tall as the UAV altitude
        outs.append([sim.step(Action(sim.hover(), sim.cophase, sim.lambda_search)) for _ in range(3)])
    for a, b in zip(*outs):
        assert torch.equal(a.rates, b.rates) and torch.equal(a.reward, b.reward)
        assert a.channels.blocked_ru is None and b.channels.blocked_ru is None


def test_resampled_cities_differ_per_environment_and_fit_the_capacity():
    cfg = load_config(
        "configs/hex8_uav3.yaml",
        {
            "scenario.city": "urban",
            "channel.blockage": True,
            "scenario.resample_layout": True,
            "scenario.ris_elements": 8,
        },
    )
    sim = BatchedSimulator(cfg, 3, seed=0, per_env_rng=True)
    real = sim.boxes[..., 5] > 0
    assert real.sum(1).min() > 10 and not torch.equal(sim.boxes[0], sim.boxes[1])
    out = sim.step(Action(sim.hover(), sim.cophase, sim.lambda_search))
    assert out.channels.blocked_ru.any() and not out.channels.blocked_ru.all()


def test_a_city_too_large_is_a_config_error():
    with pytest.raises(ConfigError, match="scenario.city 'suburban' over a 20000 m area"):
        build_layout(
            load_config(
                "configs/default.yaml", {"scenario.city": "suburban", "scenario.area_m": 20000.0}
            ).scenario
        )


@pytest.mark.parametrize(
    "urban, base, paper_size",
    [
        ("configs/urban.yaml", "configs/default.yaml", True),
        ("configs/urban_hex8_uav3.yaml", "configs/hex8_uav3.yaml", False),
    ],
)
def test_urban_configs_are_their_base_in_an_urban_city(urban, base, paper_size):
    from marl_aris.config.learner import URBAN_LEARNER, URBAN_PAPER_LEARNER
    from marl_aris.config.loader import config_to_dict

    got, want = config_to_dict(load_config(urban)), config_to_dict(load_config(base))
    # the urban learner's keys that differ from the base's (the multi-UAV base has some already;
    # the paper-size one runs all epochs, default.yaml's KL early stopping leaves the moves
    # untrained, and in a city the path is what it has to learn: docs/learner.md; at the paper
    # size its moves start on the edge-user path: docs/urban.md)
    keys = {**URBAN_LEARNER, **(URBAN_PAPER_LEARNER if paper_size else {})}
    learner = {k: v for k, v in keys.items() if want[k.split(".")[0]][k.split(".")[1]] != v}
    diff = {f"{s}.{k}": v for s in got for k, v in got[s].items() if want[s][k] != v}
    assert diff == {
        "scenario.city": "urban",
        "scenario.resample_layout": True,
        "channel.blockage": True,
        "agents.obs_buildings": 8,
        "agents.state_city_grid": 16,
        **learner,
    }


def test_buildings_far_beyond_any_cell_are_refused():
    with pytest.raises(ConfigError, match=r"scenario.buildings\[0\]: must be within"):
        load_config(None, {**URBAN, "scenario.buildings": [[1e300, 0, 4, 4, 10]]})


def test_top_down_frames_draw_the_footprints():
    from marl_aris.record import style
    from marl_aris.record.frame import FrameRenderer

    cfg = load_config(None, {**URBAN, "scenario.buildings": [WALL, [-50.0, 60.0, 8.0, 8.0, 70.0]]})
    sim = BatchedSimulator(cfg, 1, seed=0)
    renderer = FrameRenderer(sim)
    renderer.reset()
    image = renderer.frame()
    for (x, y, *_), color in [(WALL, style.BUILDING_COLOR), ([-50.0, 60.0], style.NO_FLY_BUILDING_COLOR)]:
        col, row = np.rint(renderer._canvas.to_px(np.array([x + 1.5, y - 1.5]))).astype(int)
        assert tuple(image[row, col]) == color
