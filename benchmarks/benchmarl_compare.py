"""BenchMARL's MAPPO (an external learner) on marl_aris tasks, evaluated on held-out seeds.

For each task and training seed s: BenchMARL's ``Experiment`` with its own default MAPPO, MLP
and experiment configs (``get_from_yaml()``), changed only in the budget (``--frames`` env-steps,
default 187,500 = the 750 episodes of 250 slots that ``marl-aris train`` runs; BenchMARL rounds
it up to whole batches), no loggers, no BenchMARL evaluation, one torch thread, and the
experiment settings given by the flags of :data:`SETTINGS` (envs per worker, frames per batch,
minibatch size, passes over each batch, learning rate; each left at BenchMARL's default unless
given). Then the trained policy acts deterministically on ``--episodes`` episodes of a fresh
:class:`~marl_aris.envs.torchrl_env.ArisTorchRLEnv` seeded ``1000 + s`` (the evaluation seeds of
the README's tables) and the mean episode reward (sum of eq. 12 over T slots), sum rate and QoS
violation rate (share of user-slots with zeta_u) are reported.

Usage::

    nice -n 10 python benchmarks/benchmarl_compare.py --tasks PAPER HEX8_UAV3 --seeds 0 1 2 \\
        [--frames 187500] [--episodes 50] [--envs 200 --minibatch 2000 --epochs 10] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
import time

import torch

EVAL_SEED_BASE = 1000
"""evaluation seed of training seed s: EVAL_SEED_BASE + s (as the README's tables)"""


def run_one(task_name: str, seed: int, frames: int, episodes: int, settings: dict | None = None) -> dict:
    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from marl_aris.benchmarl import MarlArisTask
    from marl_aris.envs.torchrl_env import ArisTorchRLEnv

    task = MarlArisTask[task_name].get_from_yaml()
    cfg = ExperimentConfig.get_from_yaml()
    cfg.max_n_frames = frames
    cfg.loggers = []
    cfg.evaluation = False
    cfg.render = False
    cfg.create_json = False
    cfg.checkpoint_at_end = False
    for key, value in (settings or {}).items():
        setattr(cfg, key, value)
    with tempfile.TemporaryDirectory() as folder:
        cfg.save_folder = folder
        experiment = Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(),
                                model_config=MlpConfig.get_from_yaml(),
                                critic_model_config=MlpConfig.get_from_yaml(), seed=seed, config=cfg)
        tic = time.perf_counter()
        experiment.run()
        train_s = time.perf_counter() - tic
    env = ArisTorchRLEnv(task.cfg, num_envs=episodes, seed=EVAL_SEED_BASE + seed)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.rollout(task.cfg.scenario.slots, policy=experiment.policy, break_when_any_done=False)
    group = next(iter(env.group_map))
    returns = td["next", group, "reward"][..., 0, 0].sum(-1)  # [E]: every agent has the team reward
    return {"task": task_name, "seed": seed, "frames": experiment.total_frames, "train_s": train_s,
            "env_steps_per_s": experiment.total_frames / train_s,
            "eval_seed": EVAL_SEED_BASE + seed, "episodes": episodes,
            "episode_reward": float(returns.mean()),
            "mean_sum_rate": float(td["next", "info", "sum_rate"].mean()),  # bps/Hz per slot
            "qos_violation_rate": float(td["next", "info", "qos_violation"].float().mean())}


SETTINGS = {"--envs": "on_policy_n_envs_per_worker",
            "--frames-per-batch": "on_policy_collected_frames_per_batch",
            "--minibatch": "on_policy_minibatch_size",
            "--epochs": "on_policy_n_minibatch_iters",  # passes over each collected batch
            "--lr": "lr"}
"""command-line flag -> the BenchMARL ``ExperimentConfig`` field it sets (unset: BenchMARL's default)"""


def summary(rows: list[dict]) -> dict:
    """Per task: mean and Student-t 95% half-width of the per-seed episode rewards."""
    out = {}
    t975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776}  # Student-t 0.975 quantiles by dof
    for task in sorted({r["task"] for r in rows}):
        x = [r["episode_reward"] for r in rows if r["task"] == task]
        half = t975.get(len(x) - 1, 1.96) * statistics.stdev(x) / math.sqrt(len(x)) if len(x) > 1 else None
        out[task] = {"mean": statistics.fmean(x), "ci95": half, "seeds": len(x)}
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=["PAPER", "HEX8_UAV3"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--frames", type=int, default=187_500)
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--json", default=None, help="write the rows and the summary here")
    for flag, key in SETTINGS.items():
        p.add_argument(flag, type=float if key == "lr" else int, default=None,
                       help=f"ExperimentConfig.{key} (default BenchMARL's)")
    a = p.parse_args()
    settings = {key: getattr(a, flag[2:].replace("-", "_")) for flag, key in SETTINGS.items()}
    settings = {key: value for key, value in settings.items() if value is not None}
    torch.set_num_threads(1)
    rows = []
    for task in a.tasks:
        for seed in a.seeds:
            rows.append({**run_one(task, seed, a.frames, a.episodes, settings), "settings": settings})
            print(json.dumps(rows[-1]), flush=True)
            if a.json:
                with open(a.json, "w") as f:
                    json.dump({"rows": rows, "summary": summary(rows)}, f, indent=2)
    print(json.dumps(summary(rows), indent=2))


if __name__ == "__main__":
    main()
