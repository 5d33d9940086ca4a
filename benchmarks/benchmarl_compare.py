"""BenchMARL's MAPPO (an external learner) on marl_aris tasks, evaluated on held-out seeds.

For each task and training seed s: BenchMARL's ``Experiment`` with its own default MAPPO, MLP
and experiment configs (``get_from_yaml()``), changed only in the budget (``--frames`` env-steps,
default 187,500 = the 750 episodes of 250 slots that ``marl-aris train`` runs; BenchMARL rounds
it up to whole batches), no loggers, no BenchMARL evaluation, one torch thread, and the
experiment settings given by the flags of :data:`SETTINGS` (envs per worker, frames per batch,
minibatch size, passes over each batch, learning rate; each left at BenchMARL's default unless
given). Then the trained policy acts deterministically on ``--episodes`` episodes of a fresh
:class:`~marl_aris.envs.torchrl_env.ArisTorchRLEnv` seeded ``1000 + s`` (the evaluation seeds of
the README's tables) and the mean episode reward (sum of eq. 12 over T slots) is reported, with
sum rate, violation rates and lambdas (:func:`evaluate`); the same again with sampled actions
(keys ``*_sampled``).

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
    from torchrl.envs.utils import ExplorationType

    from marl_aris.benchmarl import MarlArisTask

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
        experiment = Experiment(
            task=task,
            algorithm_config=MappoConfig.get_from_yaml(),
            model_config=MlpConfig.get_from_yaml(),
            critic_model_config=MlpConfig.get_from_yaml(),
            seed=seed,
            config=cfg,
        )
        tic = time.perf_counter()
        experiment.run()
        train_s = time.perf_counter() - tic
    row = {
        "task": task_name,
        "seed": seed,
        "frames": experiment.total_frames,
        "train_s": train_s,
        "env_steps_per_s": experiment.total_frames / train_s,
        "eval_seed": EVAL_SEED_BASE + seed,
        "episodes": episodes,
    }
    row.update(
        evaluate(task.cfg, experiment.policy, EVAL_SEED_BASE + seed, episodes, ExplorationType.DETERMINISTIC)
    )
    row.update(
        {
            f"{key}_sampled": value
            for key, value in evaluate(
                task.cfg, experiment.policy, EVAL_SEED_BASE + seed, episodes, ExplorationType.RANDOM
            ).items()
        }
    )
    return row


def evaluate(cfg, policy, seed: int, episodes: int, exploration) -> dict:
    """The policy on ``episodes`` episodes of evaluation seed ``seed``, its actions deterministic
    (``ExplorationType.DETERMINISTIC``: the TanhNormal's tanh of the mean) or sampled (``RANDOM``):
    mean episode reward (eq. 12 summed over T slots), sum rate [bps/Hz], QoS and safety violation
    rates (shares of user-slots with zeta_u and UAV-slots with xi_m), the mean lambda per BS and
    the shares of the UAV moves."""
    from torchrl.envs.utils import set_exploration_type

    from marl_aris.envs.torchrl_env import ArisTorchRLEnv

    env = ArisTorchRLEnv(cfg, num_envs=episodes, seed=seed)
    with torch.no_grad(), set_exploration_type(exploration):
        td = env.rollout(cfg.scenario.slots, policy=policy, break_when_any_done=False)
    group = next(iter(env.group_map))
    info = td["next", "info"]
    return {
        "episode_reward": float(td["next", group, "reward"][..., 0, 0].sum(-1).mean()),
        "mean_sum_rate": float(info["sum_rate"].mean()),
        "qos_violation_rate": float(info["qos_violation"].float().mean()),
        "safety_violation_rate": float(info["safety_violation"].float().mean()),
        "mean_lam": [round(float(x), 4) for x in info["lam"].mean((0, 1))],
        "uav_moves": move_shares(td["uav", "action"][..., 0]) if "uav" in env.group_map else None,
    }


def move_shares(x: torch.Tensor) -> list[float]:
    """Share of each UAV move (0 left, 1 right, 2 down, 3 up, 4 hover) among the UAV-slots, from
    the moves' continuous encoding ``x`` in [0, 5] (move ``min(floor(x), 4)``)."""
    moves = x.floor().clamp(0, 4).long().flatten()
    return [round(float(s), 4) for s in torch.bincount(moves, minlength=5) / moves.numel()]


SETTINGS = {
    "--envs": "on_policy_n_envs_per_worker",
    "--frames-per-batch": "on_policy_collected_frames_per_batch",
    "--minibatch": "on_policy_minibatch_size",
    "--epochs": "on_policy_n_minibatch_iters",  # passes over each collected batch
    "--lr": "lr",
}
"""command-line flag -> the BenchMARL ``ExperimentConfig`` field it sets (unset: BenchMARL's default)"""


def summary(rows: list[dict]) -> dict:
    """Per task and action mode (``episode_reward``: deterministic, ``episode_reward_sampled``):
    mean and Student-t 95% half-width of the per-seed episode rewards."""
    out = {}
    t975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776}  # Student-t 0.975 quantiles by dof
    for task in sorted({r["task"] for r in rows}):
        out[task] = {}
        for key in ("episode_reward", "episode_reward_sampled"):
            x = [r[key] for r in rows if r["task"] == task]
            half = (
                t975.get(len(x) - 1, 1.96) * statistics.stdev(x) / math.sqrt(len(x)) if len(x) > 1 else None
            )
            out[task][key] = {"mean": statistics.fmean(x), "ci95": half, "seeds": len(x)}
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=["PAPER", "HEX8_UAV3"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--frames", type=int, default=187_500)
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--json", default=None, help="write the rows and the summary here")
    for flag, key in SETTINGS.items():
        p.add_argument(
            flag,
            type=float if key == "lr" else int,
            default=None,
            help=f"ExperimentConfig.{key} (default BenchMARL's)",
        )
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
