"""Sweep machinery: grid parsing, job names, run_jobs on the local process pool (skip finished
jobs, resume), result files, and the CLI's input errors.

The jobs here run a stand-in job function (``fake_job``) in the pool's worker processes, so the
machinery is tested apart from training; tests/sweep/test_sweep_train.py runs real training jobs.
"""

from __future__ import annotations

import csv
import json
import math
import os

import pytest

from marl_aris.cli import main
from marl_aris.config import load_config, save_config
from marl_aris.errors import UserError
from marl_aris.run_dir import JOB_INFO_NAME, SUMMARY_NAME
from marl_aris.sweep import job_name, make_jobs, parse_grid, run_jobs, write_results
from marl_aris.sweep.aggregate import ci95_t, t975
from marl_aris.sweep.jobs import check_run_dir

PT = "channel.tx_power_dbm"


def fake_job(job) -> dict:
    """Stand-in for training: counts its calls, writes config and summary."""
    job.run_dir.mkdir(parents=True, exist_ok=True)
    with open(job.run_dir / "calls.txt", "a") as fh:
        fh.write("call\n")
    pt = job.config.channel.tx_power_dbm
    save_config(job.config, job.run_dir / "config.yaml")
    summary = {"final": {"reward": pt + job.seed, "sum_rate": 2.0 * pt}, "episodes": 2, "policy": "fake"}
    (job.run_dir / SUMMARY_NAME).write_text(json.dumps(summary))
    return summary


def crash_job(job) -> dict:
    """Stand-in for a job whose process dies (killed, out of memory) at 13 dBm."""
    if job.config.channel.tx_power_dbm == 13.0:
        os._exit(3)
    return fake_job(job)


def read_csv(path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def calls(job) -> int:
    return len((job.run_dir / "calls.txt").read_text().splitlines())


# ---------------------------------------------------------------------------------------------
# grid and names
# ---------------------------------------------------------------------------------------------


def test_parse_grid_splits_outside_brackets():
    grid = parse_grid(
        ["channel.tx_power_dbm=10,20.5", "scenario.uav_start=[[0,35]],[[20,35]]", "system.access=noma, oma"]
    )
    assert grid == {
        PT: [10, 20.5],
        "scenario.uav_start": [[[0, 35]], [[20, 35]]],
        "system.access": ["noma", "oma"],
    }


@pytest.mark.parametrize(
    "item, message",
    [
        ("channel.tx_power_dbm", "expected key=v1,v2"),
        ("=1,2", "expected key=v1,v2"),
        ("channel.tx_power_dbm=", "expected key=v1,v2"),
        ("channel.tx_power_dbm=10,,20", "empty value"),
        ("scenario.uav_start=[[0,35],[1,2]", "unbalanced"),
    ],
)
def test_parse_grid_rejects_malformed(item, message):
    with pytest.raises(UserError, match=message):
        parse_grid([item])


def test_parse_grid_rejects_repeated_key():
    with pytest.raises(UserError, match="given twice"):
        parse_grid([f"{PT}=10", f"{PT}=20"])


def test_make_jobs_product_names_and_seeds(tmp_path):
    jobs = make_jobs(
        "configs/paper.yaml",
        {PT: [10, 20], "scenario.ris_elements": [60]},
        2,
        tmp_path,
        overrides={"train.seed": 5},
    )
    names = [j.name for j in jobs]
    assert names == [
        "tx_power_dbm=10__ris_elements=60__seed5",
        "tx_power_dbm=10__ris_elements=60__seed6",
        "tx_power_dbm=20__ris_elements=60__seed5",
        "tx_power_dbm=20__ris_elements=60__seed6",
    ]
    assert [j.seed for j in jobs] == [5, 6, 5, 6]
    assert jobs[2].config.channel.tx_power_dbm == 20.0 and jobs[2].config.scenario.ris_elements == 60
    assert jobs[0].params == {PT: 10.0, "scenario.ris_elements": 60}  # canonical types
    assert jobs[3].run_dir == tmp_path / "runs" / names[3]
    # the same point typed differently (10 / 10.0) is the same job
    again = make_jobs("configs/paper.yaml", {"scenario.ris_elements": [60], PT: [10.0]}, [5], tmp_path)
    assert again[0].name == names[0]


def test_job_name_is_safe_and_distinct_for_lists():
    a = job_name({"scenario.uav_start": [[0.0, 35.0]]}, 0)
    b = job_name({"scenario.uav_start": [[0.0, 36.0]]}, 0)
    assert a != b and "/" not in a and " " not in a and a.endswith("__seed0")
    assert job_name({"scenario.uav_start": [[0.0, 35.0]]}, 0) == a
    # keys sharing a last component keep their section
    both = job_name({"x.lam": 0.6, "y.lam": 0.7}, 1)
    assert both == "x.lam=0.6__y.lam=0.7__seed1"


@pytest.mark.parametrize(
    "grid, message",
    [
        ({"scenario.ris_elementz": [60]}, "did you mean 'scenario.ris_elements'"),
        ({"scenario.ris_elements": [60, 0]}, "scenario.ris_elements: must be > 0"),
        ({"train.seed": [1, 2]}, "--seeds"),
        ({PT: []}, "no values"),
    ],
)
def test_make_jobs_rejects_bad_grids(tmp_path, grid, message):
    with pytest.raises(UserError, match=message):
        make_jobs("configs/paper.yaml", grid, 1, tmp_path)


# ---------------------------------------------------------------------------------------------
# running: local pool, skip finished, failing job, resume
# ---------------------------------------------------------------------------------------------


def test_local_sweep_two_points_two_seeds_then_resume(tmp_path):
    # first call: seed 0 only, as if the sweep had been stopped half-way
    first = make_jobs("configs/paper.yaml", {PT: [10, 20]}, 1, tmp_path)
    res = run_jobs(first, "local", max_workers=2, job_fn=fake_job)
    assert [r.status for r in res] == ["done", "done"]
    assert all(r.backend == "local" and r.host for r in res)
    assert all((j.run_dir / JOB_INFO_NAME).is_file() for j in first)

    # second call: 2 points x 2 seeds; the two seed-0 runs are found and not rerun
    jobs = make_jobs("configs/paper.yaml", {PT: [10, 20]}, 2, tmp_path)
    seen = []
    res = run_jobs(jobs, "local", max_workers=2, job_fn=fake_job, on_result=seen.append)
    assert [r.status for r in res] == ["skipped", "done", "skipped", "done"]
    assert [calls(j) for j in jobs] == [1, 1, 1, 1]
    assert [r.status for r in seen[:2]] == ["skipped", "skipped"]  # reported before the runs
    assert res[0].backend == "local" and res[0].summary["final"]["reward"] == 10.0

    results_csv, aggregate_csv = write_results(res, tmp_path)
    rows = read_csv(results_csv)
    assert [r["name"] for r in rows] == [j.name for j in jobs]
    assert [float(r[PT]) for r in rows] == [10, 10, 20, 20]
    assert [int(r["seed"]) for r in rows] == [0, 1, 0, 1]
    assert [float(r["final.reward"]) for r in rows] == [10, 11, 20, 21]
    assert {r["backend"] for r in rows} == {"local"} and all(r["error"] == "" for r in rows)
    agg = read_csv(aggregate_csv)
    assert [float(r[PT]) for r in agg] == [10, 20]
    assert [int(r["seeds"]) for r in agg] == [2, 2]
    assert [float(r["final.reward_mean"]) for r in agg] == [10.5, 20.5]
    # t interval of {10, 11}: t(0.975, 1) * s / sqrt(2) with s = 1 / sqrt(2)
    assert float(agg[0]["final.reward_ci95"]) == pytest.approx(12.706 * 0.5)
    assert float(agg[1]["final.sum_rate_ci95"]) == 0.0
    assert "policy_mean" not in agg[0]  # text entries of the summary are not metrics

    # third call: nothing left to run, no backend started
    res = run_jobs(jobs, "local", max_workers=1, job_fn=fake_job)
    assert all(r.status == "skipped" for r in res) and [calls(j) for j in jobs] == [1, 1, 1, 1]


def test_a_dying_job_process_fails_alone(tmp_path):
    jobs = make_jobs("configs/paper.yaml", {PT: [13, 10]}, 1, tmp_path)
    res = run_jobs(jobs, "local", max_workers=2, job_fn=crash_job)
    assert [r.status for r in res] == ["failed", "done"]
    assert res[0].error == (
        "worker lost: ChildProcessError: the job's process ended with exit code 3 before returning a result"
    )
    assert res[1].summary["final"]["reward"] == 10.0


def test_reused_folder_with_another_config_is_refused(tmp_path):
    (job,) = make_jobs("configs/paper.yaml", {PT: [10]}, 1, tmp_path)
    save_config(load_config(job.config, {"scenario.ris_elements": 30}), job.run_dir / "config.yaml")
    with pytest.raises(UserError, match=r"different config \(scenario.ris_elements: 30 there, 120 now"):
        check_run_dir(job)
    save_config(load_config(job.config, {"train.device": "cuda"}), job.run_dir / "config.yaml")
    check_run_dir(job)  # where it trained does not matter


T975 = {1: 12.7062, 2: 4.3027, 5: 2.5706, 29: 2.0452, 30: 2.0423, 31: 2.0395, 50: 2.0086, 200: 1.9719}
"""Student t 0.975 quantiles (scipy.stats.t.ppf(0.975, df), as printed in t tables)"""


def test_t_quantiles_and_interval():
    for df, q in T975.items():
        assert t975(df) == pytest.approx(q, abs=2e-3)
    assert math.isnan(ci95_t([1.0]))
    assert ci95_t([1.0, 2.0, 3.0]) == pytest.approx(4.303 * 1.0 / math.sqrt(3))


# ---------------------------------------------------------------------------------------------
# CLI input errors: one line, exit 2, nothing written
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--grid", "channel.tx_power_dbm"], "--grid 'channel.tx_power_dbm': expected key=v1,v2"),
        (["--grid", "channel.tx_powr_dbm=10,20"], "did you mean 'channel.tx_power_dbm'"),
        (["--grid", "scenario.ris_elements=60,-1"], "scenario.ris_elements: must be > 0"),
        (["--seeds", "0"], "--seeds must be >= 1"),
        (["--address", "127.0.0.1:6379"], "--address is for --backend ray"),
        (["--workers", "0"], "--workers must be >= 1"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(tmp_path, capsys, extra, message):
    out = tmp_path / "sweep"
    code = main(["sweep", "configs/paper.yaml", "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (out / "results.csv").exists()


def test_cli_unreachable_ray_address_fails_fast(tmp_path, capsys):
    pytest.importorskip("ray", reason="Ray is not installed (pip install '.[ray]')")
    out = tmp_path / "sweep"
    code = main(
        ["sweep", "configs/paper.yaml", "--backend", "ray", "--address", "127.0.0.1:1", "--out", str(out)]
    )
    err = capsys.readouterr().err
    assert code == 2 and "--address 127.0.0.1:1: no Ray cluster answers there" in err
    assert not out.exists()


def test_ctrl_c_ends_a_running_sweep_with_one_line_and_resumable_runs(tmp_path):
    """SIGINT reaches the whole process group (the terminal's Ctrl-C): the jobs ignore it, the
    sweep ends them cleanly (no per-job tracebacks, no leaked-semaphore warnings, no temporary
    files) and exits 130."""
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "sweep"
    cmd = [
        sys.executable,
        "-m",
        "marl_aris",
        "sweep",
        str(root / "configs" / "paper.yaml"),
        "--out",
        str(out),
        "--workers",
        "2",
        "--grid",
        "channel.tx_power_dbm=10,20",
        "--set",
        "train.episodes=2000",
        "--set",
        "train.num_envs=2",
        "--set",
        "scenario.slots=20",
        "--set",
        "train.rollout_slots=10",
        "--set",
        "scenario.ris_elements=4",
    ]
    env = {**os.environ, "PYTHONPATH": str(root)}

    def own_group_with_ctrl_c():  # in the child, before exec
        os.setsid()
        # a shell without job control starts background commands with SIGINT ignored, and
        # an ignored disposition survives exec: restore the terminal's default
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=own_group_with_ctrl_c,
        env=env,
    )
    try:
        deadline = time.monotonic() + 120
        while len(list(out.glob("runs/*/checkpoint.pt"))) < 2:  # both jobs are training
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stderr
    assert stderr == "marl-aris sweep: interrupted\n", stderr
    assert not list(out.rglob("*.tmp"))


def test_layouts_repeat_every_point_and_seed_and_aggregate_over_them(tmp_path):
    """``--layouts N``: every grid point and seed on N layout seeds; the layout is not a grid
    value, so aggregate.csv is over layouts x seeds and results.csv names each run's layout."""
    from marl_aris.sweep.aggregate import aggregate_table, results_table
    from marl_aris.sweep.jobs import JobResult

    jobs = make_jobs(
        "configs/paper.yaml", {PT: [10, 20]}, 2, tmp_path, overrides={"scenario.layout_seed": 4}, layouts=3
    )
    assert len(jobs) == 2 * 2 * 3
    assert jobs[0].name == "tx_power_dbm=10__seed0__layout4" and jobs[2].name.endswith("__layout6")
    assert [j.config.scenario.layout_seed for j in jobs[:3]] == [4, 5, 6]
    assert all(j.params == {PT: 10.0} for j in jobs[:6])
    results = [JobResult(j, "done", {}, metrics={"reward": float(i)}) for i, j in enumerate(jobs)]
    columns, rows = aggregate_table(results)
    assert [r["seeds"] for r in rows] == [6, 6]
    assert rows[0]["reward_mean"] == pytest.approx(2.5)  # runs 0..5: 2 seeds x 3 layouts
    columns, rows = results_table(results)
    assert columns.index("layout_seed") == columns.index("seed") + 1
    assert [r["layout_seed"] for r in rows[:3]] == [4, 5, 6]
    # without --layouts nothing changes
    assert "layout_seed" not in results_table(results[:1])[0]
    with pytest.raises(UserError, match="scenario.layout_seed"):
        make_jobs("configs/paper.yaml", {"scenario.layout_seed": [0, 1]}, 1, tmp_path, layouts=2)
    with pytest.raises(UserError, match="--layouts"):
        make_jobs("configs/paper.yaml", {}, 1, tmp_path, layouts=0)


def test_the_backends_import_only_the_backend_interface_from_the_sweep():
    """No circle: ``sweep/jobs.py`` picks a backend; the backends import only ``sweep/backend.py``."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "marl_aris" / "sweep"
    for name in ("local.py", "ray_backend.py", "backend.py"):
        tree = ast.parse((root / name).read_text())
        imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        sweep = {m for m in imported if m.startswith("marl_aris.sweep")}
        assert sweep <= ({"marl_aris.sweep.backend"} if name != "backend.py" else set()), (name, sweep)
