"""Typed configs: paper defaults, overrides, and one-line errors naming the key (SPEC.md section 7)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from marl_aris.config import load_config
from marl_aris.config.loader import all_keys, config_to_dict, parse_overrides, save_config
from marl_aris.errors import ConfigError, UserError

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "configs" / "paper.yaml"

SPEC_KEYS = (
    "scenario.layout scenario.num_cells scenario.num_uavs scenario.ris_elements "
    "scenario.bs_positions scenario.uav_start scenario.center_users scenario.edge_users "
    "scenario.obstacles scenario.layout_seed scenario.slots scenario.step_m channel.tx_power_dbm "
    "channel.phase_bits system.access system.ris agents.mode agents.phase_mode agents.trajectory "
    "train.episodes train.num_envs baseline.lam"
).split()


def test_every_spec_key_exists():
    keys = set(all_keys())
    assert [k for k in SPEC_KEYS if k not in keys] == []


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
    assert (cfg.agents.mode, cfg.agents.phase_mode, cfg.agents.trajectory) == ("joint", "learned",
                                                                               "learned")
    assert (t.episodes, t.lr, t.clip_coef, t.gamma, t.epochs, t.minibatch_size, t.hidden) == (
        750, 2.75e-4, 0.1, 0.98, 20, 128, 64)
    assert 0.5 < cfg.baseline.lam < 1.0


def test_paper_yaml_physics_sections_equal_defaults():
    cfg, default = load_config(PAPER), load_config(None)
    for section in ("scenario", "channel", "system", "agents"):
        assert getattr(cfg, section) == getattr(default, section), section


def test_overrides_dict_and_strings():
    cfg = load_config(PAPER, {"channel.tx_power_dbm": 10, "scenario.ris_elements": 8})
    assert cfg.channel.tx_power_dbm == 10.0 and isinstance(cfg.channel.tx_power_dbm, float)
    assert cfg.scenario.ris_elements == 8
    cfg = load_config(PAPER, ["scenario.obstacles=[[10,20],[30,-5]]", "system.access=oma",
                              "system.ris=false", "channel.phase_bits=3", "train.lr=1e-3"])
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
    cfg = load_config(PAPER, {"scenario.layout": "explicit", "scenario.bs_positions": [[0, 0], [40, 0]],
                              "channel.phase_bits": 2})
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


@pytest.mark.parametrize("key, value", [
    ("scenario.num_cells", "two"), ("scenario.num_cells", 2.5), ("scenario.num_cells", True),
    ("scenario.ris_elements", [1]), ("system.ris", "yes"), ("system.access", "fdma"),
    ("agents.phase_mode", "optimal"), ("channel.tx_power_dbm", "high"),
    ("scenario.bs_positions", [[0, "a"]]), ("scenario.obstacles", 5), ("scenario", 5),
])
def test_wrong_type_names_key(key, value):
    assert key in config_error(PAPER, {key: value})


@pytest.mark.parametrize("key, value", [
    ("scenario.ris_elements", 0), ("scenario.ris_elements", -3), ("scenario.num_cells", 0),
    ("scenario.num_uavs", 0), ("scenario.slots", 0), ("scenario.step_m", 0.0),
    ("baseline.lam", 1.2), ("baseline.lam", 0.5), ("baseline.lam", 1.0), ("baseline.lam", 0.3),
    ("system.initial_lam", 1.0), ("channel.phase_bits", 0), ("train.gamma", 1.5),
    ("channel.bandwidth_hz", -1.0), ("scenario.forbidden_radius_m", -1.0),
])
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


def test_paper_yaml_lists_every_key():
    """configs/paper.yaml says it lists every key of the config: keep that true."""
    import yaml

    def leaves(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from leaves(v, f"{prefix}{k}.")
            else:
                yield prefix + k

    listed = set(leaves(yaml.safe_load(PAPER.read_text())))
    sections = {k for k in all_keys() if "." not in k}
    assert sorted(set(all_keys()) - sections - listed) == []
