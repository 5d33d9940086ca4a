"""The LOS lambda constants are searched once per layout, config and path and cached: a later
search (a run's priors, its evaluations, ``los``) reads them back; a bad file is searched again."""

from __future__ import annotations

import logging

import pytest
import torch

import marl_aris.task.los as los
from marl_aris.cache import DamagedEntry, check_lambdas, lambda_path
from marl_aris.config import load_config


@pytest.fixture
def cfg():
    return load_config("configs/paper.yaml", {"scenario.slots": 6, "baseline.los_search_episodes": 2})


def _files(root):
    return list((root / "los_lambdas").glob("*.pt"))


def test_search_runs_once_then_reads_the_cache(cfg, tmp_path, monkeypatch):
    monkeypatch.setenv("MARL_ARIS_CACHE", str(tmp_path))
    first = los.search_lambdas(cfg)
    assert len(_files(tmp_path)) == 1
    with monkeypatch.context() as mp:
        mp.setattr(los, "_search", lambda *a: pytest.fail("searched again"))
        assert torch.equal(los.search_lambdas(cfg), first)
    # another config is another entry
    los.search_lambdas(load_config(cfg, {"baseline.los_search_seed": 5}))
    assert len(_files(tmp_path)) == 2


def test_cached_lambdas_equal_the_uncached_search(cfg, tmp_path, monkeypatch):
    monkeypatch.setenv("MARL_ARIS_CACHE", str(tmp_path))
    from marl_aris.scenario.build import build_layout

    lam = los.search_lambdas(cfg)
    direct = los._search(
        load_config(cfg, {"channel.csi_nmse_db": None}), build_layout(cfg.scenario), None, "cpu"
    )
    assert torch.equal(lam, direct)


@pytest.mark.parametrize("damage", ["bytes", "off_grid", "shape"])
def test_a_damaged_entry_is_searched_again(cfg, tmp_path, monkeypatch, caplog, damage):
    monkeypatch.setenv("MARL_ARIS_CACHE", str(tmp_path))
    first = los.search_lambdas(cfg)
    (path,) = _files(tmp_path)
    if damage == "bytes":
        path.write_bytes(b"not a torch file")
    else:
        data = torch.load(path, weights_only=True)
        data["lam"] = data["lam"] + 0.001 if damage == "off_grid" else data["lam"][:1]
        torch.save(data, path)
    with caplog.at_level(logging.WARNING, logger="marl_aris.cache"):
        assert torch.equal(los.search_lambdas(cfg), first)
    assert "searching again" in caplog.text
    assert torch.equal(torch.load(path, weights_only=True)["lam"], first)  # replaced


def test_an_unwritable_cache_is_no_cache(cfg, tmp_path, monkeypatch, caplog):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("MARL_ARIS_CACHE", str(blocker / "cache"))
    with caplog.at_level(logging.WARNING, logger="marl_aris.cache"):
        lam = los.search_lambdas(cfg)
    assert lam.shape == (2,) and "running without it" in caplog.text


def test_check_lambdas_accepts_the_grid_only():
    clustered = torch.tensor([True, True, False])
    ok = torch.tensor([0.5 + 30 * 0.005, 0.5 + 99 * 0.005, 0.0], dtype=torch.float32)
    assert torch.equal(check_lambdas(ok, clustered, 0.005, torch.float32), ok)
    for bad in ([0.75, 1.0, 0.0], [0.75, 0.8, 0.6], [0.7501, 0.8, 0.0]):
        with pytest.raises(DamagedEntry):
            check_lambdas(torch.tensor(bad), clustered, 0.005, torch.float32)
    assert lambda_path("ab" * 32).name == "ab" * 10 + ".pt"


@pytest.mark.parametrize(
    ("config", "over", "episodes"),
    [
        ("configs/paper.yaml", {}, 16),  # I = 2, T = 250: far under the budget
        ("configs/hex8_uav3.yaml", {}, 16),
        ("configs/hex16_uav4.yaml", {}, 16),  # 16 x 250 x 16 = 64,000: the budget exactly
        ("configs/hex8_uav3.yaml", {"scenario.num_cells": 32, "scenario.num_uavs": 8}, 8),
        ("configs/hex8_uav3.yaml", {"scenario.num_cells": 64, "scenario.num_uavs": 16}, 4),
        ("configs/hex8_uav3.yaml", {"scenario.num_cells": 128, "scenario.num_uavs": 32}, 2),
        ("configs/hex8_uav3.yaml", {"scenario.num_cells": 512, "scenario.num_uavs": 128}, 1),  # at least one
        ("configs/hex8_uav3.yaml", {"scenario.num_cells": 64, "scenario.slots": 50}, 16),  # shorter episodes
        ("configs/hex8_uav3.yaml", {"scenario.num_cells": 64, "baseline.los_search_cells_slots": None}, 16),
        ("configs/hex8_uav3.yaml", {"baseline.los_search_episodes": 3}, 3),  # a cap, never more
    ],
)
def test_the_search_budget_caps_its_episodes_by_cells_times_slots(config, over, episodes):
    cfg = load_config(config, over)
    assert los.search_episodes(cfg, cfg.scenario.num_cells) == episodes


def test_a_binding_budget_searches_what_that_many_episodes_search(cfg, tmp_path, monkeypatch):
    """The budget sets the episodes and nothing else: 2 x 6 slots x 2 cells of budget in a
    config asking for 5 episodes searches exactly what 2 episodes without a budget do; it is
    part of the cache key."""
    monkeypatch.setenv("MARL_ARIS_CACHE", str(tmp_path))
    capped = load_config(
        cfg, {"baseline.los_search_episodes": 5, "baseline.los_search_cells_slots": 2 * 6 * 2 + 1}
    )
    free = load_config(cfg, {"baseline.los_search_episodes": 2, "baseline.los_search_cells_slots": None})
    assert los.search_episodes(capped, 2) == 2
    assert torch.equal(los.search_lambdas(capped), los.search_lambdas(free))
    assert len(_files(tmp_path)) == 2  # two configs, two entries


@pytest.mark.parametrize("value", [0, -5])
def test_a_budget_below_one_cell_slot_is_refused(value):
    from marl_aris.errors import ConfigError

    with pytest.raises(ConfigError, match="los_search_cells_slots"):
        load_config("configs/paper.yaml", {"baseline.los_search_cells_slots": value})
