"""Rerun recordings of episodes and of training (docs/playback.md).

Recording stays outside the environment: it reads what the simulator computed.

* :mod:`~marl_aris.record.scene` — the static 3-D scene (area, BSs, cells, users, obstacles).
* :mod:`~marl_aris.record.episode` — one episode on the ``slot`` timeline.
* :mod:`~marl_aris.record.blueprint` — the default viewer layouts embedded in each file.
* :mod:`~marl_aris.record.recorder` — :func:`record_episodes`, one .rrd per episode.
* :mod:`~marl_aris.record.training` — trainer callbacks: training curves on an ``episode``
  timeline, and periodic rollout recordings.
* :mod:`~marl_aris.record.live` — the live view of ``render_mode="human"``;
  :mod:`~marl_aris.record.viewer` — starting viewers on localhost only.
* :mod:`~marl_aris.record.frame` — the top-down RGB frames of ``render_mode="rgb_array"``.
"""

__all__ = ["EpisodeRecorder", "episode_paths", "record_episodes"]


def __getattr__(name: str):
    # loaded on first use, so the modules that need neither rerun nor torch (viewer, for the
    # CLI's ``play``; frame, for rgb_array) import without them
    if name in __all__:
        from marl_aris.record import recorder

        return getattr(recorder, name)
    raise AttributeError(f"module 'marl_aris.record' has no attribute {name!r}")
