"""MO-PPO knows nothing of wireless: it imports only torch and the agent contract, and it learns
a tiny task that is not the simulator's."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch

from marl_aris.algo.distributions import categorical_log_prob, sample_categorical, sample_gaussian
from marl_aris.algo.losses import moppo_loss
from marl_aris.algo.networks import ActorCritic, flatten_parameters
from marl_aris.algo.storage import Batch, GroupBatch
from marl_aris.algo.update import ppo_update, uses_fused
from marl_aris.spec import GroupSpec, uniform_action
from marl_aris.train.options import loss_options, update_options

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_importing_the_algorithm_loads_no_simulator_env_physics_or_scenario():
    code = (
        "import sys, marl_aris.algo, marl_aris.algo.update, marl_aris.algo.advantages, "
        "marl_aris.algo.normalizers\n"
        "bad = sorted(m for m in sys.modules if m.startswith(('marl_aris.sim', 'marl_aris.envs', "
        "'marl_aris.physics', 'marl_aris.scenario', 'marl_aris.cli', 'marl_aris.config')))\n"
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", out.stdout


TOY = GroupSpec(
    "bandit",
    ("a0", "a1"),
    obs_dim=3,
    num_heads=1,
    num_choices=3,
    num_angles=0,
    num_bounded=1,
    low=-2.0,
    high=2.0,
)
"""two agents, each sees a context x in R^3, picks one of 3 arms and a value y in (-2, 2)"""


def _toy_rollout(model: ActorCritic, gen: torch.Generator, B: int) -> tuple[Batch, torch.Tensor]:
    """A contextual bandit: reward = 1{arm = argmax x} - (y - x_0)^2, the team reward the mean
    over the two agents; one-slot episodes, so the advantage is r - V(s)."""
    A = TOY.num_agents
    obs = torch.randn(B, A, TOY.obs_dim, generator=gen)
    state = obs.flatten(1)
    actor = model.actors["bandit"]
    with torch.no_grad():
        logits, mean = actor(obs)
        arm = sample_categorical(logits, gen)
        u, lp_c = sample_gaussian(mean, actor.log_std, gen)
        lp_d = categorical_log_prob(logits, arm)
        y = TOY.to_bounds(u)[..., 0]
        reward = ((arm[..., 0] == obs.argmax(-1)).float() - (y - obs[..., 0]).square()).mean(-1)
        adv = reward - model.critic(state)
    group = GroupBatch(obs, arm, u, lp_d, lp_c)
    return Batch(state, (adv - adv.mean()) / (adv.std() + 1e-8), reward, {"bandit": group}), reward


def _train(gradient: str, iterations: int = 40) -> tuple[float, float]:
    torch.manual_seed(0)
    model = ActorCritic({"bandit": TOY}, state_dim=6, hidden=32, log_std_init=-0.5)
    flat = flatten_parameters(model)
    opt = torch.optim.Adam([flat], lr=3e-3)
    gen = torch.Generator().manual_seed(1)
    loss = loss_options(clip_coef=0.2)
    upd = update_options(epochs=4, minibatch_size=64, max_grad_norm=0.5, gradient=gradient)
    assert uses_fused(moppo_loss, loss, upd) == (gradient == "fused")
    first = float(_toy_rollout(model, gen, 512)[1].mean())
    for _ in range(iterations):
        batch, _ = _toy_rollout(model, gen, 256)
        row = ppo_update(model, opt, flat, batch, loss, upd, gen)
    assert set(row) >= {"pg_loss_discrete", "value_loss", "grad_norm", "log_std_mean"}
    return first, float(_toy_rollout(model, gen, 512)[1].mean())


def test_mo_ppo_learns_a_toy_contextual_bandit_with_either_gradient():
    for gradient in ("fused", "autograd"):
        first, last = _train(gradient)
        # a uniform arm and y ~ N(0, e^-1) score about 1/3 - 1.4; the best policy 1
        assert first < -0.7 and last > 0.5, (gradient, first, last)


def test_fused_and_autograd_updates_agree_on_the_toy_task():
    """Same seeds, both gradient paths: the parameters after 5 updates agree to float rounding."""
    params = []
    for gradient in ("fused", "autograd"):
        torch.manual_seed(0)
        model = ActorCritic({"bandit": TOY}, state_dim=6, hidden=16, log_std_init=0.0).double()
        flat = flatten_parameters(model)
        opt = torch.optim.Adam([flat], lr=1e-3)
        gen = torch.Generator().manual_seed(2)
        for _ in range(5):
            batch, _ = _toy_rollout(model.float(), gen, 64)
            model.double()
            batch = batch.map(lambda v: v.double() if v.is_floating_point() else v)
            ppo_update(
                model,
                opt,
                flat,
                batch,
                loss_options(clip_coef=0.2, ent_coef=0.01),
                update_options(epochs=2, minibatch_size=32, gradient=gradient),
                gen,
            )
        params.append(flat.detach().clone())
    torch.testing.assert_close(params[0], params[1], atol=1e-9, rtol=1e-7)


def test_a_new_loss_term_falls_back_to_autograd_without_touching_the_fused_path():
    """A researcher's variant of the loss (here an extra L2 penalty on the critic's output)
    trains through autograd by passing it as ``loss_fn``; the fused path is not taken."""

    def with_penalty(model, mb, opts):
        loss, terms = moppo_loss(model, mb, opts)
        penalty = model.critic(mb.state).square().mean()
        return loss + 0.1 * penalty, {**terms, "penalty": penalty}

    upd = update_options(epochs=2, minibatch_size=64, gradient="fused")
    assert not uses_fused(with_penalty, loss_options(clip_coef=0.2), upd)
    torch.manual_seed(0)
    model = ActorCritic({"bandit": TOY}, state_dim=6, hidden=16, log_std_init=0.0)
    flat = flatten_parameters(model)
    opt = torch.optim.Adam([flat], lr=1e-3)
    gen = torch.Generator().manual_seed(3)
    batch, _ = _toy_rollout(model, gen, 128)
    before = flat.detach().clone()
    row = ppo_update(model, opt, flat, batch, loss_options(clip_coef=0.2), upd, gen, loss_fn=with_penalty)
    assert "penalty" in row and not torch.equal(before, flat.detach())


def test_uniform_action_draws_every_part_inside_its_bounds_and_repeats_with_its_seed():
    spec = GroupSpec("g", ("a0", "a1", "a2"), 4, 2, 5, 3, 2, low=0.2, high=0.8)
    draw = [uniform_action(spec, 400, torch.Generator().manual_seed(7)) for _ in range(2)]
    a = draw[0]
    assert a.discrete.shape == (400, 3, 2) and a.cont.shape == (400, 3, 5)
    assert set(a.discrete.unique().tolist()) == set(range(5))  # every choice, none outside
    angles, bounded = a.cont[..., :3], a.cont[..., 3:]
    assert angles.abs().max() <= torch.pi and angles.min() < -3.0 and angles.max() > 3.0
    assert bounded.min() >= 0.2 and bounded.max() < 0.8 and abs(bounded.mean().item() - 0.5) < 0.02
    assert torch.equal(a.discrete, draw[1].discrete) and torch.equal(a.cont, draw[1].cont)
    none = uniform_action(GroupSpec("p", ("b",), 1, 0, 1, 0, 1), 2, torch.Generator().manual_seed(0))
    assert none.discrete is None and none.cont.shape == (2, 1, 1)
