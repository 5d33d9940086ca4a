"""MO-PPO building blocks on tiny hand-made inputs: action map, log-probabilities, the clipped
objectives, the closed-form gradients against autograd, advantages, normalisers, flat Adam."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from marl_aris.algo.advantages import advantages
from marl_aris.algo.distributions import (
    categorical_log_prob,
    categorical_log_prob_entropy,
    gaussian_entropy,
    gaussian_log_prob,
    gaussian_log_prob_values,
    sample_categorical,
    sample_gaussian,
)
from marl_aris.algo.losses import (
    clipped_surrogate,
    fused_supports,
    moppo_backward,
    moppo_loss,
)
from marl_aris.algo.networks import MLP, ActorCritic, clip_grad_norm_, flatten_parameters
from marl_aris.algo.normalizers import RunningMeanStd
from marl_aris.algo.storage import Batch, GroupBatch, PackedBatch
from marl_aris.spec import GroupSpec
from marl_aris.train.options import loss_options, update_options

# ---------------------------------------------------------------------------------------------
# action map and distributions
# ---------------------------------------------------------------------------------------------


def test_to_bounds_maps_phases_by_wrapping_and_lambdas_into_the_open_interval():
    u = torch.tensor([[-7.0, -math.pi, 0.5, math.pi, 9.0, -8.0, 0.0, 8.0]])
    a = _spec("g", 1, 3, 0, 5, 3).to_bounds(u)
    theta, lam = a[0, :5], a[0, 5:]
    assert torch.all(theta >= -math.pi) and torch.all(theta < math.pi)
    # wrapping keeps the phase: exp(j theta) = exp(j u)
    assert torch.allclose(torch.cos(theta), torch.cos(u[0, :5]), atol=1e-5)
    assert torch.allclose(torch.sin(theta), torch.sin(u[0, :5]), atol=1e-5)
    assert theta[3] == pytest.approx(-math.pi)  # pi is the same phase as -pi
    assert lam[1] == pytest.approx(0.75)  # u = 0 -> midpoint of (0.5, 1)
    assert torch.all(lam > 0.5) and torch.all(lam < 1.0)
    u2 = torch.linspace(-8, 8, 50).unsqueeze(-1)
    lam2 = _spec("g", 1, 3, 0, 0, 1).to_bounds(u2)[:, 0]
    assert torch.all(lam2[1:] > lam2[:-1]) and torch.all(lam2 > 0.5) and torch.all(lam2 < 1.0)


def test_log_probs_and_entropies_match_torch_distributions():
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(6, 2, 3, 5, generator=g)
    moves = torch.randint(0, 5, (6, 2, 3), generator=g)
    cat = torch.distributions.Categorical(logits=logits)
    assert torch.allclose(categorical_log_prob(logits, moves), cat.log_prob(moves).sum(-1), atol=1e-6)
    logp, ent = categorical_log_prob_entropy(logits, moves)
    assert torch.allclose(logp, cat.log_prob(moves).sum(-1), atol=1e-6)
    assert torch.allclose(ent, cat.entropy().sum(-1), atol=1e-6)
    mean = torch.randn(6, 2, 4, generator=g)
    log_std = torch.tensor([0.0, -0.5, 0.3, 1.0])
    u = torch.randn(6, 2, 4, generator=g)
    normal = torch.distributions.Normal(mean, log_std.exp())
    assert torch.allclose(gaussian_log_prob(u, mean, log_std), normal.log_prob(u).sum(-1), atol=1e-5)
    assert gaussian_entropy(log_std) == pytest.approx(float(normal.entropy()[0, 0].sum()), abs=1e-5)


def test_samplers_follow_their_distributions():
    g = torch.Generator().manual_seed(1)
    logits = torch.log(torch.tensor([0.1, 0.2, 0.3, 0.4, 0.0]) + 1e-12).expand(20000, 1, 5)
    moves = sample_categorical(logits, g)
    freq = torch.bincount(moves.flatten(), minlength=5).float() / moves.numel()
    assert torch.allclose(freq, torch.tensor([0.1, 0.2, 0.3, 0.4, 0.0]), atol=0.015)
    mean, log_std = torch.full((20000, 2), 1.5), torch.tensor([0.0, math.log(0.2)])
    u, logp = sample_gaussian(mean, log_std, g)
    assert u.mean(0).tolist() == pytest.approx([1.5, 1.5], abs=0.03)
    assert u.std(0).tolist() == pytest.approx([1.0, 0.2], rel=0.03)
    assert torch.allclose(logp, gaussian_log_prob(u, mean, log_std), atol=1e-4)


# ---------------------------------------------------------------------------------------------
# the clipped objectives
# ---------------------------------------------------------------------------------------------


def test_clipped_surrogate_on_a_hand_made_batch():
    """eps = 0.1; ratios 0.5, 1.05, 1.5 with advantages +1 and -1."""
    ratio = torch.tensor([[0.5], [1.05], [1.5], [0.5], [1.05], [1.5]])
    adv = torch.tensor([[1.0], [1.0], [1.0], [-1.0], [-1.0], [-1.0]])
    logp_old = torch.zeros(6, 1)
    neg, kl, cf = clipped_surrogate(ratio.log(), logp_old, adv, 0.1)
    # min(r A, clip(r) A): A > 0 -> 0.5, 1.05, 1.1; A < 0 -> -0.9, -1.05, -1.5
    expected = (0.5 + 1.05 + 1.1 - 0.9 - 1.05 - 1.5) / 6
    assert float(neg) == pytest.approx(-expected)
    assert float(cf) == pytest.approx(4 / 6)
    r = ratio.flatten()
    assert float(kl) == pytest.approx(float(((r - 1) - r.log()).mean()))


def _tiny_batch(groups, B=9, seed=0):
    g = torch.Generator().manual_seed(seed)
    model = ActorCritic(groups, state_dim=5, hidden=8, log_std_init=-0.3)
    per_group = {}
    for name, spec in groups.items():
        A = spec.num_agents
        obs = torch.randn(B, A, spec.obs_dim, generator=g)
        prior = 2.0 * torch.randn(B, A, spec.num_heads, 5, generator=g) if spec.prior_logits else None
        prior_mean = torch.randn(B, A, spec.cont_dim, generator=g) if spec.prior_means else None
        with torch.no_grad():
            logits, mean = model.actors[name](obs, prior, prior_mean)
        move = torch.randint(0, 5, (B, A, spec.num_heads), generator=g)
        u = mean + torch.randn(B, A, spec.cont_dim, generator=g)
        lp_d = categorical_log_prob(logits, move) + 0.2 * torch.randn(B, A, generator=g)
        lp_v = gaussian_log_prob_values(u, mean, model.actors[name].log_std.detach())
        lp_v = lp_v + 0.2 * torch.randn(B, A, spec.cont_dim, generator=g)  # some ratios clipped
        per_group[name] = GroupBatch(
            obs,
            move,
            u,
            lp_d,
            lp_v.sum(-1),
            F.one_hot(move, 5).float(),
            logp_values_old=lp_v,
            prior=prior,
            prior_mean=prior_mean,
        )
    mb = Batch(
        torch.randn(B, 5, generator=g), torch.randn(B, generator=g), torch.randn(B, generator=g), per_group
    )
    return model, mb


def _spec(name, agents, obs_dim, moves, n_phase, n_lam, prior=False, prior_mean=False):
    return GroupSpec(
        name,
        tuple(f"{name}_{i}" for i in range(agents)),
        obs_dim,
        moves,
        5,
        n_phase,
        n_lam,
        0.5,
        1.0,
        prior_logits=prior,
        prior_means=prior_mean,
    )


JOINT = {"joint": _spec("joint", 1, 6, 2, 4, 2)}
PER_ENTITY = {"uav": _spec("uav", 3, 7, 1, 4, 0), "power": _spec("power", 2, 4, 0, 0, 1)}
PRIOR = {
    "uav": _spec("uav", 3, 7, 1, 4, 0, prior=True),
    "power": _spec("power", 2, 4, 0, 0, 1, prior_mean=True),
}
"""per entity with prior logits on the moves and prior means of the lambdas (agents.mask_illegal_moves,
agents.lam_prior)"""


def test_discrete_and_continuous_objectives_are_separate_not_one_joint_ratio():
    """A discrete ratio far above 1 + eps is clipped on its own; the continuous one still
    carries its gradient (a joint ratio r_d r_c would be clipped as a whole)."""
    model, mb = _tiny_batch(JOINT, B=4)
    actor = model.actors["joint"]
    jb = mb.groups["joint"]
    with torch.no_grad():
        logits, mean = actor(jb.obs)
        lp_d = categorical_log_prob(logits, jb.discrete)
        lp_c = gaussian_log_prob(jb.u, mean, actor.log_std)
    mb.adv = torch.ones(4)
    jb.logp_discrete_old, jb.logp_cont_old = lp_d - 2.0, lp_c  # r_d = e^2, r_c = 1
    with torch.no_grad():
        terms = moppo_loss(model, mb, loss_options())[1]
    assert float(terms["clipfrac_discrete"]) == 1.0 and float(terms["clipfrac_continuous"]) == 0.0
    assert float(terms["pg_loss_discrete"]) == pytest.approx(-1.1)  # -clip(e^2) A
    assert float(terms["pg_loss_continuous"]) == pytest.approx(-1.0)
    flat = flatten_parameters(model)
    moppo_backward(model, mb, loss_options(vf_coef=0.0, ent_coef=0.0))
    head = actor.net.layers[-1].weight.grad
    assert torch.all(head[:10] == 0)  # the clipped discrete policy gets no gradient
    assert head[10:].abs().sum() > 0  # the continuous one does
    assert flat.grad.abs().sum() > 0


@pytest.mark.parametrize("groups", [JOINT, PER_ENTITY, PRIOR], ids=["joint", "per_entity", "prior"])
@pytest.mark.parametrize("ent_coef", [0.0, 0.05])
@pytest.mark.parametrize("ratios", ["joint", "per_value"])
def test_closed_form_gradient_equals_autograd_of_the_loss(groups, ent_coef, ratios):
    model, mb = _tiny_batch(groups)
    model.double()
    mb = mb.map(lambda v: v.double() if v.is_floating_point() else v)
    flat = flatten_parameters(model)
    opts = loss_options(vf_coef=0.5, ent_coef=ent_coef, continuous_ratios=ratios)
    assert fused_supports(opts)
    moppo_backward(model, mb, opts)
    manual = flat.grad.clone()
    flat.grad.zero_()
    moppo_loss(model, mb, opts)[0].backward()
    assert torch.allclose(manual, flat.grad, atol=1e-12, rtol=1e-9)
    assert flat.grad.abs().max() > 1e-3


def test_mlp_backward_equals_autograd():
    torch.manual_seed(0)
    net = MLP(5, 7, 3, 1.0).double()
    x = torch.randn(11, 5, dtype=torch.float64)
    w = torch.randn(11, 3, dtype=torch.float64)
    (net(x) * w).sum().backward()
    expected = [p.grad.clone() for p in net.parameters()]
    for p in net.parameters():
        p.grad.zero_()
    with torch.no_grad():
        net.backward(net.activations(x), w)
    for p, e in zip(net.parameters(), expected):
        assert torch.allclose(p.grad, e, atol=1e-12)


def test_flat_parameters_share_storage_and_clip_like_torch():
    torch.manual_seed(0)
    model = ActorCritic(JOINT, 5, 8, 0.0)
    reference = [p.detach().clone() for p in model.parameters()]
    flat = flatten_parameters(model)
    assert all(torch.equal(p, r) for p, r in zip(model.parameters(), reference))
    flat.data.add_(1.0)
    assert all(torch.equal(p, r + 1.0) for p, r in zip(model.parameters(), reference))
    flat.grad.normal_()
    copies = [torch.nn.Parameter(p.detach().clone()) for p in model.parameters()]
    for c, p in zip(copies, model.parameters()):
        c.grad = p.grad.clone()
    expected = torch.nn.utils.clip_grad_norm_(copies, 0.5)
    norm = clip_grad_norm_(flat.grad, 0.5)
    assert float(norm) == pytest.approx(float(expected), rel=1e-5)
    for c, p in zip(copies, model.parameters()):  # the grads are views into flat.grad
        assert torch.allclose(p.grad, c.grad, rtol=1e-5, atol=1e-7)


# ---------------------------------------------------------------------------------------------
# advantages
# ---------------------------------------------------------------------------------------------


def test_nstep_advantage_is_eq14_to_the_segment_end():
    gamma = 0.5
    rewards = torch.tensor([[1.0], [2.0], [3.0], [4.0]])
    values = torch.tensor([[10.0], [20.0], [30.0], [40.0]])
    no_cut = torch.zeros(4, 1, dtype=torch.bool)
    last = torch.tensor([100.0])  # V of the state after the segment
    adv, ret = advantages(rewards, values, no_cut, torch.zeros(4, 1), last, gamma, 1.0)
    # G_3 = 4 + 0.5 * 100, G_t = r_t + 0.5 G_{t+1}
    assert ret[:, 0].tolist() == pytest.approx([9.5, 17.0, 30.0, 54.0])
    assert adv[:, 0].tolist() == pytest.approx([-0.5, -3.0, 0.0, 14.0])


def test_truncation_bootstraps_from_the_final_state_and_returns_stay_in_their_episode():
    gamma = 0.5
    rewards = torch.tensor([[1.0], [2.0], [3.0], [4.0]])
    values = torch.tensor([[10.0], [20.0], [30.0], [40.0]])
    cut = torch.tensor([[False], [True], [False], [False]])  # the episode ends after slot 1
    final = torch.tensor([[0.0], [50.0], [0.0], [0.0]])  # V of that episode's final state
    last = torch.tensor([100.0])
    _, ret = advantages(rewards, values, cut, final, last, gamma, 1.0)
    assert ret[:, 0].tolist() == pytest.approx([1 + 0.5 * 27.0, 2 + 0.5 * 50.0, 30.0, 54.0])
    td, _ = advantages(rewards, values, cut, final, last, gamma, 0.0)
    assert td[1, 0] == pytest.approx(2 + 0.5 * 50 - 20)  # r + gamma V(final), not V(s_2)
    assert td[3, 0] == pytest.approx(4 + 0.5 * 100 - 40)


def test_gae_equals_its_definition_as_a_discounted_sum_of_td_errors():
    g = torch.Generator().manual_seed(0)
    T, gamma, lam = 6, 0.9, 0.7
    rewards, values = torch.randn(T, 3, generator=g), torch.randn(T, 3, generator=g)
    last = torch.randn(3, generator=g)
    adv, ret = advantages(
        rewards, values, torch.zeros(T, 3, dtype=torch.bool), torch.zeros(T, 3), last, gamma, lam
    )
    v_next = torch.cat([values[1:], last.unsqueeze(0)])
    delta = rewards + gamma * v_next - values
    expected = torch.stack([sum((gamma * lam) ** k * delta[t + k] for k in range(T - t)) for t in range(T)])
    assert torch.allclose(adv, expected, atol=1e-5)
    assert torch.allclose(ret, adv + values)


# ---------------------------------------------------------------------------------------------
# normalisers and storage
# ---------------------------------------------------------------------------------------------


def test_running_mean_std_matches_numpy_over_batches():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, size=(300, 4))
    rms = RunningMeanStd((4,))
    for chunk in np.array_split(data, 7):
        rms.update(torch.as_tensor(chunk))
    assert rms.mean.numpy() == pytest.approx(data.mean(0), rel=1e-6)
    assert rms.var.numpy() == pytest.approx(data.var(0), rel=1e-3)
    y = rms.normalize(torch.as_tensor(data, dtype=torch.float32))
    assert y.mean(0).abs().max() < 1e-3 and (y.std(0) - 1).abs().max() < 0.01
    other = RunningMeanStd((4,))
    other.load_state_dict(rms.state_dict())
    assert torch.equal(other.mean, rms.mean) and other.count == rms.count
    with pytest.raises(ValueError, match="shape"):
        RunningMeanStd((3,)).load_state_dict(rms.state_dict())


def test_packed_minibatch_equals_direct_indexing():
    g = torch.Generator().manual_seed(0)
    groups = {
        "a": GroupBatch(
            torch.randn(10, 2, 3, generator=g),
            torch.randint(0, 5, (10, 2, 1), generator=g),
            torch.zeros(10, 2, 0),
            torch.randn(10, 2, generator=g),
            torch.randn(10, 2, generator=g),
        )
    }
    batch = Batch(
        torch.randn(10, 4, generator=g), torch.randn(10, generator=g), torch.randn(10, generator=g), groups
    )
    packed = PackedBatch(batch)
    perm = torch.tensor([7, 0, 3, 9, 1, 2, 8, 4, 6, 5])
    minibatches = list(packed.minibatches(perm, 4))
    assert [len(mb.adv) for mb in minibatches] == [4, 4, 2]
    for mb, idx in zip(minibatches, perm.split(4)):
        want = batch.map(lambda v: v[idx])  # noqa: B023
        got_t, want_t = [], []
        mb.map(got_t.append), want.map(want_t.append)
        assert len(got_t) == len(want_t) == 8 and mb.groups["a"].onehot is None
        for a, b in zip(got_t, want_t):
            assert a.dtype == b.dtype and torch.equal(a, b)


def test_split_continuous_ratios_clip_angles_and_bounded_values_apart():
    """continuous_ratios: split -- the angles and the bounded values of a group each get their
    own ratio, clipped on its own: ratios e^-0.5 and e^0.5 are both clipped, while their
    product, the joint ratio 1, is not."""
    from marl_aris.algo.losses import clipped_surrogate

    spec = GroupSpec("g", ("a0",), 3, 0, 5, 4, 1, 0.5, 1.0)
    model = ActorCritic({"g": spec}, 3, 8, 0.0)
    gen = torch.Generator().manual_seed(0)
    B = 16
    obs = torch.randn(B, 1, 3, generator=gen)
    _, mean = model.actors["g"](obs)
    mean = mean.detach()
    u = mean + torch.randn(B, 1, 5, generator=gen)
    log_std = model.actors["g"].log_std.detach()
    lp_a = gaussian_log_prob(u[..., :4], mean[..., :4], log_std[:4])
    lp_b = gaussian_log_prob(u[..., 4:], mean[..., 4:], log_std[4:])
    # the old policy: the angles' log-prob higher by 0.5 (0.125 each), the bounded value's lower by 0.5
    shift = torch.tensor([0.125, 0.125, 0.125, 0.125, -0.5])
    group = GroupBatch(
        obs,
        torch.zeros(B, 1, 0, dtype=torch.long),
        u,
        torch.zeros(B, 1),
        lp_a + 0.5 + lp_b - 0.5,
        logp_values_old=gaussian_log_prob_values(u, mean, log_std) + shift,
    )
    batch = Batch(torch.randn(B, 3, generator=gen), torch.ones(B), torch.zeros(B), {"g": group})
    joint = moppo_loss(model, batch, loss_options())[1]
    split = moppo_loss(model, batch, loss_options(continuous_ratios="split"))[1]
    assert float(joint["clipfrac_continuous"]) == 0.0
    assert float(split["clipfrac_continuous"]) == 1.0
    adv = torch.ones(B, 1)
    want = clipped_surrogate(lp_a, lp_a + 0.5, adv, 0.1)[0] + clipped_surrogate(lp_b, lp_b - 0.5, adv, 0.1)[0]
    torch.testing.assert_close(split["pg_loss_continuous"], want)


def test_per_value_ratios_clip_each_value_on_its_own():
    """continuous_ratios: per_value -- every continuous value has its own ratio and clipped
    surrogate (summed over the values): per-value ratios e^0.2 and e^-0.2 are all clipped while
    their product, the joint ratio 1, is not; the summed approx_kl is the sum of the values';
    at ratio 1 the per-value loss has the joint loss's gradient (its value is C times -A)."""
    spec = GroupSpec("g", ("a0",), 3, 0, 5, 4, 1, 0.5, 1.0)
    model = ActorCritic({"g": spec}, 3, 8, 0.0)
    gen = torch.Generator().manual_seed(0)
    B = 16
    obs = torch.randn(B, 1, 3, generator=gen)
    with torch.no_grad():
        mean = model.actors["g"](obs)[1]
    u = mean + torch.randn(B, 1, 5, generator=gen)
    log_std = model.actors["g"].log_std.detach()
    lp = gaussian_log_prob_values(u, mean, log_std)  # [B, 1, 5]
    torch.testing.assert_close(lp.sum(-1), gaussian_log_prob(u, mean, log_std))
    shift = torch.tensor([0.2, -0.2, 0.2, -0.2, 0.0])  # the values' old log-densities; sum 0
    none = torch.zeros(B, 1, 0, dtype=torch.long)
    group = GroupBatch(obs, none, u, torch.zeros(B, 1), lp.sum(-1), logp_values_old=lp + shift)
    batch = Batch(torch.randn(B, 3, generator=gen), torch.ones(B), torch.zeros(B), {"g": group})
    with torch.no_grad():
        joint = moppo_loss(model, batch, loss_options())[1]
        per_value = moppo_loss(model, batch, loss_options(continuous_ratios="per_value"))[1]
    assert float(joint["clipfrac_continuous"]) == 0.0
    assert float(per_value["clipfrac_continuous"]) == pytest.approx(0.8)  # 4 of the 5 values
    kl = 2 * ((math.exp(-0.2) - 1 + 0.2) + (math.exp(0.2) - 1 - 0.2))
    assert float(per_value["approx_kl_continuous"]) == pytest.approx(kl, rel=1e-5)
    # clip(e^-0.2) A = 0.9 (A = 1, ratio below 1 - eps: the unclipped e^-0.2 is the min) ...
    want = -(2 * math.exp(-0.2) + 2 * (1 + 0.1) + 1.0)
    assert float(per_value["pg_loss_continuous"]) == pytest.approx(want, rel=1e-5)
    # at ratio 1 the sum of the per-value surrogates has the joint one's gradient
    at_one = replace(batch, groups={"g": replace(group, logp_values_old=lp)})
    grads = []
    for ratios in ("joint", "per_value"):
        model.zero_grad()
        loss, terms = moppo_loss(model, at_one, loss_options(continuous_ratios=ratios))
        loss.backward()
        grads.append(torch.cat([p.grad.flatten() for p in model.actors["g"].parameters()]))
        want = -1.0 if ratios == "joint" else -5.0  # -A, and -A summed over the 5 values
        assert float(terms["pg_loss_continuous"].detach()) == pytest.approx(want, rel=1e-6)
    torch.testing.assert_close(grads[0], grads[1])


def test_fold_map_reaches_the_bounds_with_full_slope_and_stays_inside():
    from marl_aris.spec import BOUNDED_MAPS, FOLD_MARGIN

    fold = BOUNDED_MAPS["fold"]
    u = torch.tensor([-2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 6.0, -6.0, 100.0], dtype=torch.float64)
    m = FOLD_MARGIN
    want = torch.tensor([0.0, 0.25, 0.5, 0.75, 1.0, 0.75, 0.0, 1.0, 0.5], dtype=torch.float64)
    torch.testing.assert_close(fold(u), m + (1 - 2 * m) * want)
    x = torch.linspace(-50, 50, 10001, dtype=torch.float64)
    y = fold(x)
    assert y.min() >= m - 1e-12 and y.max() <= 1 - m + 1e-12
    slope = (y[1:] - y[:-1]).abs() / (x[1] - x[0])
    full = (slope - (1 - 2 * m) / 4).abs() < 1e-6
    assert full.float().mean() > 0.99  # |slope| 1/4 everywhere but at the folds
    spec = _spec("g", 1, 3, 0, 0, 1)
    folded = GroupSpec(**{**spec.__dict__, "bounded_map": "fold"})
    lam = folded.to_bounds(torch.tensor([[-2.0]]))
    assert 0.5 < float(lam) < 0.501  # lambda's lower bound, reached at u = -2


@pytest.mark.parametrize("bounded_map", ["sigmoid", "fold"])
def test_pre_action_inverts_the_bounded_map(bounded_map):
    spec = GroupSpec(**{**_spec("g", 1, 3, 0, 2, 2).__dict__, "bounded_map": bounded_map})
    lam = torch.tensor([0.501, 0.505, 0.75, 0.93, 0.999], dtype=torch.float64)
    u = spec.pre_action(lam)
    back = spec.to_bounds(torch.cat([torch.zeros(5, 2, dtype=torch.float64), torch.stack([u, u], -1)], -1))[
        :, 2
    ]
    torch.testing.assert_close(back, lam)


def test_init_mean_starts_the_gaussian_means_where_asked():
    model = ActorCritic(JOINT, state_dim=5, hidden=8, log_std_init=0.0)
    actor = model.actors["joint"]
    start = torch.tensor([0.0, 0.0, 0.0, 0.0, -4.6, 2.1])
    actor.init_mean(start)
    logits, mean = actor(torch.zeros(3, 1, 6))
    torch.testing.assert_close(mean, start.expand(3, 1, 6))
    assert torch.count_nonzero(logits) == 0  # the move logits keep their zero bias


@pytest.mark.parametrize("groups", [JOINT, PER_ENTITY], ids=["joint", "per_entity"])
def test_discrete_policy_reads_its_own_advantage_in_both_gradient_paths(groups):
    """``adv_discrete`` (train.gae_lambda_moves): the discrete surrogate uses it, the continuous
    one keeps ``adv``; the closed-form gradient follows autograd; equal to ``adv``, nothing
    changes."""
    model, mb = _tiny_batch(groups)
    model.double()
    mb = mb.map(lambda v: v.double() if v.is_floating_point() else v)
    opts = loss_options()
    same = moppo_loss(model, replace(mb, adv_discrete=mb.adv.clone()), opts)[1]
    plain = moppo_loss(model, mb, opts)[1]
    for k in plain:
        torch.testing.assert_close(same[k], plain[k])
    own = replace(mb, adv_discrete=-2.0 * mb.adv)
    terms = moppo_loss(model, own, opts)[1]
    torch.testing.assert_close(terms["pg_loss_continuous"], plain["pg_loss_continuous"])
    if any(s.num_heads for s in groups.values()):
        assert not torch.isclose(terms["pg_loss_discrete"], plain["pg_loss_discrete"])
    flat = flatten_parameters(model)
    moppo_backward(model, own, opts)
    manual = flat.grad.clone()
    flat.grad.zero_()
    moppo_loss(model, own, opts)[0].backward()
    assert torch.allclose(manual, flat.grad, atol=1e-12, rtol=1e-9)


def test_target_kl_stops_the_epochs_once_the_policy_has_moved_that_far():
    """A tiny target_kl ends the update after its first epoch: the same networks as E = 1."""
    from marl_aris.algo.update import ppo_update

    def run(opts):
        torch.manual_seed(0)  # the same networks each time
        model, mb = _tiny_batch(JOINT, B=16)
        flat = flatten_parameters(model)
        optimizer = torch.optim.Adam([flat], lr=1e-2)
        ppo_update(model, optimizer, flat, mb, loss_options(), opts, torch.Generator().manual_seed(1))
        return flat.detach().clone()

    one = run(update_options(epochs=1, minibatch_size=8))
    early = run(update_options(epochs=5, minibatch_size=8, target_kl=1e-12))
    full = run(update_options(epochs=5, minibatch_size=8))
    assert torch.equal(early, one)
    assert not torch.equal(full, one)


@pytest.mark.parametrize(
    "target_kl,epochs_run", [(None, 5), (1e-12, 1), (1e9, 5)], ids=["none", "tiny", "huge"]
)
def test_target_kl_counts_the_adam_steps_an_update_takes(target_kl, epochs_run):
    """E = 5 epochs of 16 samples in minibatches of 8 (2 Adam steps an epoch): no target_kl, or
    one never reached, runs all 10 steps; a tiny one stops after the first epoch's 2 (the
    default learner's 0.02 nats is exceeded after its first epoch: docs/learner.md)."""
    from marl_aris.algo.update import ppo_update

    class Counting(torch.optim.Adam):
        steps = 0

        def step(self, closure=None):
            Counting.steps += 1
            return super().step(closure)

    torch.manual_seed(0)
    model, mb = _tiny_batch(JOINT, B=16)
    flat = flatten_parameters(model)
    opts = update_options(epochs=5, minibatch_size=8, target_kl=target_kl)
    ppo_update(model, Counting([flat], lr=1e-2), flat, mb, loss_options(), opts, torch.Generator())
    assert Counting.steps == 2 * epochs_run


def test_the_algorithms_options_have_no_defaults_of_their_own():
    """Defaults live once: every field of the loss's and the update's options is the ``train.*``
    key of its name, taken from :class:`TrainConfig` (no second table of defaults in ``algo/``);
    the default gradient is autograd, the fused one opt-in."""
    import dataclasses

    from marl_aris.algo.losses import LossOptions
    from marl_aris.algo.update import UpdateOptions
    from marl_aris.config.train import TrainConfig

    train = {f.name: f.default for f in dataclasses.fields(TrainConfig)}
    for cls, make in ((LossOptions, loss_options), (UpdateOptions, update_options)):
        for f in dataclasses.fields(cls):
            assert f.default is dataclasses.MISSING and f.name in train, (cls.__name__, f.name)
        assert dataclasses.asdict(make()) == {f.name: train[f.name] for f in dataclasses.fields(cls)}
    assert update_options().gradient == "autograd"
    assert loss_options().clip_coef == TrainConfig().clip_coef
    assert fused_supports(loss_options()) and not fused_supports(loss_options(continuous_ratios="split"))
    with pytest.raises(TypeError, match="no field 'clip'"):
        loss_options(clip=0.3)
