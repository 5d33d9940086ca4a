"""BatchedSimulator: seeding, prefetch, RNG state, truncation, phase modes, RIS switch, layouts,
and one slot's rates recomputed here from the slot's CSI (paper eqs. 4-9, 12)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from reference_model import LAYOUT_A, LAYOUT_C, layout_overrides

from marl_aris.config import load_config
from marl_aris.physics.mobility import HOVER
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator


def make(overrides=None, n=3, seed=0, base=LAYOUT_A, **kwargs) -> BatchedSimulator:
    over = {**layout_overrides(base), "scenario.ris_elements": 6, "scenario.slots": 10}
    over.update(overrides or {})
    return BatchedSimulator(load_config(None, over), num_envs=n, seed=seed, **kwargs)


def actions(sim: BatchedSimulator, slot: int) -> Action:
    """Deterministic per-slot actions: a move pattern, phases and lambdas."""
    g = torch.Generator().manual_seed(100 + slot)
    move = torch.randint(0, 5, (sim.num_envs, sim.M), generator=g)
    theta = (torch.rand(sim.num_envs, sim.M, sim.K, generator=g) * 2 - 1) * math.pi
    lam = 0.5 + 0.5 * torch.rand(sim.num_envs, sim.I, generator=g)
    return Action(move, theta, lam)


def run(sim: BatchedSimulator, slots: int, start: int = 0):
    outs = []
    for s in range(start, start + slots):
        out = sim.step(actions(sim, s))
        outs.append(
            (out.rates.clone(), out.reward.clone(), out.uav_xy.clone(), out.channels.h_direct.clone())
        )
    return outs


def same(a, b) -> bool:
    return all(torch.equal(x, y) for pa, pb in zip(a, b) for x, y in zip(pa, pb))


# ---------------------------------------------------------------------------------------------
# seeding and the noise stream
# ---------------------------------------------------------------------------------------------


def test_same_seed_same_outputs_different_seed_different():
    a, b, c = make(seed=1), make(seed=1), make(seed=2)
    ra, rb, rc = run(a, 4), run(b, 4), run(c, 4)
    assert same(ra, rb)
    assert not torch.equal(ra[0][0], rc[0][0])
    for s in (a, b, c):
        s.close()


def test_reset_with_seed_replays_the_episode():
    sim = make(seed=3)
    first = run(sim, 3)
    sim.reset(seed=3)
    assert same(first, run(sim, 3))


@pytest.mark.parametrize("per_env", [False, True])
def test_prefetch_on_off_gives_identical_stream(per_env):
    over = {"agents.phase_mode": "random"}  # uniform phases drawn from the stream too
    on = make(over, seed=5, prefetch=True, per_env_rng=per_env)
    off = make(over, seed=5, prefetch=False, per_env_rng=per_env)
    r_on, r_off = run(on, 4), run(off, 4)
    assert same(r_on, r_off)
    on.reset(seed=9)
    off.reset(seed=9)
    assert same(run(on, 2), run(off, 2))
    on.close()


@pytest.mark.parametrize("prefetch", [False, True])
def test_rng_state_round_trip(prefetch):
    sim = make({"agents.phase_mode": "random"}, seed=4, prefetch=prefetch)
    run(sim, 2)
    state, pos = sim.rng_state(), sim.uav_xy.clone()
    ahead = run(sim, 3, start=2)
    sim.set_rng_state(state)
    sim.uav_xy = pos.clone()
    assert same(ahead, run(sim, 3, start=2))
    # into a fresh simulator built with another seed
    other = make({"agents.phase_mode": "random"}, seed=99, prefetch=prefetch)
    other.set_rng_state(state)
    other.uav_xy = pos.clone()
    assert same(ahead, run(other, 3, start=2))


@pytest.mark.parametrize("prefetch", [False, True])
def test_rng_state_round_trip_after_partial_per_env_reseed(prefetch):
    # per-env streams: reseeding one environment mid-stream, then checkpointing
    sim = make(seed=4, prefetch=prefetch, per_env_rng=True)
    run(sim, 2)
    sim.reset(seed=[50], env_ids=[1])
    state = sim.rng_state()
    ahead = run(sim, 2, start=2)
    sim.set_rng_state(state)
    again = run(sim, 2, start=2)
    # fading draws (h_direct) are a pure function of the stream
    for (_, _, _, h1), (_, _, _, h2) in zip(ahead, again):
        assert torch.equal(h1, h2)


def test_per_env_rng_env_j_equals_single_env_seeded_seed_plus_j():
    batch = make(n=3, seed=10, per_env_rng=True, prefetch=False)
    hb = [batch.advance(batch.hover()).h_direct.clone() for _ in range(3)]
    for j in range(3):
        single = make(n=1, seed=10 + j, per_env_rng=True, prefetch=False)
        for s in range(3):
            h = single.advance(single.hover()).h_direct
            assert torch.equal(h[0], hb[s][j])


def test_partial_reset_of_per_env_stream_only_changes_that_env():
    a = make(n=3, seed=0, per_env_rng=True, prefetch=False)
    b = make(n=3, seed=0, per_env_rng=True, prefetch=False)
    a.advance(a.hover())
    b.advance(b.hover())
    b.reset(seed=[77], env_ids=[2])
    ha, hb = a.advance(a.hover()).h_direct, b.advance(b.hover()).h_direct
    assert torch.equal(ha[:2], hb[:2]) and not torch.equal(ha[2], hb[2])
    fresh = make(n=1, seed=77, per_env_rng=True, prefetch=False)
    assert torch.equal(fresh.advance(fresh.hover()).h_direct[0], hb[2])


# ---------------------------------------------------------------------------------------------
# episode structure
# ---------------------------------------------------------------------------------------------


def test_truncation_at_T_and_reset():
    sim = make(n=2)  # T = 10
    for s in range(1, 11):
        out = sim.step(actions(sim, s))
        assert out.t.tolist() == [s, s]
        assert out.truncated.tolist() == [s >= 10] * 2
    sim.reset()
    np.testing.assert_array_equal(sim.uav_xy[:, 0].numpy(), [[0.0, 35.0]] * 2)
    out = sim.step(actions(sim, 0))
    assert out.t.tolist() == [1, 1] and not out.truncated.any()


def test_reset_env_ids_only_touches_those_envs():
    sim = make(n=3, prefetch=False)
    right = torch.full((3, 1), 1)
    for _ in range(3):
        sim.step(Action(right, torch.zeros(3, 1, 6), torch.full((3, 2), 0.8)))
    sim.reset(env_ids=[1])
    assert sim.t.tolist() == [3, 0, 3]
    assert sim.uav_xy[:, 0].tolist() == [[3.0, 35.0], [0.0, 35.0], [3.0, 35.0]]


def test_lambda_of_unclustered_bs_is_zero_and_state_is_kept():
    sim = make(n=2, base=LAYOUT_C)
    out = sim.step(Action(sim.hover(), torch.zeros(2, 2, 6), torch.tensor([[0.6, 0.7, 0.9]] * 2)))
    torch.testing.assert_close(out.lam, torch.tensor([[0.6, 0.7, 0.0]] * 2))
    assert torch.equal(sim.lam, out.lam) and torch.equal(sim.rates, out.rates)


# ---------------------------------------------------------------------------------------------
# phase modes, quantisation, RIS switch
# ---------------------------------------------------------------------------------------------


def test_learned_phases_used_as_given_and_required():
    sim = make(n=2)
    _, theta, lam = actions(sim, 0)
    out = sim.step(Action(sim.hover(), theta, lam))
    torch.testing.assert_close(out.theta, theta)
    with pytest.raises(ValueError):
        sim.step(Action(sim.hover(), None, lam))


def test_random_phase_mode_uses_stream_uniforms_and_ignores_theta():
    sim = make({"agents.phase_mode": "random"}, n=400)
    out = sim.step(Action(sim.hover(), torch.zeros(400, 1, 6), torch.full((400, 2), 0.8)))
    assert torch.equal(out.theta, out.channels.uniform_phase)
    th = out.theta.flatten()
    assert th.min() >= -math.pi and th.max() < math.pi
    # uniform on [-pi, pi): mean 0 (SE pi / sqrt(3 n)), E cos = 0
    n = th.numel()
    assert abs(th.mean().item()) < 4 * math.pi / math.sqrt(3 * n)
    assert abs(th.cos().mean().item()) < 4 * math.sqrt(0.5 / n)


def test_closed_form_phase_mode_is_cophasing_of_the_slot():
    sim = make({"agents.phase_mode": "closed_form"}, n=4)
    out = sim.step(Action(sim.hover(), torch.zeros(4, 1, 6), torch.full((4, 2), 0.8)))
    torch.testing.assert_close(out.theta, sim.cophase(out.channels))
    # co-phasing beats the zero phases for the edge user's JT signal
    g_cf, _ = sim.gains(out.channels, out.theta)
    g_0, _ = sim.gains(out.channels, torch.zeros(4, 1, 6))
    assert torch.all(g_cf[:, :, 2].sum(-1) >= g_0[:, :, 2].sum(-1))


def test_callable_phases_receive_the_slot_channels():
    sim = make(n=2)
    seen = []

    def policy(ch):
        seen.append(ch)
        return torch.full((2, 1, 6), 0.5)

    out = sim.step(Action(sim.hover(), policy, torch.full((2, 2), 0.8)))
    assert seen[0] is out.channels
    torch.testing.assert_close(out.theta, torch.full((2, 1, 6), 0.5))


def test_phase_bits_quantise_applied_phases():
    sim = make({"channel.phase_bits": 2}, n=2)
    _, theta, lam = actions(sim, 0)
    out = sim.step(Action(sim.hover(), theta, lam))
    levels = (out.theta + math.pi) / (math.pi / 2)
    torch.testing.assert_close(levels, levels.round())


def test_hover_trajectory_ignores_moves():
    sim = make({"agents.trajectory": "hover"}, n=2)
    for s in range(3):
        out = sim.step(Action(torch.full((2, 1), 1), *actions(sim, s)[1:]))
    assert out.uav_xy[:, 0].tolist() == [[0.0, 35.0]] * 2


def test_ris_false_removes_reflection():
    sim = make({"system.ris": False}, n=3)
    out = sim.step(Action(sim.hover(), None, torch.full((3, 2), 0.8)))
    assert out.channels.g_br is None and out.channels.g_ru is None
    h = out.channels.h_direct
    g = h.abs() ** 2
    # edge links blocked and no RIS: nothing reaches the edge user
    assert torch.all(out.rates[:, 2] == 0)
    inv_rho = sim.inv_rho
    r_c0 = torch.log2(1 + 0.2 * g[:, 0, 0] / (g[:, 1, 0] + inv_rho))
    torch.testing.assert_close(out.rates[:, 0], r_c0)


def test_ris_false_with_open_edge_links_gives_direct_edge_rate():
    sim = make({"system.ris": False, "channel.edge_direct_blocked": False}, n=3)
    out = sim.step(Action(sim.hover(), None, torch.full((3, 2), 0.8)))
    g = out.channels.h_direct.abs() ** 2
    inv = sim.inv_rho
    gamma_f = 0.8 * (g[:, 0, 2] + g[:, 1, 2]) / (0.2 * (g[:, 0, 2] + g[:, 1, 2]) + inv)
    torch.testing.assert_close(out.rates[:, 2], torch.log2(1 + gamma_f))


# ---------------------------------------------------------------------------------------------
# one slot recomputed from its CSI
# ---------------------------------------------------------------------------------------------


def recompute(sim, out, lam, via_ris=False, access="noma"):
    """Rates of the slot from its channels, by hand: H = h + sum_m h_mu^T Theta_m h_im."""
    ch = out.channels
    h = ch.h_direct.to(torch.complex128).numpy()
    g_br = (ch.g_br * ch.scale_br.unsqueeze(-1)).to(torch.complex128).numpy()  # [N, I, M, K]
    g_ru = (ch.g_ru * ch.scale_ru.unsqueeze(-1)).to(torch.complex128).numpy()  # [N, M, U, K]
    s = np.exp(1j * out.theta.double().numpy())  # [N, M, K]
    H = h + np.einsum("nimk,nmk,nmuk->niu", g_br, s, g_ru)
    G, Gi = np.abs(H) ** 2, np.abs(H if via_ris else h) ** 2
    I, inv = sim.I, sim.inv_rho
    clusters = [list(c) for c in sim.layout.clusters]
    cl = {i: f for f, S in enumerate(clusters) for i in S}
    rates = []
    for i in range(I):
        interf = sum(Gi[:, j, i] for j in range(I) if j != i)
        if access == "noma":
            li = lam[i] if i in cl else 0.0
            rates.append(np.log2(1 + (1 - li) * G[:, i, i] / (interf + inv)))
        else:
            rates.append((0.5 if i in cl else 1.0) * np.log2(1 + G[:, i, i] / (interf + inv)))
    for f, S in enumerate(clusters):
        u = I + f
        other = sum((G[:, j, u] for j in range(I) if j not in S), np.zeros(len(G)))
        if access == "noma":
            num = sum(lam[i] * G[:, i, u] for i in S)
            den = sum((1 - lam[i]) * G[:, i, u] for i in S) + other + inv
            rates.append(np.log2(1 + num / den))
        else:
            rates.append(0.5 * np.log2(1 + sum(G[:, i, u] for i in S) / (other + inv)))
    return np.stack(rates, -1)


@pytest.mark.parametrize(
    "over",
    [
        {},
        {"system.access": "oma"},
        {"system.interference_via_ris": True},
        {"channel.tx_power_dbm": 0.0, "scenario.ris_elements": 6},
    ],
)
@pytest.mark.parametrize("base", [LAYOUT_A, LAYOUT_C])
def test_slot_rates_recomputed_from_csi(base, over):
    over = {"channel.dtype": "complex128", **over}
    sim = make(over, n=5, base=base)
    lam = [0.6, 0.9, 0.7][: sim.I]
    _, theta, _ = actions(sim, 0)
    out = sim.step(Action(sim.hover(), theta, torch.tensor([lam] * 5, dtype=torch.float64)))
    expected = recompute(
        sim, out, lam, over.get("system.interference_via_ris", False), over.get("system.access", "noma")
    )
    np.testing.assert_allclose(out.rates.numpy(), expected, rtol=1e-9)
    zeta = expected <= np.array([0.5] * sim.I + [0.2] * sim.F)
    reward = expected.sum(-1) * (1 - zeta.mean(-1))
    np.testing.assert_allclose(out.reward.numpy(), reward, rtol=1e-9)
    np.testing.assert_array_equal(out.qos_violation.numpy(), zeta)


def test_enforce_sic_caps_the_edge_rate():
    # co-phased 64 elements make the edge user strong enough that SIC fails in some slots
    over = {"channel.dtype": "complex128", "agents.phase_mode": "closed_form", "scenario.ris_elements": 64}
    free = make(over, n=200, seed=3, prefetch=False)
    capped = make({**over, "system.enforce_sic": True}, n=200, seed=3, prefetch=False)
    lam = torch.full((200, 2), 0.55, dtype=torch.float64)
    a = free.step(Action(free.hover(), None, lam))
    b = capped.step(Action(capped.hover(), None, lam))
    torch.testing.assert_close(a.rates[:, :2], b.rates[:, :2])
    assert torch.all(b.rates[:, 2] <= a.rates[:, 2] + 1e-12)
    ok = a.sic_ok[:, 0]
    torch.testing.assert_close(a.rates[ok, 2], b.rates[ok, 2])
    assert (~ok).any() and torch.all(b.rates[~ok, 2] < a.rates[~ok, 2])


# ---------------------------------------------------------------------------------------------
# layouts per episode
# ---------------------------------------------------------------------------------------------


def paper_sim(resample: bool, seed=0, n=2, per_env=False):
    over = {"scenario.ris_elements": 4, "scenario.slots": 10, "scenario.resample_layout": resample}
    return BatchedSimulator(
        load_config(None, over), num_envs=n, seed=seed, prefetch=False, per_env_rng=per_env
    )


def test_fixed_layout_is_kept_across_episodes():
    sim = paper_sim(False)
    before = sim.user_xy.clone()
    sim.reset(seed=1)
    sim.reset(seed=2)
    assert torch.equal(sim.user_xy, before)
    assert torch.equal(sim.user_xy[0], sim.user_xy[1])


def test_resample_layout_draws_new_valid_layouts_reproducibly():
    sim = paper_sim(True, seed=0)
    first = sim.user_xy.clone()
    sim.reset(seed=1)
    second = sim.user_xy.clone()
    assert not torch.equal(first, second)
    assert not torch.equal(second[0], second[1])  # each env its own layout
    again = paper_sim(True, seed=0)
    assert torch.equal(again.user_xy, first)
    # every drawn layout satisfies the model
    for _ in range(5):
        sim.reset()
        bs, users, obs = sim.bs_xy, sim.user_xy, sim.obstacles_xy
        assert torch.all((users[:, :2] - bs).norm(dim=-1) <= 30.0)
        assert torch.all((users[:, 2:] - bs).norm(dim=-1) > 30.0)
        assert torch.all((obs - sim.uav_start_xy).norm(dim=-1) >= 10.0)
        assert torch.equal(sim.bs_xy[0, 0], torch.tensor([-35.0, -35.0]))


def test_resample_layout_rng_state_round_trip():
    sim = paper_sim(True, seed=4)
    state = sim.rng_state()
    sim.reset()
    nxt = sim.user_xy.clone()
    sim.set_rng_state(state)
    sim.reset()
    assert torch.equal(sim.user_xy, nxt)


def test_hover_gives_start_position_and_no_violation_over_episode():
    sim = make(n=2)
    for _ in range(10):
        out = sim.step(Action(torch.full((2, 1), HOVER), *actions(sim, 0)[1:]))
        assert not out.safety_violation.any()
    assert out.uav_xy[:, 0].tolist() == [[0.0, 35.0]] * 2


def test_hovering_slots_reuse_the_hop_geometry_until_something_moves():
    """:meth:`hop_links` returns the last slot's geometry and steering vectors while the ARIS
    and the far ends stay put, and fresh ones once a UAV or a user moves: always equal to a
    recomputation at the current positions, and the hovering slots' rates equal an uncached
    simulator's."""
    from marl_aris.physics.fading import ris_link_geometry, steering_vector

    def fresh(sim):
        sin_w, d = ris_link_geometry(sim.uav_xy, sim._far_xy, sim._far_dz2)
        return sin_w, d, steering_vector(sin_w, sim.K)

    sim, ref = make(), make()
    hover = torch.full((sim.num_envs, sim.M), HOVER)
    first = sim.hop_links(sim.uav_xy)
    for s in range(3):
        a = actions(sim, s)
        out = sim.step(Action(hover, a.theta, a.lam))
        ref._hop_cache = None  # the reference recomputes every slot
        expect = ref.step(Action(hover, a.theta, a.lam))
        assert torch.equal(out.rates, expect.rates)
    assert sim.hop_links(sim.uav_xy)[2] is first[2]  # reused, not rebuilt
    before = sim.uav_xy.clone()
    sim.step(actions(sim, 3))  # the UAVs move
    assert not torch.equal(sim.uav_xy, before)
    for got, want in zip(sim.hop_links(sim.uav_xy), fresh(sim)):
        assert torch.equal(got, want)
    sim.place_users(sim.user_xy + 3.0)  # the users move
    for got, want in zip(sim.hop_links(sim.uav_xy), fresh(sim)):
        assert torch.equal(got, want)
