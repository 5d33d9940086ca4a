"""The exhaustive-search plan cache is checked before it is trusted: planted files (altered
moves, moves out of range or of the wrong dtype, a NaN map, a truncated file, a stale digest)
are recomputed, never used, and a cache that cannot be written means no cache."""

from __future__ import annotations

import logging

import pytest
import torch

from baselines import exhaustive
from baselines.exhaustive import CACHE_FORMAT, cache_path, plan, plan_digest
from marl_aris.cli import main
from marl_aris.config import load_config
from marl_aris.scenario.build import build_layout

SMALL = {"baseline.grid_m": 15.0, "baseline.mc_samples": 4, "scenario.slots": 30, "scenario.ris_elements": 4}
"""a plan of a few seconds"""


@pytest.fixture
def cfg():
    return load_config("configs/paper.yaml", SMALL)


@pytest.fixture(scope="module")
def computed(tmp_path_factory):
    """The plan of the small config and its cache file's bytes, computed once."""
    root = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MARL_ARIS_CACHE", str(root))
        cfg = load_config("configs/paper.yaml", SMALL)
        result = plan(cfg)
        return result, _file(cfg).read_bytes()


@pytest.fixture
def cache(tmp_path, monkeypatch, computed, cfg):
    """A cache folder holding the small config's plan file."""
    monkeypatch.setenv("MARL_ARIS_CACHE", str(tmp_path / "cache"))
    path = _file(cfg)
    path.parent.mkdir(parents=True)
    path.write_bytes(computed[1])
    return tmp_path / "cache"


def _file(cfg) -> object:
    planned = load_config(cfg, {"agents.phase_mode": "learned", "agents.trajectory": "learned"})
    return cache_path(plan_digest(planned, build_layout(planned.scenario), 0))


def _equal(a, b) -> bool:
    return (
        all(torch.equal(getattr(a, k), getattr(b, k)) for k in ("xs", "ys", "reward_map", "moves", "path"))
        and a.expected_return == b.expected_return
    )


def _tamper_all_left(data):  # moves and path altered consistently: only the DP check sees it
    p = data["plan"]
    start_ij = (int(torch.argmin((p["ys"] - 35.0).abs())), int(torch.argmin(p["xs"].abs())))
    p["moves"] = torch.zeros_like(p["moves"])  # 0 = left
    p["path"] = exhaustive._path(p["xs"], p["ys"], start_ij, p["moves"], 1.0)
    p["expected_return"] = float(p["reward_map"][start_ij[0], start_ij[1] - 30 : start_ij[1]].sum())


def _moves_out_of_range(data):
    data["plan"]["moves"][3] = 7


def _moves_as_floats(data):
    data["plan"]["moves"] = data["plan"]["moves"].double()


def _nan_map(data):
    r = data["plan"]["reward_map"]
    r[tuple(torch.isfinite(r).nonzero()[0])] = float("nan")


def _map_changed_without_checksum(data):
    r = data["plan"]["reward_map"]
    r[torch.isfinite(r)] += 1.0


def _forged_consistently(data):
    """A forged map with moves, path, return and the old unkeyed checksum (of the map alone) all
    recomputed to fit it: only the keyed checksum sees it."""
    import hashlib

    p = data["plan"]
    r = p["reward_map"]
    r[torch.isfinite(r)] *= -1.0
    start_ij = (int(torch.argmin((p["ys"] - 35.0).abs())), int(torch.argmin(p["xs"].abs())))
    p["moves"], p["expected_return"] = exhaustive.best_path(r, start_ij, len(p["moves"]))
    p["path"] = exhaustive._path(p["xs"], p["ys"], start_ij, p["moves"], 1.0)
    data["checksum"] = hashlib.sha256(r.contiguous().numpy().tobytes()).hexdigest()


def _moved_under_another_digest(data):
    """A good plan filed under another config's digest, its checksum recomputed the old way."""
    import hashlib

    data["digest"] = "0" * 64
    data["checksum"] = hashlib.sha256(data["plan"]["reward_map"].contiguous().numpy().tobytes()).hexdigest()


def _stale_digest(data):
    data["digest"] = "0" * 64


def _wrong_format(data):
    data["format"] = "marl_aris.exhaustive_plan.v2"


def _missing_entry(data):
    del data["plan"]["path"]


@pytest.mark.parametrize(
    "tamper",
    [
        _tamper_all_left,
        _moves_out_of_range,
        _moves_as_floats,
        _nan_map,
        _map_changed_without_checksum,
        _stale_digest,
        _wrong_format,
        _missing_entry,
        _forged_consistently,
        _moved_under_another_digest,
    ],
)
def test_a_planted_cache_file_is_recomputed_never_used(cfg, cache, computed, caplog, tamper):
    reference = computed[0]
    path = _file(cfg)
    data = torch.load(path, weights_only=True)
    assert data["format"] == CACHE_FORMAT
    with pytest.MonkeyPatch.context() as mp, caplog.at_level(logging.WARNING):
        mp.setattr(exhaustive, "reward_map", lambda *a: pytest.fail("recomputed a good file"))
        assert _equal(plan(cfg), reference)  # the planted copy of a good file is used as is
    assert not caplog.records
    tamper(data)
    torch.save(data, path)
    with caplog.at_level(logging.WARNING, logger="marl_aris.exhaustive"):
        again = plan(cfg)
    assert _equal(again, reference)
    assert "ignoring the cached plan" in caplog.text and str(path) in caplog.text
    assert len(caplog.records) == 1 and "\n" not in caplog.records[0].getMessage()
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="marl_aris.exhaustive"):
        assert _equal(plan(cfg), reference)  # the rewritten file is valid again
    assert not caplog.records


def test_a_truncated_cache_file_is_recomputed(cfg, cache, computed, caplog):
    reference = computed[0]
    path = _file(cfg)
    path.write_bytes(path.read_bytes()[:200])
    with caplog.at_level(logging.WARNING, logger="marl_aris.exhaustive"):
        assert _equal(plan(cfg), reference)
    assert "unreadable" in caplog.text


def test_the_cache_key_follows_the_layout_the_config_and_the_code(cfg, monkeypatch):
    planned = load_config(cfg, {"agents.phase_mode": "learned", "agents.trajectory": "learned"})
    layout = build_layout(planned.scenario)
    digest = plan_digest(planned, layout, 0)
    assert plan_digest(planned, layout, 1) != digest
    assert plan_digest(load_config(planned, {"channel.tx_power_dbm": 10}), layout, 0) != digest
    moved = build_layout(load_config(planned, {"scenario.layout_seed": 5}).scenario)
    assert plan_digest(planned, moved, 0) != digest
    monkeypatch.setattr(exhaustive, "_CODE_VERSION", "another release")
    assert plan_digest(planned, layout, 0) != digest


def test_a_cache_that_cannot_be_written_means_no_cache(cfg, tmp_path, monkeypatch, caplog):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("MARL_ARIS_CACHE", str(blocker / "cache"))  # nothing can be made there
    with caplog.at_level(logging.WARNING, logger="marl_aris.exhaustive"):
        result = plan(cfg)
    assert result.moves.shape == (30,) and "running without it" in caplog.text
    assert str(blocker) in caplog.text


def test_a_damaged_file_in_a_read_only_cache_is_not_used(cfg, cache, computed, monkeypatch, caplog):
    reference = computed[0]
    path = _file(cfg)
    data = torch.load(path, weights_only=True)
    _moves_out_of_range(data)
    torch.save(data, path)

    def read_only(target, data):
        raise PermissionError(13, "Permission denied", str(target))

    monkeypatch.setattr(exhaustive, "atomic_write_bytes", read_only)
    with caplog.at_level(logging.WARNING, logger="marl_aris.exhaustive"):
        assert _equal(plan(cfg), reference)
    assert "ignoring the cached plan" in caplog.text and "running without it" in caplog.text


def test_evaluate_exhaustive_with_an_unwritable_cache_runs_uncached(tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("MARL_ARIS_CACHE", str(blocker / "cache"))
    overrides = [x for k, v in SMALL.items() for x in ("--set", f"{k}={v}")]
    assert (
        main(
            [
                "evaluate",
                "configs/paper.yaml",
                "--policy",
                "exhaustive",
                "--episodes",
                "2",
                *overrides,
                "--json",
            ]
        )
        == 0
    )
    assert '"policy": "exhaustive"' in capsys.readouterr().out
