"""The CUDA path: simulator against the CPU, trainer tensors on the GPU, a sweep job on the GPU.

Those tests need a GPU and are skipped without one (CI has none; ``benchmarks/gpu_check.sh``
runs the full check on a GPU machine). What runs everywhere: ``--device cuda`` without a GPU is
a one-line error, and the GPU check script itself runs CPU against CPU and can fail.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
import torch

from marl_aris.cli import main
from marl_aris.sweep import make_jobs, run_jobs

needs_cuda = pytest.mark.skipif(
    not torch.cuda.is_available(),
    reason="no CUDA device here (CI has none); benchmarks/gpu_check.sh checks the CUDA path on a GPU",
)
CUDA = torch.device("cuda")


@pytest.fixture(scope="module")
def gpu_check():
    """benchmarks/gpu_check.py as a module."""
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "gpu_check.py"
    spec = importlib.util.spec_from_file_location("gpu_check", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@needs_cuda
@pytest.mark.parametrize(
    "case", ["paper_c64_learned", "paper_c128_closed_form_lambda_search", "hex6_2aris_random_phases_3bit"]
)
def test_simulator_on_cuda_matches_cpu(gpu_check, case):
    overrides, lam_mode = gpu_check.CASES[case]
    r = gpu_check.compare_case(case, overrides, lam_mode, CUDA, num_envs=32, slots=20)
    assert r["ok"], r


@needs_cuda
def test_trainer_tensors_stay_on_cuda(gpu_check):
    r = gpu_check.check_trainer(CUDA, episodes=4, slots=20, num_envs=2)
    assert r["ok"] and r["updates"] >= 2, r


@needs_cuda
def test_sweep_job_trains_on_cuda(tmp_path):
    jobs = make_jobs(
        "configs/paper.yaml",
        {"channel.tx_power_dbm": [10]},
        1,
        tmp_path,
        device="cuda",
        overrides={"train.episodes": 2, "scenario.slots": 10, "train.num_envs": 2},
    )
    (res,) = run_jobs(jobs, "local")
    assert res.status == "done", res.error
    assert json.loads((res.job.run_dir / "summary.json").read_text())["device"].startswith("cuda")


@needs_cuda
def test_rollout_workers_feed_a_learner_on_cuda(tmp_path):
    """train.rollout_workers: the learner on the GPU, the shards' environments on the CPU (inline
    here: the Ray actors run the same shards and exchange the same CPU tensors)."""
    from marl_aris.config import load_config
    from marl_aris.train.trainer import Trainer

    overrides = {
        "scenario.ris_elements": 4,
        "scenario.slots": 20,
        "train.rollout_slots": 10,
        "train.num_envs": 3,
        "train.episodes": 3,
        "train.epochs": 2,
        "train.rollout_workers": 2,
        "train.device": "cuda",
    }
    trainer = Trainer(
        load_config("configs/paper.yaml", overrides),
        tmp_path / "run",
        progress=False,
        rollout_backend="inline",
    )
    shards = list(trainer.workers._shards)
    assert len(shards) == 2
    summary = trainer.run()
    assert all(s.env.device.type == "cpu" for s in shards)
    assert summary["episodes"] == 3 and summary["device"].startswith("cuda")
    assert trainer.flat_params.device.type == "cuda" and trainer.storage.reward.device.type == "cuda"
    assert trainer.obs_norm["joint"].mean.device.type == "cuda"


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the error shown where there is no GPU")
def test_device_cuda_without_gpu_is_one_line_error(tmp_path, capsys):
    code = main(
        [
            "sweep",
            "configs/paper.yaml",
            "--device",
            "cuda",
            "--out",
            str(tmp_path / "s"),
            "--set",
            "train.episodes=2",
            "--set",
            "scenario.slots=10",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "--device cuda: no GPU on this machine" in err


def test_gpu_check_runs_cpu_against_cpu(gpu_check):
    assert gpu_check.main(["--device", "cpu", "--quick"]) == 0


def test_gpu_check_detects_a_difference(gpu_check, monkeypatch):
    replay = gpu_check.ReplayedNoise.next

    def perturbed(self):  # the "device" side gets draws 0.1% off the CPU's
        normal, uniform = replay(self)
        return normal * 1.001, uniform

    monkeypatch.setattr(gpu_check.ReplayedNoise, "next", perturbed)
    overrides, lam_mode = gpu_check.CASES["paper_c64_learned"]
    r = gpu_check.compare_case("perturbed", overrides, lam_mode, torch.device("cpu"), 8, 10)
    assert not r["ok"] and r["max_rate_err"] > r["rate_tol"]
