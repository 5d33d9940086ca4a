"""Episode recordings read back with ``rerun.chunk.RrdReader``: entities, timeline, static
geometry, blueprint, and values equal to what the simulator computed and the policy applied."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import torch
from rerun.chunk import RrdReader

from baselines import ClosedFormPolicy, RandomPolicy
from marl_aris.config import load_config
from marl_aris.errors import UserError
from marl_aris.evaluation import run_episodes
from marl_aris.policies import Policy
from marl_aris.record import style
from marl_aris.record.episode import bar_chart_values, line_strips, trails
from marl_aris.record.recorder import EpisodeRecorder, episode_files, episode_paths

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper.yaml"
T = 12
"""slots of the short test episodes"""


# ---------------------------------------------------------------------------------------------
# reading helpers (only RrdReader, independent of the writer)
# ---------------------------------------------------------------------------------------------


def chunks(path: Path) -> list:
    return list(RrdReader(path).stream())


def column(path: Path, entity: str, component: str) -> tuple[np.ndarray, list]:
    """``(slot, values)`` of one temporal component, sorted by slot."""
    slots, values = [], []
    for ch in chunks(path):
        if ch.entity_path == entity and not ch.is_static:
            b = ch.to_record_batch()
            if component in b.column_names:
                slots += b.column("slot").to_pylist()
                values += b.column(component).to_pylist()
    order = np.argsort(slots)
    return np.asarray(slots)[order], [values[j] for j in order]


def static_value(path: Path, entity: str, component: str) -> list:
    for ch in chunks(path):
        if ch.entity_path == entity and ch.is_static:
            b = ch.to_record_batch()
            if component in b.column_names:
                return b.column(component).to_pylist()[0]
    raise AssertionError(f"no static {component} at {entity}")


def rerun_cli(*args: str, tmp: Path) -> subprocess.CompletedProcess:
    """Run the ``rerun`` CLI with its config and data folders in ``tmp`` (not the home folder)."""
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp / "xdg_config"), XDG_DATA_HOME=str(tmp / "xdg_data"))
    exe = Path(sys.executable).with_name("rerun")
    return subprocess.run([str(exe), *args], env=env, capture_output=True, text=True, timeout=60)


# ---------------------------------------------------------------------------------------------
# one recorded episode of the random policy on the paper config (the UAV moves)
# ---------------------------------------------------------------------------------------------


class Captured:
    """What the simulator produced for env 0, captured beside the recorder."""

    def __init__(self):
        self.theta, self.uav_xy, self.rates, self.reward, self.lam, self.xi = [], [], [], [], [], []
        self.bs_xy = self.user_xy = self.obstacles_xy = None

    def hook(self, recorder):
        def both(sim, out, first):
            if self.bs_xy is None:
                self.bs_xy = sim.bs_xy[0].numpy().copy()
                self.user_xy = sim.user_xy[0].numpy().copy()
                self.obstacles_xy = sim.obstacles_xy[0].numpy().copy()
            self.theta.append(out.theta[0].numpy().copy())
            self.uav_xy.append(out.uav_xy[0].numpy().copy())
            self.rates.append(out.rates[0].numpy().copy())
            self.reward.append(float(out.reward[0]))
            self.lam.append(out.lam[0].numpy().copy())
            self.xi.append(out.safety_violation[0].numpy().copy())
            recorder(sim, out, first)

        return both


@pytest.fixture(scope="module")
def paper_cfg():
    return load_config(PAPER, {"scenario.slots": T})


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, paper_cfg):
    out = tmp_path_factory.mktemp("rec") / "paper.rrd"
    files = episode_files(out, 1, "paper", "random", 0, paper_cfg)
    cap = Captured()
    recorder = EpisodeRecorder(files)
    run_episodes(paper_cfg, RandomPolicy(), 1, seed=3, hook=cap.hook(recorder))
    assert recorder.written == [out]
    return out, cap


SCENE = {
    "/world/area": "LineStrips3D",
    "/world/bs": "Points3D",
    "/world/bs/masts": "LineStrips3D",
    "/world/cells": "LineStrips3D",
    "/world/users/center": "Points3D",
    "/world/users/edge": "Points3D",
    "/world/obstacles": "Cylinders3D",
    "/world/obstacles/forbidden": "LineStrips3D",
}
TEMPORAL = {
    "/world/uav/0": "Points3D",
    "/world/uav/0/trail": "LineStrips3D",
    "/world/uav/0/links": "LineStrips3D",
    "/phases/uav_0": "BarChart",
    "/metrics/rates": "Scalars",
    "/metrics/sum_rate": "Scalars",
    "/metrics/reward": "Scalars",
    "/metrics/lambda": "Scalars",
    "/metrics/qos_violation": "Scalars",
    "/metrics/safety_violation": "Scalars",
    "/metrics/sic_ok": "Scalars",
}


def archetypes(path: Path) -> dict[str, set[str]]:
    """entity path -> the archetypes of its components (from the chunk schemas)."""
    out: dict[str, set[str]] = {}
    for ch in chunks(path):
        for name in ch.to_record_batch().column_names:
            if ":" in name:
                out.setdefault(ch.entity_path, set()).add(name.split(":")[0])
    return out


def test_entity_paths_and_archetypes(recorded):
    path, _ = recorded
    found = archetypes(path)
    for entity, arch in {**SCENE, **TEMPORAL}.items():
        assert arch in found.get(entity, set()), (entity, found.get(entity))


def test_scene_is_static_and_episode_on_slot_timeline(recorded):
    path, _ = recorded
    rows: dict[str, int] = {}
    for ch in chunks(path):
        if ch.entity_path in SCENE:
            assert ch.is_static and ch.timeline_names == [], ch.entity_path
        if not ch.is_static:
            assert ch.timeline_names == ["slot"], (ch.entity_path, ch.timeline_names)
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    assert rows == {e: T for e in TEMPORAL}
    slots, _ = column(path, "/metrics/reward", "Scalars:scalars")
    assert slots.tolist() == list(range(T))


def test_blueprint_embedded(recorded):
    path, _ = recorded
    reader = RrdReader(path)
    (bp,) = reader.blueprints()
    kinds, timeline = set(), None
    for ch in reader.stream(store=bp):
        b = ch.to_record_batch()
        if "ViewBlueprint:class_identifier" in b.column_names:
            kinds.update(b.column("ViewBlueprint:class_identifier").to_pylist()[0])
        if "TimePanelBlueprint:timeline" in b.column_names:
            timeline = b.column("TimePanelBlueprint:timeline").to_pylist()[0]
    assert {"3D", "TimeSeries", "BarChart"} <= kinds
    assert timeline == ["slot"]


def test_phases_equal_applied(recorded):
    path, cap = recorded
    _, values = column(path, "/phases/uav_0", "BarChart:values")
    got = np.array([v[0]["buffer"] for v in values], dtype=np.float32)
    want = np.array([th[0] for th in cap.theta], dtype=np.float32)  # ARIS 0, [T, K]
    assert got.shape == (T, 120)
    np.testing.assert_array_equal(got, want)
    assert [v[0]["shape"] for v in values] == [[120]] * T


def test_positions_trail_and_links(recorded, paper_cfg):
    path, cap = recorded
    H_R = paper_cfg.scenario.uav_height_m
    _, pos = column(path, "/world/uav/0", "Points3D:positions")
    xyz = np.array([p[0] for p in pos])
    want = np.concatenate([np.array(cap.uav_xy)[:, 0], np.full((T, 1), H_R)], axis=1)
    np.testing.assert_allclose(xyz, want, atol=1e-4)
    assert len(np.unique(xyz[:, :2], axis=0)) > 1, "the random policy should move the UAV"
    _, colors = column(path, "/world/uav/0", "Points3D:colors")
    xi = np.array(cap.xi)[:, 0]
    red = np.array([c[0] for c in colors]) == _rgba(style.UAV_VIOLATION_COLOR)
    np.testing.assert_array_equal(red, xi)

    _, trail = column(path, "/world/uav/0/trail", "LineStrips3D:strips")
    for s, strips in enumerate(trail):
        (strip,) = strips
        assert len(strip) == s + 2
        np.testing.assert_allclose(strip[-1], want[s], atol=1e-4)
        np.testing.assert_allclose(strip[0][:2], paper_cfg_start(), atol=1e-4)

    _, links = column(path, "/world/uav/0/links", "LineStrips3D:strips")
    _, link_colors = column(path, "/world/uav/0/links", "LineStrips3D:colors")
    bs = np.concatenate([cap.bs_xy, np.full((2, 1), paper_cfg.scenario.bs_height_m)], axis=1)
    users = np.concatenate([cap.user_xy, np.zeros((3, 1))], axis=1)
    # paper: BS0 -> c0, BS0 -> f0, BS1 -> c1, BS1 -> f0, each through ARIS 0
    pairs = [(0, 0), (0, 2), (1, 1), (1, 2)]
    for s in range(T):
        assert len(links[s]) == len(pairs)
        for (i, u), strip, rgba in zip(pairs, links[s], link_colors[s]):
            np.testing.assert_allclose(strip, [bs[i], want[s], users[u]], atol=1e-4)
            assert rgba == _rgba(style.rate_colors(cap.rates[s][u]))


def paper_cfg_start() -> np.ndarray:
    return np.array([0.0, 35.0])  # the paper layout's UAV start


def _rgba(rgb) -> int:
    """rerun's packed 0xRRGGBBAA of an opaque colour."""
    r, g, b = (int(c) for c in rgb)
    return (r << 24) | (g << 16) | (b << 8) | 0xFF


def test_scalars_and_static_geometry_equal_simulator(recorded, paper_cfg):
    path, cap = recorded
    _, rates = column(path, "/metrics/rates", "Scalars:scalars")
    np.testing.assert_allclose(np.array(rates), np.array(cap.rates), rtol=1e-6)
    _, reward = column(path, "/metrics/reward", "Scalars:scalars")
    np.testing.assert_allclose(np.array(reward)[:, 0], cap.reward, rtol=1e-6)
    _, lam = column(path, "/metrics/lambda", "Scalars:scalars")
    np.testing.assert_allclose(np.array(lam), np.array(cap.lam), rtol=1e-6)  # both BSs clustered
    assert static_value(path, "/metrics/rates", "SeriesLines:names") == ["c0", "c1", "f0"]

    sc = paper_cfg.scenario
    bs = np.array(static_value(path, "/world/bs", "Points3D:positions"))
    np.testing.assert_allclose(bs[:, :2], cap.bs_xy, atol=1e-4)
    np.testing.assert_allclose(bs[:, 2], sc.bs_height_m)
    assert static_value(path, "/world/bs", "Points3D:labels") == ["BS0", "BS1"]
    center = np.array(static_value(path, "/world/users/center", "Points3D:positions"))
    np.testing.assert_allclose(center[:, :2], cap.user_xy[:2], atol=1e-4)
    assert static_value(path, "/world/users/edge", "Points3D:labels") == ["f0"]
    cells = static_value(path, "/world/cells", "LineStrips3D:strips")
    for i, ring in enumerate(cells):
        d = np.linalg.norm(np.array(ring)[:, :2] - cap.bs_xy[i], axis=1)
        np.testing.assert_allclose(d, sc.cell_radius_m, rtol=1e-5)
    forbidden = static_value(path, "/world/obstacles/forbidden", "LineStrips3D:strips")
    for o, ring in enumerate(forbidden):
        ring = np.array(ring)
        d = np.linalg.norm(ring[:, :2] - cap.obstacles_xy[o], axis=1)
        np.testing.assert_allclose(d, sc.forbidden_radius_m, rtol=1e-5)
        np.testing.assert_allclose(ring[:, 2], sc.uav_height_m)


def test_rrd_verify_passes(recorded, tmp_path):
    path, _ = recorded
    res = rerun_cli("rrd", "verify", str(path), tmp=tmp_path)
    assert res.returncode == 0, res.stderr
    truncated = tmp_path / "truncated.rrd"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    assert rerun_cli("rrd", "verify", str(truncated), tmp=tmp_path).returncode != 0


# ---------------------------------------------------------------------------------------------
# any I and M, several episodes side by side
# ---------------------------------------------------------------------------------------------


def test_scale_out_layout_several_episodes(tmp_path):
    cfg = load_config(
        PAPER,
        {
            "scenario.layout": "line",
            "scenario.num_cells": 4,
            "scenario.num_uavs": 2,
            "scenario.ris_elements": 8,
            "scenario.slots": 5,
        },
    )
    files = episode_files(tmp_path / "line.rrd", 3, "line", "random", 0, cfg)
    theta = []

    def hook(sim, out, first):
        theta.append(out.theta.numpy().copy())  # [N, M, K]
        recorder(sim, out, first)

    recorder = EpisodeRecorder(files)
    run_episodes(cfg, RandomPolicy(), 3, seed=1, hook=hook)
    assert [f.name for f in recorder.written] == ["line_ep000.rrd", "line_ep001.rrd", "line_ep002.rrd"]
    theta = np.array(theta)  # [T, N, M, K]
    for e, path in enumerate(recorder.written):
        found = archetypes(path)
        for m in range(2):
            assert "Points3D" in found[f"/world/uav/{m}"]
            assert "BarChart" in found[f"/phases/uav_{m}"]
            _, values = column(path, f"/phases/uav_{m}", "BarChart:values")
            got = np.array([v[0]["buffer"] for v in values], dtype=np.float32)
            np.testing.assert_array_equal(got, theta[:, e, m].astype(np.float32))
        # 4 cells: each BS serves its centre user and its cluster's edge user -> 8 links per ARIS
        _, links = column(path, "/world/uav/1/links", "LineStrips3D:strips")
        assert [len(row) for row in links] == [8] * 5
        assert static_value(path, "/world/bs", "Points3D:labels") == ["BS0", "BS1", "BS2", "BS3"]
        assert static_value(path, "/metrics/rates", "SeriesLines:names") == [
            "c0",
            "c1",
            "c2",
            "c3",
            "f0",
            "f1",
        ]
        props = [ch for ch in chunks(path) if ch.entity_path == "/__properties"]
        name = props[0].to_record_batch().column("RecordingInfo:name").to_pylist()[0]
        assert name == [f"line/random/episode_{e:03d}"]


# ---------------------------------------------------------------------------------------------
# files: naming, atomic writes
# ---------------------------------------------------------------------------------------------


def test_episode_paths():
    assert episode_paths("a/b.rrd", 1) == [Path("a/b.rrd")]
    assert episode_paths("b.rrd", 2) == [Path("b_ep000.rrd"), Path("b_ep001.rrd")]
    assert episode_paths("b.rrd", 1001)[-1] == Path("b_ep1000.rrd")
    with pytest.raises(UserError, match=r"\.rrd"):
        episode_paths("b.txt", 1)
    with pytest.raises(UserError, match="--episodes"):
        episode_paths("b.rrd", 0)


class FailingPolicy(Policy):
    """Random actions, then an error in slot 3."""

    name = "failing"

    def reset(self, sim, seed):
        self.inner, self.slot = RandomPolicy(), 0
        self.inner.reset(sim, seed)

    def act(self, sim):
        self.slot += 1
        if self.slot == 3:
            raise RuntimeError("policy failed")
        return self.inner.act(sim)


def test_nothing_half_written(tmp_path, paper_cfg):
    files = episode_files(tmp_path / "x.rrd", 1, "paper", "failing", 0, paper_cfg)
    with pytest.raises(RuntimeError, match="policy failed"):
        run_episodes(paper_cfg, FailingPolicy(), 1, hook=EpisodeRecorder(files))
    assert list(tmp_path.iterdir()) == []


def test_no_temporary_files_left(recorded):
    path, _ = recorded
    assert [p.name for p in path.parent.iterdir()] == [path.name]


# ---------------------------------------------------------------------------------------------
# pure helpers
# ---------------------------------------------------------------------------------------------


def test_arrow_builders_equal_rerun_converters():
    rng = np.random.default_rng(0)
    values = rng.uniform(-np.pi, np.pi, (6, 5)).astype(np.float32)
    ours = bar_chart_values(values).as_arrow_array()
    theirs = [c for c in rr.BarChart.columns(values=values[0])][0].as_arrow_array().values
    for s in range(6):
        one = [c for c in rr.BarChart.columns(values=values[s])][0].as_arrow_array().values
        assert ours[s].values.equals(one)
    assert ours.type.value_type == theirs.type

    xyz, start = rng.normal(size=(4, 3)), rng.normal(size=3)
    points, lengths = trails(xyz, start)
    ours = line_strips(points, lengths, np.ones(4, dtype=np.int64)).as_arrow_array()
    want = [np.concatenate([start[None], xyz[: s + 1]]) for s in range(4)]
    theirs = [c for c in rr.LineStrips3D.columns(strips=want)][0].as_arrow_array()
    assert ours.equals(theirs)


def test_rate_colors():
    full = style.RATE_COLOR_FULL_SCALE_BPS_HZ
    got = style.rate_colors(np.array([0.0, full / 2, full, 10 * full, -1.0]))
    stops = style.RATE_COLOR_STOPS.astype(np.uint8)
    np.testing.assert_array_equal(got, [stops[0], stops[1], stops[2], stops[2], stops[0]])
    mid = style.rate_colors(np.array([full / 4]))[0].astype(float)
    np.testing.assert_allclose(mid, (style.RATE_COLOR_STOPS[0] + style.RATE_COLOR_STOPS[1]) / 2, atol=0.5)


def test_collector_keeps_copies(paper_cfg):
    """The trace must not alias simulator state that a later slot or reset overwrites."""
    from marl_aris.record.episode import TraceCollector
    from marl_aris.sim.simulator import BatchedSimulator

    sim = BatchedSimulator(paper_cfg, num_envs=2, seed=0)
    policy = RandomPolicy()
    policy.reset(sim, 0)
    col, xy = TraceCollector(sim), []
    for _ in range(T):
        out = sim.step(policy.act(sim))
        xy.append(out.uav_xy.clone())
        col.add(out)
    sim.reset()
    sim.close()
    traces = col.traces()
    np.testing.assert_array_equal(traces[1].uav_xy, torch.stack(xy)[:, 1].numpy())
    with pytest.raises(RuntimeError, match="more than"):
        col.add(out)


def test_resampled_layouts_each_file_its_own_geometry(tmp_path, paper_cfg):
    cfg = load_config(paper_cfg, {"scenario.resample_layout": True, "scenario.slots": 3})
    files = episode_files(tmp_path / "r.rrd", 2, "paper", "random", 0, cfg)
    users = []

    def hook(sim, out, first):
        if not users:
            users.append(sim.user_xy.numpy().copy())  # [N, U, 2], the episodes' layouts
        recorder(sim, out, first)

    recorder = EpisodeRecorder(files)
    run_episodes(cfg, RandomPolicy(), 2, seed=5, hook=hook)
    (users,) = users
    assert not np.allclose(users[0], users[1])
    for e, path in enumerate(recorder.written):
        center = np.array(static_value(path, "/world/users/center", "Points3D:positions"))
        np.testing.assert_allclose(center[:, :2], users[e, :2], atol=1e-4)


def test_recording_ids_differ_between_scenarios_and_episode_counts(paper_cfg, tmp_path):
    """The viewer merges recordings of one id: the same episode recorded twice merges, a
    different scenario (a --set override) or episode count (episode 0 depends on it) does not."""

    def ids(episodes, cfg, seed=0):
        return [
            f.recording_id for f in episode_files(tmp_path / "x.rrd", episodes, "paper", "random", seed, cfg)
        ]

    other = load_config(paper_cfg, {"scenario.layout": "hex", "scenario.num_cells": 8})
    assert ids(1, paper_cfg) == ids(1, load_config(paper_cfg))  # same episode: same id
    assert ids(1, paper_cfg)[0] not in ids(2, paper_cfg)
    assert ids(1, paper_cfg) != ids(1, other) and ids(1, paper_cfg) != ids(1, paper_cfg, seed=1)
    assert len(set(ids(3, paper_cfg))) == 3


@pytest.mark.parametrize(
    "over, absent",
    [
        ({"system.ris": False}, ["/world/uav/0/links", "/phases/uav_0"]),
        ({"system.access": "oma"}, ["/metrics/lambda"]),
    ],
)
def test_no_ris_draws_no_reflected_links_and_oma_logs_no_lambda(tmp_path, paper_cfg, over, absent):
    """What a variant does not use is not shown as if it were in effect."""
    cfg = load_config(paper_cfg, {**over, "scenario.slots": 3})
    files = episode_files(tmp_path / "v.rrd", 1, "paper", "random", 0, cfg)
    record = EpisodeRecorder(files)
    run_episodes(cfg, RandomPolicy(), 1, 0, hook=record)
    temporal = {str(ch.entity_path) for ch in chunks(files[0].path) if not ch.is_static}
    assert "/metrics/reward" in temporal or "metrics/reward" in {p.lstrip("/") for p in temporal}
    for path in absent:
        assert path.lstrip("/") not in {p.lstrip("/") for p in temporal}, path


def test_moving_users_are_recorded_with_trails(tmp_path):
    """With ``scenario.user_mobility`` the users are points on the slot timeline with trails from
    their start, and the links end at the users' positions of the slot."""
    cfg = load_config(
        PAPER, {"scenario.slots": T, "scenario.user_mobility": "random_walk", "scenario.user_speed_mps": 3.0}
    )
    out = tmp_path / "walk.rrd"
    recorder = EpisodeRecorder(episode_files(out, 1, "walk", "closed_form", 0, cfg))
    users = []

    def hook(sim, step, first):
        users.append(step.user_xy[0].numpy().copy())
        recorder(sim, step, first)

    run_episodes(cfg, ClosedFormPolicy(), 1, seed=2, hook=hook)
    users = np.concatenate([np.array(users), np.zeros((T, 3, 1))], axis=-1)  # [T, U, 3]
    assert not np.allclose(users[0], users[-1]), "the users should move"
    _, center = column(out, "/world/users/center", "Points3D:positions")
    _, edge = column(out, "/world/users/edge", "Points3D:positions")
    np.testing.assert_allclose(np.array(center), users[:, :2], atol=1e-4)
    np.testing.assert_allclose(np.array(edge), users[:, 2:], atol=1e-4)
    for u, name in enumerate(["c0", "c1", "f0"]):
        _, trail = column(out, f"/world/users/{name}/trail", "LineStrips3D:strips")
        assert len(trail) == T
        for s, (strip,) in enumerate(trail):
            assert len(strip) == s + 2
            np.testing.assert_allclose(strip[-1], users[s, u], atol=1e-4)
    _, links = column(out, "/world/uav/0/links", "LineStrips3D:strips")
    np.testing.assert_allclose(np.array(links[-1])[:, 2], users[-1, [0, 2, 1, 2]], atol=1e-4)
    kinds = archetypes(out)
    assert "/world/users/center" in kinds and not any(
        ch.is_static for ch in chunks(out) if ch.entity_path == "/world/users/center"
    )


def test_live_view_trails_moving_users(tmp_path):
    """``render_mode="human"`` streamed to a file: each moving user's trail at slot s holds its
    start and its positions of slots 0..s, as in a recorded file."""
    import marl_aris

    out = tmp_path / "live.rrd"
    env = marl_aris.parallel_env(
        PAPER,
        {"scenario.slots": T, "scenario.user_mobility": "random_walk", "scenario.user_speed_mps": 3.0},
        render_mode="human",
        viewer=str(out),
    )
    env.reset(seed=2)
    users = []
    while env.agents:
        env.step({a: env.action_space(a).sample() for a in env.agents})
        users.append(env._env.sim.user_xy[0].numpy().copy())
    env.close()
    users = np.concatenate([np.array(users), np.zeros((T, 3, 1))], axis=-1)  # [T, U, 3]
    assert not np.allclose(users[0], users[-1]), "the users should move"
    for u, name in enumerate(["c0", "c1", "f0"]):
        _, trail = column(out, f"/world/users/{name}/trail", "LineStrips3D:strips")
        assert len(trail) == T
        for s, (strip,) in enumerate(trail):
            assert len(strip) == s + 2
            np.testing.assert_allclose(np.array(strip[1:]), users[: s + 1, u], atol=1e-4)


# ---------------------------------------------------------------------------------------------
# cities: buildings as boxes, blocked hops per slot (channel.blockage)
# ---------------------------------------------------------------------------------------------

CITY = {
    "scenario.layout": "explicit",
    "scenario.num_cells": 2,
    "scenario.num_uavs": 1,
    "scenario.bs_positions": [[-35.0, -35.0], [35.0, 35.0]],
    "scenario.center_users": [[-40.0, -20.0], [30.0, 50.0]],
    "scenario.edge_users": [[40.0, -40.0]],
    "scenario.obstacles": [],
    "scenario.uav_start": [[0.0, 35.0]],
    "scenario.city": "urban",
    "channel.blockage": True,
    "scenario.buildings": [[20.0, -2.5, 6.0, 6.0, 40.0], [-50.0, 60.0, 8.0, 8.0, 70.0]],
    "scenario.ris_elements": 8,
    "scenario.slots": T,
}
"""a 40 m building between the UAV start and edge user f0, and a 70 m one (no-fly)"""


def _blocked_hops(step) -> list[np.ndarray]:
    """``[n, 2, 3]`` the blocked hops of ARIS 0 in env 0: (BS or user, ARIS), BSs first."""
    uav = np.append(step["uav"], 50.0)
    ends = [np.append(b, 25.0) for b in step["bs"]] + [np.append(u, 0.0) for u in step["users"]]
    mask = np.concatenate([step["br"][:, 0], step["ru"][0]])
    return np.array([[e, uav] for e, m in zip(ends, mask) if m]).reshape(-1, 2, 3)


def test_buildings_and_blocked_hops_are_recorded(tmp_path):
    cfg = load_config(None, CITY)
    out = tmp_path / "city.rrd"
    recorder = EpisodeRecorder(episode_files(out, 1, "city", "random", 0, cfg))
    steps = []

    def hook(sim, step, first):
        steps.append(
            {
                "uav": step.uav_xy[0, 0].numpy().copy(),
                "bs": sim.bs_xy[0].numpy().copy(),
                "users": step.user_xy[0].numpy().copy(),
                "br": step.blocked_br[0].numpy().copy(),
                "ru": step.blocked_ru[0].numpy().copy(),
            }
        )
        recorder(sim, step, first)

    run_episodes(cfg, RandomPolicy(), 1, seed=3, hook=hook)
    assert any(s["ru"].any() for s in steps), "the building should block f0's hop"
    centers = np.array(static_value(out, "/world/buildings", "Boxes3D:centers"))
    half = np.array(static_value(out, "/world/buildings", "Boxes3D:half_sizes"))
    got = sorted(np.concatenate([centers[:, :2], 2 * half], 1).round(4).tolist())
    assert got == sorted([[20.0, -2.5, 6.0, 6.0, 40.0], [-50.0, 60.0, 8.0, 8.0, 70.0]])
    colors = static_value(out, "/world/buildings", "Boxes3D:colors")
    assert sorted(colors) == sorted([_rgba(style.BUILDING_COLOR), _rgba(style.NO_FLY_BUILDING_COLOR)])
    slots, strips = column(out, "/world/uav/0/blocked", "LineStrips3D:strips")
    assert list(slots) == list(range(T))
    for s, row in zip(slots, strips):
        np.testing.assert_allclose(np.array(row).reshape(-1, 2, 3), _blocked_hops(steps[s]), atol=1e-4)


def test_no_blockage_records_no_blocked_hops(tmp_path):
    cfg = load_config(None, {**CITY, "channel.blockage": False})
    out = tmp_path / "plain.rrd"
    recorder = EpisodeRecorder(episode_files(out, 1, "plain", "random", 0, cfg))
    run_episodes(cfg, RandomPolicy(), 1, seed=3, hook=recorder)
    found = archetypes(out)
    assert "/world/uav/0/blocked" not in found and "Boxes3D" in found["/world/buildings"]
