"""The Gymnasium env: registration, Gymnasium's env checker, and equality with the joint
ParallelEnv."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from env_scenarios import SHORT
from gymnasium.utils.env_checker import check_env

import marl_aris
from marl_aris.envs.gym_env import ArisCompNomaEnv
from marl_aris.errors import ConfigError


def test_registered_under_the_marl_aris_namespace():
    assert marl_aris.GYM_ID == "marl_aris/ArisCompNoma-v0"
    spec = gymnasium.spec(marl_aris.GYM_ID)
    assert spec.namespace == "marl_aris" and spec.name == "ArisCompNoma" and spec.version == 0
    env = gymnasium.make(marl_aris.GYM_ID, overrides=SHORT)
    assert isinstance(env.unwrapped, ArisCompNomaEnv)
    obs, info = env.reset(seed=0)
    assert obs.shape == (9,) and info["rates"] == {"c0": 0.0, "c1": 0.0, "f0": 0.0}
    steps = 0
    truncated = False
    while not truncated:
        obs, reward, terminated, truncated, step_info = env.step(env.action_space.sample())
        assert not terminated and isinstance(reward, float) and step_info.keys() == info.keys()
        info = step_info
        steps += 1
    assert steps == 10 and info["t"] == 10 and set(info["rates"]) == {"c0", "c1", "f0"}


# the checker's advice does not apply: actions are in physical units (radians, power fractions)
# and the rates in the observation have no finite upper bound (see marl_aris.envs.spaces)
@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
@pytest.mark.filterwarnings("ignore:.*maximum value is infinity")
def test_passes_gymnasiums_env_checker():
    check_env(marl_aris.gym_env(overrides=SHORT), skip_render_check=True)


def test_paper_spaces():
    env = marl_aris.gym_env()
    assert env.observation_space.shape == (9,)
    assert env.action_space["move"].n == 5
    assert env.action_space["phase"].shape == (120,)
    assert env.action_space["power"].shape == (2,)


@pytest.mark.parametrize(
    "actor_view",
    [{}, {"agents.actor_rates": False, "agents.actor_lambdas": False}],
    ids=["paper", "actor_view_of_default_yaml"],
)
def test_equals_the_joint_parallel_env(actor_view):
    """Observation for observation: with the actor-input switches off (configs/default.yaml) the
    Gymnasium env observes what the joint actor sees, not the critic's state."""
    over = {**SHORT, **actor_view}
    gym_env = marl_aris.gym_env(overrides=over, render_mode="ansi")
    par_env = marl_aris.parallel_env(overrides=over)
    obs_g, _ = gym_env.reset(seed=21)
    obs_p, _ = par_env.reset(seed=21)
    np.testing.assert_array_equal(obs_g, obs_p["joint"])
    gym_env.action_space.seed(0)
    for _ in range(10):
        action = gym_env.action_space.sample()
        obs_g, r_g, _, trunc_g, info_g = gym_env.step(action)
        obs_p, r_p, _, trunc_p, info_p = par_env.step({"joint": action})
        np.testing.assert_array_equal(obs_g, obs_p["joint"])
        assert (r_g, trunc_g, info_g) == (r_p["joint"], trunc_p["joint"], info_p["joint"])
    assert trunc_g and gym_env.render().startswith("slot 10/10")


def test_per_entity_config_is_rejected_with_the_key():
    with pytest.raises(ConfigError, match="agents.mode"):
        marl_aris.gym_env(overrides={"agents.mode": "per_entity"})


def test_bad_config_keys_name_the_key():
    with pytest.raises(ConfigError, match="did you mean 'scenario.slots'"):
        gymnasium.make(marl_aris.GYM_ID, overrides={"scenario.slot": 5})


def test_nan_action_names_the_agent():
    env = marl_aris.gym_env(overrides=SHORT)
    env.reset(seed=0)
    action = env.action_space.sample()
    action["power"] = np.array([np.nan, 0.7], dtype=np.float32)
    with pytest.raises(ValueError, match="agent 'joint': NaN in 'power'"):
        env.step(action)
