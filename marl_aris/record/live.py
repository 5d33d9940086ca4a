"""A live rerun view of an env's episodes (``render_mode="human"``).

:class:`LiveView` streams what the simulator computes, slot by slot, with the recordings' own
entities, styles and blueprint (:func:`~marl_aris.record.scene.log_scene`,
:func:`~marl_aris.record.episode.log_episode`, :func:`~marl_aris.record.blueprint.episode_blueprint`),
so a live episode looks like a ``marl-aris record`` file. Each episode is its own recording
(``<env>/live/episode_<e>``) of application ``marl_aris``.

Where it goes (``viewer``):

* None -- the native viewer listening on ``127.0.0.1:9876``, started at the first ``reset``
  if none listens yet (:func:`~marl_aris.record.viewer.spawn_viewer`: its server binds
  localhost only, and it stays open after the script ends, as rerun's ``spawn`` leaves it).
  Without a display (Linux with neither ``DISPLAY`` nor ``WAYLAND_DISPLAY``, a server, CI), or
  when the viewer does not start, nothing is spawned: the stream goes to a file in a new
  private temporary folder, named in a ``UserWarning`` (``rerun FILE`` opens it; ``marl-aris
  play FILE --web`` serves it), so checks such as gymnasium's ``check_env``, which build every
  render mode, pass on a headless machine;
* ``"rerun+http://HOST:PORT/proxy"`` -- connect to a running viewer (``rerun`` started by hand,
  on another machine through a tunnel, ...);
* a path ending in ``.rrd`` -- write the stream to that file as it happens (``rerun FILE``
  opens it later; episode e > 0 goes to ``FILE_ep<e>.rrd``).

Nothing blocks at construction, and :meth:`LiveView.close` never raises (a viewer that went
away is a warning).
"""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

import numpy as np
import rerun as rr

from marl_aris.record.blueprint import episode_blueprint
from marl_aris.record.episode import EpisodeTrace, log_episode, log_series_styles
from marl_aris.record.recorder import APPLICATION_ID, RRD_SUFFIX
from marl_aris.record.scene import log_scene, scenes_from_sim
from marl_aris.record.viewer import GRPC_PORT, grpc_url, has_display, listening, spawn_viewer
from marl_aris.sim.simulator import BatchedSimulator, StepOutput

URL_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")
"""how a ``viewer`` URL starts (anything else is a .rrd path, ``rerun_ep.rrd`` included)"""
CLOSE_TIMEOUT_S = 2.0
"""how long :meth:`LiveView.close` waits for the stream to reach the viewer"""


class LiveView:
    """Streams environment 0 of ``sim`` to a viewer (module docstring).

    Args:
        sim: the env's simulator.
        name: first part of the recording names.
        viewer: None (spawn), a ``rerun+http://...`` URL, or a ``.rrd`` path.
    """

    def __init__(self, sim: BatchedSimulator, name: str, viewer: str | Path | None = None):
        if (
            viewer is not None
            and not str(viewer).startswith(URL_SCHEMES)
            and Path(viewer).suffix != RRD_SUFFIX
        ):
            raise ValueError(
                f"viewer must be None (spawn), a rerun+http:// URL or a path ending "
                f"in {RRD_SUFFIX}, got {str(viewer)!r}"
            )
        self.sim, self.name, self.viewer = sim, name, viewer
        self.episode = -1
        self.rec: rr.RecordingStream | None = None
        self.spawned = None
        """the viewer process this view started (None: it found one listening, or streams elsewhere)"""
        if viewer is None and not has_display():
            self._to_file("no display (DISPLAY / WAYLAND_DISPLAY unset), so no viewer is spawned")

    def _to_file(self, why: str) -> None:
        """Stream to a file in a new private temporary folder from now on, and say where."""
        folder = Path(tempfile.mkdtemp(prefix="marl_aris_live_"))
        self.viewer = folder / f"{self.name.replace('/', '_')}{RRD_SUFFIX}"
        warnings.warn(
            f"render_mode='human': {why}; the live view goes to {self.viewer} (open it "
            f"with `rerun FILE` or `marl-aris play FILE --web`; choose with "
            f"viewer='episode.rrd' or viewer='{grpc_url()}')",
            UserWarning,
            stacklevel=2,
        )

    def _viewer_url(self) -> str | None:
        """The localhost viewer's URL, started if none listens; None (and streaming to a file
        from now on) when it cannot start."""
        if listening(GRPC_PORT):
            return grpc_url(GRPC_PORT)
        try:
            self.spawned = spawn_viewer(GRPC_PORT)
        except (RuntimeError, OSError) as exc:
            self._to_file(str(exc).splitlines()[0])
            return None
        return grpc_url(GRPC_PORT)

    def _open(self) -> rr.RecordingStream:
        e = self.episode
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{self.name}/live/{id(self)}/{e}")
        blueprint = episode_blueprint(self.sim.M)
        if self.viewer is None:
            url = self._viewer_url()
            if url is not None:
                self.viewer = url
        v = self.viewer
        if str(v).startswith(URL_SCHEMES):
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
        log_episode(
            self.rec,
            self.scene,
            trace,
            first_slot=slot,
            trail_before=self._trail,
            user_trail_before=self._user_trail,
        )
        xyz = np.append(trace.uav_xy[0], np.full((self.sim.M, 1), self.scene.uav_height_m), 1)
        self._trail = [np.concatenate([tr, xyz[m][None]]) for m, tr in enumerate(self._trail)]
        if self.scene.users_move:
            users = np.append(trace.user_xy[0], np.zeros((len(self._user_trail), 1)), 1)
            self._user_trail = [np.concatenate([tr, users[u][None]]) for u, tr in enumerate(self._user_trail)]

    def close(self) -> None:
        """End the current episode's recording (the viewer stays open); never raises: a stream
        that cannot be delivered within :data:`CLOSE_TIMEOUT_S` is a ``UserWarning``."""
        rec, self.rec = self.rec, None
        if rec is None:
            return
        try:
            rec.flush(timeout_sec=CLOSE_TIMEOUT_S)
        except Exception as exc:  # noqa: BLE001 -- whatever rerun raises, closing the env goes on
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            warnings.warn(
                f"render_mode='human': the live view's last slots were not delivered "
                f"to {self.viewer} ({reason[:160]})",
                UserWarning,
                stacklevel=3,
            )
        try:
            rec.disconnect()
        except Exception:  # noqa: BLE001, S110 -- nothing more to deliver
            pass
