"""``marl-aris bench``: the keys of its JSON summary, measured in one run."""

from __future__ import annotations

import json

import pytest

from marl_aris.cli import main


def test_bench_quick_json_has_the_spec_keys(capsys):
    assert main(["bench", "--quick", "--json", "--num-envs", "32"]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in (
        "pettingzoo_env_steps_per_s",
        "batched_env_steps_per_s",
        "train_env_steps_per_s",
        "vector_env_steps_per_s",
        "noise_bound_env_steps_per_s",
    ):
        assert result[key] > 0, key
    assert result["batched_num_envs"] == 32
    assert result["batched_over_pettingzoo"] == pytest.approx(
        result["batched_env_steps_per_s"] / result["pettingzoo_env_steps_per_s"]
    )
    assert result["agents_mode"] == "joint" and result["ris_elements"] == 120  # the paper config
    assert result["torch_threads"] == 1
    assert result["train"]["num_envs"] == 2 and result["train"]["env_steps"] == 2 * 250


def test_bench_text_output_and_bad_arguments(capsys):
    assert main(["bench", "--quick", "--num-envs", "8", "--set", "scenario.slots=20"]) == 0
    out = capsys.readouterr().out
    assert "PettingZoo env loop" in out and "env-steps/s" in out
    assert main(["bench", "--num-envs", "0"]) == 2
    assert "--num-envs must be in 1..262,144, got 0" in capsys.readouterr().err
    assert main(["bench", "--num-envs", str(10**12)]) == 2
    assert "--num-envs must be in 1..262,144" in capsys.readouterr().err
    assert main(["bench", "--set", "scenario.slot=3"]) == 2
    assert "did you mean 'scenario.slots'" in capsys.readouterr().err


@pytest.mark.parametrize("mode", ["joint", "per_entity"])
def test_single_env_floor_benchmark_splits_a_step(mode):
    """benchmarks/single_env_floor.py: the parts of a PettingZoo step and the call-count floor."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "benchmarks" / "single_env_floor.py"
    proc = subprocess.run(
        [
            sys.executable,
            str(script),
            "--steps",
            "40",
            "--json",
            "--set",
            f"agents.mode={mode}",
            "--set",
            "scenario.ris_elements=8",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    r = json.loads(proc.stdout)
    assert r["agents_mode"] == mode
    for key in (
        "actions_us",
        "simulator_us",
        "observations_us",
        "infos_us",
        "torch_us_per_call",
        "numpy_us_per_call",
    ):
        assert r[key] > 0, key
    assert r["pettingzoo_steps_per_s"] == pytest.approx(1e6 / r["pettingzoo_us_per_step"])
    # a slot makes dozens of operator calls from Python (moves, channels, rates, observations)
    assert 30 < r["torch_calls_per_step"] < 2000
    assert r["floor_us_torch"] == pytest.approx(r["torch_calls_per_step"] * r["torch_us_per_call"])
    assert r["floor_us_numpy"] == pytest.approx(r["torch_calls_per_step"] * r["numpy_us_per_call"])
    assert r["target_us_per_step"] == pytest.approx(1e6 / 3000)
