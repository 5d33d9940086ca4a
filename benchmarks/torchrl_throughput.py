"""Env-steps/s of the batched TorchRL env and of BenchMARL's MAPPO on it, against the path through
TorchRL's ``PettingZooWrapper``, measured in one run (issue 15's targets; not a timed test).

Figures (env-steps = slots of one environment, per second of wall time):

* ``vector_env_steps_per_s`` -- the training :class:`~marl_aris.envs.VectorEnv`, N envs, random
  actions (:func:`marl_aris.benchmark.vector_env_steps_per_s`, as ``marl-aris bench``);
* ``torchrl_env_steps_per_s`` -- :func:`marl_aris.torchrl_env` with the same N, ``rollout`` with
  random actions drawn from its action spec every step (TensorDict bookkeeping included);
* ``pettingzoo_wrapper_env_steps_per_s`` -- ``torchrl.envs.PettingZooWrapper`` over
  ``ArrayInfos(FlatParallelActions(parallel_env(...)))``, one env, ``rollout`` likewise;
* ``benchmarl_mappo_batched_env_steps_per_s`` and ``benchmarl_mappo_pettingzoo_env_steps_per_s``
  -- BenchMARL's MAPPO (its default configs but for the ``--mappo-*`` settings, the same for both)
  on :class:`~marl_aris.benchmarl.MarlArisTask` and on the same task through the wrapper
  (BenchMARL puts ``--mappo-envs`` wrappers in a ``SerialEnv``), one batch of ``--mappo-frames``
  env-steps each, collection and training included.

Usage::

    nice -n 10 python benchmarks/torchrl_throughput.py [--num-envs 4096] [--json FILE]

The env figures are on the paper config (``agents.mode: joint`` for the env, per-entity for
the PettingZoo and BenchMARL paths, which need several agents).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import torch


def rollout_rate(env, steps: int) -> float:
    env.rollout(2, break_when_any_done=False)  # warm-up
    tic = time.perf_counter()
    env.rollout(steps, break_when_any_done=False)
    return (
        env.batch_size.numel() * steps / (time.perf_counter() - tic)
        if env.batch_size
        else steps / (time.perf_counter() - tic)
    )


def pettingzoo_wrapper(overrides: dict):
    from torchrl.envs import PettingZooWrapper

    import marl_aris
    from marl_aris.wrappers import ArrayInfos, FlatParallelActions

    return PettingZooWrapper(
        ArrayInfos(FlatParallelActions(marl_aris.parallel_env(overrides=overrides))),
        use_mask=False,
        categorical_actions=False,
    )


PER_ENTITY = {"agents.mode": "per_entity"}


def through_wrapper(name: str):
    """The BenchMARL task ``name`` with one env through TorchRL's PettingZooWrapper instead of
    the batched env (BenchMARL batches it in a SerialEnv)."""
    from marl_aris.benchmarl import MarlArisClass

    class ThroughWrapper(MarlArisClass):
        def get_env_fun(self, num_envs, continuous_actions, seed, device):
            return lambda: pettingzoo_wrapper(PER_ENTITY)

        def observation_spec(self, env):  # no global state through the wrapper; infos per group
            spec = env.observation_spec_unbatched.clone()
            for key in [k for k in spec.keys(True, True) if "info" in k or k == "state"]:
                del spec[key]
            return spec

        def state_spec(self, env):
            return None

    globals()["ThroughWrapper"] = ThroughWrapper  # BenchMARL pickles the task
    ThroughWrapper.__qualname__ = "ThroughWrapper"
    return ThroughWrapper(name, {})


def mlp_config(hidden: int | None):
    """BenchMARL's default MLP config, or with two hidden layers of ``hidden`` units."""
    from benchmarl.models.mlp import MlpConfig

    cfg = MlpConfig.get_from_yaml()
    if hidden is not None:
        cfg.num_cells = [hidden, hidden]
    return cfg


def mappo_rate(
    task, frames: int, envs: int, iters: int | None, minibatch: int | None = None, hidden: int | None = None
) -> float:
    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig

    cfg = ExperimentConfig.get_from_yaml()
    cfg.max_n_frames = frames
    cfg.on_policy_collected_frames_per_batch = frames
    cfg.on_policy_n_envs_per_worker = envs
    if iters is not None:
        cfg.on_policy_n_minibatch_iters = iters
    if minibatch is not None:
        cfg.on_policy_minibatch_size = minibatch
    cfg.loggers, cfg.evaluation, cfg.render, cfg.create_json = [], False, False, False
    with tempfile.TemporaryDirectory() as folder:
        cfg.save_folder = folder
        exp = Experiment(
            task=task,
            algorithm_config=MappoConfig.get_from_yaml(),
            model_config=mlp_config(hidden),
            critic_model_config=mlp_config(hidden),
            seed=0,
            config=cfg,
        )
        tic = time.perf_counter()
        exp.run()
        return exp.total_frames / (time.perf_counter() - tic)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--steps", type=int, default=40, help="batched steps of the env figures")
    p.add_argument("--pz-steps", type=int, default=200, help="steps of the PettingZooWrapper figure")
    p.add_argument("--mappo-frames", type=int, default=3000)
    p.add_argument("--mappo-envs", type=int, default=30)
    p.add_argument(
        "--mappo-iters",
        type=int,
        default=None,
        help="on_policy_n_minibatch_iters, passes over each batch (default BenchMARL's, 45: training-bound)",
    )
    p.add_argument(
        "--mappo-minibatch",
        type=int,
        default=None,
        help="on_policy_minibatch_size (default BenchMARL's, 400)",
    )
    p.add_argument(
        "--mappo-hidden",
        type=int,
        default=None,
        help="units of the actors' and critics' two hidden layers (default BenchMARL's, "
        "256; MO-PPO's train.hidden is 64)",
    )
    p.add_argument("--skip-mappo", action="store_true")
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    torch.set_num_threads(1)
    import marl_aris
    from marl_aris.benchmark import vector_env_steps_per_s
    from marl_aris.config import load_config

    cfg = load_config(None)
    dev = torch.device(a.device)
    res: dict = {"num_envs": a.num_envs, "device": str(dev), "torch_threads": torch.get_num_threads()}
    res["vector_env_steps_per_s"] = vector_env_steps_per_s(cfg, a.num_envs, a.steps, dev)
    res["torchrl_env_steps_per_s"] = rollout_rate(
        marl_aris.torchrl_env(cfg, num_envs=a.num_envs, device=dev), a.steps
    )
    res["pettingzoo_wrapper_env_steps_per_s"] = rollout_rate(pettingzoo_wrapper(PER_ENTITY), a.pz_steps)
    res["torchrl_over_vector"] = res["torchrl_env_steps_per_s"] / res["vector_env_steps_per_s"]
    res["torchrl_over_pettingzoo_wrapper"] = (
        res["torchrl_env_steps_per_s"] / res["pettingzoo_wrapper_env_steps_per_s"]
    )
    if not a.skip_mappo:
        from marl_aris.benchmarl import MarlArisTask

        task = MarlArisTask.PAPER.get_from_yaml()
        res.update(
            mappo_frames=a.mappo_frames,
            mappo_envs=a.mappo_envs,
            mappo_iters=a.mappo_iters,
            mappo_minibatch=a.mappo_minibatch,
            mappo_hidden=a.mappo_hidden,
        )
        settings = (a.mappo_frames, a.mappo_envs, a.mappo_iters, a.mappo_minibatch, a.mappo_hidden)
        res["benchmarl_mappo_batched_env_steps_per_s"] = mappo_rate(task, *settings)
        res["benchmarl_mappo_pettingzoo_env_steps_per_s"] = mappo_rate(through_wrapper("PAPER"), *settings)
        res["mappo_batched_over_pettingzoo"] = (
            res["benchmarl_mappo_batched_env_steps_per_s"] / res["benchmarl_mappo_pettingzoo_env_steps_per_s"]
        )
    print(json.dumps(res, indent=2))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=2)


if __name__ == "__main__":
    main()
