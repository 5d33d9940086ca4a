"""Moving users (``scenario.user_mobility: random_walk``): kinematics, regions, seeding, the
channels and observations that follow them, and that standing users are today's simulator."""

from __future__ import annotations

import math

import pytest
import torch
from reference_model import LAYOUT_A, LAYOUT_C, layout_overrides

from marl_aris.config import load_config
from marl_aris.physics.mobility import in_user_region, move_users, random_headings
from marl_aris.sim.action import Action
from marl_aris.sim.observations import joint_state
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.task import Task

WALK = {"scenario.user_mobility": "random_walk", "scenario.user_speed_mps": 2.0}


def make(overrides=None, n=4, seed=0, base=LAYOUT_A, **kwargs) -> BatchedSimulator:
    over = {**layout_overrides(base), "scenario.ris_elements": 6, "scenario.slots": 60}
    over.update(overrides or {})
    return BatchedSimulator(load_config(None, over), num_envs=n, seed=seed, **kwargs)


def walk(sim: BatchedSimulator, slots: int) -> torch.Tensor:
    """``[slots + 1, N, U, 2]`` user positions over ``slots`` hovering slots."""
    theta = torch.zeros(sim.num_envs, sim.M, sim.K)
    lam = torch.full((sim.num_envs, sim.I), 0.7)
    xs = [sim.user_xy.clone()]
    for _ in range(slots):
        sim.step(Action(sim.hover(), theta, lam))
        xs.append(sim.user_xy.clone())
    return torch.stack(xs)


def test_headings_are_unit_vectors_of_uniform_angle():
    z = torch.randn(100_000, dtype=torch.complex128, generator=torch.Generator().manual_seed(0))
    h = random_headings(z)
    torch.testing.assert_close(h.norm(dim=-1), torch.ones(len(z), dtype=torch.float64))
    angle = torch.atan2(h[:, 1], h[:, 0])
    counts = torch.histc(angle, bins=8, min=-math.pi, max=math.pi)
    assert (counts / len(z) - 1 / 8).abs().max() < 0.01


def test_move_users_steps_at_speed_and_cancels_steps_out_of_the_region():
    bs = torch.tensor([[[0.0, 0.0]]])
    home = torch.tensor([[[0.0, 0.0], [40.0, 0.0]]])  # centre user at the BS, edge user at 40 m
    xy = torch.tensor([[[29.5, 0.0], [40.0, 0.0]]])
    east = torch.tensor([[[1.0, 0.0], [1.0, 0.0]]])
    west = -east
    # centre user: 29.5 + 1 > r = 30 leaves its cell (cancelled); edge user: 41 is fine
    assert move_users(xy, east, 1.0, bs, home, 30.0, 75.0).tolist() == [[[29.5, 0.0], [41.0, 0.0]]]
    # west: centre user fine; edge user at 39 is still outside the cell and within r of home
    assert move_users(xy, west, 1.0, bs, home, 30.0, 75.0).tolist() == [[[28.5, 0.0], [39.0, 0.0]]]
    # edge user into the cell (30 - 0.5 < r): cancelled
    near = torch.tensor([[[0.0, 0.0], [30.5, 0.0]]])
    assert move_users(near, west, 1.0, bs, home, 30.0, 75.0)[0, 1].tolist() == [30.5, 0.0]
    # the area is closed at L/2, and an edge user stays within r of its start
    far, home60 = torch.tensor([[[0.0, 0.0], [70.0, 0.0]]]), torch.tensor([[[0.0, 0.0], [60.0, 0.0]]])
    assert move_users(far, east, 5.0, bs, home60, 30.0, 75.0)[0, 1].tolist() == [75.0, 0.0]
    assert move_users(far, east, 6.0, bs, home60, 30.0, 75.0)[0, 1].tolist() == [70.0, 0.0]
    assert move_users(far, east, 5.0, bs, home, 30.0, 75.0)[0, 1].tolist() == [70.0, 0.0]


@pytest.mark.parametrize("base", [LAYOUT_A, LAYOUT_C])
def test_users_walk_at_their_speed_and_stay_in_their_regions(base):
    sim = make(WALK, base=base)
    xs = walk(sim, 60)
    step = (xs[1:] - xs[:-1]).norm(dim=-1)  # [T, N, U]
    moved = step > 0
    torch.testing.assert_close(step[moved], torch.full_like(step[moved], 2.0))  # v * dt
    assert moved.float().mean() > 0.8  # most steps stay inside the region
    r, half = sim.cfg.scenario.cell_radius_m, sim.half_area_m
    for x in xs:
        assert in_user_region(x, sim.bs_xy, sim.user_home_xy, r, half).all()
    # the centre user of cell i stays inside cell i, edge users outside every cell
    d = (xs[:, :, : sim.I] - sim.bs_xy).norm(dim=-1)
    assert (d <= r + 1e-4).all()
    de = (xs[:, :, sim.I :].unsqueeze(3) - sim.bs_xy.unsqueeze(2)).norm(dim=-1)
    assert (de > r - 1e-4).all()
    # a random walk: displacement after T slots ~ sqrt(T) steps, not T steps
    assert (xs[-1] - xs[0]).norm(dim=-1).mean() < 0.5 * 60 * 2.0


def test_speed_and_slot_duration_set_the_step():
    sim = make({**WALK, "scenario.user_speed_mps": 1.5, "scenario.slot_duration_s": 0.5})
    step = (walk(sim, 10).diff(dim=0)).norm(dim=-1)
    torch.testing.assert_close(step[step > 0], torch.full_like(step[step > 0], 0.75))


def test_walks_are_seeded_reset_and_independent_of_the_channels():
    a, b, c = make(WALK, seed=3), make(WALK, seed=3), make(WALK, seed=4)
    xa, xb, xc = walk(a, 20), walk(b, 20), walk(c, 20)
    assert torch.equal(xa, xb) and not torch.equal(xa, xc)
    a.reset(seed=3)
    assert torch.equal(a.user_xy, a.user_home_xy)  # every episode starts at the layout
    assert torch.equal(walk(a, 20), xa)
    # the CSI setting does not change the walk (streams of their own)
    d = make({**WALK, "channel.csi_nmse_db": -10.0}, seed=3)
    assert torch.equal(walk(d, 20), xa)


def test_per_env_walk_env_j_equals_single_env_seeded_seed_plus_j():
    batch = make(WALK, n=3, seed=5, per_env_rng=True)
    single = make(WALK, n=1, seed=7, per_env_rng=True)
    assert torch.equal(walk(batch, 15)[:, 2], walk(single, 15)[:, 0])


def test_channels_follow_the_users():
    sim = make(WALK)
    walk(sim, 10)
    d = (
        (sim.bs_xy.unsqueeze(2) - sim.user_xy.unsqueeze(1)).square().sum(-1) + sim.layout.bs_height_m**2
    ).sqrt()
    expected = (sim.rho0 * d.pow(-sim._alpha_direct)).sqrt() * sim._direct_open
    torch.testing.assert_close(sim._direct_scale, expected)
    assert torch.equal(sim._far_xy[:, sim.I :], sim.user_xy)
    out = sim.step(Action(sim.hover(), torch.zeros(sim.num_envs, 1, sim.K), torch.full((4, 2), 0.7)))
    # the ARIS -> user scales are those of the users' new positions
    uav = torch.cat([out.uav_xy[..., :], torch.full((4, 1, 1), sim.cfg.scenario.uav_height_m)], -1)
    users = torch.cat([sim.user_xy, torch.zeros(4, sim.U, 1)], -1)
    d_ru = (uav.unsqueeze(2) - users.unsqueeze(1)).norm(dim=-1)
    beta = sim.rho0 * d_ru.pow(-sim.cfg.channel.alpha_ris) / (1 + sim.kappa)
    torch.testing.assert_close(out.channels.scale_ru, beta.sqrt())


def test_global_state_holds_the_user_positions_only_when_users_move():
    still, moving = make(), make(WALK)
    assert joint_state(still).shape[-1] == 9
    walk(moving, 5)
    s = joint_state(moving)
    assert s.shape[-1] == 9 + 2 * moving.U
    torch.testing.assert_close(s[:, 9:], (moving.user_xy / moving.half_area_m).reshape(4, -1))
    assert Task(moving.cfg, moving).groups["joint"].obs_dim == 9 + 2 * moving.U


def test_mobility_none_is_the_standing_simulator_bit_for_bit():
    """``none`` draws no headings and keeps the channel stream; speed is ignored."""
    a = make()
    b = make({"scenario.user_speed_mps": 7.0})
    assert a.user_noise is None and b.user_noise is None
    g = torch.Generator().manual_seed(1)
    for _ in range(5):
        move = torch.randint(0, 5, (4, 1), generator=g)
        theta = torch.rand(4, 1, 6, generator=g) * 6.0 - 3.0
        oa, ob = a.step(Action(move, theta, None)), b.step(Action(move, theta, None))
        assert torch.equal(oa.rates, ob.rates) and torch.equal(a.user_xy, a.user_home_xy)


def test_bad_mobility_keys_are_config_errors():
    from marl_aris.errors import ConfigError

    with pytest.raises(ConfigError, match="scenario.user_mobility"):
        load_config(None, {"scenario.user_mobility": "teleport"})
    with pytest.raises(ConfigError, match="scenario.user_speed_mps"):
        load_config(None, {"scenario.user_speed_mps": -1.0})
    with pytest.raises(ConfigError, match="scenario.slot_duration_s"):
        load_config(None, {"scenario.slot_duration_s": 0.0})
