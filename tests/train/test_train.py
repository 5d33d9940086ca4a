"""MO-PPO training end to end on tiny configs: run-folder files, checkpoints and trained policies,
exact resume after a crash, multi-agent training, the ``train`` / ``evaluate --policy checkpoint``
commands, and a short run that really learns."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

from baselines import RandomPolicy
from marl_aris.cli import main
from marl_aris.config import config_to_dict, load_config
from marl_aris.config.train import TrainConfig
from marl_aris.errors import CheckpointError, UserError
from marl_aris.evaluation import run_episodes
from marl_aris.run_dir import CHECKPOINT_NAME
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.train.checkpoint import load_checkpoint
from marl_aris.train.policy import CheckpointPolicy
from marl_aris.train.trainer import Trainer, train, training_throughput

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper.yaml"

TINY = {
    "scenario.ris_elements": 4,
    "scenario.slots": 20,
    "train.rollout_slots": 10,
    "train.num_envs": 4,
    "train.episodes": 12,
    "train.epochs": 2,
    "train.minibatch_size": 16,
}
"""three rounds of four 20-slot episodes, two updates per round"""


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def tiny(**extra):
    return load_config(PAPER, {**TINY, **extra})


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def without(rows: list[dict], *keys: str) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in keys} for r in rows]


class Crash(Exception):
    """Raised by a callback to stop training as a crash would."""


class CrashAtUpdate:
    def __init__(self, update: int):
        self.update = update

    def on_update(self, trainer):
        if trainer.updates_done == self.update:
            raise Crash


# ---------------------------------------------------------------------------------------------
# the run folder
# ---------------------------------------------------------------------------------------------


def test_train_writes_config_metrics_updates_checkpoint_and_summary(tmp_path):
    cfg = tiny()
    rows_seen = []

    class Rows:
        def on_episode(self, row):
            rows_seen.append(row)

    summary = train(cfg, tmp_path, device="cpu", progress=False, callbacks=[Rows()])
    metrics = read_csv(tmp_path / "metrics.csv")
    assert list(metrics[0]) == [
        "episode",
        "env_steps",
        "reward",
        "sum_rate",
        "rate_c0",
        "rate_c1",
        "rate_f0",
        "qos_violations",
        "safety_violations",
        "wall_s",
    ]
    assert [int(r["episode"]) for r in metrics] == list(range(1, 13))
    assert [int(r["env_steps"]) for r in metrics] == [20 * e for e in range(1, 13)]
    assert len(rows_seen) == 12 and float(rows_seen[-1]["reward"]) == pytest.approx(
        float(metrics[-1]["reward"])
    )
    updates = read_csv(tmp_path / "updates.csv")
    assert len(updates) == 6 == summary["updates"]  # 12 episodes x 20 slots / (4 envs x 10 slots)
    for key in (
        "approx_kl_discrete",
        "approx_kl_continuous",
        "clipfrac_discrete",
        "clipfrac_continuous",
        "entropy_discrete",
        "entropy_continuous",
        "value_loss",
        "explained_variance",
        "grad_norm",
    ):
        assert all(float(u[key]) == float(u[key]) for u in updates), key  # no NaN
    assert float(updates[0]["entropy_discrete"]) > 0
    assert config_to_dict(load_config(tmp_path / "config.yaml")) == config_to_dict(cfg)
    assert json.loads((tmp_path / "summary.json").read_text())["episodes"] == 12
    assert summary["env_steps"] == 12 * 20 and summary["train_env_steps_per_s"] > 0
    data = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    assert data["progress"]["episodes"] == 12 and data["config"] == config_to_dict(cfg)


def test_a_second_run_into_the_same_folder_needs_resume(tmp_path):
    train(tiny(), tmp_path, device="cpu", progress=False)
    with pytest.raises(UserError, match="--resume"):
        train(tiny(), tmp_path, device="cpu", progress=False)


def test_the_last_round_uses_only_the_episodes_that_remain(tmp_path):
    summary = train(tiny(**{"train.episodes": 6}), tmp_path, device="cpu", progress=False)
    assert len(read_csv(tmp_path / "metrics.csv")) == 6
    assert summary["env_steps"] == 6 * 20


def test_rollouts_end_with_the_episode_when_rollout_slots_does_not_divide_it(tmp_path):
    cfg = tiny(**{"scenario.slots": 25, "train.episodes": 8})  # rollouts of 10, 10 and 5 slots
    summary = train(cfg, tmp_path, device="cpu", progress=False)
    assert summary["updates"] == 2 * 3 and summary["env_steps"] == 8 * 25
    assert [int(u["env_steps"]) for u in read_csv(tmp_path / "updates.csv")] == [40, 80, 100, 140, 180, 200]
    assert len(read_csv(tmp_path / "metrics.csv")) == 8


# ---------------------------------------------------------------------------------------------
# resume
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "overrides",
    [{}, {"scenario.resample_layout": True, "train.checkpoint_every": 2}],
    ids=["default", "resample_layout-checkpoint_every_2"],
)
def test_a_run_resumed_after_a_crash_writes_the_rows_of_an_uninterrupted_run(tmp_path, overrides):
    cfg = tiny(**overrides)
    train(cfg, tmp_path / "whole", device="cpu", progress=False)
    # crash in the middle of round 3 (update 5): with checkpoint_every 2 the checkpoint is the
    # one after round 2 and round 3's first update row must be dropped; with checkpoint_every 1
    # likewise (rounds end at updates 2, 4, 6)
    with pytest.raises(Crash):
        train(cfg, tmp_path / "cut", device="cpu", progress=False, callbacks=[CrashAtUpdate(5)])
    assert len(read_csv(tmp_path / "cut" / "updates.csv")) == 5
    train(cfg, tmp_path / "cut", resume=True, device="cpu", progress=False)
    for name, volatile in (("metrics.csv", ("wall_s",)), ("updates.csv", ("wall_s", "steps_per_s"))):
        whole = without(read_csv(tmp_path / "whole" / name), *volatile)
        cut = without(read_csv(tmp_path / "cut" / name), *volatile)
        assert cut == whole, name


def test_resume_refuses_a_changed_config(tmp_path):
    with pytest.raises(Crash):
        train(tiny(), tmp_path, device="cpu", progress=False, callbacks=[CrashAtUpdate(3)])
    with pytest.raises(CheckpointError, match="train.lr"):
        train(tiny(**{"train.lr": 1e-3}), tmp_path, resume=True, device="cpu", progress=False)


def test_resume_without_a_checkpoint_starts_over(tmp_path):
    with pytest.raises(Crash):
        train(tiny(), tmp_path, device="cpu", progress=False, callbacks=[CrashAtUpdate(1)])
    assert not (tmp_path / CHECKPOINT_NAME).exists()
    train(tiny(), tmp_path / "ref", device="cpu", progress=False)
    train(tiny(), tmp_path, resume=True, device="cpu", progress=False)
    assert without(read_csv(tmp_path / "metrics.csv"), "wall_s") == without(
        read_csv(tmp_path / "ref" / "metrics.csv"), "wall_s"
    )


# ---------------------------------------------------------------------------------------------
# checkpoints and the trained policy
# ---------------------------------------------------------------------------------------------


def test_checkpoint_policy_acts_like_the_trainers_policy_and_deterministically(tmp_path):
    cfg = tiny()
    trainer = Trainer(cfg, tmp_path, device="cpu", progress=False)
    trainer.run()
    live, loaded = trainer.policy(), CheckpointPolicy(tmp_path / CHECKPOINT_NAME, cfg)
    sim = BatchedSimulator(cfg, 3, seed=5)
    try:
        live.reset(sim, 0)
        loaded.reset(sim, 0)
        for _ in range(5):
            a, b, again = live.act(sim), loaded.act(sim), loaded.act(sim)
            for x, y, z in zip(a, b, again):
                assert torch.equal(x, y) and torch.equal(y, z)
            theta, lam = a.theta, a.lam
            assert theta.shape == (3, 1, 4) and torch.all(theta >= -torch.pi) and torch.all(theta < torch.pi)
            assert torch.all((lam > 0.5) & (lam < 1.0))
            sim.step(a)
    finally:
        sim.close()


def test_a_checkpoint_that_does_not_fit_the_config_is_a_one_line_error(tmp_path, capsys):
    train(tiny(), tmp_path, device="cpu", progress=False)
    ckpt = tmp_path / CHECKPOINT_NAME
    with pytest.raises(CheckpointError, match="does not fit the config"):
        CheckpointPolicy(ckpt, tiny(**{"scenario.ris_elements": 8}))
    with pytest.raises(CheckpointError, match="groups"):
        CheckpointPolicy(ckpt, tiny(**{"agents.mode": "per_entity"}))
    rc = main(
        [
            "evaluate",
            str(tmp_path),
            "--policy",
            "checkpoint",
            "--episodes",
            "1",
            "--set",
            "scenario.ris_elements=8",
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "does not fit" in err
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(ckpt.read_bytes()[:200])
    rc = main(["evaluate", str(bad), "--policy", "checkpoint", "--episodes", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "corrupt" in err
    rc = main(["evaluate", str(PAPER), "--policy", "checkpoint", "--episodes", "1"])
    assert rc == 2 and "RUN_DIR or a CHECKPOINT" in capsys.readouterr().err


def test_evaluate_a_run_dir_and_a_checkpoint_with_the_checkpoint_policy(tmp_path, capsys):
    train(tiny(), tmp_path, device="cpu", progress=False)
    outputs = []
    for source in (tmp_path, tmp_path / CHECKPOINT_NAME):
        rc = main(
            ["evaluate", str(source), "--policy", "checkpoint", "--episodes", "2", "--seed", "7", "--json"]
        )
        assert rc == 0
        outputs.append(json.loads(capsys.readouterr().out))
    assert outputs[0] == outputs[1]
    assert outputs[0]["policy"] == "checkpoint" and set(outputs[0]["mean_rates"]) == {"c0", "c1", "f0"}


# ---------------------------------------------------------------------------------------------
# multi-agent training
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "layout",
    [
        {},
        {"scenario.layout": "line", "scenario.num_cells": 4, "scenario.num_uavs": 2},
    ],
    ids=["I2-M1", "line-I4-M2"],
)
def test_multi_agent_training_updates_every_actor_and_the_shared_critic(tmp_path, layout):
    cfg = tiny(**{"agents.mode": "per_entity", "train.episodes": 4, **layout})
    trainer = Trainer(cfg, tmp_path, device="cpu", progress=False)
    assert set(trainer.model.actors) == {"uav", "power"}
    assert trainer.model.actors["power"].num_heads == 0  # power agents: continuous only
    before = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    trainer.run()
    after = trainer.model.state_dict()
    for prefix in ("actors.uav.", "actors.power.", "critic."):
        assert any(not torch.equal(before[k], after[k]) for k in after if k.startswith(prefix)), prefix
    updates = read_csv(tmp_path / "updates.csv")
    assert len(updates) == 2 and all(float(u["value_loss"]) >= 0 for u in updates)
    assert len(read_csv(tmp_path / "metrics.csv")) == 4
    rc = main(["evaluate", str(tmp_path), "--policy", "checkpoint", "--episodes", "1"])
    assert rc == 0


# ---------------------------------------------------------------------------------------------
# the train command
# ---------------------------------------------------------------------------------------------


def _tiny_yaml(tmp_path: Path, **extra) -> Path:
    data = yaml.safe_load(PAPER.read_text()) or {}
    for key, value in {**TINY, **extra}.items():
        section, name = key.split(".")
        data.setdefault(section, {})[name] = value
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_train_command_writes_a_run_and_resume_of_a_finished_run_changes_nothing(tmp_path, capsys):
    config = _tiny_yaml(tmp_path)
    out = tmp_path / "run"
    assert (
        main(["train", str(config), "--out", str(out), "--seed", "3", "--device", "cpu", "--no-progress"])
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == 12 and summary["seed"] == 3
    assert load_config(out / "config.yaml").train.seed == 3
    rows = read_csv(out / "metrics.csv")
    assert main(["train", str(config), "--out", str(out), "--seed", "3", "--no-progress"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["train", str(config), "--out", str(out), "--seed", "3", "--resume", "--no-progress"]) == 0
    assert read_csv(out / "metrics.csv") == rows
    assert main(["train", str(config), "--out", str(out), "--set", "train.bogus=1"]) == 2


def test_kill_9_during_training_then_resume_gives_the_uninterrupted_rows(tmp_path):
    config = _tiny_yaml(tmp_path, **{"train.episodes": 40})
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "marl_aris", "train", str(config), "--device", "cpu", "--no-progress"]
    ref = subprocess.run([*cmd, "--out", str(tmp_path / "ref")], env=env, capture_output=True, timeout=300)
    assert ref.returncode == 0, ref.stderr.decode()
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [*cmd, "--out", str(out)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / CHECKPOINT_NAME).exists() and len(read_csv(out / "updates.csv")) >= 7:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert (
        main(["train", str(config), "--out", str(out), "--resume", "--device", "cpu", "--no-progress"]) == 0
    )
    assert without(read_csv(out / "metrics.csv"), "wall_s") == without(
        read_csv(tmp_path / "ref" / "metrics.csv"), "wall_s"
    )


# ---------------------------------------------------------------------------------------------
# it learns
# ---------------------------------------------------------------------------------------------


def test_training_throughput_reports_end_to_end_steps_per_second():
    result = training_throughput(tiny(), env_steps=100, device="cpu")
    assert result["train_env_steps_per_s"] > 0 and result["env_steps"] >= 100


def test_a_short_training_run_beats_the_untrained_and_the_random_policy(tmp_path):
    """Few episodes on a small array: the policy learns at least the power split, which
    decides most of the reward (paper Fig. 2: the QoS-constrained sum rate)."""
    cfg = load_config(
        PAPER,
        {
            "scenario.ris_elements": 8,
            "scenario.slots": 50,
            "train.episodes": 200,
            "train.num_envs": 20,
            "train.rollout_slots": 10,
            "train.lr": 1e-3,
        },
    )
    fresh = Trainer(cfg, tmp_path / "untrained", device="cpu", progress=False)
    untrained = fresh.policy()
    fresh.close()
    train(cfg, tmp_path / "run", device="cpu", progress=False)
    trained = CheckpointPolicy(tmp_path / "run" / CHECKPOINT_NAME, cfg)
    score = {
        name: run_episodes(cfg, p, 16, seed=123).reward.mean()
        for name, p in (("untrained", untrained), ("trained", trained), ("random", RandomPolicy()))
    }
    assert score["trained"] > 1.03 * score["untrained"], score
    assert score["trained"] > 1.03 * score["random"], score


@pytest.mark.slow
def test_paper_training_learns_and_beats_random_and_hover_random_phases(tmp_path):
    """The full paper config (750 episodes x 250 slots); a few minutes on 2 CPU cores."""
    from baselines import HoverRandomPhasePolicy

    cfg = load_config(PAPER)
    summary = train(cfg, tmp_path, device="cpu", progress=False)
    rows = read_csv(tmp_path / "metrics.csv")
    assert len(rows) == 750 and summary["env_steps"] == 750 * 250
    assert summary["reward_last_tenth"] > 1.03 * summary["reward_first_tenth"]
    trained = CheckpointPolicy(tmp_path / CHECKPOINT_NAME, cfg)
    score = {
        name: run_episodes(cfg, p, 20, seed=123).reward.mean()
        for name, p in (
            ("trained", trained),
            ("random", RandomPolicy()),
            ("hover_random_ps", HoverRandomPhasePolicy()),
        )
    }
    assert score["trained"] > 1.05 * score["random"], score
    assert score["trained"] > score["hover_random_ps"], score


@pytest.mark.parametrize(
    "damage, says",
    [
        (lambda d: d.pop("config"), "has no config"),
        (lambda d: d.update(config=5), "config is of type int"),
        (lambda d: d.update(config="hello"), "config is of type str"),
        (lambda d: d.pop("model"), "has no model"),
        (lambda d: d["model"].pop("actors"), "has no model.actors"),
        (lambda d: d.pop("normalizers"), "has no normalizers"),
        (
            lambda d: d["model"]["actors"]["joint"].update({"log_std": "x"}),
            "actors.joint.log_std is of type str, not a tensor",
        ),
    ],
)
def test_a_damaged_checkpoint_is_named_in_one_line(tmp_path, capsys, damage, says):
    """A checkpoint with the format tag but missing or mistyped parts (hand-made or damaged)."""
    from marl_aris.train.checkpoint import load_checkpoint, save_checkpoint

    train(tiny(), tmp_path, device="cpu", progress=False)
    data = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    data.pop("format")
    damage(data)
    bad = tmp_path / "damaged.pt"
    save_checkpoint(bad, data)
    rc = main(["evaluate", str(bad), "--policy", "checkpoint", "--episodes", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "damaged.pt" in err and says in err, err


def test_a_checkpoint_with_an_invalid_config_names_the_checkpoint(tmp_path, capsys):
    from marl_aris.train.checkpoint import load_checkpoint, save_checkpoint

    train(tiny(), tmp_path, device="cpu", progress=False)
    data = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    data.pop("format")
    data["config"]["scenario"]["bogus"] = 1
    save_checkpoint(tmp_path / "edited.pt", data)
    rc = main(["evaluate", str(tmp_path / "edited.pt"), "--policy", "checkpoint", "--episodes", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert "edited.pt' holds an invalid config: unknown config key 'scenario.bogus'" in err


@pytest.mark.parametrize("mode", ["joint", "per_entity"])
@pytest.mark.parametrize("lam_param", ["sigmoid", "fold"])
def test_lam_init_los_starts_the_lambdas_at_the_los_search(tmp_path, mode, lam_param):
    """train.lam_init: los -- the untrained policy's lambdas are the ``los`` baseline's searched
    constants (per_entity: one shared power policy, at the mean pre-action of its BSs'); the
    phase means stay at 0."""
    from marl_aris.task.los import search_lambdas

    cfg = tiny(
        **{
            "train.lam_init": "los",
            "agents.mode": mode,
            "agents.lam_param": lam_param,
            "baseline.los_search_episodes": 2,
        }
    )
    lam = search_lambdas(cfg)[[0, 1]].float()  # the paper's two clustered BSs
    assert not torch.allclose(lam, torch.full_like(lam, 0.75))
    trainer = Trainer(cfg, tmp_path, device="cpu", progress=False)
    try:
        group = "joint" if mode == "joint" else "power"
        actor = trainer.model.actors[group]
        bias = actor.net.layers[-1].bias.detach()[actor.num_heads * actor.num_choices :]
        start = actor.spec.to_bounds(bias)
        a = actor.spec.num_angles
        want = lam if mode == "joint" else actor.spec.to_bounds(actor.spec.pre_action(lam).mean()[None])
        torch.testing.assert_close(start[a:], want, rtol=0, atol=1e-5)
        assert torch.count_nonzero(bias[:a]) == 0
    finally:
        trainer.close()


@pytest.mark.parametrize("prior", ["hover", "none"])
def test_the_default_learner_starts_as_los_in_every_part(tmp_path, prior):
    """configs/default.yaml before its first update is the los baseline: it hovers (the hover
    prior's 4 nats over the network's near-zero move logits), co-phases the line of sight (phase
    residuals near 0) and applies los's searched constant lambdas (lam_init: los), so the
    rewards of the same episodes agree. Without the prior the argmax of the near-zero logits
    leaves the hover point (docs/learner.md, "No drift below los")."""
    from baselines.los import LosPolicy

    over: dict[str, object] = {**TINY, "baseline.los_search_episodes": 2}
    if prior == "none":  # the default's other keys kept
        over["agents.move_prior"] = "none"
    cfg = load_config(ROOT / "configs" / "default.yaml", over)
    trainer = Trainer(cfg, tmp_path, device="cpu", progress=False)
    try:
        policy = trainer.policy()
    finally:
        trainer.close()
    xy: dict[str, list[torch.Tensor]] = {"learner": [], "los": []}  # [N, M, 2] after each slot

    def runs(name, pol):
        hook = lambda sim, out, first: xy[name].append(sim.uav_xy.clone())  # noqa: E731
        return run_episodes(cfg, pol, 3, seed=7, hook=hook).reward

    got, want = runs("learner", policy), runs("los", LosPolicy())
    same_path = all(torch.equal(a, b) for a, b in zip(xy["learner"], xy["los"], strict=True))
    assert same_path == (prior == "hover")
    if prior == "hover":
        assert abs(got - want).max() < 1e-3 * abs(want).min()


def test_per_head_advantages_and_kl_early_stopping_train_and_are_off_by_default(tmp_path):
    """train.gae_lambda_moves and train.target_kl change the updates; their defaults (null)
    are the plain loss and schedule."""
    runs = {}
    for name, extra in (
        ("plain", {}),
        ("moves", {"train.gae_lambda_moves": 0.95}),
        ("kl", {"train.target_kl": 1e-9}),
    ):
        cfg = tiny(**{"train.advantage": "gae", "train.gae_lambda": 0.0, "train.episodes": 4, **extra})
        train(cfg, tmp_path / name, device="cpu", progress=False)
        runs[name] = without(read_csv(tmp_path / name / "updates.csv"), "wall_s", "steps_per_s")
    assert runs["moves"][0]["pg_loss_discrete"] != runs["plain"][0]["pg_loss_discrete"]
    assert runs["kl"][0]["approx_kl_continuous"] != runs["plain"][0]["approx_kl_continuous"]
    defaults = TrainConfig()
    assert defaults.gae_lambda_moves is None and defaults.target_kl is None and defaults.lam_init == "none"


def test_per_value_ratios_train_in_both_gradient_paths(tmp_path):
    """train.continuous_ratios: per_value -- the trainer stores each value's old log-density,
    the clip then bounds every value's step (a lower clip fraction than one ratio over the
    phases and lambdas), and the fused gradient trains the same networks as autograd."""
    rows = {}
    for name, extra in (
        ("joint", {}),
        ("per_value", {"train.continuous_ratios": "per_value"}),
        ("per_value_fused", {"train.continuous_ratios": "per_value", "train.gradient": "fused"}),
    ):
        cfg = tiny(**{"train.advantage": "gae", "train.gae_lambda": 0.0, "train.episodes": 4, **extra})
        train(cfg, tmp_path / name, device="cpu", progress=False)
        rows[name] = read_csv(tmp_path / name / "updates.csv")
    for a, b in zip(rows["per_value"], rows["per_value_fused"]):
        for key in ("pg_loss_continuous", "approx_kl_continuous", "value_loss", "log_std_mean"):
            assert float(a[key]) == pytest.approx(float(b[key]), rel=1e-3, abs=1e-6), key
    clip = {n: float(r[-1]["clipfrac_continuous"]) for n, r in rows.items()}
    assert clip["per_value"] < clip["joint"], clip
