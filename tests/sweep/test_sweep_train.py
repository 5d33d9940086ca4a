"""``marl-aris sweep`` end to end with real (tiny) training jobs: 2 grid points x 2 seeds on the
local process pool and on a local Ray instance, a failing job, and the resume of a partly
finished sweep."""

from __future__ import annotations

import csv
import json

import pytest

from marl_aris.cli import main

TINY = [
    "--set",
    "train.episodes=2",
    "--set",
    "scenario.slots=10",
    "--set",
    "train.num_envs=2",
    "--set",
    "train.epochs=1",
    "--device",
    "cpu",
    "--cpus-per-job",
    "1",
]
GRID = ["--grid", "channel.tx_power_dbm=10,20"]
NAMES = [
    "tx_power_dbm=10__seed0",
    "tx_power_dbm=10__seed1",
    "tx_power_dbm=20__seed0",
    "tx_power_dbm=20__seed1",
]


def read_csv(path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_local_sweep_failing_job_then_resume(tmp_path, capsys):
    out = tmp_path / "sweep"
    broken = out / "runs" / "tx_power_dbm=20__seed0"
    broken.mkdir(parents=True)
    (broken / "checkpoint.pt").write_bytes(b"not a checkpoint")  # this job cannot resume

    code = main(["sweep", "configs/paper.yaml", *GRID, "--seeds", "1", "--out", str(out), *TINY])
    text = capsys.readouterr().out
    assert code == 1
    assert "FAILED tx_power_dbm=20__seed0: CheckpointError" in text
    assert "done tx_power_dbm=10__seed0" in text
    rows = read_csv(out / "results.csv")
    assert [r["status"] for r in rows] == ["done", "failed"]
    assert rows[1]["error"].startswith("CheckpointError: checkpoint") and "corrupt" in rows[1]["error"]
    assert rows[1]["reward_last_tenth"] == "" and "Traceback" in (broken / "error.txt").read_text()
    assert float(rows[0]["episodes"]) == 2 and rows[0]["reward_last_tenth"] != ""
    agg = read_csv(out / "aggregate.csv")
    assert [(int(r["seeds"]), int(r["failed"])) for r in agg] == [(1, 0), (0, 1)]
    assert agg[1]["reward_last_tenth_mean"] == "" and agg[0]["reward_last_tenth_ci95"] == ""
    first_summary = out / "runs" / NAMES[0] / "summary.json"
    stamp = first_summary.stat().st_mtime_ns

    # second call, now 2 points x 2 seeds: the finished job is not rerun, the failed one is
    (broken / "checkpoint.pt").unlink()
    code = main(["sweep", "configs/paper.yaml", *GRID, "--seeds", "2", "--out", str(out), *TINY])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "1 finished earlier, 0 failed" in text and "3 job(s) ran" in text
    assert not (broken / "error.txt").exists()
    assert first_summary.stat().st_mtime_ns == stamp
    for name in NAMES:
        summary = json.loads((out / "runs" / name / "summary.json").read_text())
        assert summary["episodes"] == 2 and summary["env_steps"] == 20
    rows = read_csv(out / "results.csv")
    assert [r["name"] for r in rows] == NAMES
    assert [r["status"] for r in rows] == ["skipped", "done", "done", "done"]
    assert {r["backend"] for r in rows} == {"local"}
    agg = read_csv(out / "aggregate.csv")
    assert [(float(r["channel.tx_power_dbm"]), int(r["seeds"])) for r in agg] == [(10, 2), (20, 2)]
    for r in agg:
        assert float(r["sum_rate_last_tenth_ci95"]) >= 0.0
        assert float(r["reward_last_tenth_mean"]) == pytest.approx(
            sum(
                float(x["reward_last_tenth"])
                for x in rows
                if x["channel.tx_power_dbm"] == r["channel.tx_power_dbm"]
            )
            / 2
        )


def test_ray_sweep_two_points_two_seeds(tmp_path, capsys):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install '.[ray]')")
    out = tmp_path / "sweep"
    code = main(
        ["sweep", "configs/paper.yaml", *GRID, "--seeds", "2", "--backend", "ray", "--out", str(out), *TINY]
    )
    text = capsys.readouterr().out
    assert code == 0, text
    assert "started a local Ray instance" in text and "backend ray" in text
    assert not ray.is_initialized()  # the instance started for the sweep is shut down
    rows = read_csv(out / "results.csv")
    assert [r["name"] for r in rows] == NAMES
    assert {r["status"] for r in rows} == {"done"} and {r["backend"] for r in rows} == {"ray"}
    for name in NAMES:
        assert json.loads((out / "runs" / name / "summary.json").read_text())["episodes"] == 2
        assert json.loads((out / "runs" / name / "job.json").read_text())["backend"] == "ray"
    assert len(read_csv(out / "aggregate.csv")) == 2
