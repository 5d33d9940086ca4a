"""``python -m marl_aris evaluate`` as a user runs it: the JSON summary for good input, and for bad
input exit status 2 with exactly one stderr line naming the key or file, and no traceback
 (docs/design.md, "At the command line").

Every command runs in its own process. Two run as fresh ``python -m marl_aris`` interpreters;
the others are forked, one at a time, from one interpreter that has imported ``marl_aris.cli``
once (importing torch costs seconds of CPU per process): each child runs ``marl_aris/__main__.py``
with its own ``sys.argv``, stdout and stderr, exactly as ``python -m marl_aris`` does, and an
uncaught exception prints its traceback and exits 1 as in a fresh interpreter.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from reference_model import LAYOUT_A, layout_overrides

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "configs" / "paper.yaml")
QUICK = [
    "--episodes",
    "2",
    "--set",
    "scenario.slots=10",
    "--set",
    "scenario.ris_elements=4",
    "--device",
    "cpu",
]


def explicit_sets(**changes) -> list[str]:
    over = {**layout_overrides(LAYOUT_A), **{f"scenario.{k}": v for k, v in changes.items()}}
    out = []
    for key, value in over.items():
        out += ["--set", f"{key}={json.dumps(value)}"]
    return out


# name -> (argv after `evaluate`, text the single error line must contain)
BAD = {
    "misspelt_key": (
        [PAPER, "--policy", "hover_random_ps", "--set", "scenario.ris_elemnts=8"],
        ["scenario.ris_elemnts", "scenario.ris_elements"],
    ),
    "unknown_key_in_yaml": (
        ["{tmp}/unknown.yaml", "--policy", "hover_random_ps"],
        ["system.acess", "system.access"],
    ),
    "wrong_type": (
        [PAPER, "--policy", "hover_random_ps", "--set", "scenario.num_cells=two"],
        ["scenario.num_cells"],
    ),
    "k_below_one": (
        [PAPER, "--policy", "hover_random_ps", "--set", "scenario.ris_elements=0"],
        ["scenario.ris_elements"],
    ),
    "tx_power_nan": (
        [PAPER, "--policy", "hover_random_ps", "--set", "channel.tx_power_dbm=.nan"],
        ["channel.tx_power_dbm"],
    ),
    "lam_out_of_range": (
        [PAPER, "--policy", "hover_random_ps", "--set", "baseline.lam=1.2"],
        ["baseline.lam", "(0.5, 1)"],
    ),
    "position_outside_area": (
        [PAPER, "--policy", "hover_random_ps", *explicit_sets(uav_start=[[0.0, 80.0]])],
        ["scenario.uav_start"],
    ),
    "uav_start_in_forbidden_disk": (
        [PAPER, "--policy", "hover_random_ps", *explicit_sets(uav_start=[[-5.0, 10.0]])],
        ["scenario.uav_start", "forbidden"],
    ),
    "edge_user_inside_cell": (
        [PAPER, "--policy", "hover_random_ps", *explicit_sets(edge_users=[[30.0, 30.0]])],
        ["scenario.edge_users"],
    ),
    "missing_config_file": (
        ["{tmp}/does_not_exist.yaml", "--policy", "hover_random_ps"],
        ["does_not_exist.yaml"],
    ),
    "invalid_yaml": (["{tmp}/broken.yaml", "--policy", "hover_random_ps"], ["broken.yaml", "YAML"]),
    "unknown_policy": ([PAPER, "--policy", "best"], ["--policy", "best"]),
    "tx_power_overflowing": (
        [PAPER, "--policy", "closed_form", "--set", "channel.tx_power_dbm=5000"],
        ["channel.tx_power_dbm", "[-100, 100]"],
    ),
    "grid_cluster_out_of_range": (
        [
            PAPER,
            "--policy",
            "closed_form",
            "--set",
            "scenario.layout=line",
            "--set",
            "scenario.num_cells=4",
            "--set",
            "scenario.clusters=[[0,9]]",
        ],
        ["scenario.clusters[0]", "BS 9"],
    ),
}
FRESH = {"missing_config_file"}  # bad inputs that also run in a fresh interpreter
GOOD = [PAPER, "--policy", "hover_random_ps", "--json", "--seed", "1", *QUICK, *explicit_sets()]


FORK_RUNNER = textwrap.dedent("""
    import json, os, runpy, sys, tempfile, traceback
    import marl_aris.cli

    marl_aris.cli.build_parser()  # imports torch and every sub-command module, once

    results = {}
    for name, argv in json.load(sys.stdin).items():
        out_f, err_f = tempfile.TemporaryFile(), tempfile.TemporaryFile()
        pid = os.fork()
        if pid == 0:
            os.dup2(out_f.fileno(), 1)
            os.dup2(err_f.fileno(), 2)
            sys.argv = ["marl_aris", "evaluate", *argv]
            try:
                runpy.run_module("marl_aris", run_name="__main__", alter_sys=True)
                code = 0
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (exc.code is not None)
                if isinstance(exc.code, str):
                    print(exc.code, file=sys.stderr)
            except BaseException:
                traceback.print_exc()
                code = 1
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(int(code))
        _, status = os.waitpid(pid, 0)
        out_f.seek(0)
        err_f.seek(0)
        results[name] = [os.waitstatus_to_exitcode(status), out_f.read().decode(),
                         err_f.read().decode()]
    json.dump(results, sys.stdout)
""")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Every command's (exit status, stdout, stderr), by name."""
    tmp = tmp_path_factory.mktemp("cli")
    (tmp / "unknown.yaml").write_text("system:\n  acess: oma\n")
    (tmp / "broken.yaml").write_text("scenario:\n  layout: [paper\n  slots: 3\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MARL_ARIS_THREADS": "1"}
    commands = {name: [a.replace("{tmp}", str(tmp)) for a in argv] for name, (argv, _) in BAD.items()}
    # without fork (Windows) every command runs in a fresh interpreter
    fresh = {name: commands[name] for name in (FRESH if hasattr(os, "fork") else commands)}
    fresh["good"] = GOOD

    def start(argv):
        return subprocess.Popen(
            [sys.executable, *argv],
            cwd=tmp,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    procs = {name: start(["-m", "marl_aris", "evaluate", *argv]) for name, argv in fresh.items()}
    out = {}
    if hasattr(os, "fork"):
        forked = start(["-c", FORK_RUNNER])
        stdout, stderr = forked.communicate(json.dumps(commands), timeout=300)
        assert forked.returncode == 0, stderr
        out = {name: tuple(v) for name, v in json.loads(stdout).items()}
    for name, proc in procs.items():
        p_out, p_err = proc.communicate(timeout=300)
        out["fresh:" + name] = (proc.returncode, p_out, p_err)
        out.setdefault(name, out["fresh:" + name])
    return out


def test_good_input_prints_spec_json(runs):
    code, stdout, stderr = runs["good"]
    assert code == 0, stderr
    summary = json.loads(stdout)
    for key in (
        "policy",
        "episodes",
        "mean_reward",
        "mean_sum_rate",
        "mean_rates",
        "qos_violation_rate",
        "safety_violations",
    ):
        assert key in summary
    assert summary["policy"] == "hover_random_ps" and summary["episodes"] == 2
    assert list(summary["mean_rates"]) == ["c0", "c1", "f0"]
    assert summary["mean_sum_rate"] == pytest.approx(sum(summary["mean_rates"].values()), rel=1e-6)
    assert summary["safety_violations"] == 0.0  # hover never violates
    assert 0.0 <= summary["qos_violation_rate"] <= 1.0
    assert "Traceback" not in stderr


@pytest.mark.parametrize("name", list(BAD) + ["fresh:" + n for n in sorted(FRESH)])
def test_bad_input_exits_2_with_one_line(runs, name):
    code, stdout, stderr = runs[name]
    assert code == 2, (stdout, stderr)
    assert "Traceback" not in stderr and "Traceback" not in stdout
    lines = stderr.strip("\n").split("\n")
    assert len(lines) == 1, stderr
    for needle in BAD[name.removeprefix("fresh:")][1]:
        assert needle in lines[0], lines[0]
    assert stdout == ""


@pytest.mark.parametrize(
    "layout",
    [["--set", "scenario.clusters=[]"], ["--set", "scenario.layout=line", "--set", "scenario.num_cells=1"]],
)
@pytest.mark.parametrize("policy", ["closed_form", "exhaustive", "no_ris", "los", "los_map"])
def test_csi_baselines_run_on_a_layout_without_clusters(layout, policy, capsys):
    """No CoMP cluster, no edge user: the lambda search has nothing to choose (it used to index
    an empty cluster table)."""
    from marl_aris.cli import main

    argv = ["evaluate", PAPER, "--policy", policy, "--json", "--set", "baseline.grid_m=10", *QUICK, *layout]
    assert main(argv) == 0, capsys.readouterr().err
    assert json.loads(capsys.readouterr().out)["mean_sum_rate"] > 0
