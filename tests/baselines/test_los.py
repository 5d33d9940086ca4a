"""The ``los`` baseline: line-of-sight co-phasing from positions, constant searched lambdas."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from baselines.closed_form import ClosedFormPolicy
from baselines.los import LosPolicy
from marl_aris.config import load_config
from marl_aris.errors import ConfigError
from marl_aris.evaluation import run_episodes
from marl_aris.physics.fading import steering_vector
from marl_aris.physics.ris import (
    cophase,
    los_cophase,
    reflected_channel,
    reflection,
    superpose_phases,
    wrap_phase,
)
from marl_aris.sim.action import Action
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.task.los import search_lambdas, search_seed

PAPER = "configs/paper.yaml"
F64 = torch.float64


def test_los_cophase_aligns_every_element_of_a_one_bs_pure_los_path():
    """One BS, pure LOS (kappa -> infinity): every cascaded term a_k(w_br) a_k(w_ru) e^{j theta_k}
    has the same phase, so |sum_k| = K exactly (and the gain of a scaled channel is maximal)."""
    gen = torch.Generator().manual_seed(3)
    N, K = 5, 37
    sin_br = torch.rand(N, 1, 1, generator=gen, dtype=F64) * 2 - 1
    sin_ru = torch.rand(N, 1, 2, generator=gen, dtype=F64) * 2 - 1
    d_br, d_ru = torch.full((N, 1, 1), 40.0, dtype=F64), torch.full((N, 1, 2), 60.0, dtype=F64)
    members, mask = torch.zeros(1, 1, dtype=torch.long), torch.ones(1, 1, dtype=torch.bool)
    edge_user = torch.tensor([1])
    theta = los_cophase(
        sin_br, d_br, sin_ru, d_ru, K, 2.2, members, mask, edge_user, torch.zeros(N, 1, dtype=torch.long)
    )
    terms = steering_vector(sin_br[:, 0, 0], K) * steering_vector(sin_ru[:, 0, 1], K)
    total = (terms * reflection(theta[:, 0])).sum(-1).abs()
    torch.testing.assert_close(total, torch.full((N,), float(K), dtype=F64))
    # the other user (not targeted) is not co-phased
    other = steering_vector(sin_br[:, 0, 0], K) * steering_vector(sin_ru[:, 0, 0], K)
    assert ((other * reflection(theta[:, 0])).sum(-1).abs() < 0.9 * K).all()


def _pure_los_channels(sim: BatchedSimulator):
    """The slot's channels with every fading draw zero: h = sqrt(beta kappa / (1 + kappa)) a."""
    normal = torch.zeros(sim.num_envs, sim.noise.width, dtype=sim.cdtype)
    return sim.draw_channels(sim.uav_xy, normal)


@pytest.mark.parametrize("xy", [(0.0, 35.0), (-20.0, 10.0), (30.0, -40.0)])
def test_los_phases_equal_csi_cophasing_of_a_pure_los_channel(xy):
    """On the paper's CoMP cluster (two BSs, eigenvector co-phasing) with a pure-LOS channel, the
    phases from positions alone are those of CSI-aware co-phasing, and reach its gain."""
    cfg = load_config(PAPER, {"channel.dtype": "complex128"})
    sim = BatchedSimulator(cfg, 2, prefetch=False)
    sim.uav_xy = torch.tensor([[xy]], dtype=F64).expand(2, 1, 2).clone()
    ch = _pure_los_channels(sim)
    csi, los = sim.cophase(ch), sim.los_phases(sim.uav_xy)

    def edge_signal(theta):  # sum_i |H_if|^2 of the edge user over the cluster's BSs
        H = reflected_channel(ch.g_br, ch.scale_br, ch.g_ru, ch.scale_ru, reflection(theta))
        return H[:, :, -1].abs().square().sum(-1)

    torch.testing.assert_close(edge_signal(los), edge_signal(csi), rtol=1e-9, atol=0)
    # equal up to one common phase per ARIS (eigenvectors have an arbitrary phase)
    diff = torch.polar(torch.ones_like(los), los - csi)
    assert (diff / diff[..., :1]).angle().abs().max() < 1e-6


def _brute_force_constant(search, gain, gain_int):
    """Mean J_f of every grid pair (the paper's one cluster of two BSs), the best one."""
    j = torch.arange(1, search.J)
    cand = torch.cartesian_prod(j, j).view(-1, 1, 2)  # [C, F=1, S=2]
    score = search.mean_objective(gain, gain_int, cand)[:, 0]
    return search._lam(cand[score.argmax()]), score.max()


def test_best_constant_lambda_is_the_grid_optimum_of_the_mean_reward():
    cfg = load_config(PAPER, {"baseline.lam_grid_step": 0.01})
    sim = BatchedSimulator(cfg, 8, seed=4, prefetch=False)
    gains, ints = [], []
    for _ in range(30):
        ch = sim.advance(sim.hover())
        g, gi = sim.gains(ch, sim.los_phases(sim.uav_xy))
        gains.append(g)
        ints.append(gi)
    gain, gain_int = torch.cat(gains), torch.cat(ints)
    search = sim.lambda_search
    got = search.best_constant(gain, gain_int)
    want, best = _brute_force_constant(search, gain, gain_int)
    cand = torch.round((got - 0.5) / search.step).long().view(1, 1, 2)
    assert search.mean_objective(gain, gain_int, cand)[0, 0] == pytest.approx(float(best), rel=1e-6)
    torch.testing.assert_close(got, want)


def test_lambda_search_runs_on_episodes_of_its_own_stream():
    """The search's noise seed is none of the seeds an evaluation with the same integer seed uses,
    the lambdas do not depend on the evaluation seed, and the search seed changes them."""
    for s in range(4):
        eval_seeds = np.random.SeedSequence(s).generate_state(2)  # as run_episodes, one batch
        assert search_seed(s) not in set(int(x) for x in eval_seeds)
    cfg = load_config(
        PAPER, {"scenario.slots": 20, "baseline.los_search_episodes": 2, "baseline.lam_grid_step": 0.01}
    )
    policy = LosPolicy()
    lams = []
    for seed in (0, 123):
        sim = BatchedSimulator(cfg, 2, seed=seed, prefetch=False)
        policy.reset(sim, seed)
        lams.append(policy.lam[0].clone())
    torch.testing.assert_close(lams[0], lams[1])
    others = {
        tuple(search_lambdas(load_config(cfg, {"baseline.los_search_seed": s})).tolist()) for s in range(2, 8)
    }
    assert len(others) > 1  # different search episodes, different (noisy) optima


def test_los_follows_a_given_path_with_phases_of_the_moved_positions():
    cfg = load_config(PAPER, {"scenario.slots": 6, "baseline.los_search_episodes": 1})
    moves = torch.tensor([0, 0, 2, 2, 4, 1])  # left, left, down, down, hover, right
    policy = LosPolicy(moves)
    sim = BatchedSimulator(cfg, 3, prefetch=False)
    policy.reset(sim, 0)
    for _ in range(6):
        out = sim.step(policy.act(sim))
        torch.testing.assert_close(out.theta, sim.los_phases(out.uav_xy))
    torch.testing.assert_close(sim.uav_xy[0, 0], torch.tensor([-1.0, 33.0]))


def test_los_beats_hover_with_random_phases_and_the_same_lambdas():
    """What LOS co-phasing is worth: uniform phases with a searched constant lambda (BS1's, at
    both BSs) earn clearly less."""
    cfg = load_config(PAPER, {"scenario.slots": 40, "baseline.los_search_episodes": 2})
    los = run_episodes(cfg, LosPolicy(), 4, seed=5)
    lam = float(search_lambdas(load_config(cfg, {"agents.phase_mode": "learned"}))[1])
    from baselines import HoverRandomPhasePolicy

    rnd = run_episodes(load_config(cfg, {"baseline.lam": lam}), HoverRandomPhasePolicy(), 4, seed=5)
    assert los.reward.mean() > 1.03 * rnd.reward.mean()
    assert math.isfinite(float(los.reward.mean()))


def test_moves_toward_takes_the_nearest_legal_move_and_hovers_when_none_is_nearer():
    from marl_aris.physics.mobility import HOVER, moves_toward

    pos = torch.tensor([[[0.0, 0.0]], [[0.0, 0.0]], [[0.0, 0.0]], [[5.0, 5.0]]])  # [N=4, M=1, 2]
    target = torch.tensor([[[3.0, 0.0]], [[0.0, -2.0]], [[0.0, 0.0]], [[5.0, 5.4]]])
    none = torch.zeros(4, 0, 2)
    mv = moves_toward(pos, target, 1.0, 10.0, none, 1.0, 5.0)
    assert mv.tolist() == [[1], [2], [HOVER], [HOVER]]  # right, down, there, 0.4 m: no move nearer
    # an obstacle whose forbidden disk the move to the right would enter: hover, never flagged
    obstacle = torch.tensor([[[1.5, 0.0]]])
    assert moves_toward(pos[:1], target[:1], 1.0, 10.0, obstacle, 1.0, 5.0).tolist() == [[HOVER]]
    # the area's edge and another UAV's position block as in apply_moves
    edge = moves_toward(
        torch.tensor([[[10.0, 0.0]]]),
        torch.tensor([[[12.0, 0.0]]]),
        1.0,
        10.0,
        torch.zeros(1, 0, 2),
        1.0,
        5.0,
    )
    assert edge.tolist() == [[HOVER]]
    two = torch.tensor([[[0.0, 0.0], [4.0, 0.0]]])
    toward_other = moves_toward(
        two, torch.tensor([[[9.0, 0.0], [4.0, 0.0]]]), 1.0, 10.0, torch.zeros(1, 0, 2), 1.0, 3.5
    )
    assert toward_other.tolist() == [[HOVER, HOVER]]  # (1, 0) would be 3 m from the other UAV


def test_assign_targets_is_one_to_one_nearest_first():
    from marl_aris.physics.mobility import assign_targets

    src = torch.tensor([[[0.0, 0.0], [1.0, 0.0], [50.0, 0.0]]])
    dst = torch.tensor([[[0.9, 0.0], [10.0, 0.0]]])
    # (1, 0) -> user 0 first (0.1 m), then (0, 0) -> user 1 (10 m); the third UAV gets none
    assert assign_targets(src, dst).tolist() == [[1, 0, -1]]


@pytest.mark.parametrize("config", ["configs/hex8_uav3.yaml", "configs/hex16_uav4.yaml"])
def test_edge_users_path_reaches_distinct_edge_users_without_violations(config):
    cfg = load_config(config, {"baseline.los_path": "edge_users", "scenario.slots": 120})
    sim = BatchedSimulator(cfg, 1, prefetch=False)
    targets = sim.edge_targets()
    edge_xy = sim.user_xy[0, sim.I :]
    hits = [int((edge_xy - targets[0, m]).norm(dim=-1).argmin()) for m in range(sim.M)]
    assert len(set(hits)) == sim.M  # one edge user per UAV
    flagged = 0
    for _ in range(cfg.scenario.slots):
        out = sim.step(Action(sim.moves_toward(targets), sim.los_phases(sim.uav_xy), None))
        flagged += int(out.safety_violation.sum())
    assert flagged == 0
    # unit moves on the 1 m grid: each UAV ends within half a step per axis of its target
    assert ((sim.uav_xy - targets).abs() <= 0.5 + 1e-4).all()


def test_los_edge_users_path_beats_hover_at_hex8():
    """Flying to the edge users is worth reward at scale (the UAVs start 50-63 m from them)."""
    over = {"baseline.los_search_episodes": 4, "system.cophase_targets": 1}
    hover = run_episodes(load_config("configs/hex8_uav3.yaml", over), LosPolicy(), 4, seed=5)
    fly = run_episodes(
        load_config("configs/hex8_uav3.yaml", {**over, "baseline.los_path": "edge_users"}),
        LosPolicy(),
        4,
        seed=5,
    )
    assert fly.reward.mean() > 1.015 * hover.reward.mean()


def test_superposed_phases_keep_a_coherent_share_for_every_target():
    """Two phase fronts superposed: each user's array gain keeps about 2/pi of the coherent sum
    of all K elements (the projection of e^{ia} + e^{ib} onto unit modulus), far above the
    sqrt(K) of random phases; one front superposed is that front."""
    K = 256
    g = torch.Generator().manual_seed(0)
    a, b = (torch.rand(K, generator=g) * 2 - 1) * math.pi, (torch.rand(K, generator=g) * 2 - 1) * math.pi
    theta = superpose_phases(torch.stack([a, b]))
    for front in (a, b):
        gain = torch.exp(1j * (theta - front)).sum().abs()
        assert 0.55 * K < gain < 0.8 * K  # 2/pi = 0.64
    torch.testing.assert_close(superpose_phases(a.unsqueeze(0)), wrap_phase(a))


def test_two_cophase_targets_serve_the_two_nearest_edge_users_of_each_aris():
    """system.cophase_targets: 2 at hex-16/4 (4 ARIS, 8 edge users): the edge users that no ARIS
    is nearest to gain rate, the nearest ones keep above their minimum, the reward rises."""
    cfg = load_config("configs/hex16_uav4.yaml", {"scenario.slots": 5, "baseline.los_search_episodes": 2})
    sim = BatchedSimulator(cfg, 2, seed=0)
    sim.reset(seed=0)
    two = sim.target_clusters(sim.uav_xy, 2)  # [N, M, 2]
    assert torch.equal(two[..., 0], sim.target_cluster(sim.uav_xy))
    assert (two[..., 0] != two[..., 1]).all()
    assert sim.target_clusters(sim.uav_xy, 99).shape[-1] == sim.F  # at most F targets
    one = run_episodes(cfg, LosPolicy(targets=1), 2, seed=3)
    both = run_episodes(cfg, LosPolicy(targets=2), 2, seed=3)
    nearest = sorted(set(two[0, :, 0].tolist()))
    second = sorted(set(two[0, :, 1].tolist()) - set(nearest))
    F0 = sim.I
    rates_one, rates_both = one.rates.mean(0), both.rates.mean(0)  # [U]
    assert (rates_both[[F0 + f for f in second]] > 2 * rates_one[[F0 + f for f in second]]).all()
    assert (rates_both[[F0 + f for f in nearest]] > cfg.system.rate_min_edge_bps_hz).all()
    assert both.reward.mean() > 1.05 * one.reward.mean()


def test_closed_form_superposes_csi_cophasing_toward_the_two_nearest_edge_users():
    """system.cophase_targets: 2 for closed_form, the CSI counterpart of los's: J = 1 targets per
    ARIS is the one-target co-phasing; J = 2 lifts the edge users no ARIS is nearest to and the
    reward, and the superposed phases keep a coherent share of the nearest edge user's gain."""
    cfg = load_config("configs/hex16_uav4.yaml", {"scenario.slots": 5})
    sim = BatchedSimulator(cfg, 2, seed=0, prefetch=False)
    sim.reset(seed=0)
    ch = sim.draw_channels(
        sim.uav_xy,
        torch.randn(
            sim.num_envs, sim.noise.width, generator=torch.Generator().manual_seed(1), dtype=sim.cdtype
        ),
    )
    args = (ch.g_br, ch.scale_br, ch.g_ru, ch.scale_ru, sim.members, sim.member_mask, sim.edge_user)
    nearest = sim.target_cluster(sim.uav_xy)
    torch.testing.assert_close(cophase(*args, nearest.unsqueeze(-1)), cophase(*args, nearest))
    one, two = sim.cophase(ch), sim.cophase(ch, targets=2)
    assert not torch.allclose(one, two)

    def edge_gain(theta):  # [N, F]: sum over the cluster's BSs of |H_if|^2 of each edge user
        H = reflected_channel(ch.g_br, ch.scale_br, ch.g_ru, ch.scale_ru, reflection(theta))
        h = H[:, sim.members, sim.edge_user.unsqueeze(-1).expand_as(sim.members)]  # [N, F, S]
        return (h.abs().square() * sim.member_mask).sum(-1)

    g1, g2 = edge_gain(one), edge_gain(two)
    served = torch.zeros_like(g1, dtype=torch.bool).scatter_(1, nearest, True)
    second = torch.zeros_like(served).scatter_(1, sim.target_clusters(sim.uav_xy, 2)[..., 1], True)
    second &= ~served  # edge users that some ARIS has as its second target only
    assert second.any()
    assert (g2[served] > 0.2 * g1[served]).all() and (g2[second] > 2 * g1[second]).all()
    single = run_episodes(cfg, ClosedFormPolicy(targets=1), 2, seed=3)
    both = run_episodes(cfg, ClosedFormPolicy(targets=2), 2, seed=3)
    assert both.reward.mean() > 1.05 * single.reward.mean()
    with pytest.raises(ConfigError, match="system.cophase_targets"):
        load_config(PAPER, {"system.cophase_targets": 0})
