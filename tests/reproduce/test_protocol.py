"""The study protocol's result cache: a stored result is reused only for equal settings and, for a
trained cell, the same checkpoint."""

from __future__ import annotations

import json

from marl_aris.reproduce.protocol import cached, checkpoint_digest
from marl_aris.run_dir import CHECKPOINT_NAME, SUMMARY_NAME


def _finished_run(folder, checkpoint: bytes):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / CHECKPOINT_NAME).write_bytes(checkpoint)
    (folder / SUMMARY_NAME).write_text("{}")
    return folder


def test_a_trained_cell_is_evaluated_again_when_its_checkpoint_changes(tmp_path):
    run, path, calls = tmp_path / "run", tmp_path / "result.json", []

    def compute():
        calls.append(1)
        return {"mean_reward": float(len(calls))}

    settings = {"method": "mo_ppo", "seed": 0}
    assert checkpoint_digest(run) is None  # not finished: nothing to name
    _finished_run(run, b"first checkpoint")
    first = cached(path, settings, compute, run=run)
    assert cached(path, settings, compute, run=run) == first and len(calls) == 1  # reused
    stored = json.loads(path.read_text())["settings"]
    assert stored == {**settings, "checkpoint_sha256": checkpoint_digest(run)}
    _finished_run(run, b"a retrained checkpoint in the same folder")
    second = cached(path, settings, compute, run=run)
    assert len(calls) == 2 and second["mean_reward"] == 2.0
    # a baseline's cell (no run) keeps its settings as given
    base = tmp_path / "baseline.json"
    cached(base, settings, compute)
    assert json.loads(base.read_text())["settings"] == settings
