"""Rerun recordings of episodes and of training (docs/playback.md).

Recording stays outside the environment: it reads what the simulator computed.

* :mod:`~marl_aris.record.scene` — the static 3-D scene (area, BSs, cells, users, obstacles).
* :mod:`~marl_aris.record.episode` — one episode on the ``slot`` timeline.
* :mod:`~marl_aris.record.blueprint` — the default viewer layouts embedded in each file.
* :mod:`~marl_aris.record.recorder` — :func:`record_episodes`, one .rrd per episode.
* :mod:`~marl_aris.record.training` — trainer callbacks: training curves on an ``episode``
  timeline, and periodic rollout recordings.
"""

from marl_aris.record.recorder import EpisodeRecorder, episode_paths, record_episodes

__all__ = ["EpisodeRecorder", "episode_paths", "record_episodes"]
