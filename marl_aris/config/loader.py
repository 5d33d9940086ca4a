"""Load, override, check and save configs.

A config comes from YAML (a path), a nested dict, or a :class:`Config`; overrides are
``{"dotted.key": value}`` or ``["dotted.key=value", ...]`` with values parsed as YAML, so
``--set scenario.obstacles=[[10,20],[30,-5]]`` works. A file may name the file it derives from
(``extends: paper.yaml``, relative to the file) and list only the keys that differ. Unknown keys
are rejected with the closest known key suggested, values are type-checked against the dataclass
annotations, and ranges are checked by :func:`validate`. Every failure is a
:class:`~marl_aris.errors.ConfigError` whose message names the key.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import math
import reprlib
import types
import typing
from pathlib import Path
from typing import Any, Literal, Union

import numpy as np
import yaml

from marl_aris.config.schema import BUILDING_FIELDS, MAX_CITY_GRID, Config
from marl_aris.errors import ConfigError
from marl_aris.io import atomic_write_text

ConfigSource = str | Path | dict | Config | None


def load_config(source: ConfigSource = None, overrides: dict | list[str] | None = None) -> Config:
    """Build a checked :class:`Config`.

    Args:
        source: a YAML path (its ``extends`` chain resolved: :func:`_read_yaml`), a nested dict,
            a ``Config`` (copied), or None for the paper defaults.
        overrides: ``{"section.key": value}`` or ``["section.key=value", ...]`` applied on top.

    Raises:
        ConfigError: unknown key, wrong type, value out of range, unreadable file, YAML beyond
            the limits of :func:`load_yaml`, a structure nested too deeply or too large for
            memory (one line, never the expanded value).
    """
    try:
        return _load_config(source, overrides)
    except RecursionError:
        raise ConfigError(f"{_source_name(source)}: nested too deeply to be a config") from None
    except MemoryError:
        raise ConfigError(f"{_source_name(source)}: too large to load (out of memory)") from None


def _source_name(source: ConfigSource) -> str:
    return f"config file {str(source)!r}" if isinstance(source, (str, Path)) else "config"


def _load_config(source: ConfigSource, overrides: dict | list[str] | None) -> Config:
    if isinstance(source, Config):
        data = config_to_dict(source)
    elif isinstance(source, dict):
        data = copy.deepcopy(source)
    elif source is None:
        data = {}
    elif isinstance(source, (str, Path)):
        data = _read_yaml(Path(source))
    else:
        raise ConfigError(f"config must be a YAML path, a dict or a Config, got {type(source).__name__}")
    if isinstance(overrides, (list, tuple)):
        overrides = parse_overrides(overrides)
    elif overrides is not None and not isinstance(overrides, dict):
        raise ConfigError(
            "overrides must be a dict {'section.key': value} or a list of "
            f"'section.key=value' strings, got {type(overrides).__name__}"
        )
    for key, value in (overrides or {}).items():
        _set_dotted(data, key, value)
    cfg = _build(Config, data, "")
    validate(cfg)
    return cfg


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """Turn ``["a.b=v", ...]`` into ``{"a.b": yaml(v)}``."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {excerpt(item)}: expected key=value, e.g. channel.tx_power_dbm=10")
        out[key.strip()] = load_yaml(raw, f"--set {shorten(key.strip())}") if raw.strip() else None
    return out


def config_to_dict(cfg: Config) -> dict:
    """The config as a nested dict of plain values (what ``config.yaml`` holds)."""
    return dataclasses.asdict(cfg)


def config_to_yaml(cfg: Config) -> str:
    """The resolved config as YAML, every key in schema order (what ``config.yaml`` and
    ``marl-aris config`` hold)."""
    return yaml.safe_dump(config_to_dict(cfg), sort_keys=False)


def save_config(cfg: Config, path: str | Path) -> None:
    """Write the resolved config as YAML, atomically."""
    atomic_write_text(path, config_to_yaml(cfg))


def _sections() -> list[str]:
    """The top-level sections of :class:`Config` (``scenario``, ``channel``, ...)."""
    return [f.name for f in dataclasses.fields(Config)]


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    """``typing.get_type_hints`` of a config dataclass, resolved once (the schema is fixed; the
    resolution evaluates every annotation string and cost most of a ``load_config`` call)."""
    return typing.get_type_hints(cls)


@functools.cache
def _keys(cls: type, prefix: str) -> tuple[str, ...]:
    keys: list[str] = []
    for f in dataclasses.fields(cls):
        name = prefix + f.name
        keys.append(name)
        hint = _type_hints(cls)[f.name]
        if dataclasses.is_dataclass(hint):
            keys.extend(_keys(hint, name + "."))
    return tuple(keys)


def all_keys(cls: type = Config, prefix: str = "") -> list[str]:
    """Every dotted key of a config dataclass, sections included."""
    return list(_keys(cls, prefix))


# ---------------------------------------------------------------------------------------------
# reading and building
# ---------------------------------------------------------------------------------------------


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, except that a key given twice in one mapping is an error (PyYAML
    keeps the last silently, so a duplicated section would drop the first one's keys)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # "<<: *anchor": merged keys may be overridden by explicit ones
            key = self.construct_object(key_node, deep=deep)
            if not isinstance(key, typing.Hashable):
                continue  # PyYAML's own error ("found unhashable key") follows
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"key {key!r} appears twice (line {key_node.start_mark.line + 1})",
                    key_node.start_mark,
                )
            seen.add(key)
        return super().construct_mapping(node, deep)


MAX_YAML_BYTES = 1 << 20
"""largest config file (each file of an ``extends`` chain) or ``--set`` value read, in bytes
(1 MiB; a file listing every key is 3.4 KiB)"""
MAX_YAML_DEPTH = 32
"""deepest nesting of YAML collections (a config nests 4: section, key, list of [x, y] pairs)"""
MAX_YAML_ALIASES = 100
"""most ``*alias`` references in one document"""
MAX_YAML_NODES = 100_000
"""most YAML values once every alias is expanded (a "billion laughs" document of a few hundred
bytes expands to 10^9; the largest config the size limits allow holds about 10^4)"""


class YamlTooLarge(yaml.YAMLError):
    """A YAML document beyond the limits of :func:`load_yaml`."""


class _BoundedLoader(_UniqueKeyLoader):
    """:class:`_UniqueKeyLoader` that refuses, while composing and before constructing anything,
    documents nested deeper than :data:`MAX_YAML_DEPTH`, with more than
    :data:`MAX_YAML_ALIASES` aliases, recursive aliases, or more than :data:`MAX_YAML_NODES`
    values once the aliases are expanded."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_YAML_ALIASES:
                raise YamlTooLarge(f"more than {MAX_YAML_ALIASES} aliases")
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise YamlTooLarge(f"nested deeper than {MAX_YAML_DEPTH} levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def get_single_data(self):
        node = self.get_single_node()
        if node is None:
            return None
        _check_expanded_size(node)
        return self.construct_document(node)


def _check_expanded_size(root: yaml.Node) -> None:
    """Count the values of ``root`` with every alias expanded, without expanding any (each
    node's count is computed once), and refuse recursive aliases."""
    count: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]

    def children(node: yaml.Node) -> list:
        if isinstance(node, yaml.SequenceNode):
            return node.value
        if isinstance(node, yaml.MappingNode):
            return [n for pair in node.value for n in pair]
        return []

    while stack:
        node, finished = stack.pop()
        if finished:
            on_path.discard(id(node))
            count[id(node)] = 1 + sum(count[id(c)] for c in children(node))
            if count[id(node)] > MAX_YAML_NODES:
                raise YamlTooLarge(f"more than {MAX_YAML_NODES:,} values once its aliases are expanded")
            continue
        if id(node) in count:
            continue
        if id(node) in on_path:
            raise YamlTooLarge("an alias refers to a collection that contains it")
        on_path.add(id(node))
        stack.append((node, True))
        stack.extend((c, False) for c in children(node) if id(c) not in count)


def load_yaml(text: str, where: str):
    """Parse one YAML document within the limits above (duplicate keys refused).

    Args:
        text: the document.
        where: what it is, for messages (``config file 'x.yaml'``, ``--set key``).

    Raises:
        ConfigError: one line naming ``where``: invalid YAML or beyond a limit.
    """
    if len(text) > MAX_YAML_BYTES:
        raise ConfigError(f"{where} is larger than {MAX_YAML_BYTES:,} bytes; a config is a few KiB")
    try:
        return yaml.load(text, Loader=_BoundedLoader)
    except YamlTooLarge as exc:
        raise ConfigError(f"{where} is refused: {exc} (limits of marl_aris.config.loader)") from None
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"{where} is not valid YAML: {shorten(first, MAX_MESSAGE_CHARS)}") from None


EXTENDS_KEY = "extends"
"""top-level key of a config file naming the file it derives from (a path relative to the file);
the file's sections are merged over that file's, key by key"""
MAX_EXTENDS_DEPTH = 16
"""longest chain of ``extends`` (the shipped configs chain at most 3)"""


def _read_yaml(path: Path, chain: tuple[Path, ...] = ()) -> dict:
    """The mapping of sections of the config file ``path`` with its ``extends`` chain resolved:
    each file of the chain is read within the limits of :func:`load_yaml`, and the keys of a
    file replace those of the file it extends (sections are merged, values replaced whole)."""
    data = _read_one(path)
    base = data.pop(EXTENDS_KEY, None)
    if base is None:
        return data
    where = f"config file {str(path)!r}"
    if not isinstance(base, str) or not base.strip():
        raise ConfigError(f"{where}: {EXTENDS_KEY} must name a config file, got {excerpt(base)}")
    here = path.resolve()
    target = (path.parent / base).resolve()
    names = [p.name for p in (*chain, here, target)]
    if target in (*chain, here):
        raise ConfigError(f"{where}: {EXTENDS_KEY} makes a cycle ({' -> '.join(names)})")
    if len(chain) + 1 >= MAX_EXTENDS_DEPTH:
        raise ConfigError(f"{where}: {EXTENDS_KEY} chain longer than {MAX_EXTENDS_DEPTH} files")
    if not target.is_file():
        raise ConfigError(f"{where}: {EXTENDS_KEY} {base!r} does not exist (looked for {str(target)!r})")
    merged = _read_yaml(target, (*chain, here))
    for section, values in data.items():
        if isinstance(values, dict) and isinstance(merged.get(section), dict):
            merged[section] = {**merged[section], **values}
        else:
            merged[section] = values
    return merged


def _read_one(path: Path) -> dict:
    where = f"config file {str(path)!r}"
    if not path.is_file():
        raise ConfigError(f"{where} does not exist")
    if path.stat().st_size > MAX_YAML_BYTES:
        raise ConfigError(f"{where} is larger than {MAX_YAML_BYTES:,} bytes; a config is a few KiB")
    try:
        text = path.read_text()
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{where} is not valid YAML: not UTF-8 text ({exc.reason})") from None
    data = load_yaml(text, where)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{where} must hold a mapping of sections")
    return data


MAX_EXCERPT_CHARS = 80
"""longest excerpt of a value quoted in an error message"""
MAX_MESSAGE_CHARS = 200
"""longest quoted parser message"""
_REPR = reprlib.Repr()  # keyword arguments need Python 3.12
_REPR.maxlevel, _REPR.maxstring, _REPR.maxlong, _REPR.maxother = 3, 40, 40, 40
_REPR.maxtuple = _REPR.maxlist = _REPR.maxdict = _REPR.maxset = 4


def excerpt(value: Any, limit: int = MAX_EXCERPT_CHARS) -> str:
    """A short ``repr`` of ``value`` for an error message: nested and long collections are cut
    while they are written (never expanded whole), then the text to ``limit`` characters."""
    return shorten(_REPR.repr(value), limit)


def shorten(text: str, limit: int = MAX_EXCERPT_CHARS) -> str:
    """``text`` cut to ``limit`` characters (``...`` at the end when cut)."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _unknown(key: str) -> ConfigError:
    if len(key) > MAX_EXCERPT_CHARS:
        return ConfigError(f"unknown config key {excerpt(key)}")
    keys = all_keys()
    section, _, name = key.rpartition(".")
    if section in keys:  # a known section: the closest key in it, else the list of its keys
        names = [
            k[len(section) + 1 :]
            for k in keys
            if k.startswith(section + ".") and "." not in k[len(section) + 1 :]
        ]
        close = [f"{section}.{n}" for n in difflib.get_close_matches(name, names, n=1, cutoff=0.6)]
    else:
        names = []
        close = difflib.get_close_matches(
            key, [k for k in keys if k.count(".") == key.count(".")], n=1, cutoff=0.6
        )
    if not close:  # a key put under the wrong section
        close = [k for k in keys if k.rsplit(".", 1)[-1] == name][:1]
    if close:
        hint = f"; did you mean {close[0]!r}?"
    elif names:
        hint = f"; the keys of {section!r} are {', '.join(names)}"
    elif not section:
        hint = f"; the sections are {', '.join(k for k in keys if '.' not in k)}"
    else:
        hint = ""
    return ConfigError(f"unknown config key {key!r}{hint}")


def _set_dotted(data: dict, key: str, value: Any) -> None:
    parts = key.split(".")
    keys = all_keys()
    for depth in range(1, len(parts)):  # a key under a value (not under a section) is unknown
        prefix = ".".join(parts[:depth])
        if prefix in keys and not any(k.startswith(prefix + ".") for k in keys):
            raise _unknown(key)
    node = data
    for depth, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            section = ".".join(parts[: depth + 1])
            if depth == 0 and section in _sections():  # a section holding a value
                raise ConfigError(
                    f"{section}: expected a mapping of keys, got {type(child).__name__} ({excerpt(child)})"
                )
            raise _unknown(key)
        node = child
    node[parts[-1]] = value


def _build(cls: type, data: Any, prefix: str):
    where = prefix.rstrip(".") or "config"
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping of keys, got {type(data).__name__}")
    hints = _type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    for key in data:
        if key not in names:
            raise _unknown(prefix + str(key))
    kwargs = {}
    for name in names:
        if name not in data:
            continue
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            kwargs[name] = _build(hint, data[name], prefix + name + ".")
        else:
            kwargs[name] = _coerce(data[name], hint, prefix + name)
    return cls(**kwargs)


def _describe(hint: Any) -> str:
    origin = typing.get_origin(hint)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(hint))
    if origin in (Union, types.UnionType):
        parts = [_describe(a) for a in typing.get_args(hint) if a is not type(None)]
        return " or ".join(parts) + " or null"
    if origin is list:
        return f"a list of {_describe(typing.get_args(hint)[0])}"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(hint, str(hint))


class _Mismatch(ConfigError):
    """``key: expected <type>, got <excerpt>``; the text is made only when shown (a union tries
    each type in turn, and a large value must not be written out for every try)."""

    def __init__(self, key: str, hint: Any, value: Any):
        super().__init__(key)
        self.key, self.hint, self.value = key, hint, value

    def __str__(self) -> str:
        return f"{self.key}: expected {_describe(self.hint)}, got {excerpt(self.value)}"


def _coerce(value: Any, hint: Any, key: str):
    """Check ``value`` against the annotation ``hint``; return it converted (int -> float)."""
    origin = typing.get_origin(hint)
    bad = _Mismatch(key, hint, value)
    if origin in (Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, key)
            except ConfigError:
                continue
        raise bad
    if origin is Literal:
        if value not in typing.get_args(hint):
            raise bad
        return value
    if origin is list:
        if not isinstance(value, (list, tuple)):
            raise bad
        (item,) = typing.get_args(hint)
        return [_coerce(v, item, f"{key}[{i}]") for i, v in enumerate(value)]
    if hint is bool:  # numpy scalars (e.g. from a sweep grid) count as the Python ones
        if not isinstance(value, (bool, np.bool_)):
            raise bad
        return bool(value)
    if hint is int:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise bad
        return int(value)
    if hint is float:
        if isinstance(value, str):  # YAML 1.1 reads "1e-3" as a string
            try:
                value = float(value)
            except ValueError:
                raise bad from None
        if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, float, np.integer, np.floating)
        ):
            raise bad
        try:
            value = float(value)
        except OverflowError:  # a YAML integer of hundreds of digits
            value = math.inf
        if not math.isfinite(value):
            raise ConfigError(f"{key}: must be a finite number, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise bad
        return value
    raise TypeError(f"unsupported config annotation {hint!r} for {key}")  # programming error


# ---------------------------------------------------------------------------------------------
# ranges
# ---------------------------------------------------------------------------------------------


def _require(ok: bool, key: str, allowed: str, value: Any) -> None:
    if not ok:
        raise ConfigError(f"{key}: must be {allowed}, got {excerpt(value)}")


def validate(cfg: Config) -> None:
    """Check value ranges that types cannot express. Geometry is checked by the layout builder."""
    s, c, y, a, t, b = cfg.scenario, cfg.channel, cfg.system, cfg.agents, cfg.train, cfg.baseline
    positive = [
        ("scenario.num_cells", s.num_cells),
        ("scenario.num_uavs", s.num_uavs),
        ("scenario.ris_elements", s.ris_elements),
        ("scenario.slots", s.slots),
        ("scenario.step_m", s.step_m),
        ("scenario.area_m", s.area_m),
        ("scenario.cell_radius_m", s.cell_radius_m),
        ("scenario.isd_m", s.isd_m),
        ("channel.bandwidth_hz", c.bandwidth_hz),
        ("train.episodes", t.episodes),
        ("train.num_envs", t.num_envs),
        ("train.lr", t.lr),
        ("train.epochs", t.epochs),
        ("train.minibatch_size", t.minibatch_size),
        ("train.hidden", t.hidden),
        ("baseline.grid_m", b.grid_m),
        ("baseline.mc_samples", b.mc_samples),
        ("baseline.lam_grid_step", b.lam_grid_step),
        ("baseline.los_search_episodes", b.los_search_episodes),
        ("system.cophase_targets", y.cophase_targets),
    ]
    for key, value in positive:
        _require(value > 0, key, "> 0", value)
    nonneg = [
        ("scenario.num_obstacles", s.num_obstacles),
        ("scenario.forbidden_radius_m", s.forbidden_radius_m),
        ("scenario.uav_separation_m", s.uav_separation_m),
        ("scenario.bs_height_m", s.bs_height_m),
        ("scenario.uav_height_m", s.uav_height_m),
        ("scenario.obstacle_height_m", s.obstacle_height_m),
        ("system.k_viol", y.k_viol),
        ("system.rate_min_center_bps_hz", y.rate_min_center_bps_hz),
        ("system.rate_min_edge_bps_hz", y.rate_min_edge_bps_hz),
        ("agents.obs_users", a.obs_users),
        ("agents.obs_obstacles", a.obs_obstacles),
        ("agents.obs_uavs", a.obs_uavs),
        ("agents.obs_bs", a.obs_bs),
        ("agents.obs_buildings", a.obs_buildings),
        ("agents.state_city_grid", a.state_city_grid),
        ("agents.move_prior_logit", a.move_prior_logit),
        ("baseline.los_search_seed", b.los_search_seed),
    ]
    for key, value in nonneg:
        _require(value >= 0, key, ">= 0", value)
    _require(
        a.state_city_grid <= MAX_CITY_GRID,
        "agents.state_city_grid",
        f"at most {MAX_CITY_GRID} (a G x G grid, G^2 state values)",
        a.state_city_grid,
    )
    for key, value in [("baseline.lam", b.lam), ("system.initial_lam", y.initial_lam)]:
        _require(0.5 < value < 1.0, key, "inside (0.5, 1)", value)
    _require(b.lam_grid_step < 0.5, "baseline.lam_grid_step", "< 0.5", b.lam_grid_step)
    if b.los_search_cells_slots is not None:
        _require(
            b.los_search_cells_slots > 0,
            "baseline.los_search_cells_slots",
            "> 0 or null",
            b.los_search_cells_slots,
        )
    if a.power_credit != "team":  # a joint agent has no power agents of its own to credit
        _require(
            a.mode == "per_entity",
            "agents.power_credit",
            "team with agents.mode joint (served credits per_entity power agents)",
            a.power_credit,
        )
    if c.phase_bits is not None:
        _require(1 <= c.phase_bits <= 16, "channel.phase_bits", "an integer in 1..16 or null", c.phase_bits)
    if y.interference_radius_m is not None:
        _require(
            0 < y.interference_radius_m <= MAX_LENGTH_M,
            "system.interference_radius_m",
            f"in (0, {MAX_LENGTH_M:g}] m or null (exact, no cutoff)",
            y.interference_radius_m,
        )
    if c.csi_nmse_db is not None:
        _require(
            MIN_CSI_NMSE_DB <= c.csi_nmse_db <= 0.0,
            "channel.csi_nmse_db",
            f"in [{MIN_CSI_NMSE_DB:g}, 0] dB or null (perfect CSI)",
            c.csi_nmse_db,
        )
    if s.buildings is not None:
        for j, b in enumerate(s.buildings):
            if len(b) != BUILDING_FIELDS:
                raise ConfigError(
                    f"scenario.buildings[{j}]: expected [x, y, width, depth, height] "
                    f"in metres, got {len(b)} values"
                )
            if not all(math.isfinite(v) for v in b) or min(b[2:]) <= 0:
                raise ConfigError(
                    f"scenario.buildings[{j}] = {list(b)}: width, depth and height must be finite and > 0"
                )
            _require(
                all(abs(v) <= MAX_LENGTH_M for v in b),
                f"scenario.buildings[{j}]",
                f"within +-{MAX_LENGTH_M:g} m",
                list(b),
            )
    if c.nlos_excess_db is not None:
        _require(
            0.0 <= c.nlos_excess_db <= MAX_NLOS_EXCESS_DB,
            "channel.nlos_excess_db",
            f"in [0, {MAX_NLOS_EXCESS_DB:g}] dB or null (the city's)",
            c.nlos_excess_db,
        )
    elif c.blockage and s.city == "none" and s.buildings is not None:
        raise ConfigError(
            "channel.nlos_excess_db: give it (in dB) for channel.blockage with "
            "scenario.buildings and scenario.city none (no environment to take it from)"
        )
    _require(
        0.0 <= s.user_speed_mps <= MAX_USER_SPEED_MPS,
        "scenario.user_speed_mps",
        f"in [0, {MAX_USER_SPEED_MPS:g}] m/s",
        s.user_speed_mps,
    )
    _require(
        0.0 < s.slot_duration_s <= MAX_SLOT_DURATION_S,
        "scenario.slot_duration_s",
        f"in (0, {MAX_SLOT_DURATION_S:g}] s",
        s.slot_duration_s,
    )
    _require(0.0 < t.gamma <= 1.0, "train.gamma", "in (0, 1]", t.gamma)
    _require(0.0 < t.clip_coef < 1.0, "train.clip_coef", "in (0, 1)", t.clip_coef)
    for key, value in [
        ("train.rollout_slots", t.rollout_slots),
        ("train.max_grad_norm", t.max_grad_norm),
        ("train.adam_eps", t.adam_eps),
        ("train.checkpoint_every", t.checkpoint_every),
    ]:
        _require(value > 0, key, "> 0", value)
    for key, value in [("train.vf_coef", t.vf_coef), ("train.ent_coef", t.ent_coef)]:
        _require(value >= 0, key, ">= 0", value)
    _require(0.0 <= t.gae_lambda <= 1.0, "train.gae_lambda", "in [0, 1]", t.gae_lambda)
    if t.gae_lambda_moves is not None:
        _require(
            0.0 <= t.gae_lambda_moves <= 1.0,
            "train.gae_lambda_moves",
            "in [0, 1] or null",
            t.gae_lambda_moves,
        )
    _require(t.rollout_workers >= 0, "train.rollout_workers", ">= 0", t.rollout_workers)
    _require(
        t.rollout_workers <= t.num_envs,
        "train.rollout_workers",
        f"at most train.num_envs ({t.num_envs}): every worker steps at least one environment",
        t.rollout_workers,
    )
    if t.target_kl is not None:
        _require(t.target_kl > 0.0, "train.target_kl", "positive or null", t.target_kl)
    for key in ("alpha_direct", "alpha_interference", "alpha_ris", "alpha_edge_direct"):
        value = getattr(c, key)
        _require(
            0 < value <= MAX_PATHLOSS_EXPONENT, f"channel.{key}", f"in (0, {MAX_PATHLOSS_EXPONENT:g}]", value
        )
    _validate_magnitudes(cfg)


MIN_CSI_NMSE_DB = -100.0
"""smallest channel.csi_nmse_db (an estimation error 1e-10 of the channel power: perfect CSI for
every purpose here; 0 dB is an estimate that is pure noise)"""
MAX_NLOS_EXCESS_DB = 100.0
"""largest channel.nlos_excess_db (the published environments lie at 20-34 dB)"""
MAX_USER_SPEED_MPS = 100.0
"""largest scenario.user_speed_mps (360 km/h, a high-speed train; users here walk or drive)"""
MAX_SLOT_DURATION_S = 3600.0
"""largest scenario.slot_duration_s (one hour)"""
MAX_LENGTH_M = 1e5
"""largest distance, height or coordinate a config may hold, in metres (100 km: the path-loss
model is referenced to 1 m and meant for cells of tens to hundreds of metres; the bound keeps
every squared distance finite in float32)"""
MAX_SIZES = {
    "scenario.num_cells": 1024,
    "scenario.num_uavs": 256,
    "scenario.ris_elements": 16384,
    "scenario.num_obstacles": 1024,
    "scenario.slots": 10**6,
    "train.num_envs": 65536,
    "train.rollout_slots": 10**6,
    "train.minibatch_size": 2**20,
    "train.hidden": 65536,
    "train.episodes": 10**9,
    "train.epochs": 10**4,
    "baseline.mc_samples": 65536,
    "baseline.los_search_episodes": 65536,
}
"""largest sizes a config may ask for: far beyond the scale-out experiments (I = 16, M = 4,
K = 480) and the largest RIS prototypes (thousands of elements), small enough that a typo like
K = 1e8 fails here instead of exhausting memory"""
REFERENCE_DISTANCE_M = 1.0
"""distance at which the path gain is rho_0 (paper Sec. II-B); the model holds beyond it"""
MAX_PATHLOSS_EXPONENT = 10.0
"""largest path-loss exponent (measured exponents lie between 1.6 and 6)"""
DB_RANGES = {
    "channel.tx_power_dbm": (-100.0, 100.0),  # 0.1 fW to 10 MW
    "channel.noise_psd_dbm_hz": (-300.0, 0.0),  # thermal noise: -174 dBm/Hz at 290 K
    "channel.rho0_db": (-200.0, 50.0),  # path gain at 1 m (paper: -30 dB)
    "channel.kappa_db": (-100.0, 100.0),  # Rician factor (paper: 3 dB)
}
"""allowed range of each dB-valued key: wide physical bounds that keep the linear values finite"""
MAX_BANDWIDTH_HZ = 1e12
MAX_SNR_DB = 300.0
"""largest |P_t / sigma^2| in dB: its linear value and its inverse 1/rho stay normal float32
numbers (float32 holds 1.2e-38 .. 3.4e38)"""
MAX_K_VIOL = 1e6
"""largest K_viol (a penalty far above any sum rate; larger ones overflow float32 rewards)"""
MIN_LAM_GRID_STEP = 1e-4
"""finest lambda grid: at most 5,000 candidate splits per slot"""
LOG_STD_RANGE = (-10.0, 5.0)
"""allowed train.log_std_init and train.log_std_init_phase: sigma from 4.5e-5 to 148 (beyond,
sampling over- or underflows; log_std_init_phase = +-50 gave a traceback)"""
MAX_LR = 1.0
"""largest train.lr: Adam moves every weight by about lr per step, so at 1 a tanh network's
weights change by O(1) each step (the paper: 2.75e-4); lr = 50 turned the weights into NaN
within one episode"""
MAX_LOSS_COEF = 1e6
"""largest train.vf_coef and train.ent_coef: a million times the policy terms already drowns
them; near 1e38 the float32 loss overflows and the gradients become NaN"""
MIN_ADAM_EPS = 1e-30
"""smallest train.adam_eps: float32 holds normal numbers down to 1.2e-38, and an eps that rounds
to 0 gives 0/0 = NaN for a weight whose gradient is 0 (1e-300 did)"""
MAX_PRIOR_LOGIT = 100.0
"""largest agents.move_prior_logit, in nats: e^-100 = 4e-44 leaves the other moves below float32's
smallest normal number (1.2e-38), so larger priors change nothing (4e38 overflows to inf and the
move probabilities become NaN)"""


def _validate_magnitudes(cfg: Config) -> None:
    """Bounds that keep every derived quantity a finite float (lengths, dB values, SNR, seeds)
    and every tensor allocatable (sizes)."""
    s, c, y, t, b = cfg.scenario, cfg.channel, cfg.system, cfg.train, cfg.baseline
    for key, top in MAX_SIZES.items():
        section, name = key.split(".")
        value = getattr(getattr(cfg, section), name)
        _require(value <= top, key, f"<= {top:,}", value)
    lengths = [
        "step_m",
        "area_m",
        "cell_radius_m",
        "isd_m",
        "bs_height_m",
        "uav_height_m",
        "obstacle_height_m",
        "forbidden_radius_m",
        "uav_separation_m",
    ]
    for key in lengths:
        value = getattr(s, key)
        _require(value <= MAX_LENGTH_M, f"scenario.{key}", f"<= {MAX_LENGTH_M:g} m", value)
    _require(b.grid_m <= MAX_LENGTH_M, "baseline.grid_m", f"<= {MAX_LENGTH_M:g} m", b.grid_m)
    # users stand at 0 m: these keep every link at least the reference distance of rho_0 long
    for key in ("bs_height_m", "uav_height_m"):
        value = getattr(s, key)
        _require(
            value >= REFERENCE_DISTANCE_M,
            f"scenario.{key}",
            f">= {REFERENCE_DISTANCE_M:g} m (the reference distance of rho_0)",
            value,
        )
    if abs(s.uav_height_m - s.bs_height_m) < REFERENCE_DISTANCE_M:
        raise ConfigError(
            f"scenario.uav_height_m = {s.uav_height_m:g} m must differ from "
            f"scenario.bs_height_m = {s.bs_height_m:g} m by >= "
            f"{REFERENCE_DISTANCE_M:g} m: an ARIS overhead a BS would be closer "
            "than the reference distance of rho_0"
        )
    for key in ("bs_positions", "center_users", "edge_users", "obstacles", "uav_start"):
        for i, xy in enumerate(getattr(s, key) or []):
            if any(abs(v) > MAX_LENGTH_M for v in xy):
                raise ConfigError(
                    f"scenario.{key}[{i}]: coordinates must lie within "
                    f"+-{MAX_LENGTH_M:g} m, got {excerpt(xy)}"
                )
    for key, (low, high) in DB_RANGES.items():
        value = getattr(c, key.split(".")[1])
        _require(low <= value <= high, key, f"in [{low:g}, {high:g}]", value)
    _require(
        c.bandwidth_hz <= MAX_BANDWIDTH_HZ,
        "channel.bandwidth_hz",
        f"in (0, {MAX_BANDWIDTH_HZ:g}] Hz",
        c.bandwidth_hz,
    )
    snr_db = c.tx_power_dbm - c.noise_psd_dbm_hz - 10.0 * math.log10(c.bandwidth_hz)
    if abs(snr_db) > MAX_SNR_DB:
        raise ConfigError(
            f"channel: the transmit SNR P_t / sigma^2 = {snr_db:.4g} dB (from "
            "tx_power_dbm, noise_psd_dbm_hz and bandwidth_hz) must lie within "
            f"+-{MAX_SNR_DB:g} dB"
        )
    _require(y.k_viol <= MAX_K_VIOL, "system.k_viol", f"<= {MAX_K_VIOL:g}", y.k_viol)
    _require(
        b.lam_grid_step >= MIN_LAM_GRID_STEP,
        "baseline.lam_grid_step",
        f">= {MIN_LAM_GRID_STEP:g}",
        b.lam_grid_step,
    )
    low, high = LOG_STD_RANGE
    _require(low <= t.log_std_init <= high, "train.log_std_init", f"in [{low:g}, {high:g}]", t.log_std_init)
    if t.log_std_init_phase is not None:
        _require(
            low <= t.log_std_init_phase <= high,
            "train.log_std_init_phase",
            f"in [{low:g}, {high:g}] or null",
            t.log_std_init_phase,
        )
    _require(t.lr <= MAX_LR, "train.lr", f"in (0, {MAX_LR:g}]", t.lr)
    _require(t.adam_eps >= MIN_ADAM_EPS, "train.adam_eps", f">= {MIN_ADAM_EPS:g}", t.adam_eps)
    for key, value in [("train.vf_coef", t.vf_coef), ("train.ent_coef", t.ent_coef)]:
        _require(value <= MAX_LOSS_COEF, key, f"in [0, {MAX_LOSS_COEF:g}]", value)
    _require(
        cfg.agents.move_prior_logit <= MAX_PRIOR_LOGIT,
        "agents.move_prior_logit",
        f"in [0, {MAX_PRIOR_LOGIT:g}] nats",
        cfg.agents.move_prior_logit,
    )
    for key, value in [("train.seed", t.seed), ("scenario.layout_seed", s.layout_seed)]:
        _require(value >= 0, key, "an integer >= 0", value)
