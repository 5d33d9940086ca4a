"""Rendering as the ecosystems expect it: top-down ``rgb_array`` frames in every face (and
videos through gymnasium's ``RecordVideo``), and a ``render_mode="human"`` that is safe on a
headless machine (no spawn, a file, localhost only, ``close()`` never raises)."""

from __future__ import annotations

import os
import warnings

import gymnasium as gym
import numpy as np
import pytest

import marl_aris
from marl_aris.record import style
from marl_aris.record.frame import Canvas

SHORT = {"scenario.slots": 4}


@pytest.fixture
def headless(monkeypatch, tmp_path):
    """No display, and temporary files under tmp_path."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    return tmp_path


def _colour_count(frame: np.ndarray, color) -> int:
    return int(np.all(frame == np.asarray(color, dtype=np.uint8), axis=-1).sum())


# ---------------------------------------------------------------------------------------------
# frames
# ---------------------------------------------------------------------------------------------


def test_canvas_maps_metres_to_pixels_and_draws_where_told():
    c = Canvas(area_m=100.0, size_px=120, margin_px=10)  # 1 px per metre
    np.testing.assert_allclose(
        c.to_px(np.array([[-50.0, 50.0], [50.0, -50.0], [0.0, 0.0]])), [[10, 10], [110, 110], [60, 60]]
    )
    c.points(np.array([[60.0, 60.0]]), (255, 0, 0), radius_px=2)
    assert _colour_count(c.image, (255, 0, 0)) == 21  # the disc of radius 2: d^2 <= r^2 + r
    c.segments(np.array([[0.0, 5.0]]), np.array([[119.0, 5.0]]), (0, 255, 0))
    assert _colour_count(c.image, (0, 255, 0)) == 120  # one pixel per column
    c.points(np.array([[-1.0, -1.0], [500.0, 3.0]]), (0, 0, 255), radius_px=3)  # off the canvas: cut
    assert _colour_count(c.image, (0, 0, 255)) == 6  # offsets >= 1 with d^2 <= 12 of the first


def test_rgb_array_frame_shows_the_scene_uavs_trails_and_links():
    env = marl_aris.gym_env(overrides=SHORT, render_mode="rgb_array")
    assert env.metadata["render_fps"] == style.FRAME_FPS and "rgb_array" in env.metadata["render_modes"]
    env.reset(seed=0)
    first = env.render()
    S = style.FRAME_SIZE_PX
    assert first.shape == (S, S, 3) and first.dtype == np.uint8
    for color in (
        style.BS_COLOR,
        style.CENTER_USER_COLOR,
        style.EDGE_USER_COLOR,
        style.CELL_COLOR,
        style.OBSTACLE_COLOR,
        style.FORBIDDEN_COLOR,
        style.UAV_COLOR,
    ):
        assert _colour_count(first, color) > 0, color
    assert _colour_count(first, style.TRAIL_COLOR) == 0  # no slot yet: no trail, no links
    right = {"move": 1, "phase": np.zeros(120, np.float32), "power": np.full(2, 0.75, np.float32)}
    for _ in range(3):
        env.step(right)
    frame = env.render()
    assert frame is not first and _colour_count(frame, style.TRAIL_COLOR) > 0
    link_colors = {
        tuple(c)
        for c in style.rate_colors(
            np.array(list(env.unwrapped._env.info(env.unwrapped._env.last)["rates"].values()))
        )
    }
    assert all(_colour_count(frame, c) > 0 for c in link_colors)  # every link in its rate's colour
    bar = frame[-1]  # progress bar 3/4 of the way
    filled = np.all(bar == np.asarray(style.BS_COLOR, np.uint8), axis=-1)
    assert abs(filled.mean() - 3 / 4) < 0.01


def test_rgb_array_in_the_parallel_and_torchrl_envs():
    penv = marl_aris.parallel_env(overrides={**SHORT, "agents.mode": "per_entity"}, render_mode="rgb_array")
    penv.reset(seed=0)
    penv.step({a: penv.action_space(a).sample() for a in penv.agents})
    assert penv.render().shape == (style.FRAME_SIZE_PX, style.FRAME_SIZE_PX, 3)
    pytest.importorskip("torchrl")
    tenv = marl_aris.torchrl_env(overrides={**SHORT, "agents.mode": "per_entity"}, num_envs=2)
    td = tenv.reset()
    frames = [tenv.render(mode="rgb_array")]
    td = tenv.rand_step(td)
    frames.append(tenv.render(mode="rgb_array"))
    assert all(f.shape == (style.FRAME_SIZE_PX, style.FRAME_SIZE_PX, 3) for f in frames)
    assert not np.array_equal(frames[0], frames[1])  # the slot went on (bar, links)
    with pytest.raises(ValueError, match="rgb_array"):
        tenv.render(mode="human")


def test_record_video_writes_an_episode(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(
        gym.make(marl_aris.GYM_ID, overrides=SHORT, render_mode="rgb_array"),
        str(tmp_path / "videos"),
        episode_trigger=lambda e: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


# ---------------------------------------------------------------------------------------------
# the ecosystems' render checks, headless
# ---------------------------------------------------------------------------------------------


def test_check_env_and_render_test_pass_headless(headless):
    from gymnasium.utils.env_checker import check_env
    from pettingzoo.test import render_test

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(gym.make(marl_aris.GYM_ID, overrides=SHORT))  # builds every render mode
        render_test(lambda render_mode=None: marl_aris.env(overrides=SHORT, render_mode=render_mode))
    assert list(headless.glob("marl_aris_live_*/*.rrd"))  # human mode went to files


def test_human_mode_without_display_streams_to_a_private_file(headless):
    from rerun.chunk import RrdReader

    with pytest.warns(UserWarning, match="no display.*viewer='episode.rrd'"):
        env = marl_aris.gym_env(overrides=SHORT, render_mode="human")
    path = env.unwrapped._env.live.viewer
    assert path.parent.parent == headless and oct(path.parent.stat().st_mode & 0o777) == "0o700"
    env.reset(seed=0)
    for _ in range(4):
        env.step(env.action_space.sample())
    env.close()
    env.close()  # twice: still quiet
    assert any("slot" in c.timeline_names for c in RrdReader(str(path)).stream())


def test_human_mode_spawns_on_localhost_only_and_close_never_raises(monkeypatch, tmp_path):
    from marl_aris.record import live

    calls = []
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(live, "listening", lambda port: False)
    monkeypatch.setattr(live, "spawn_viewer", lambda port: calls.append(port) or object())
    env = marl_aris.gym_env(overrides=SHORT, render_mode="human")
    env.reset(seed=0)  # "connects" to 127.0.0.1:9876, where nothing listens
    assert calls == [9876] and env.unwrapped._env.live.viewer == "rerun+http://127.0.0.1:9876/proxy"
    monkeypatch.setattr(live, "CLOSE_TIMEOUT_S", 0.1)
    with pytest.warns(UserWarning, match="not delivered"):
        env.close()  # the viewer is not there: a warning, not an exception


def test_spawn_viewer_binds_localhost(monkeypatch):
    from marl_aris.record import viewer

    seen = {}

    class Proc:
        returncode = 1

        def poll(self):
            return 1

    def popen(cmd, **kwargs):
        seen["cmd"], seen["kwargs"] = cmd, kwargs
        return Proc()

    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(viewer.subprocess, "Popen", popen)
    with pytest.raises(RuntimeError, match="did not start"):
        viewer.spawn_viewer(9876, timeout_s=0.1)
    cmd = seen["cmd"]
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1" and cmd[cmd.index("--port") + 1] == "9876"
    assert seen["kwargs"]["start_new_session"]
    monkeypatch.delenv("DISPLAY")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if os.sys.platform.startswith("linux"):
        assert not viewer.has_display()


@pytest.mark.skipif(
    __import__("importlib").util.find_spec("benchmarl") is None,
    reason="benchmarl is not installed (pip install -e '.[benchmarl]')",
)
def test_benchmarl_evaluation_renders_video_frames(tmp_path, monkeypatch):
    """BenchMARL's evaluation calls ``render(mode="rgb_array")`` every slot and stacks the frames
    into its video tensor; with no logger nothing is written (torchvision, which its csv logger
    needs for the mp4, is not required)."""
    import importlib.util

    import benchmarl.algorithms
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.experiment.logger import Logger
    from benchmarl.models.mlp import MlpConfig

    from marl_aris.benchmarl import MarlArisClass, MarlArisTask

    has_tv = importlib.util.find_spec("torchvision") is not None
    assert MarlArisClass.has_render(None, None) == has_tv
    monkeypatch.setattr(MarlArisClass, "has_render", lambda self, env: True)
    videos = []
    original = Logger.log_evaluation

    def log_evaluation(self, rollouts, total_frames, step, video_frames=None):
        videos.append(video_frames)
        return original(self, rollouts, total_frames, step, video_frames)

    monkeypatch.setattr(Logger, "log_evaluation", log_evaluation)
    cfg = ExperimentConfig.get_from_yaml()
    cfg.max_n_frames = cfg.on_policy_collected_frames_per_batch = 32
    cfg.on_policy_n_envs_per_worker, cfg.on_policy_n_minibatch_iters = 4, 1
    cfg.evaluation, cfg.render, cfg.evaluation_interval, cfg.evaluation_episodes = True, True, 32, 1
    cfg.loggers, cfg.save_folder, cfg.checkpoint_at_end = [], str(tmp_path), False
    Experiment(
        task=MarlArisTask.PAPER.get_task(config={"overrides": SHORT}),
        algorithm_config=benchmarl.algorithms.IppoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=cfg,
    ).run()
    frames = videos[0]
    assert len(frames) >= 3 and all(f.shape == (style.FRAME_SIZE_PX,) * 2 + (3,) for f in frames)  # T - 1
    assert np.stack(frames).dtype == np.uint8  # what BenchMARL turns into its [1, T, 3, H, W] video
