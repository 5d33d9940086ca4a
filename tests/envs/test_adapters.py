"""The library adapters: the TorchRL env, the BenchMARL task, the flat-action wrappers, the
Gymnasium vector env, max_cycles, reset infos, the live view and the thread policy."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import marl_aris
from marl_aris.envs.vector import VectorEnv
from marl_aris.errors import ConfigError
from marl_aris.physics.mobility import HOVER
from marl_aris.spec import GroupAction, choice_from_continuous
from marl_aris.wrappers import FlatActions, FlatCodec, FlatParallelActions, FlatVectorEnv

ROOT = Path(__file__).resolve().parents[2]
SHORT = {"scenario.slots": 6}
PER_ENTITY = {**SHORT, "agents.mode": "per_entity"}
DEVICES = [
    "cpu",
    pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")),
]


def test_import_marl_aris_loads_no_optional_library():
    code = (
        "import sys, marl_aris; bad = [m for m in ('torchrl', 'tensordict', 'benchmarl', "
        "'stable_baselines3', 'ray') if m in sys.modules]; assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize(
    "x,choice", [(0.0, 0), (0.999, 0), (1.0, 1), (4.5, 4), (5.0, 4), (-0.01, -1), (5.01, -1), (math.nan, -1)]
)
def test_continuous_encoding_of_a_choice(x, choice):
    assert int(choice_from_continuous(torch.tensor([x]), 5)[0]) == choice


# ---------------------------------------------------------------------------------------------
# TorchRL
# ---------------------------------------------------------------------------------------------

needs_torchrl = pytest.mark.skipif(
    __import__("importlib").util.find_spec("torchrl") is None,
    reason="torchrl is not installed (pip install -e '.[torchrl]')",
)


@needs_torchrl
@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize(
    "overrides,groups",
    [
        (PER_ENTITY, {"power": 2, "uav": 1}),
        (SHORT, {"joint": 1}),
        ({**PER_ENTITY, "system.access": "oma"}, {"uav": 1}),
        ({**PER_ENTITY, "scenario.user_mobility": "random_walk"}, {"power": 2, "uav": 1}),
    ],
)
def test_torchrl_env_passes_check_env_specs(overrides, groups, device):
    from torchrl.envs.utils import check_env_specs

    env = marl_aris.torchrl_env(None, overrides, num_envs=3, device=device)
    check_env_specs(env)
    assert {g: len(a) for g, a in env.group_map.items()} == groups  # a group without a decision is left out
    for name, g in env.groups.items():  # sizes from the contract, not hard-coded
        assert env.observation_spec[name, "observation"].shape == (3, g.num_agents, g.obs_dim)
        assert env.action_spec[name, "action"].shape == (3, g.num_agents, g.num_heads + g.cont_dim)
    td = env.rollout(6, break_when_any_done=False)
    assert td["next", "done"][:, -1].all() and not td["next", "done"][:, :-1].any()
    assert td["next", "info", "t"][:, -1].tolist() == [6, 6, 6]


@needs_torchrl
def test_torchrl_env_steps_like_the_vector_env():
    """Same seed, same actions: the TorchRL env's rewards, observations and state are the
    VectorEnv's (one set of equations), its move encoding the contract's."""
    from tensordict import TensorDict

    env = marl_aris.torchrl_env(None, PER_ENTITY, num_envs=4, seed=7)
    venv = VectorEnv(env.cfg, 4, seed=7)
    td = env.reset()
    venv.reset()
    gen = torch.Generator().manual_seed(0)
    for _ in range(3):
        move = torch.randint(0, 5, (4, 1, 1), generator=gen)
        phase = (torch.rand(4, 1, 120, generator=gen) * 2 - 1) * math.pi
        lam = 0.5 + 0.5 * torch.rand(4, 2, 1, generator=gen)
        flat_uav = torch.cat([move + 0.5, phase], -1)  # the middle of the move's interval
        act = TensorDict({"uav": {"action": flat_uav}, "power": {"action": lam}}, batch_size=[4])
        out = env.step(td.update(act))["next"]
        vs = venv.step({"uav": GroupAction(move, phase), "power": GroupAction(None, lam)})
        torch.testing.assert_close(out["uav", "reward"][:, 0, 0], vs.reward.float())
        torch.testing.assert_close(out["power", "observation"], vs.obs["power"].float())
        torch.testing.assert_close(out["state"], vs.state.float())
        td = out


@needs_torchrl
@needs_torchrl
def test_torchrl_env_refuses_other_dtypes_nan_and_sizes_in_one_line():
    from marl_aris.envs.torchrl_env import ArisTorchRLEnv

    for n in (0, 65537, 2.0, True):
        with pytest.raises(ValueError, match="num_envs must be an integer in 1..65,536"):
            ArisTorchRLEnv(overrides=PER_ENTITY, num_envs=n)
    env = ArisTorchRLEnv(overrides=PER_ENTITY, num_envs=2)
    td = env.reset()
    for change, says in [
        (
            lambda a: a.to(torch.complex64),
            "agent group 'power': actions must be real floating-point numbers, got dtype torch.complex64",
        ),
        (lambda a: a > 0, "got dtype torch.bool"),
        (
            lambda a: a.index_fill(0, torch.tensor([1]), float("nan")),
            "agent group 'power': power_0 (env 1) action entry 0 is nan, outside its bounds [0.5, 1]",
        ),
    ]:
        act = env.action_spec.rand()
        act["power", "action"] = change(act["power", "action"])
        with pytest.raises(ValueError) as info:
            env.step(td.clone().update(act))
        assert str(info.value) == says or says in str(info.value), str(info.value)
    assert env.sim.t.tolist() == [0, 0]


def test_torchrl_env_rejects_actions_outside_the_spec_and_resets_by_mask():
    env = marl_aris.torchrl_env(None, PER_ENTITY, num_envs=2)
    td = env.reset()
    act = env.action_spec.rand()
    act["power", "action"][0, 0, 0] = 1.2
    with pytest.raises(ValueError, match="agent group 'power'"):
        env.step(td.update(act))
    act = env.action_spec.rand()
    act["uav", "action"][1, 0, 0] = -0.5  # a move below 0
    with pytest.raises(ValueError, match="agent group 'uav'"):
        env.step(td.update(act))
    for _ in range(2):
        td = env.step(td.update(env.action_spec.rand()))["next"]
    assert env.sim.t.tolist() == [2, 2]
    td["_reset"] = torch.tensor([[True], [False]])
    env.reset(td)
    assert env.sim.t.tolist() == [0, 2]


# ---------------------------------------------------------------------------------------------
# BenchMARL
# ---------------------------------------------------------------------------------------------

needs_benchmarl = pytest.mark.skipif(
    __import__("importlib").util.find_spec("benchmarl") is None,
    reason="benchmarl is not installed (pip install -e '.[benchmarl]')",
)


@needs_benchmarl
def test_benchmarl_tasks_and_their_checks():
    from marl_aris.benchmarl import MarlArisTask

    hex8 = MarlArisTask.HEX8_UAV3.get_from_yaml()
    assert (hex8.cfg.scenario.num_cells, hex8.cfg.scenario.num_uavs) == (8, 3)
    assert hex8.cfg.agents.mode == "per_entity" and hex8.max_steps(None) == 250
    env = hex8.get_env_fun(2, True, 0, "cpu")()
    assert hex8.group_map(env) == env.group_map and "state" in hex8.state_spec(env).keys()
    assert "state" not in hex8.observation_spec(env).keys()
    with pytest.raises(ConfigError, match="unknown keys"):
        MarlArisTask.PAPER.get_task(config={"num_envs": 3})
    with pytest.raises(ConfigError, match="per_entity"):
        MarlArisTask.PAPER.get_task(config={"overrides": {"agents.mode": "joint"}})


@needs_benchmarl
def test_benchmarl_task_config_limits_and_action_type():
    from marl_aris.benchmarl import MarlArisTask

    deep = node = {}
    for _ in range(5000):  # a RecursionError before the task config went through the limits
        node["a"] = node = {}
    with pytest.raises(ConfigError, match="nested deeper than 32"):
        MarlArisTask.PAPER.get_task(config={"overrides": deep})
    with pytest.raises(ConfigError, match="scenario.slots: must be > 0"):
        MarlArisTask.PAPER.get_task(config={"overrides": {"scenario": {"slots": 0}}})
    with pytest.raises(ConfigError, match="must be a mapping"):
        MarlArisTask.PAPER.get_task(config={"overrides": [1]})
    task = MarlArisTask.HEX8_UAV3.get_task(config={"overrides": {"scenario": {"slots": 7}}})
    assert (task.cfg.scenario.slots, task.cfg.scenario.num_cells) == (7, 8)  # nested keeps the base
    with pytest.raises(ConfigError, match="continuous only"):
        task.get_env_fun(2, False, 0, "cpu")


@needs_benchmarl
def test_benchmarl_task_file_goes_through_the_capped_reader(tmp_path):
    from marl_aris.benchmarl import MarlArisTask

    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(
        "a: &a [x, x, x, x, x, x, x, x, x, x]\n"
        + "".join(f"{c}: &{c} [{', '.join(['*' + p] * 10)}]\n" for p, c in zip("abcdefgh", "bcdefghi"))
        + "overrides: {}\n"
    )
    with pytest.raises(ConfigError, match="refused"):
        MarlArisTask.PAPER.get_from_yaml(str(bomb))
    good = tmp_path / "task.yaml"
    good.write_text("overrides: {scenario.slots: 9}\n")
    assert MarlArisTask.PAPER.get_from_yaml(str(good)).cfg.scenario.slots == 9


@needs_benchmarl
def test_benchmarl_command_line_finds_the_tasks(tmp_path):
    """``python -m benchmarl.run algorithm=mappo task=marl_aris/paper`` (BenchMARL's hydra entry
    point) finds the shipped task file through the package's hydra plugin and trains a tiny
    budget; the scale tasks resolve the same way (composed in-process)."""
    from benchmarl.hydra_config import load_task_config_from_hydra
    from hydra import compose, initialize_config_module

    with initialize_config_module("benchmarl.conf", version_base=None):
        for name in ("marl_aris/hex8_uav3", "marl_aris/hex16_uav4"):
            cfg = compose(
                "config", overrides=["algorithm=mappo", f"task={name}", "+task.overrides.scenario.slots=5"]
            )
            task = load_task_config_from_hydra(cfg.task, name)
            assert task.cfg.scenario.slots == 5 and task.cfg.scenario.layout == "hex"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "benchmarl.run",
            "algorithm=mappo",
            "task=marl_aris/paper",
            "experiment.max_n_frames=32",
            "experiment.on_policy_collected_frames_per_batch=32",
            "experiment.on_policy_n_envs_per_worker=2",
            "experiment.on_policy_n_minibatch_iters=1",
            "experiment.on_policy_minibatch_size=16",
            "experiment.loggers=[]",
            "experiment.evaluation=False",
            "experiment.render=False",
            f"hydra.run.dir={tmp_path}",
            "+task.overrides.scenario.slots=16",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "Task: marl_aris/paper" in done.stdout
    assert list(tmp_path.glob("mappo_paper_mlp__*"))  # BenchMARL's run folder, in hydra's


@needs_benchmarl
@pytest.mark.parametrize("algorithm", ["IppoConfig", "MasacConfig"])
def test_benchmarl_algorithms_run(algorithm, tmp_path):
    import benchmarl.algorithms
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    from marl_aris.benchmarl import MarlArisTask

    cfg = ExperimentConfig.get_from_yaml()
    cfg.max_n_frames = 64
    cfg.on_policy_collected_frames_per_batch = cfg.off_policy_collected_frames_per_batch = 64
    cfg.on_policy_n_envs_per_worker = cfg.off_policy_n_envs_per_worker = 4
    cfg.on_policy_n_minibatch_iters, cfg.off_policy_n_optimizer_steps = 1, 2
    cfg.off_policy_train_batch_size = 16
    cfg.loggers, cfg.evaluation, cfg.render, cfg.save_folder = [], False, False, str(tmp_path)
    exp = Experiment(
        task=MarlArisTask.PAPER.get_task(config={"overrides": SHORT}),
        algorithm_config=getattr(benchmarl.algorithms, algorithm).get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=cfg,
    )
    exp.run()
    assert exp.total_frames == 64


# ---------------------------------------------------------------------------------------------
# flat actions, the Gymnasium vector env
# ---------------------------------------------------------------------------------------------


def test_flat_codec_round_trip_and_bounds():
    env = marl_aris.gym_env(
        overrides={**SHORT, "scenario.num_uavs": 2, "scenario.layout": "hex", "scenario.num_cells": 4}
    )
    codec = FlatCodec(env.action_space)
    assert codec.space.shape == (2 + 2 * 120 + len(env.sim.layout.clustered_bs),)
    assert (codec.space.low == -1).all() and (codec.space.high == 1).all()
    env.action_space.seed(0)
    for _ in range(5):
        a = env.action_space.sample()
        back = codec.decode(codec.encode(a))
        np.testing.assert_array_equal(back["move"], a["move"])
        np.testing.assert_allclose(back["phase"], a["phase"], atol=1e-5)
        np.testing.assert_allclose(back["power"], a["power"], atol=1e-6)
    x = np.zeros(codec.size)
    x[:2] = [-1.0, 1.0]  # the ends of [-1, 1]: first and last move
    d = codec.decode(x)
    assert d["move"].tolist() == [0, HOVER] and np.allclose(d["power"], 0.75)


def test_flat_actions_outside_the_box_are_refused_not_clipped():
    env = FlatActions(marl_aris.gym_env(overrides=SHORT))
    env.reset(seed=0)
    x = np.zeros(env.action_space.shape, dtype=np.float32)
    env.step(x)
    x[-1] = 1.5  # lambda 1.125
    with pytest.raises(ValueError, match="power"):
        env.step(x)


@pytest.mark.parametrize(
    "make, says",
    [
        (lambda x: x.astype(np.complex64), "must be real numbers (float or int), got dtype complex64"),
        (lambda x: x > 0, "got dtype bool"),
        (lambda x: np.array([*x[:-1], "a"], dtype=object), "got dtype object"),
        (
            lambda x: np.concatenate([[np.nan], x[1:]]),
            "entry 0 (move) is nan, outside the flat bound [-1, 1]",
        ),
        (lambda x: np.concatenate([[1.5], x[1:]]), "entry 0 (move) is 1.5, outside the flat bound [-1, 1]"),
        (lambda x: np.concatenate([x[:1], [-3.0], x[2:]]), "entry 1 (phase) is -3.0, outside"),
    ],
)
def test_flat_actions_refuse_other_dtypes_nan_and_values_outside_the_bound(make, says):
    env = FlatActions(marl_aris.gym_env(overrides=SHORT))
    env.reset(seed=0)
    x = make(np.zeros(env.action_space.shape, dtype=np.float32))
    with pytest.raises(ValueError) as info:
        env.step(x)
    assert says in str(info.value) and len(str(info.value).splitlines()) == 1
    assert env.unwrapped.sim.t.tolist() == [0]  # nothing stepped


def test_flat_parallel_and_vector_actions_name_the_agent_and_entry():
    env = FlatParallelActions(marl_aris.parallel_env(overrides=PER_ENTITY))
    env.reset(seed=0)
    actions = {a: np.zeros(env.action_space(a).shape, dtype=np.float32) for a in env.agents}
    actions["power_1"] = np.array([np.inf], dtype=np.float32)
    with pytest.raises(ValueError, match="agent 'power_1': entry 0 is inf, outside the flat bound"):
        env.step(actions)
    envs = FlatVectorEnv(num_envs=2, overrides=SHORT)
    envs.reset(seed=0)
    x = np.zeros((2, envs.single_action_space.shape[0]))
    x[1, 3] = -1.01
    with pytest.raises(ValueError, match=r"FlatVectorEnv actions: entry \[1, 3\] is -1.01, outside"):
        envs.step(x)
    with pytest.raises(ValueError, match="got dtype complex128"):
        envs.step(x.astype(complex))


def test_flat_parallel_actions_keep_padded_bounds_valid():
    ss = pytest.importorskip("supersuit", reason="supersuit is not installed (pip install -e '.[dev]')")
    env = ss.pad_action_space_v0(FlatParallelActions(marl_aris.parallel_env(overrides=PER_ENTITY)))
    space = env.action_space("power_0")
    assert space.shape == (121,) and (space.low == -1).all() and (space.high == 1).all()
    env.reset(seed=0)
    for _ in range(6):
        env.step({a: np.ones(121, dtype=np.float32) for a in env.agents})  # lambda = 1, move = hover
    assert not env.agents


def test_flat_vector_env_is_the_batched_gymnasium_env():
    from gymnasium.utils.env_checker import data_equivalence

    envs = FlatVectorEnv(overrides=SHORT, num_envs=3, seed=0, autoreset_mode="same_step")
    assert envs.metadata["autoreset_mode"].name == "SAME_STEP"
    obs, infos = envs.reset(seed=5)
    assert obs.shape == (3, 9) and envs.single_action_space.shape == (1 + 120 + 2,)
    single = marl_aris.gym_env(overrides=SHORT)
    obs1, info1 = single.reset(seed=0)
    np.testing.assert_allclose(obs[0], obs1)  # the same start state
    assert set(infos) == {"sum_rate", "rates", "qos_violation", "safety_violation", "sic_ok", "lam", "t"}
    for _ in range(6):
        obs, reward, terminated, truncated, step_infos = envs.step(envs.action_space.sample())
        assert step_infos.keys() - {"final_obs", "_final_obs"} == infos.keys() and not terminated.any()
    assert truncated.all() and step_infos["_final_obs"].all() and step_infos["final_obs"].shape == (3, 9)
    assert not data_equivalence(obs, step_infos["final_obs"]) and (step_infos["t"] == 6).all()
    np.testing.assert_allclose(obs[:, :2], np.tile(obs1[:2], (3, 1)))  # reset: UAVs back at the start
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros((2, 123)))
    with pytest.raises(ConfigError, match="joint"):
        FlatVectorEnv(overrides=PER_ENTITY)


# ---------------------------------------------------------------------------------------------
# PettingZoo conventions
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("make", [marl_aris.parallel_env, marl_aris.gym_env])
def test_max_cycles_is_an_alias_of_scenario_slots(make):
    assert make(max_cycles=7).cfg.scenario.slots == 7
    assert make(overrides={"scenario.slots": 7}, max_cycles=7).cfg.scenario.slots == 7
    assert make("configs/paper.yaml", max_cycles=9).cfg.scenario.slots == 9  # a file is the base
    with pytest.raises(ConfigError, match="max_cycles=5 conflicts with scenario.slots=7"):
        make(overrides=["scenario.slots=7"], max_cycles=5)
    with pytest.raises(ConfigError, match="conflicts"):
        make({"scenario": {"slots": 7}}, max_cycles=5)
    for bad in (0, True, 2.5, "10"):
        with pytest.raises(ConfigError, match="max_cycles must be an integer"):
            make(max_cycles=bad)


def test_parallel_env_episode_lasts_max_cycles_and_reset_infos_have_steps_keys():
    env = marl_aris.parallel_env(overrides={"agents.mode": "per_entity"}, max_cycles=4)
    assert env.max_cycles == 4
    _, infos = env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, _, _, step_infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        for a, info in step_infos.items():
            assert info.keys() == infos[a].keys()
            for key, value in info.items():  # same inner keys too
                assert not isinstance(value, dict) or value.keys() == infos[a][key].keys()
        steps += 1
    assert steps == 4 and infos["power_0"]["t"] == 0 and infos["uav_0"]["sic_ok"] == {"f0": True}


def test_live_view_streams_every_slot(tmp_path):
    from rerun.chunk import RrdReader

    out = tmp_path / "live.rrd"
    env = marl_aris.parallel_env(render_mode="human", viewer=str(out), max_cycles=5)
    env.reset(seed=0)
    while env.agents:
        env.step({a: env.action_space(a).sample() for a in env.agents})
    env.reset()  # a second episode: its own recording and file
    env.close()
    chunks = list(RrdReader(str(out)).stream())
    slots = sorted(
        {
            int(v)
            for chunk in chunks
            if "slot" in chunk.timeline_names
            for v in chunk.to_record_batch().column("slot").to_pylist()
        }
    )
    assert slots == [0, 1, 2, 3, 4]  # every slot of the episode, streamed as it happened
    assert {"/world/uav/0", "/world/uav/0/trail", "/metrics/reward"} <= {str(c.entity_path) for c in chunks}
    assert (tmp_path / "live_ep1.rrd").exists()
    with pytest.raises(ValueError, match="viewer must be"):
        marl_aris.parallel_env(render_mode="human", viewer="somewhere.txt")


def test_envs_apply_marl_aris_threads_and_nothing_else(monkeypatch):
    before = torch.get_num_threads()
    try:
        monkeypatch.delenv("MARL_ARIS_THREADS", raising=False)
        torch.set_num_threads(2)
        marl_aris.gym_env(overrides=SHORT)
        assert torch.get_num_threads() == 2  # untouched
        monkeypatch.setenv("MARL_ARIS_THREADS", "1")
        marl_aris.parallel_env(overrides=SHORT)
        assert torch.get_num_threads() == 1
        monkeypatch.setenv("MARL_ARIS_THREADS", "x")
        with pytest.raises(Exception, match="MARL_ARIS_THREADS must be an integer"):
            marl_aris.parallel_env(overrides=SHORT)
    finally:
        torch.set_num_threads(before)
