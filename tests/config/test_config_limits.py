"""Config loading bounds what it expands and prints: YAML "billion laughs", recursive aliases,
deep nesting and oversized files are one-line errors before anything is built, and the values
quoted in error messages are short excerpts."""

from __future__ import annotations

import pytest

from marl_aris.cli import main
from marl_aris.config import load_config
from marl_aris.config import loader as loader_module
from marl_aris.config.loader import (
    MAX_YAML_ALIASES,
    MAX_YAML_BYTES,
    MAX_YAML_DEPTH,
    excerpt,
    parse_overrides,
)
from marl_aris.errors import ConfigError

MAX_LINE = 300
"""an error line that echoes no expanded value is far shorter than this"""


def laughs(levels: int = 9, width: int = 9) -> str:
    """A "billion laughs" config: ``width ** levels`` values from a few hundred bytes."""
    lines = [f"l0: &l0 [{', '.join(['lol'] * width)}]"]
    for i in range(1, levels):
        lines.append(f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * width)}]")
    lines.append(f"scenario:\n  slots: *l{levels - 1}")
    return "\n".join(lines) + "\n"


def error_line(capsys, *argv: str) -> str:
    assert main(list(argv)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and len(err) < MAX_LINE, err[:MAX_LINE]
    return err


def test_a_billion_laughs_config_is_refused_in_one_short_line(tmp_path, capsys):
    text = laughs()
    assert len(text.encode()) < 600 and text.count("*") <= MAX_YAML_ALIASES  # within the alias cap
    path = tmp_path / "laughs.yaml"
    path.write_text(text)
    err = error_line(capsys, "train", str(path), "--out", str(tmp_path / "run"))
    assert "laughs.yaml" in err and "once its aliases are expanded" in err
    assert not (tmp_path / "run").exists()


def test_many_aliases_and_recursive_aliases_are_refused(tmp_path):
    path = tmp_path / "many.yaml"
    path.write_text("a: &a 1\nscenario:\n  obstacles: [" + ", ".join(["*a"] * 200) + "]\n")
    with pytest.raises(ConfigError, match=f"more than {MAX_YAML_ALIASES} aliases"):
        load_config(path)
    path.write_text("scenario:\n  obstacles: &o [1, *o]\n")
    with pytest.raises(ConfigError, match="refers to a collection that contains it"):
        load_config(path)


def test_deep_nesting_is_a_one_line_error_not_a_recursion_traceback(tmp_path, capsys):
    path = tmp_path / "deep.yaml"
    path.write_text("scenario:\n  obstacles: " + "[" * 600 + "]" * 600 + "\n")
    err = error_line(capsys, "evaluate", str(path), "--policy", "random")
    assert f"nested deeper than {MAX_YAML_DEPTH} levels" in err
    deep: dict = {}
    node = deep
    for _ in range(5000):  # a Python dict nested beyond the interpreter's recursion limit
        node["x"] = {}
        node = node["x"]
    with pytest.raises(ConfigError, match="nested too deeply"):
        load_config(deep)


def test_an_oversized_config_file_or_set_value_is_refused(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text("# " + "x" * MAX_YAML_BYTES + "\n")
    with pytest.raises(ConfigError, match="larger than"):
        load_config(path)
    with pytest.raises(ConfigError, match="--set scenario.slots is larger than"):
        parse_overrides(["scenario.slots=" + "1" * (MAX_YAML_BYTES + 1)])


def test_expanding_set_and_grid_values_are_refused():
    value = "[" + ", ".join(["&a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"] + ["*a"] * 30) + "]"
    assert parse_overrides([f"scenario.obstacles={value}"])  # small once expanded: accepted
    laugh = (
        "["
        + ", ".join([f"&a{i} [" + ", ".join([f"*a{i - 1}" if i else "1"] * 9) + "]" for i in range(9)])
        + "]"
    )
    with pytest.raises(ConfigError, match="--set scenario.obstacles is refused"):
        parse_overrides([f"scenario.obstacles={laugh}"])
    from marl_aris.sweep import parse_grid

    with pytest.raises(ConfigError, match="--grid scenario.obstacles value"):
        parse_grid([f"scenario.obstacles={laugh}"])


def test_error_messages_quote_a_short_excerpt_of_large_values(tmp_path):
    path = tmp_path / "wide.yaml"
    path.write_text("scenario:\n  slots: [" + ", ".join(["123456789"] * 50_000) + "]\n")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    message = str(err.value)
    assert message.startswith("scenario.slots: expected an integer, got [123456789, ")
    assert len(message) < 120 and message.endswith("...]")
    long_key = "k" * 10_000
    with pytest.raises(ConfigError) as err:
        load_config({"scenario": {long_key: 1}})
    assert len(str(err.value)) < 120
    assert excerpt({"a": list(range(10**5))}) == "{'a': [0, 1, 2, 3, ...]}"


def test_anchors_and_merge_keys_within_the_limits_still_work(tmp_path):
    path = tmp_path / "anchors.yaml"
    path.write_text("scenario: &s\n  slots: 7\n  ris_elements: 4\ntrain:\n  episodes: 3\n")
    assert load_config(path).scenario.slots == 7
    path.write_text("base: &b {slots: 7}\n")  # unknown top-level key: still refused as before
    with pytest.raises(ConfigError, match="unknown config key 'base'"):
        load_config(path)


def test_memory_error_while_loading_is_a_one_line_config_error(tmp_path, monkeypatch):
    def exhausted(*args):
        raise MemoryError

    monkeypatch.setattr(loader_module, "_load_config", exhausted)
    with pytest.raises(ConfigError, match=r"config file '.*x.yaml': too large to load"):
        load_config(tmp_path / "x.yaml")


@pytest.mark.parametrize("key, value", [("train.log_std_init_phase", "50"), ("train.lr", "100")])
def test_extreme_finite_values_are_one_line_errors_on_the_command_line(tmp_path, capsys, key, value):
    err = error_line(
        capsys,
        "train",
        "configs/default.yaml",
        "--out",
        str(tmp_path / "run"),
        "--set",
        f"{key}={value}",
        "--set",
        "train.episodes=1",
    )
    assert key in err and not (tmp_path / "run").exists()
