"""The study protocol every reproduction follows: ``reproduce paper`` (with ``--layouts`` and the
diagnosis), ``reproduce scale`` and ``reproduce robustness``.

A study is a grid of *cells*: one method at one point (a setting, a size) and one training seed
s. Each cell goes through the same steps, written once here:

1. a trained method's run trains under ``OUT/runs`` (:func:`marl_aris.reproduce.jobs.train_all`);
   its cell waits for the run to finish (:func:`trained_policy`: None until then, so a failed
   training leaves its cells missing and the others go on);
2. the policy (the run's checkpoint, or a baseline made from the seed) is evaluated on whole
   episodes of evaluation seed :func:`~marl_aris.seeding.eval_seed` of s, the same episodes for
   every method of that seed (:func:`evaluate_policy`);
3. the result is stored as JSON, ``{"settings": ..., <the summary>}``, where ``settings`` is
   everything the result depends on beyond the code; a stored result with equal settings is
   reused, so a second call with the same folder recomputes nothing that finished
   (:func:`cached`; a trained cell's settings hold its checkpoint's digest, so a retrained run
   is evaluated again);
4. the study reads the results of a cell over its seeds (mean and Student-t 95% CI) into its
   CSVs, figures and ``summary.md``.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path

import torch

from marl_aris.config import Config, load_config
from marl_aris.evaluation import EpisodeStats, StepHook, run_episodes, summarize
from marl_aris.io import atomic_write_text
from marl_aris.policies import Policy
from marl_aris.run_dir import CHECKPOINT_NAME, CONFIG_NAME, is_finished
from marl_aris.seeding import eval_seed
from marl_aris.train.policy import CheckpointPolicy


def load_result(path: Path, settings: dict) -> dict | None:
    """The stored result at ``path`` when it exists, parses and has these settings."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("settings") == settings else None


def checkpoint_digest(rdir: Path) -> str | None:
    """SHA-256 of the checkpoint of the finished run in ``rdir`` (None while it has not
    finished): what a trained cell's result depends on beyond its settings."""
    if not is_finished(rdir):
        return None
    digest = hashlib.sha256()
    with open(rdir / CHECKPOINT_NAME, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def cached(
    path: Path, settings: dict, compute: Callable[[], dict | None], run: Path | None = None
) -> dict | None:
    """The stored result at ``path`` with ``settings``, or ``{"settings": settings, **compute()}``
    written there atomically (None, and nothing written, when ``compute`` returns None).

    ``run``: the run folder a trained cell evaluates; its checkpoint's digest
    (:func:`checkpoint_digest`) joins the settings, so a result is never reused for another
    checkpoint (a run retrained or replaced in the same folder)."""
    if run is not None:
        settings = {**settings, "checkpoint_sha256": checkpoint_digest(run)}
    stored = load_result(path, settings)
    if stored is not None:
        return stored
    body = compute()
    if body is None:
        return None
    result = {"settings": settings, **body}
    atomic_write_text(path, json.dumps(result, indent=2))
    return result


def trained_policy(rdir: Path, cfg: Config | None = None) -> tuple[Config, CheckpointPolicy] | None:
    """The config and the checkpoint policy of the finished run in ``rdir`` (acting on ``cfg``
    where given, else on the run's own config), or None while the run has not finished."""
    if not is_finished(rdir):
        return None
    cfg = load_config(rdir / CONFIG_NAME) if cfg is None else cfg
    return cfg, CheckpointPolicy(rdir / CHECKPOINT_NAME, cfg)


def evaluate_policy(
    cfg: Config,
    policy: Policy,
    method: str,
    seed: int,
    episodes: int,
    device: str | torch.device = "cpu",
    hook: StepHook | None = None,
) -> tuple[EpisodeStats, dict]:
    """``episodes`` whole episodes of ``policy`` on training seed ``seed``'s evaluation seed: the
    statistics and their :func:`~marl_aris.evaluation.summarize` summary."""
    stats = run_episodes(cfg, policy, episodes, eval_seed(seed), device, hook=hook)
    return stats, summarize(stats, method, eval_seed(seed))
