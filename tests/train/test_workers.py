"""Rollout workers (``train.rollout_workers``): W shards on Ray actors give the rows of the same
shards stepped in this process; a dead worker stops the run with one line and a checkpoint that
resumes to the uninterrupted rows (slow: ``-m slow``); bad worker counts and addresses are
one-line errors."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from marl_aris.cli import main
from marl_aris.config import load_config
from marl_aris.errors import ConfigError
from marl_aris.runlock import hold_run_folder
from marl_aris.seeding import shard_seeds, train_seeds
from marl_aris.train.trainer import Trainer
from marl_aris.train.workers import WorkerDied, shard_sizes

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper.yaml"

TINY = {
    "scenario.ris_elements": 4,
    "scenario.slots": 20,
    "train.rollout_slots": 10,
    "train.num_envs": 5,
    "train.episodes": 10,
    "train.epochs": 2,
    "train.minibatch_size": 16,
    "train.rollout_workers": 2,
}
"""two rounds of five 20-slot episodes over two uneven shards (3 + 2 environments)"""

TIMING = ("wall_s", "steps_per_s")

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def tiny(**extra):
    return load_config(PAPER, {**TINY, **extra})


def rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(fh)]


def run(cfg, out: Path, backend: str, callbacks=(), resume: bool = False) -> Trainer:
    trainer = Trainer(cfg, out, progress=False, callbacks=callbacks, rollout_backend=backend)
    try:
        with hold_run_folder(out):
            trainer.run(resume)
    finally:
        trainer.close()
    return trainer


@pytest.fixture(scope="module")
def ray_instance():
    """One local Ray instance for the module (the trainers join it and leave it running)."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False)
    yield ray
    ray.shutdown()


def test_shards_are_consecutive_near_equal_and_draw_their_own_streams():
    assert shard_sizes(25, 2) == [13, 12]
    assert shard_sizes(8, 4) == [2, 2, 2, 2]
    assert shard_sizes(3, 3) == [1, 1, 1]
    env, policy, _ = train_seeds(0)
    seeds = shard_seeds(env, policy, 3)
    flat = [s for pair in seeds for s in pair]
    assert len(set(flat)) == 6 and env not in flat and policy not in flat
    assert shard_seeds(env, policy, 2) == seeds[:2]  # shard w's streams do not depend on W


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("train.rollout_workers=-1", "train.rollout_workers: must be >= 0"),
        ("train.rollout_workers=6", "train.rollout_workers: must be at most train.num_envs (5)"),
    ],
)
def test_bad_worker_counts_are_one_line_errors(tmp_path, capsys, override, message):
    with pytest.raises(ConfigError, match="train.rollout_workers"):
        tiny(**{override.split("=")[0]: int(override.split("=")[1])})
    sets = [a for k, v in TINY.items() if k != "train.rollout_workers" for a in ("--set", f"{k}={v}")]
    code = main(["train", str(PAPER), *sets, "--set", override, "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_ray_address_needs_workers_and_an_answering_cluster(tmp_path, capsys):
    out = str(tmp_path / "run")
    code = main(["train", str(PAPER), "--ray-address", "127.0.0.1:1", "--out", out])
    assert code == 2 and "--ray-address is for train.rollout_workers >= 1" in capsys.readouterr().err
    code = main(
        [
            "train",
            str(PAPER),
            "--set",
            "train.rollout_workers=2",
            "--ray-address",
            "127.0.0.1:1",
            "--out",
            out,
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "--ray-address 127.0.0.1:1: no Ray cluster answers there" in err
    assert len(err.strip().splitlines()) == 1 and not Path(out).exists()


def test_ray_workers_give_the_rows_of_the_same_shards_in_process(tmp_path, ray_instance):
    cfg = tiny()
    run(cfg, tmp_path / "inline", "inline")
    run(cfg, tmp_path / "ray", "ray")
    inline, remote = rows(tmp_path / "inline" / "metrics.csv"), rows(tmp_path / "ray" / "metrics.csv")
    assert len(inline) == 10
    assert [r["reward"] for r in remote] == [r["reward"] for r in inline]
    assert remote == inline
    assert rows(tmp_path / "ray" / "updates.csv") == rows(tmp_path / "inline" / "updates.csv")
    # the shards draw their own streams: not the rows of the one in-process VectorEnv
    run(tiny(**{"train.rollout_workers": 0}), tmp_path / "w0", "ray")
    assert [r["reward"] for r in rows(tmp_path / "w0" / "metrics.csv")] != [r["reward"] for r in inline]


class KillWorker:
    """Kill rollout worker 1 once the first round's checkpoint is written."""

    def on_update(self, trainer):
        if trainer.checkpointed == 5 and trainer.workers.slot == 0:
            import ray

            ray.kill(trainer.workers._shards[1])


@pytest.mark.slow  # three more runs and two more pairs of worker processes: about 20-50 s
def test_a_dead_worker_stops_the_run_and_its_checkpoint_resumes_exactly(tmp_path, ray_instance):
    cfg = tiny(**{"train.episodes": 15})
    run(cfg, tmp_path / "reference", "inline")
    out = tmp_path / "run"
    with pytest.raises(WorkerDied) as info:
        run(cfg, out, "ray", callbacks=[KillWorker()])
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("rollout worker 1 (environments 3..4) died")
    assert "continues it from its checkpoint after episode 5" in message
    assert len(rows(out / "metrics.csv")) == 5
    run(cfg, out, "ray", resume=True)
    assert rows(out / "metrics.csv") == rows(tmp_path / "reference" / "metrics.csv")
    assert rows(out / "updates.csv") == rows(tmp_path / "reference" / "updates.csv")
