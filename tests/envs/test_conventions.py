"""Conventions of the ecosystems: gymnasium's vector API (autoreset modes, vector wrappers,
``make_vec``, seed lists), the spec's ``max_episode_steps``, the AEC constructor, explicit
constructor signatures, flat-action errors that name what was passed, and ``play``'s viewer
lifetime."""

from __future__ import annotations

import inspect
import os
import signal
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import marl_aris
from marl_aris.wrappers import FlatActions, FlatVectorEnv

SHORT = {"scenario.slots": 3}


def _run_episode(envs, slots):
    out = []
    for _ in range(slots):
        out.append(envs.step(np.zeros(envs.action_space.shape, np.float32)))
    return out


# ---------------------------------------------------------------------------------------------
# gymnasium vector conventions
# ---------------------------------------------------------------------------------------------


def test_next_step_autoreset_is_the_default_and_starts_the_episode_one_step_later():
    envs = FlatVectorEnv(overrides=SHORT, num_envs=2, seed=0)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    first, _ = envs.reset(seed=1)
    steps = _run_episode(envs, 3)
    obs, _, _, truncated, infos = steps[-1]
    assert truncated.all() and "final_obs" not in infos and (infos["t"] == 3).all()
    assert not np.allclose(obs, first)  # the last observation of the episode, not a reset one
    obs, reward, terminated, truncated, infos = envs.step(np.full(envs.action_space.shape, 5.0))
    # the autoreset step ignores its actions (even invalid ones) and starts the new episodes
    np.testing.assert_allclose(obs[:, :2], first[:, :2])
    assert (reward == 0).all() and not terminated.any() and not truncated.any() and (infos["t"] == 0).all()
    _, _, _, truncated, infos = envs.step(np.zeros(envs.action_space.shape, np.float32))
    assert not truncated.any() and (infos["t"] == 1).all()


def test_disabled_autoreset_needs_a_reset():
    envs = FlatVectorEnv(overrides=SHORT, num_envs=2, autoreset_mode=AutoresetMode.DISABLED)
    envs.reset(seed=0)
    _run_episode(envs, 3)
    with pytest.raises(RuntimeError, match="reset"):
        envs.step(np.zeros(envs.action_space.shape, np.float32))
    envs.reset(options={"reset_mask": np.array([True, True])})
    envs.step(np.zeros(envs.action_space.shape, np.float32))
    with pytest.raises(ValueError, match="reset_mask"):
        envs.reset(options={"reset_mask": np.array([True, False])})
    with pytest.raises(ValueError, match="autoreset_mode must be one of"):
        FlatVectorEnv(overrides=SHORT, autoreset_mode="sometimes")


def test_gymnasium_vector_wrappers_compose():
    from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics, TransformObservation

    base = FlatVectorEnv(overrides=SHORT, num_envs=3, seed=0)
    envs = RecordEpisodeStatistics(
        TransformObservation(NormalizeObservation(base), lambda o: o * 2.0, base.observation_space)
    )
    obs, _ = envs.reset(seed=0)
    for _ in range(7):  # two episodes and the autoreset steps
        obs, _, _, truncated, infos = envs.step(envs.action_space.sample())
        assert np.isfinite(obs).all()
        if truncated.any():
            assert "episode" in infos and infos["_episode"].all()


def test_make_vec_returns_the_flat_vector_env_and_max_episode_steps_caps_t():
    from marl_aris.config.schema import ScenarioConfig

    spec = gym.spec(marl_aris.GYM_ID)
    assert spec.max_episode_steps == marl_aris.MAX_EPISODE_STEPS == ScenarioConfig.slots == 250
    envs = gym.make_vec(
        marl_aris.GYM_ID, 4, vectorization_mode="vector_entry_point", overrides={"scenario.slots": 6}
    )
    assert isinstance(envs.unwrapped, FlatVectorEnv) and envs.num_envs == 4
    assert envs.unwrapped.cfg.scenario.slots == 6  # the spec's 250 is a cap, as TimeLimit
    capped = gym.make_vec(
        marl_aris.GYM_ID,
        2,
        vectorization_mode="vector_entry_point",
        overrides={"scenario.slots": 6},
        max_episode_steps=2,
    )
    assert capped.unwrapped.cfg.scenario.slots == 2
    single = gym.make(marl_aris.GYM_ID, overrides={"scenario.slots": 6})
    assert single.spec.max_episode_steps == 250
    with pytest.raises(ValueError, match="max_episode_steps"):
        FlatVectorEnv(overrides=SHORT, max_episode_steps=0)


def test_reset_takes_a_list_of_seeds():
    envs = FlatVectorEnv(overrides=SHORT, num_envs=2)  # fading drawn from the noise stream

    def first_reward(seed):
        envs.reset(seed=seed)
        return envs.step(np.zeros(envs.action_space.shape, np.float32))[1]

    np.testing.assert_array_equal(first_reward([7, 8]), first_reward(7))  # gymnasium's expansion
    assert not np.array_equal(first_reward([7, 9]), first_reward(7))
    np.testing.assert_array_equal(first_reward([7, 9]), first_reward([7, 9]))
    envs.reset(seed=[None, None])
    for bad in ([1], [1, None], [1, -2], [1.5, 2]):
        with pytest.raises(ValueError, match="seed"):
            envs.reset(seed=bad)


def test_flat_vector_env_names_an_out_of_bound_action():
    envs = FlatVectorEnv(overrides=SHORT, num_envs=2)
    envs.reset(seed=0)
    a = np.zeros(envs.action_space.shape, np.float32)
    a[1, 0] = 1.5
    with pytest.raises(ValueError, match=r"entry \[1, 0\] is 1.5, outside the flat bound \[-1, 1\]"):
        envs.step(a)


# ---------------------------------------------------------------------------------------------
# constructors
# ---------------------------------------------------------------------------------------------


def test_aec_env_beside_the_parallel_env():
    from pettingzoo.test import api_test

    env = marl_aris.env(overrides={**SHORT, "agents.mode": "per_entity"})
    assert env.metadata["name"] == "aris_comp_noma_v0"
    api_test(env, num_cycles=5)
    env.reset(seed=0)
    assert env.agent_selection == env.possible_agents[0]


@pytest.mark.parametrize("make", [marl_aris.parallel_env, marl_aris.gym_env, marl_aris.env])
def test_constructors_have_explicit_keyword_signatures(make):
    params = inspect.signature(make).parameters
    assert {"config", "overrides", "render_mode", "device", "max_cycles", "viewer"} <= params.keys()
    assert not any(p.kind in (p.VAR_KEYWORD, p.VAR_POSITIONAL) for p in params.values())


def test_torchrl_env_signature_is_explicit():
    pytest.importorskip("torchrl")
    params = inspect.signature(marl_aris.torchrl_env).parameters
    assert {"config", "overrides", "num_envs", "device", "seed"} <= params.keys()
    assert not any(p.kind == p.VAR_KEYWORD for p in params.values())


@pytest.mark.parametrize("value,part", [(1.5, "move"), (-1.25, "move"), (float("nan"), "move")])
def test_flat_action_errors_name_the_value_passed_and_the_bound(value, part):
    env = FlatActions(marl_aris.gym_env(overrides=SHORT))
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, np.float32)
    a[0] = value
    with pytest.raises(ValueError, match=rf"entry 0 \({part}\) is {value!r}, outside the flat bound"):
        env.step(a)
    a[0] = 0.0
    a[-1] = 1.2  # a lambda's entry
    with pytest.raises(ValueError, match=r"entry 122 \(power\) is 1.2"):
        env.step(a)


# ---------------------------------------------------------------------------------------------
# play
# ---------------------------------------------------------------------------------------------


def test_headless_native_play_says_to_use_web(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    import rerun as rr

    rrd = tmp_path / "x.rrd"
    rec = rr.RecordingStream("test")
    rec.save(str(rrd))
    rec.log("p", rr.Points3D([[0.0, 0.0, 0.0]]))
    rec.flush()
    rec.disconnect()
    r = subprocess.run(
        [sys.executable, "-m", "marl_aris", "play", str(rrd)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert r.returncode == 2 and "--web" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process-group signals")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_play_stops_the_viewer_it_started(tmp_path, sig):
    """``play`` with a stand-in ``rerun`` (a sleeping child) gets the signal and must not leave
    its child running."""
    fake = tmp_path / "rerun"
    pidfile = tmp_path / "child.pid"
    fake.write_text(
        f"#!{sys.executable}\nimport os, time\n"
        f"open({str(pidfile)!r}, 'w').write(str(os.getpid()))\ntime.sleep(300)\n"
    )
    fake.chmod(0o755)
    rrd = tmp_path / "x.rrd"
    code = (
        "import sys, marl_aris.cli.record as r; r.rerun_executable = lambda: sys.argv[1]; "
        "r._check_readable = lambda p: None; from marl_aris.cli import main; "
        "sys.exit(main(['play', sys.argv[2], '--web']))"
    )
    rrd.write_bytes(b"")
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(fake), str(rrd)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    deadline = time.monotonic() + 60
    while not pidfile.exists() or not pidfile.read_text():
        assert time.monotonic() < deadline and proc.poll() is None, proc.stderr.read()
        time.sleep(0.1)
    child = int(pidfile.read_text())
    proc.send_signal(sig)
    assert proc.wait(30) == 128 + sig
    time.sleep(0.2)
    with pytest.raises(ProcessLookupError):
        os.kill(child, 0)
