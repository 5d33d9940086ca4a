"""Typed configs: paper defaults, overrides, extends chains, and one-line errors naming the key."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from marl_aris.config import load_config
from marl_aris.config.loader import all_keys, config_to_dict, parse_overrides, save_config
from marl_aris.errors import ConfigError, UserError
from marl_aris.sim.action import Action

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper.yaml"

REQUIRED_KEYS = (
    "scenario.layout scenario.num_cells scenario.num_uavs scenario.ris_elements "
    "scenario.bs_positions scenario.uav_start scenario.center_users scenario.edge_users "
    "scenario.obstacles scenario.layout_seed scenario.slots scenario.step_m channel.tx_power_dbm "
    "channel.phase_bits system.access system.ris agents.mode agents.phase_mode agents.trajectory "
    "train.episodes train.num_envs baseline.lam"
).split()


def test_every_spec_key_exists():
    keys = set(all_keys())
    assert [k for k in REQUIRED_KEYS if k not in keys] == []


def test_defaults_are_the_papers_setup():
    cfg = load_config(None)
    s, c, y, t = cfg.scenario, cfg.channel, cfg.system, cfg.train
    assert (s.layout, s.num_cells, s.num_uavs, s.ris_elements, s.num_obstacles) == ("paper", 2, 1, 120, 2)
    assert (s.slots, s.step_m, s.area_m, s.cell_radius_m) == (250, 1.0, 150.0, 30.0)
    assert (s.bs_height_m, s.uav_height_m, s.forbidden_radius_m) == (25.0, 50.0, 10.0)
    assert s.resample_layout is False and s.uav_separation_m == 5.0
    assert (c.tx_power_dbm, c.bandwidth_hz, c.noise_psd_dbm_hz) == (20.0, 10e6, -174.0)
    assert (c.rho0_db, c.kappa_db) == (-30.0, 3.0)
    assert (c.alpha_direct, c.alpha_interference, c.alpha_ris) == (3.0, 3.5, 2.2)
    assert c.edge_direct_blocked is True and c.phase_bits is None
    assert (y.access, y.ris, y.enforce_sic, y.interference_via_ris) == ("noma", True, False, False)
    assert (y.rate_min_center_bps_hz, y.rate_min_edge_bps_hz, y.k_viol) == (0.5, 0.2, 7.0)
    assert (cfg.agents.mode, cfg.agents.phase_mode, cfg.agents.trajectory) == ("joint", "learned", "learned")
    assert (t.episodes, t.lr, t.clip_coef, t.gamma, t.epochs, t.minibatch_size, t.hidden) == (
        750,
        2.75e-4,
        0.1,
        0.98,
        20,
        128,
        64,
    )
    assert 0.5 < cfg.baseline.lam < 1.0


def test_paper_yaml_physics_sections_equal_defaults():
    cfg, default = load_config(PAPER), load_config(None)
    for section in ("scenario", "channel", "system", "agents"):
        assert getattr(cfg, section) == getattr(default, section), section


def test_overrides_dict_and_strings():
    cfg = load_config(PAPER, {"channel.tx_power_dbm": 10, "scenario.ris_elements": 8})
    assert cfg.channel.tx_power_dbm == 10.0 and isinstance(cfg.channel.tx_power_dbm, float)
    assert cfg.scenario.ris_elements == 8
    cfg = load_config(
        PAPER,
        [
            "scenario.obstacles=[[10,20],[30,-5]]",
            "system.access=oma",
            "system.ris=false",
            "channel.phase_bits=3",
            "train.lr=1e-3",
        ],
    )
    assert cfg.scenario.obstacles == [[10.0, 20.0], [30.0, -5.0]]
    assert cfg.system.access == "oma" and cfg.system.ris is False
    assert cfg.channel.phase_bits == 3 and cfg.train.lr == pytest.approx(1e-3)
    assert load_config(cfg, ["channel.phase_bits=null"]).channel.phase_bits is None
    assert parse_overrides(["a.b= 1.5 "]) == {"a.b": 1.5}


def test_config_object_is_copied_not_shared():
    cfg = load_config(None)
    other = load_config(cfg, {"scenario.slots": 50})
    assert cfg.scenario.slots == 250 and other.scenario.slots == 50


def test_save_and_reload_round_trip(tmp_path):
    cfg = load_config(
        PAPER,
        {"scenario.layout": "explicit", "scenario.bs_positions": [[0, 0], [40, 0]], "channel.phase_bits": 2},
    )
    path = tmp_path / "config.yaml"
    save_config(cfg, path)
    again = load_config(path)
    assert config_to_dict(again) == config_to_dict(cfg)
    assert dataclasses.asdict(again) == dataclasses.asdict(cfg)


# ---------------------------------------------------------------------------------------------
# errors: a ConfigError (a UserError), one line, naming the key
# ---------------------------------------------------------------------------------------------


def config_error(source=None, overrides=None) -> str:
    with pytest.raises(ConfigError) as info:
        load_config(source, overrides)
    assert isinstance(info.value, UserError)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_unknown_key_suggests_closest():
    msg = config_error(PAPER, {"scenario.ris_elemnts": 3})
    assert "scenario.ris_elemnts" in msg and "scenario.ris_elements" in msg
    msg = config_error(PAPER, {"chanel.tx_power_dbm": 3})  # a misspelt section
    assert "'chanel" in msg and "'channel" in msg


def test_key_under_wrong_section_suggests_right_one():
    msg = config_error(PAPER, {"channel.ris_elements": 3})
    assert "channel.ris_elements" in msg and "scenario.ris_elements" in msg


def test_unknown_key_in_a_known_section_without_a_close_match_lists_that_section():
    msg = config_error(PAPER, {"channel.foo": 1})
    assert "channel.foo" in msg and "did you mean" not in msg
    assert "tx_power_dbm" in msg and "phase_bits" in msg and "ris_elements" not in msg
    msg = config_error(PAPER, {"foo": 1})
    assert "scenario" in msg and "baseline" in msg


def test_unknown_section_and_unknown_key_in_yaml(tmp_path):
    assert "bogus" in config_error(PAPER, {"bogus": 1})
    f = tmp_path / "bad.yaml"
    f.write_text("scenario:\n  slotz: 3\n")
    msg = config_error(f)
    assert "scenario.slotz" in msg and "scenario.slots" in msg


@pytest.mark.parametrize(
    "key, value",
    [
        ("scenario.num_cells", "two"),
        ("scenario.num_cells", 2.5),
        ("scenario.num_cells", True),
        ("scenario.ris_elements", [1]),
        ("system.ris", "yes"),
        ("system.access", "fdma"),
        ("agents.phase_mode", "optimal"),
        ("channel.tx_power_dbm", "high"),
        ("scenario.bs_positions", [[0, "a"]]),
        ("scenario.obstacles", 5),
        ("scenario", 5),
    ],
)
def test_wrong_type_names_key(key, value):
    assert key in config_error(PAPER, {key: value})


@pytest.mark.parametrize(
    "key, value",
    [
        ("scenario.ris_elements", 0),
        ("scenario.ris_elements", -3),
        ("scenario.num_cells", 0),
        ("scenario.num_uavs", 0),
        ("scenario.slots", 0),
        ("scenario.step_m", 0.0),
        ("baseline.lam", 1.2),
        ("baseline.lam", 0.5),
        ("baseline.lam", 1.0),
        ("baseline.lam", 0.3),
        ("system.initial_lam", 1.0),
        ("channel.phase_bits", 0),
        ("train.gamma", 1.5),
        ("channel.bandwidth_hz", -1.0),
        ("scenario.forbidden_radius_m", -1.0),
    ],
)
def test_out_of_range_names_key(key, value):
    msg = config_error(PAPER, {key: value})
    assert key in msg and repr(value) in msg


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "nan", "inf"])
def test_tx_power_must_be_finite(value):
    msg = config_error(PAPER, {"channel.tx_power_dbm": value})
    assert "channel.tx_power_dbm" in msg and "finite" in msg


def test_nan_from_override_string():
    assert "channel.tx_power_dbm" in config_error(PAPER, ["channel.tx_power_dbm=.nan"])
    assert "scenario.uav_start" in config_error(PAPER, ["scenario.uav_start=[[.nan, 0]]"])


def test_missing_file_names_file(tmp_path):
    path = tmp_path / "nope.yaml"
    msg = config_error(path)
    assert str(path) in msg


def test_invalid_yaml_names_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("scenario: [1, 2\nchannel: {\n")
    msg = config_error(path)
    assert str(path) in msg and "YAML" in msg


def test_yaml_that_is_not_a_mapping(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    assert str(path) in config_error(path)


def test_malformed_override_string():
    assert "expected key=value" in config_error(PAPER, ["channel.tx_power_dbm"])
    assert "channel.tx_power_dbm" in config_error(PAPER, ["channel.tx_power_dbm=[1,"])


SHIPPED = sorted((ROOT / "configs").glob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_each_shipped_config_extends_another_and_lists_only_what_differs_with_a_comment(path):
    """paper.yaml is the typed defaults (it sets nothing); every other shipped config names the
    file it derives from and lists only keys whose value differs from that file's, each with a
    comment on its line."""
    import yaml

    data = yaml.safe_load(path.read_text()) or {}
    if path.name == "paper.yaml":
        assert data == {}
        assert config_to_dict(load_config(path)) == config_to_dict(load_config(None))
        return
    base = path.parent / data.pop("extends")
    assert base.is_file()
    resolved = config_to_dict(load_config(base))
    lines = path.read_text().splitlines()
    for section, values in data.items():
        for key, value in values.items():
            assert resolved[section][key] != value, f"{path.name}: {section}.{key} repeats its base"
            line = next(ln for ln in lines if ln.startswith(f"  {key}:"))
            assert "#" in line, f"{path.name}: {section}.{key} has no comment"


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_extends_merges_a_chain_relative_to_each_file(tmp_path):
    (tmp_path / "sub").mkdir()
    _write(tmp_path / "base.yaml", "scenario: {slots: 9, ris_elements: 8}\ntrain: {seed: 4}\n")
    _write(tmp_path / "sub" / "mid.yaml", "extends: ../base.yaml\nscenario: {slots: 7}\n")
    top = _write(tmp_path / "top.yaml", "extends: sub/mid.yaml\ntrain: {lr: 0.001}\n")
    cfg = load_config(top, ["train.seed=5"])
    assert (cfg.scenario.slots, cfg.scenario.ris_elements) == (7, 8)  # merged key by key
    assert (cfg.train.seed, cfg.train.lr) == (5, 0.001)


@pytest.mark.parametrize(
    "files, message",
    [
        ({"a.yaml": "extends: a.yaml\n"}, "extends makes a cycle (a.yaml -> a.yaml)"),
        (
            {"a.yaml": "extends: b.yaml\n", "b.yaml": "extends: a.yaml\n"},
            "extends makes a cycle (a.yaml -> b.yaml -> a.yaml)",
        ),
        ({"a.yaml": "extends: nope.yaml\n"}, "extends 'nope.yaml' does not exist"),
        ({"a.yaml": "extends: [b.yaml]\n"}, "extends must name a config file"),
        ({"a.yaml": "extends: b.yaml\n", "b.yaml": "scenario: [1, 2\n"}, "b.yaml' is not valid YAML"),
        (
            {"a.yaml": "extends: b.yaml\n", "b.yaml": "scenario: {nope: 1}\n"},
            "unknown config key 'scenario.nope'",
        ),
    ],
)
def test_a_bad_extends_chain_is_a_one_line_error(tmp_path, files, message):
    for name, text in files.items():
        _write(tmp_path / name, text)
    msg = config_error(tmp_path / "a.yaml")
    assert message in msg and "\n" not in msg


def test_the_loaders_limits_apply_to_every_file_of_a_chain(tmp_path):
    from marl_aris.config.loader import MAX_YAML_ALIASES, MAX_YAML_BYTES

    _write(tmp_path / "big.yaml", "#" * (MAX_YAML_BYTES + 1))
    assert "big.yaml' is larger than" in config_error(_write(tmp_path / "a.yaml", "extends: big.yaml\n"))
    aliases = "x: &x 1\ny: [" + ", ".join(["*x"] * (MAX_YAML_ALIASES + 1)) + "]\n"
    _write(tmp_path / "many.yaml", aliases)
    assert "many.yaml' is refused" in config_error(_write(tmp_path / "b.yaml", "extends: many.yaml\n"))


def test_the_config_command_prints_the_resolved_config(tmp_path, capsys):
    import yaml

    from marl_aris.cli import main

    hex8 = ROOT / "configs" / "hex8_uav3.yaml"
    assert main(["config", str(hex8), "--set", "train.seed=3"]) == 0
    printed = yaml.safe_load(capsys.readouterr().out)
    assert printed == config_to_dict(load_config(hex8, ["train.seed=3"]))
    assert printed["agents"]["power_credit"] == "served" and printed["scenario"]["num_cells"] == 8
    _write(tmp_path / "a.yaml", "extends: b.yaml\n")
    _write(tmp_path / "b.yaml", "extends: a.yaml\n")
    assert main(["config", str(tmp_path / "a.yaml")]) == 2
    assert "extends makes a cycle" in capsys.readouterr().err


@pytest.mark.parametrize(
    "key, value",
    [
        ("channel.tx_power_dbm", 5000.0),
        ("channel.tx_power_dbm", -1e308),
        ("channel.kappa_db", 1e308),
        ("channel.rho0_db", 1e308),
        ("channel.noise_psd_dbm_hz", 1e308),
        ("channel.bandwidth_hz", 1e300),
        ("channel.alpha_ris", 1e308),
        ("scenario.bs_height_m", 1e308),
        ("scenario.step_m", 1e308),
        ("scenario.area_m", 1e308),
        ("baseline.grid_m", 1e6),
        ("system.k_viol", 1e308),
        ("baseline.lam_grid_step", 1e-300),
        ("train.log_std_init", 1e10),
        ("train.seed", -1),
        ("scenario.layout_seed", -1),
        # each of these gave a traceback in training (NaN weights or probabilities, float32 overflow)
        ("train.log_std_init_phase", 50.0),
        ("train.log_std_init_phase", -50.0),
        ("train.lr", 50.0),
        ("train.lr", 4e38),
        ("train.vf_coef", 4e38),
        ("train.ent_coef", 1e300),
        ("train.adam_eps", 1e-300),
    ],
)
def test_finite_values_that_would_overflow_the_physics_name_key(key, value):
    """Finite but extreme values are rejected up front (they used to overflow 10**(x/10), 1/rho
    or a squared distance deep in the simulator, or NaN the Gaussian policy)."""
    msg = config_error(PAPER, {key: value})
    assert key in msg and repr(value) in msg


def test_the_transmit_snr_must_stay_representable():
    msg = config_error(PAPER, {"channel.bandwidth_hz": 1e-300})
    assert "transmit SNR" in msg and "bandwidth_hz" in msg


def test_huge_coordinates_are_rejected_before_any_arithmetic():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warnings on the way to the error
        msg = config_error(PAPER, {"scenario.uav_start": [[1e308, 0.0]]})
    assert "scenario.uav_start[0]" in msg


def test_the_extreme_allowed_values_still_give_finite_rates():
    import torch

    from marl_aris.sim.simulator import BatchedSimulator

    for over in (
        {"channel.tx_power_dbm": 100.0, "channel.rho0_db": 50.0},
        {"channel.tx_power_dbm": -100.0, "channel.rho0_db": -200.0, "channel.alpha_ris": 10.0},
    ):
        sim = BatchedSimulator(load_config(PAPER, {**over, "scenario.ris_elements": 4}), 2, seed=0)
        try:
            out = sim.step(
                Action(sim.hover(), torch.zeros(2, sim.M, sim.K), 0.6 * sim.clustered.expand(2, -1))
            )
            assert torch.isfinite(out.rates).all() and torch.isfinite(out.reward).all(), over
        finally:
            sim.close()


def test_a_section_holding_a_value_is_named_even_under_an_override():
    msg = config_error({"scenario": 5}, {"scenario.slots": 3})
    assert msg.startswith("scenario: expected a mapping") and "did you mean" not in msg


def test_a_key_given_twice_in_a_yaml_file_is_an_error(tmp_path):
    f = tmp_path / "twice.yaml"
    f.write_text("scenario:\n  slots: 3\nchannel:\n  kappa_db: 2.0\nscenario:\n  ris_elements: 4\n")
    msg = config_error(f)
    assert "twice.yaml" in msg and "'scenario' appears twice (line 5)" in msg
    f.write_text("scenario:\n  ris_elements: 60\n  ris_elements: 70\n")
    assert "'ris_elements' appears twice" in config_error(f)


@pytest.mark.parametrize(
    "over, says",
    [
        ({"scenario.bs_height_m": 0.0}, "scenario.bs_height_m: must be >= 1 m"),
        ({"scenario.uav_height_m": 0.5}, "scenario.uav_height_m: must be >= 1 m"),
        ({"scenario.uav_height_m": 25.0}, "must differ from scenario.bs_height_m = 25 m"),
    ],
)
def test_heights_keep_every_link_beyond_the_reference_distance(over, says):
    """A user under a BS at height 0, or an ARIS at BS height overhead it, would sit at distance
    0, where the path gain rho_0 d^-alpha is infinite."""
    assert says in config_error(PAPER, over)


def test_python_api_sources_and_overrides_of_the_wrong_kind_are_config_errors():
    assert "config must be a YAML path, a dict or a Config, got int" in config_error(42)
    assert "overrides must be a dict" in config_error(None, 5)


def test_numpy_scalars_count_as_numbers():
    """A sweep over ``np.arange`` values hands numpy scalars to the config."""
    import numpy as np

    cfg = load_config(
        None,
        {
            "scenario.slots": np.int64(7),
            "channel.tx_power_dbm": np.float32(10),
            "system.ris": np.bool_(False),
        },
    )
    assert (cfg.scenario.slots, cfg.channel.tx_power_dbm, cfg.system.ris) == (7, 10.0, False)
    assert type(cfg.scenario.slots) is int and type(cfg.system.ris) is bool
    assert "scenario.num_cells" in config_error(None, {"scenario.num_cells": np.float64(2.5)})


def test_the_python_api_takes_device_auto():
    import marl_aris

    env = marl_aris.parallel_env(None, {"scenario.slots": 3, "scenario.ris_elements": 4}, device="auto")
    assert env.sim.device.type in ("cpu", "cuda")
    env.close()


@pytest.mark.parametrize(
    "key",
    [
        "scenario.num_cells",
        "scenario.num_uavs",
        "scenario.ris_elements",
        "scenario.num_obstacles",
        "train.num_envs",
        "baseline.mc_samples",
    ],
)
def test_sizes_that_cannot_be_allocated_are_rejected_up_front(key):
    """K = 1e8 used to exhaust memory, O = 1e8 to hang drawing obstacles."""
    assert key in config_error(PAPER, {key: 10**8}) and "<= " in config_error(PAPER, {key: 10**8})


def test_yaml_merge_keys_still_work_and_an_explicit_key_overrides_a_merged_one(tmp_path):
    f = tmp_path / "merge.yaml"
    f.write_text("scenario: &s\n  slots: 5\n  ris_elements: 4\nchannel:\n  kappa_db: 2.0\n")
    assert load_config(f).scenario.slots == 5
    f.write_text("scenario:\n  <<: {slots: 5, ris_elements: 4}\n  slots: 7\n")
    cfg = load_config(f)
    assert (cfg.scenario.slots, cfg.scenario.ris_elements) == (7, 4)


def test_a_float_key_given_a_hundreds_of_digits_integer_is_not_finite():
    assert "channel.tx_power_dbm: must be a finite number" in config_error(
        PAPER, ["channel.tx_power_dbm=1" + "0" * 400]
    )


@pytest.mark.parametrize(
    "key", ["scenario.slots", "train.rollout_slots", "train.hidden", "train.minibatch_size"]
)
def test_training_sizes_are_capped_too(key):
    assert key in config_error(PAPER, {key: 10**12})


def test_a_dotted_key_under_a_value_is_an_unknown_key_not_a_section():
    msg = config_error(PAPER, {"scenario.slots.x": 3})
    assert msg.startswith("unknown config key 'scenario.slots.x'")


def test_default_yaml_is_the_paper_with_the_marl_aris_learner():
    """configs/default.yaml = configs/paper.yaml + LEARNER (the paper's MO-PPO stays as published
    in paper.yaml, whose training rows keep the paper's values)."""
    from marl_aris.config.learner import LEARNER

    default = config_to_dict(load_config(PAPER.parent / "default.yaml"))
    assert default == config_to_dict(load_config(PAPER, dict(LEARNER)))
    paper = load_config(PAPER)
    assert (paper.agents.phase_param, paper.train.advantage) == ("elementwise", "nstep")
    assert (paper.train.lr, paper.train.clip_coef, paper.train.epochs) == (2.75e-4, 0.1, 20)


def test_the_drift_keys_validate():
    """train.target_kl is a positive number or null; train.continuous_ratios one of its three
    names; the default learner stops its updates at 0.02 nats and learns its moves on a hover
    prior, the scale configs run all epochs without a move prior (not measured there)."""
    assert "train.target_kl: must be positive or null, got 0.0" in config_error(PAPER, {"train.target_kl": 0})
    assert "expected a number or null" in config_error(PAPER, {"train.target_kl": "small"})
    msg = config_error(PAPER, {"train.continuous_ratios": "per_dim"})
    assert "'joint', 'split', 'per_value'" in msg
    assert load_config(PAPER, {"train.continuous_ratios": "per_value"}).train.continuous_ratios == "per_value"
    assert load_config(PAPER.parent / "default.yaml").train.target_kl == 0.02
    assert load_config(PAPER.parent / "hex8_uav3.yaml").train.target_kl is None
    assert load_config(PAPER.parent / "default.yaml").agents.move_prior == "hover"
    assert load_config(PAPER.parent / "hex8_uav3.yaml").agents.move_prior == "none"
