"""The scripts in examples/ run end to end (tiny budgets) and print what their docstrings say."""

import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run(script: str, *args: str) -> str:
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_every_example_is_covered_here():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == [
        "pettingzoo_random.py",
        "record_episode.py",
        "train_and_compare.py",
    ]


def test_pettingzoo_random(tmp_path):
    out = run("pettingzoo_random.py", "--episodes", "1", "--slots", "5")
    assert out.count("episode 0: return") == 2
    assert "uav_0" in out and "uav_2" in out and "11 agents" in out


def test_train_and_compare(tmp_path):
    out = run(
        "train_and_compare.py",
        "--episodes",
        "2",
        "--out",
        str(tmp_path / "run"),
        "--eval-episodes",
        "2",
        "--set",
        "scenario.slots=5",
        "--set",
        "train.num_envs=2",
    )
    assert (tmp_path / "run" / "checkpoint.pt").is_file()
    for label in ("MO-PPO (trained)", "random", "hover, random phases", "closed form", "no RIS"):
        assert label in out


def test_record_episode(tmp_path):
    out = run("record_episode.py", "--out", str(tmp_path))
    assert (tmp_path / "paper_closed_form.rrd").is_file() and (tmp_path / "line_random.rrd").is_file()
    assert "slots" in out and "static" in out
