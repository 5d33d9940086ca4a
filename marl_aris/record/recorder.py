"""Record whole episodes of a policy to .rrd files (``marl-aris record``, training rollouts).

:class:`EpisodeRecorder` is a :func:`~marl_aris.evaluation.run_episodes` hook: it reads what the
simulator computed in each slot (never touching the environment), and when the episodes of a
batch end it writes one .rrd per episode: the static scene, the episode on the ``slot`` timeline
and the default blueprint.

Files and names:

* one episode goes to ``FILE.rrd`` as given; E > 1 episodes go to ``FILE_ep000.rrd``,
  ``FILE_ep001.rrd``, ... (at least three digits, more when E > 1000);
* every file is written to a temporary name beside the target and renamed when complete, so a
  reader never sees a half-written recording;
* application id ``marl_aris``; recording name ``<run>/<policy>/episode_<e>`` (``<run>``: the
  config's stem or the run folder's name); recording id the name plus the evaluation seed, the
  number of episodes E (the E episodes are simulated side by side from one seed, so episode 0
  depends on E) and a digest of the resolved config (:func:`config_digest`): the same episode
  recorded twice has the same id and the viewer merges it instead of listing it twice, while
  recordings of different scenarios never merge.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb
import torch
import yaml

from marl_aris.config import Config, config_to_dict
from marl_aris.errors import UserError
from marl_aris.evaluation import EpisodeStats, run_episodes
from marl_aris.io import atomic_write, short_digest
from marl_aris.policies import Policy
from marl_aris.record.blueprint import episode_blueprint
from marl_aris.record.episode import EpisodeTrace, TraceCollector, log_episode, log_series_styles
from marl_aris.record.scene import Scene, log_scene, scenes_from_sim
from marl_aris.sim.simulator import BatchedSimulator, StepOutput

APPLICATION_ID = "marl_aris"
"""rerun application id of every recording"""
RRD_SUFFIX = ".rrd"
"""file suffix of a rerun recording"""
EPISODE_DIGITS = 3
"""minimum digits of the episode number in file and recording names"""


def episode_paths(out: str | Path, episodes: int) -> list[Path]:
    """The file of each episode: ``out`` itself for one, ``<stem>_ep000.rrd``... for several.

    Raises:
        UserError: ``out`` does not end in ``.rrd``, or ``episodes < 1``.
    """
    out = Path(out)
    if out.suffix != RRD_SUFFIX:
        raise UserError(f"--out {str(out)!r}: a recording file must end in {RRD_SUFFIX}")
    if episodes < 1:
        raise UserError(f"--episodes must be >= 1, got {episodes}")
    if episodes == 1:
        return [out]
    return [out.with_name(f"{out.stem}_ep{_number(e, episodes)}{RRD_SUFFIX}") for e in range(episodes)]


def _number(e: int, episodes: int) -> str:
    """Episode ``e`` of ``episodes``, zero-padded to at least :data:`EPISODE_DIGITS` digits."""
    return f"{e:0{max(EPISODE_DIGITS, len(str(episodes - 1)))}d}"


def write_rrd(
    path: str | Path,
    recording_name: str,
    recording_id: str,
    blueprint: rrb.Blueprint,
    log: Callable[[rr.RecordingStream], None],
) -> None:
    """Write one recording to ``path`` atomically.

    Args:
        path: the .rrd file (its folder is created).
        recording_name: shown by the viewer.
        recording_id: recordings with one id are merged by the viewer.
        blueprint: the default blueprint stored in the file.
        log: logs the content through the stream it is given.
    """

    def write(tmp: Path) -> None:
        # no recording properties: they hold a wall-clock start time; the name is sent alone
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, send_properties=False)
        rec.save(tmp, default_blueprint=blueprint)
        try:
            rec.send_recording_name(recording_name)
            log(rec)
        finally:
            rec.flush()
            rec.disconnect()

    atomic_write(path, write)


def write_episode(
    path: str | Path, scene: Scene, trace: EpisodeTrace, recording_name: str, recording_id: str
) -> None:
    """One episode's .rrd: static scene and series names, the ``slot`` timeline, the blueprint."""

    def log(rec: rr.RecordingStream) -> None:
        log_scene(rec, scene)
        log_series_styles(rec, scene)
        log_episode(rec, scene, trace)

    write_rrd(path, recording_name, recording_id, episode_blueprint(scene.num_uavs), log)


@dataclass(frozen=True)
class EpisodeFile:
    """Where and under which names episode e is written."""

    path: Path
    recording_name: str
    recording_id: str


def config_digest(cfg: Config) -> str:
    """Eight hex digits of a hash of the resolved config: one per scenario, policy settings
    and hyperparameters (part of the recording ids)."""
    return short_digest(yaml.safe_dump(config_to_dict(cfg), sort_keys=True))


def episode_files(
    out: str | Path, episodes: int, run_name: str, policy_name: str, seed: int, cfg: Config
) -> list[EpisodeFile]:
    """The :class:`EpisodeFile` of each of ``episodes`` episodes of ``cfg`` (see the module
    docstring)."""
    paths = episode_paths(out, episodes)
    names = [f"{run_name}/{policy_name}/episode_{_number(e, episodes)}" for e in range(episodes)]
    key = f"seed_{seed}/of_{episodes}/config_{config_digest(cfg)}"
    return [EpisodeFile(p, n, f"{n}/{key}") for p, n in zip(paths, names)]


class EpisodeRecorder:
    """A :data:`~marl_aris.evaluation.StepHook` that writes episode e to ``files[e]``.

    Args:
        files: one :class:`EpisodeFile` per episode that :func:`run_episodes` will run.
    """

    def __init__(self, files: Sequence[EpisodeFile]):
        self.files = list(files)
        self.written: list[Path] = []
        self._collector: TraceCollector | None = None
        self._scenes: list[Scene] = []

    def __call__(self, sim: BatchedSimulator, out: StepOutput, first_episode: int) -> None:
        if self._collector is None:  # first slot of a batch: the episodes' geometry is set
            self._collector = TraceCollector(sim)
            self._scenes = scenes_from_sim(sim)
        self._collector.add(out)
        if self._collector.done:
            for j, trace in enumerate(self._collector.traces()):
                f = self.files[first_episode + j]
                write_episode(f.path, self._scenes[j], trace, f.recording_name, f.recording_id)
                self.written.append(f.path)
            self._collector = None


def record_episodes(
    cfg: Config,
    policy: Policy,
    out: str | Path,
    episodes: int = 1,
    seed: int = 0,
    device: str | torch.device = "cpu",
    run_name: str = "run",
    policy_name: str | None = None,
) -> tuple[list[Path], EpisodeStats]:
    """Run ``episodes`` episodes of ``policy`` and write one .rrd per episode.

    Args:
        cfg: the scenario (the policy's overrides are applied, as in ``evaluate``).
        policy: any :class:`~marl_aris.policies.Policy`.
        out: ``FILE.rrd``; several episodes go to ``FILE_ep000.rrd``, ... (:func:`episode_paths`).
        episodes: E.
        seed: evaluation seed (same episodes as ``marl-aris evaluate --seed``).
        device: torch device of the simulator.
        run_name: first part of the recording names.
        policy_name: second part (default: the policy's ``name``).

    Returns:
        the files written, in episode order, and the episodes' statistics.
    """
    files = episode_files(out, episodes, run_name, policy_name or policy.name, seed, cfg)
    recorder = EpisodeRecorder(files)
    stats = run_episodes(cfg, policy, episodes, seed, device, hook=recorder)
    return recorder.written, stats
