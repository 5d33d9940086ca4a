"""``marl-aris bench``: the SPEC section 7 keys, measured in one run."""

from __future__ import annotations

import json

import pytest

from marl_aris.cli import main


def test_bench_quick_json_has_the_spec_keys(capsys):
    assert main(["bench", "--quick", "--json", "--num-envs", "32"]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("pettingzoo_env_steps_per_s", "batched_env_steps_per_s",
                "train_env_steps_per_s", "vector_env_steps_per_s", "noise_bound_env_steps_per_s"):
        assert result[key] > 0, key
    assert result["batched_num_envs"] == 32
    assert result["batched_over_pettingzoo"] == pytest.approx(
        result["batched_env_steps_per_s"] / result["pettingzoo_env_steps_per_s"])
    assert result["agents_mode"] == "joint" and result["ris_elements"] == 120  # the paper config
    assert result["torch_threads"] == 1
    assert result["train"]["num_envs"] == 2 and result["train"]["env_steps"] == 2 * 250


def test_bench_text_output_and_bad_arguments(capsys):
    assert main(["bench", "--quick", "--num-envs", "8", "--set", "scenario.slots=20"]) == 0
    out = capsys.readouterr().out
    assert "PettingZoo env loop" in out and "env-steps/s" in out
    assert main(["bench", "--num-envs", "0"]) == 2
    assert "--num-envs must be >= 1" in capsys.readouterr().err
    assert main(["bench", "--set", "scenario.slot=3"]) == 2
    assert "did you mean 'scenario.slots'" in capsys.readouterr().err
