"""Cost of one MO-PPO minibatch step on the paper-size networks: the fused closed-form gradient,
autograd of :func:`~marl_aris.algo.losses.moppo_loss`, and autograd of a ``torch.compile``d loss.

    python benchmarks/update_gradient.py [--steps 2000] [--mode joint|per_entity] [--no-compile]

One thread, CPU. A step is: zero the flat gradient, the gradient, clipping, one Adam step (as
:func:`marl_aris.algo.update.ppo_update`), on minibatches of 128 drawn from a 250-sample batch
(the paper's schedule). Prints microseconds per step (best of 3 rounds) and the compile time.
"""

from __future__ import annotations

import argparse
import time

import torch
import torch.nn.functional as F

from marl_aris.algo.losses import moppo_backward, moppo_loss
from marl_aris.algo.networks import ActorCritic, clip_grad_norm_, flatten_parameters
from marl_aris.algo.storage import Batch, GroupBatch, PackedBatch
from marl_aris.config import load_config
from marl_aris.scenario.build import build_layout
from marl_aris.task.contract import AgentContract
from marl_aris.train.options import loss_options


def make(mode: str, seed: int = 0):
    cfg = load_config("configs/paper.yaml", {"agents.mode": mode})
    contract = AgentContract.from_config(cfg, build_layout(cfg.scenario))
    groups = contract.learning_groups
    torch.manual_seed(seed)
    state_dim = 9
    model = ActorCritic(groups, state_dim, cfg.train.hidden, cfg.train.log_std_init)
    flat = flatten_parameters(model)
    opt = torch.optim.Adam([flat], lr=cfg.train.lr, eps=cfg.train.adam_eps, fused=True)
    g = torch.Generator().manual_seed(seed)
    M = 250
    per = {}
    for name, spec in groups.items():
        A = spec.num_agents
        obs = torch.randn(M, A, spec.obs_dim, generator=g)
        with torch.no_grad():
            _, mean = model.actors[name](obs)
        move = torch.randint(0, spec.num_choices, (M, A, spec.num_heads), generator=g)
        per[name] = GroupBatch(
            obs,
            move,
            mean + torch.randn(M, A, spec.cont_dim, generator=g),
            torch.full((M, A), -1.6),
            torch.randn(M, A, generator=g) - 100.0,
            F.one_hot(move, spec.num_choices).float(),
        )
    batch = Batch(
        torch.randn(M, state_dim, generator=g), torch.randn(M, generator=g), torch.randn(M, generator=g), per
    )
    return cfg, model, flat, opt, PackedBatch(batch), g


def run(path: str, mode: str, steps: int) -> tuple[float, float]:
    cfg, model, flat, opt, packed, g = make(mode)
    t = cfg.train
    opts = loss_options(t)
    compile_s = 0.0
    loss_fn = moppo_loss
    if path == "compiled":
        loss_fn = torch.compile(moppo_loss, dynamic=False)
    mbs = []
    perm = torch.randperm(packed.size, generator=g)
    mbs = [mb for mb in packed.minibatches(perm, t.minibatch_size)]

    def step(mb):
        flat.grad.zero_()
        if path == "fused":
            moppo_backward(model, mb, opts)
        else:
            loss_fn(model, mb, opts)[0].backward()
        clip_grad_norm_(flat.grad, t.max_grad_norm)
        opt.step()

    tic = time.perf_counter()
    for mb in mbs:  # warm-up (and compilation of both minibatch sizes)
        step(mb)
    compile_s = time.perf_counter() - tic
    best = float("inf")
    for _ in range(3):
        tic = time.perf_counter()
        for i in range(steps):
            step(mbs[i % len(mbs)])
        best = min(best, (time.perf_counter() - tic) / steps)
    return best * 1e6, compile_s


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--mode", default="joint", choices=["joint", "per_entity"])
    p.add_argument("--no-compile", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(1)
    paths = ["fused", "autograd"] + ([] if args.no_compile else ["compiled"])
    for path in paths:
        us, warm = run(path, args.mode, args.steps)
        print(f"{args.mode:10s} {path:9s} {us:8.1f} us/step   (warm-up {warm:.1f} s)")


if __name__ == "__main__":
    main()
