"""Throughput of the environments, measured in one run (``marl-aris bench``).

Every figure is environment steps (slots of one environment) per second of wall time:

* ``pettingzoo_env_steps_per_s`` -- the public ParallelEnv stepped in a Python loop, one
  environment, random actions drawn beforehand (so the figure is the env's, not the sampler's),
  resets at truncation included.
* ``batched_env_steps_per_s`` -- :class:`~marl_aris.sim.BatchedSimulator` with N environments
  stepped together (random moves, phases and lambdas, drawn beforehand), resets included.
* ``vector_env_steps_per_s`` -- the training :class:`~marl_aris.envs.VectorEnv` over the same N
  (observations, global state and episode metrics on top of the simulator).
* ``noise_bound_env_steps_per_s`` -- drawing only the slot's Gaussian (and uniform) samples for
  N environments in line, on one thread: an upper bound for any exact simulator that draws them,
  unless the draws overlap the computation (the simulator's prefetch thread for large N).
* ``train_env_steps_per_s`` -- end-to-end MO-PPO training
  (:func:`marl_aris.train.trainer.training_throughput`) on the config's hyperparameters.
"""

from __future__ import annotations

import time

import torch
from tqdm import tqdm

from marl_aris.config import Config, load_config
from marl_aris.envs.parallel_env import ArisCompNomaParallelEnv
from marl_aris.envs.vector import VectorEnv
from marl_aris.physics.mobility import NUM_MOVES
from marl_aris.physics.power import LAM_HIGH, LAM_LOW
from marl_aris.seeding import env_seeds, generator
from marl_aris.sim.action import Action
from marl_aris.sim.noise import NoiseStream
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.spec import uniform_action

ACTION_POOL = 64
"""random actions drawn before timing and cycled through"""


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def action_pool(env: ArisCompNomaParallelEnv, seed: int) -> list[dict]:
    """Reset ``env`` with ``seed`` and draw :data:`ACTION_POOL` joint actions from its spaces
    (seeded ``seed + i`` per agent)."""
    env.reset(seed=seed)
    for agent, s in zip(env.possible_agents, env_seeds(seed, range(len(env.possible_agents)))):
        env.action_space(agent).seed(s)
    return [{a: env.action_space(a).sample() for a in env.possible_agents} for _ in range(ACTION_POOL)]


def step_loop(env: ArisCompNomaParallelEnv, pool: list[dict], n: int) -> None:
    """``n`` ParallelEnv steps cycling through ``pool``, resetting at truncation."""
    for i in range(n):
        if not env.agents:
            env.reset()
        env.step(pool[i % len(pool)])


def pettingzoo_steps_per_s(cfg: Config, steps: int, device: torch.device, seed: int = 0) -> float:
    """Steps per second of the ParallelEnv loop (``cfg``'s agent mode)."""
    env = ArisCompNomaParallelEnv(cfg, device=device)
    pool = action_pool(env, seed)
    step_loop(env, pool, min(steps, 50))  # warm-up
    tic = time.perf_counter()
    step_loop(env, pool, steps)
    rate = steps / (time.perf_counter() - tic)
    env.close()
    return rate


def batched_steps_per_s(
    cfg: Config, num_envs: int, steps: int, device: torch.device, seed: int = 0
) -> tuple[float, bool]:
    """Env-steps per second of the batched simulator, and whether it prefetched its noise."""
    sim = BatchedSimulator(cfg, num_envs, device, seed=seed)
    gen = generator(seed, sim.device)
    N, M, K, I = num_envs, sim.M, sim.K, sim.I
    moves = torch.randint(0, NUM_MOVES, (ACTION_POOL, N, M), generator=gen, device=sim.device)
    theta = (torch.rand(N, M, K, generator=gen, dtype=sim.dtype, device=sim.device) * 2 - 1) * torch.pi
    lam = LAM_LOW + (LAM_HIGH - LAM_LOW) * torch.rand(N, I, generator=gen, dtype=sim.dtype, device=sim.device)

    def loop(n: int) -> None:
        for i in range(n):
            out = sim.step(Action(moves[i % ACTION_POOL], theta, lam))
            if bool(out.truncated[0]):  # every environment truncates in the same slot
                sim.reset()

    loop(3)
    _sync(sim.device)
    tic = time.perf_counter()
    loop(steps)
    _sync(sim.device)
    rate = N * steps / (time.perf_counter() - tic)
    prefetch = sim.noise.prefetch
    sim.close()
    return rate, prefetch


def vector_env_steps_per_s(
    cfg: Config, num_envs: int, steps: int, device: torch.device, seed: int = 0
) -> float:
    """Env-steps per second of the training vector env (all groups act)."""
    venv = VectorEnv(cfg, num_envs, device, seed=seed)
    venv.reset(seed=seed)
    gen = generator(seed, venv.device)
    actions = {
        name: uniform_action(spec, num_envs, gen, venv.sim.dtype, venv.device)
        for name, spec in venv.groups.items()
    }
    for _ in range(3):
        venv.step(actions)
    _sync(venv.device)
    tic = time.perf_counter()
    for _ in range(steps):
        venv.step(actions)
    _sync(venv.device)
    rate = num_envs * steps / (time.perf_counter() - tic)
    venv.close()
    return rate


def noise_bound(
    cfg: Config, num_envs: int, steps: int, device: torch.device, seed: int = 0
) -> tuple[float, float]:
    """``(env-steps/s, real Gaussian samples/s)`` of drawing only the slots' random numbers."""
    sim = BatchedSimulator(cfg, 1, device, seed=seed, prefetch=False)
    stream = NoiseStream(
        num_envs, sim.noise.width, sim.noise.uniform_width, sim.cdtype, sim.device, prefetch=False
    )
    stream.seed(seed)
    stream.next()
    _sync(sim.device)
    tic = time.perf_counter()
    for _ in range(steps):
        stream.next()
    _sync(sim.device)
    wall = time.perf_counter() - tic
    samples = 2 * stream.width * num_envs * steps  # complex = 2 real Gaussians
    return num_envs * steps / wall, samples / wall


def run_benchmark(
    cfg: Config,
    device: torch.device,
    quick: bool = False,
    num_envs: int | None = None,
    progress: bool = False,
) -> dict:
    """Every figure of the module docstring, measured one after the other in this process.

    Args:
        cfg: the config (``marl-aris bench`` uses the paper's).
        device: torch device (the CLI sets one intra-op thread on the CPU).
        quick: a few seconds in all (fewer steps, N = 256, training with two environments): for
            tests, not for figures.
        num_envs: N of the batched simulator and vector env (default 4096, quick 256).
        progress: a progress bar over the five measurements on a terminal (stderr).
    """
    N = num_envs or (256 if quick else 4096)
    pz_steps = 300 if quick else 3000
    batch_steps = 8 if quick else 40
    train_steps = cfg.scenario.slots  # one round of episodes of every training environment
    tic = time.perf_counter()
    with tqdm(total=5, desc="bench", unit="figure", disable=None if progress else True) as bar:
        pz = pettingzoo_steps_per_s(cfg, pz_steps, device)
        bar.update()
        batched, prefetch = batched_steps_per_s(cfg, N, batch_steps, device)
        bar.update()
        vector = vector_env_steps_per_s(cfg, N, batch_steps, device)
        bar.update()
        noise_steps, samples = noise_bound(cfg, N, batch_steps, device)
        bar.update()
        from marl_aris.train.trainer import training_throughput

        # quick: one round of two environments instead of train.num_envs (a smoke test)
        train_cfg = load_config(cfg, {"train.num_envs": min(cfg.train.num_envs, 2)}) if quick else cfg
        train = training_throughput(train_cfg, train_steps, device)
        bar.update()
    return {
        "pettingzoo_env_steps_per_s": pz,
        "batched_env_steps_per_s": batched,
        "batched_num_envs": N,
        "train_env_steps_per_s": train["train_env_steps_per_s"],
        "vector_env_steps_per_s": vector,
        "noise_bound_env_steps_per_s": noise_steps,
        "gaussian_samples_per_s": samples,
        "batched_over_pettingzoo": batched / pz,
        "batched_prefetch": prefetch,
        "pettingzoo_steps": pz_steps,
        "batched_steps": batch_steps,
        "train": {k: v for k, v in train.items() if k != "train_env_steps_per_s"},
        "agents_mode": cfg.agents.mode,
        "ris_elements": cfg.scenario.ris_elements,
        "device": str(device),
        "torch_threads": torch.get_num_threads(),
        "quick": quick,
        "wall_s": time.perf_counter() - tic,
        "torch": torch.__version__,
    }
