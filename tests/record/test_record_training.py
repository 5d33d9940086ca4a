"""Training in rerun: the metrics logger and the periodic rollout recorder, driven by a fake
trainer (the callback protocol of ``marl_aris.train.trainer``) and by the real one."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from rerun.chunk import RrdReader

from baselines import RandomPolicy
from marl_aris.config import load_config
from marl_aris.errors import UserError
from marl_aris.record.training import RolloutRecorder, TrainingLogger

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper.yaml"
USERS = ["c0", "c1", "f0"]


def metrics_row(episode: int) -> dict:
    """A metrics.csv row as the trainer writes it (docs/design.md, "At the command line")."""
    row = {
        "episode": episode,
        "env_steps": 250 * episode,
        "reward": 10.0 * episode,
        "sum_rate": 1.0 + episode,
    }
    row.update({f"rate_{u}": episode + 0.1 * j for j, u in enumerate(USERS)})
    row.update(qos_violations=episode % 3, safety_violations=episode % 2, wall_s=0.5 * episode)
    return row


def series(path: Path, entity: str) -> tuple[list[int], list]:
    """``(episodes, values)`` of the Scalars of ``entity``, by episode."""
    pairs = []
    for ch in RrdReader(path).stream():
        if ch.entity_path == entity and not ch.is_static:
            assert ch.timeline_names == ["episode"]
            b = ch.to_record_batch()
            pairs += zip(b.column("episode").to_pylist(), b.column("Scalars:scalars").to_pylist())
    pairs.sort()
    return [p[0] for p in pairs], [p[1] for p in pairs]


def static_names(path: Path, entity: str) -> list[str]:
    for ch in RrdReader(path).stream():
        if ch.entity_path == entity and ch.is_static:
            return ch.to_record_batch().column("SeriesLines:names").to_pylist()[0]
    raise AssertionError(entity)


class FakeTrainer:
    """What the callbacks may use of a trainer: ``episodes_done``, ``policy()``, ``device``."""

    device = torch.device("cpu")

    def __init__(self):
        self.episodes_done = 0
        self.policies = 0

    def policy(self):
        self.policies += 1
        return RandomPolicy()


def test_training_logger_episode_timeline(tmp_path):
    log = TrainingLogger(tmp_path, run_name="run", min_interval_s=0.0)
    trainer = FakeTrainer()
    for e in range(1, 6):
        log.on_episode(metrics_row(e))
        trainer.episodes_done = e
        log.on_update(trainer)
        # rewritten after every update: always a complete file with every row so far
        episodes, reward = series(tmp_path / "training.rrd", "/training/reward")
        assert episodes == list(range(1, e + 1))
    log.close()
    path = tmp_path / "training.rrd"
    episodes, reward = series(path, "/training/reward")
    assert np.array(reward)[:, 0].tolist() == [10.0 * e for e in range(1, 6)]
    _, rates = series(path, "/training/rates")
    np.testing.assert_allclose(rates, [[e, e + 0.1, e + 0.2] for e in range(1, 6)])
    assert static_names(path, "/training/rates") == USERS
    for entity in ("sum_rate", "qos_violations", "safety_violations", "env_steps", "wall_s"):
        assert series(path, f"/training/{entity}")[0] == episodes
    assert len(RrdReader(path).blueprints()) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["training.rrd"]


def test_training_logger_throttles_and_writes_at_close(tmp_path):
    log = TrainingLogger(tmp_path, min_interval_s=math.inf)
    log.on_episode(metrics_row(1))
    log.on_update(FakeTrainer())
    log.on_update(FakeTrainer())
    log.on_episode(metrics_row(2))
    log.on_update(FakeTrainer())
    assert series(tmp_path / "training.rrd", "/training/reward")[0] == [1]  # the first write only
    log.close()
    assert series(tmp_path / "training.rrd", "/training/reward")[0] == [1, 2]


def test_training_logger_resumed_run_keeps_history(tmp_path):
    rows = [metrics_row(e) for e in range(1, 4)]
    with open(tmp_path / "metrics.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    log = TrainingLogger(tmp_path, min_interval_s=0.0)
    log.on_episode(metrics_row(3))  # the resumed trainer redoes episode 3 after its checkpoint
    log.on_episode(metrics_row(4))
    log.close()
    episodes, reward = series(tmp_path / "training.rrd", "/training/reward")
    assert episodes == [1, 2, 3, 4]
    assert np.array(reward)[:, 0].tolist() == [10.0, 20.0, 30.0, 40.0]


def test_training_logger_without_rows_writes_nothing(tmp_path):
    TrainingLogger(tmp_path).close()
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def tiny_cfg():
    return load_config(PAPER, {"scenario.slots": 6, "scenario.ris_elements": 8})


def test_rollout_recorder_every_n_episodes(tmp_path, tiny_cfg):
    rec = RolloutRecorder(tiny_cfg, tmp_path, every=4, run_name="run")
    trainer = FakeTrainer()
    for done in (3, 6, 9, 12, 13):  # three environments per update, then one
        trainer.episodes_done = done
        rec.on_update(trainer)
    rec.close()
    names = sorted(p.name for p in (tmp_path / "rollouts").iterdir())
    assert names == ["episode_00006.rrd", "episode_00009.rrd", "episode_00012.rrd"]
    assert trainer.policies == 3
    path = tmp_path / "rollouts" / "episode_00006.rrd"
    rows = {ch.entity_path: ch.num_rows for ch in RrdReader(path).stream() if not ch.is_static}
    assert rows["/phases/uav_0"] == 6 and rows["/world/uav/0"] == 6
    assert len(RrdReader(path).blueprints()) == 1

    # a resumed run continues after the last recording
    again = RolloutRecorder(tiny_cfg, tmp_path, every=4)
    trainer.episodes_done = 15
    again.on_update(trainer)
    assert again.written == []
    trainer.episodes_done = 16
    again.on_update(trainer)
    assert [p.name for p in again.written] == ["episode_00016.rrd"]


def test_rollouts_use_a_fixed_seed(tmp_path, tiny_cfg):
    """Same policy, same evaluation seed: two rollouts hold the same episode."""
    rec = RolloutRecorder(tiny_cfg, tmp_path, every=1)
    trainer = FakeTrainer()
    for done in (1, 2):
        trainer.episodes_done = done
        rec.on_update(trainer)
    reward = []
    for path in rec.written:
        for ch in RrdReader(path).stream():
            if ch.entity_path == "/metrics/reward" and not ch.is_static:
                reward.append(ch.to_record_batch().column("Scalars:scalars").to_pylist())
    assert len(reward) == 2 and reward[0] == reward[1]


def test_rollout_recorder_rejects_bad_every(tmp_path, tiny_cfg):
    with pytest.raises(UserError, match="--record-every"):
        RolloutRecorder(tiny_cfg, tmp_path, every=0)


def test_real_trainer_with_both_callbacks(tmp_path, tiny_cfg):
    """The trainer's own callback calls: rows on the episode timeline, a rollout every episode."""
    train = pytest.importorskip("marl_aris.train.trainer").train
    # one environment, so the two episodes finish in two updates (batched episodes finish together
    # and get one recording per update that crosses a multiple of every)
    cfg = load_config(
        tiny_cfg, {"train.episodes": 2, "train.epochs": 1, "train.device": "cpu", "train.num_envs": 1}
    )
    run = tmp_path / "run"
    callbacks = [TrainingLogger(run, min_interval_s=0.0), RolloutRecorder(cfg, run, every=1)]
    train(cfg, run, progress=False, callbacks=callbacks)
    episodes, _ = series(run / "training.rrd", "/training/reward")
    with open(run / "metrics.csv", newline="") as fh:
        assert episodes == [int(r["episode"]) for r in csv.DictReader(fh)] == [1, 2]
    assert sorted(p.name for p in (run / "rollouts").iterdir()) == ["episode_00001.rrd", "episode_00002.rrd"]


def test_train_cli_rerun_and_record_every(tmp_path, capsys):
    """`train --rerun --record-every 1` end to end, then `record RUN --policy checkpoint`."""
    pytest.importorskip("marl_aris.cli.train")
    from marl_aris.cli import main

    run = tmp_path / "run"
    tiny = [
        "--set",
        "train.episodes=2",
        "--set",
        "scenario.slots=8",
        "--set",
        "scenario.ris_elements=8",
        "--set",
        "train.epochs=1",
        "--set",
        "train.num_envs=1",
    ]
    assert (
        main(
            [
                "train",
                str(PAPER),
                "--out",
                str(run),
                *tiny,
                "--rerun",
                "--record-every",
                "1",
                "--no-progress",
                "--device",
                "cpu",
            ]
        )
        == 0
    )
    episodes, reward = series(run / "training.rrd", "/training/reward")
    with open(run / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert episodes == [1, 2]
    np.testing.assert_allclose(np.array(reward)[:, 0], [float(r["reward"]) for r in rows])
    rollouts = sorted((run / "rollouts").iterdir())
    assert [p.name for p in rollouts] == ["episode_00001.rrd", "episode_00002.rrd"]
    slots = {ch.entity_path: ch.num_rows for ch in RrdReader(rollouts[-1]).stream() if not ch.is_static}
    assert slots["/phases/uav_0"] == 8

    out = tmp_path / "trained.rrd"
    assert main(["record", str(run), "--policy", "checkpoint", "--out", str(out)]) == 0
    assert len(RrdReader(out).blueprints()) == 1

    capsys.readouterr()
    assert main(["train", str(PAPER), "--out", str(tmp_path / "bad"), "--record-every", "0"]) == 2
    assert "--record-every must be >= 1" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_rollout_recorder_records_once_per_update_that_crosses_a_multiple(tmp_path, tiny_cfg):
    """Batched episodes (25 per update) cross several multiples of every at once: one file each
    update, named by the episode count reached."""

    class FakeTrainer:
        device = "cpu"

        def __init__(self):
            from baselines import HoverRandomPhasePolicy

            self.episodes_done = 0
            self._policy = HoverRandomPhasePolicy()

        def policy(self):
            return self._policy

    cfg = load_config(tiny_cfg, {"scenario.slots": 4})
    rec = RolloutRecorder(cfg, tmp_path, every=10)
    trainer = FakeTrainer()
    for done in (25, 50, 55, 60):
        trainer.episodes_done = done
        rec.on_update(trainer)
    assert [p.name for p in rec.written] == ["episode_00025.rrd", "episode_00050.rrd", "episode_00060.rrd"]
