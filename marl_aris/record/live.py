"""A live rerun view of an env's episodes (``render_mode="human"``).

:class:`LiveView` streams what the simulator computes, slot by slot, with the recordings' own
entities, styles and blueprint (:func:`~marl_aris.record.scene.log_scene`,
:func:`~marl_aris.record.episode.log_episode`, :func:`~marl_aris.record.blueprint.episode_blueprint`),
so a live episode looks like a ``marl-aris record`` file. Each episode is its own recording
(``<env>/live/episode_<e>``) of application ``marl_aris``.

Where it goes (``viewer``):

* None -- spawn a rerun viewer (``rerun`` on the PATH, which ``rerun-sdk`` installs), or use
  the one already listening on rerun's default port (``rr.spawn``'s behaviour);
* ``"rerun+http://HOST:PORT/proxy"`` -- connect to a running viewer (``rerun`` started by hand,
  on another machine through a tunnel, ...);
* a path ending in ``.rrd`` -- write the stream to that file as it happens (``rerun FILE``
  opens it later; episode e > 0 goes to ``FILE_ep<e>.rrd``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from marl_aris.record.blueprint import episode_blueprint
from marl_aris.record.episode import EpisodeTrace, log_episode, log_series_styles
from marl_aris.record.recorder import APPLICATION_ID, RRD_SUFFIX
from marl_aris.record.scene import log_scene, scenes_from_sim
from marl_aris.sim.simulator import BatchedSimulator, StepOutput


class LiveView:
    """Streams environment 0 of ``sim`` to a viewer (module docstring).

    Args:
        sim: the env's simulator.
        name: first part of the recording names.
        viewer: None (spawn), a ``rerun+http://...`` URL, or a ``.rrd`` path.
    """

    def __init__(self, sim: BatchedSimulator, name: str, viewer: str | Path | None = None):
        if viewer is not None and not str(viewer).startswith(("rerun://", "rerun+http://",
                                                               "rerun+https://")) \
                and Path(viewer).suffix != RRD_SUFFIX:
            raise ValueError(f"viewer must be None (spawn), a rerun+http:// URL or a path ending "
                             f"in {RRD_SUFFIX}, got {str(viewer)!r}")
        self.sim, self.name, self.viewer = sim, name, viewer
        self.episode = -1
        self.rec: rr.RecordingStream | None = None

    def _open(self) -> rr.RecordingStream:
        e = self.episode
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{self.name}/live/{id(self)}/{e}")
        blueprint = episode_blueprint(self.sim.M)
        v = self.viewer
        if v is None:
            rec.spawn(default_blueprint=blueprint)
        elif str(v).startswith("rerun"):
            rec.connect_grpc(str(v), default_blueprint=blueprint)
        else:
            path = Path(v) if e == 0 else Path(v).with_name(f"{Path(v).stem}_ep{e}{RRD_SUFFIX}")
            rec.save(path, default_blueprint=blueprint)
        rec.send_recording_name(f"{self.name}/live/episode_{e}")
        return rec

    def reset(self) -> None:
        """A new episode: a new recording with the static scene (call after the sim's reset)."""
        self.close()
        self.episode += 1
        self.rec = self._open()
        self.scene = scenes_from_sim(self.sim)[0]
        log_scene(self.rec, self.scene)
        log_series_styles(self.rec, self.scene)
        start = np.append(self.scene.uav_start_xy, np.full((self.sim.M, 1), self.scene.uav_height_m), 1)
        self._trail = [start[m][None] for m in range(self.sim.M)]  # [k, 3] per ARIS
        self._user_trail = [xyz[None] for xyz in np.asarray(self.scene.user_xyz)]  # [k, 3] per user

    def step(self, out: StepOutput) -> None:
        """Log the slot ``out`` of environment 0."""
        if self.rec is None:
            return
        row = {k: getattr(out, k)[:1].detach().cpu().numpy() for k in EpisodeTrace.__dataclass_fields__}
        trace = EpisodeTrace(**row)  # one slot: [1, ...]
        slot = int(out.t[0]) - 1
        log_episode(self.rec, self.scene, trace, first_slot=slot, trail_before=self._trail,
                    user_trail_before=self._user_trail)
        xyz = np.append(trace.uav_xy[0], np.full((self.sim.M, 1), self.scene.uav_height_m), 1)
        self._trail = [np.concatenate([tr, xyz[m][None]]) for m, tr in enumerate(self._trail)]
        if self.scene.users_move:
            users = np.append(trace.user_xy[0], np.zeros((len(self._user_trail), 1)), 1)
            self._user_trail = [np.concatenate([tr, users[u][None]])
                                for u, tr in enumerate(self._user_trail)]

    def close(self) -> None:
        if self.rec is not None:
            self.rec.flush()
            self.rec.disconnect()
            self.rec = None
