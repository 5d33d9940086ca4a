"""The simulator against an independent implementation of the paper's equations.

``reference_model.py`` (numpy, written from the paper, importing nothing of
``marl_aris``) draws i.i.d. slots of the ``hover_random_ps`` baseline: UAVs at their starts,
phases uniform in [-pi, pi) every slot, a fixed lambda. The mean per-user rates of
``marl-aris evaluate --policy hover_random_ps`` (through the CLI once, through the same
``run_episodes`` call the CLI makes otherwise) must agree with the reference within 3 % on
explicit layouts at several P_t, K and access settings. Sample sizes keep the combined standard
error of each comparison below 0.75 %, so 3 % is at least four standard errors.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from reference_model import (
    LAYOUT_A,
    LAYOUT_B,
    LAYOUT_C,
    layout_overrides,
    sample_rates,
    scenario_of,
)

from baselines import HoverRandomPhasePolicy
from marl_aris.config import load_config
from marl_aris.evaluation import run_episodes

ROOT = Path(__file__).resolve().parents[2]
TOLERANCE = 0.03
MAX_SE = 0.0075
EPISODES, SLOTS = 256, 160  # 40960 i.i.d. slots per setting (hover: fading is i.i.d. per slot)

# (name, layout, overrides, reference kwargs, reference slots)
SETTINGS = [
    (
        "A-10dBm-K32-oma",
        LAYOUT_A,
        {"channel.tx_power_dbm": 10.0, "scenario.ris_elements": 32, "system.access": "oma"},
        dict(tx_power_dbm=10.0, K=32, access="oma"),
        80000,
    ),
    (
        "A-30dBm-K16-noma-lam0.6",
        LAYOUT_A,
        {"channel.tx_power_dbm": 30.0, "scenario.ris_elements": 16, "baseline.lam": 0.6},
        dict(tx_power_dbm=30.0, K=16, lam=0.6),
        80000,
    ),
    (
        "B-0dBm-K64-noma",
        LAYOUT_B,
        {"channel.tx_power_dbm": 0.0, "scenario.ris_elements": 64},
        dict(tx_power_dbm=0.0, K=64),
        60000,
    ),
    (
        "B-20dBm-K8-oma",
        LAYOUT_B,
        {"channel.tx_power_dbm": 20.0, "scenario.ris_elements": 8, "system.access": "oma"},
        dict(tx_power_dbm=20.0, K=8, access="oma"),
        80000,
    ),
    (
        "B-20dBm-noRIS-open-edge",
        LAYOUT_B,
        {"system.ris": False, "channel.edge_direct_blocked": False, "scenario.ris_elements": 8},
        dict(ris=False, edge_blocked=False, K=8),
        80000,
    ),
    (
        "C-20dBm-K16-noma-M2-I3",
        LAYOUT_C,
        {"channel.tx_power_dbm": 20.0, "scenario.ris_elements": 16},
        dict(tx_power_dbm=20.0, K=16),
        60000,
    ),
    (
        "C-30dBm-K16-oma-open-edge",
        LAYOUT_C,
        {
            "channel.tx_power_dbm": 30.0,
            "scenario.ris_elements": 16,
            "system.access": "oma",
            "channel.edge_direct_blocked": False,
        },
        dict(tx_power_dbm=30.0, K=16, access="oma", edge_blocked=False),
        60000,
    ),
]


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def compare(sim_episode_rates: np.ndarray, ref_slot_rates: np.ndarray, names: list[str], what: str):
    """Mean per-user rates within TOLERANCE; the comparison's standard error below MAX_SE."""
    sim_mean = sim_episode_rates.mean(0)
    ref_mean = ref_slot_rates.mean(0)
    se_sim = sim_episode_rates.std(0, ddof=1) / math.sqrt(len(sim_episode_rates))
    se_ref = ref_slot_rates.std(0, ddof=1) / math.sqrt(len(ref_slot_rates))
    rel_se = np.sqrt(se_sim**2 + se_ref**2) / ref_mean
    rel_err = sim_mean / ref_mean - 1
    report = ", ".join(
        f"{u}: sim {s:.4f} ref {r:.4f} ({e:+.2%} +- {se:.2%})"
        for u, s, r, e, se in zip(names, sim_mean, ref_mean, rel_err, rel_se)
    )
    assert np.all(rel_se < MAX_SE), f"{what}: sample too small: {report}"
    assert np.all(np.abs(rel_err) < TOLERANCE), f"{what}: {report}"


def config_overrides(layout: dict, extra: dict) -> dict:
    return {**layout_overrides(layout), "scenario.slots": SLOTS, **extra}


@pytest.mark.parametrize("name, layout, extra, ref_kwargs, ref_slots", SETTINGS, ids=[s[0] for s in SETTINGS])
def test_hover_random_ps_mean_rates_match_reference(name, layout, extra, ref_kwargs, ref_slots):
    cfg = load_config(ROOT / "configs" / "paper.yaml", config_overrides(layout, extra))
    stats = run_episodes(cfg, HoverRandomPhasePolicy(), EPISODES, seed=11)
    ref = sample_rates(scenario_of(layout, **ref_kwargs), ref_slots, seed=12345)
    compare(stats.rates, ref, stats.user_names, name)


def test_cli_evaluate_matches_reference_at_paper_settings():
    # the paper's P_t = 20 dBm, K = 120, NOMA, lambda = 0.8, through `python -m marl_aris evaluate`
    sets = []
    for key, value in config_overrides(LAYOUT_A, {}).items():
        sets += ["--set", f"{key}={json.dumps(value)}"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "marl_aris",
            "evaluate",
            str(ROOT / "configs" / "paper.yaml"),
            "--policy",
            "hover_random_ps",
            "--episodes",
            str(EPISODES),
            "--seed",
            "3",
            "--json",
            "--device",
            "cpu",
            *sets,
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["policy"] == "hover_random_ps" and summary["episodes"] == EPISODES
    names = list(summary["mean_rates"])
    assert names == ["c0", "c1", "f0"]
    sim_mean = np.array([summary["mean_rates"][u] for u in names])
    ref = sample_rates(scenario_of(LAYOUT_A, K=120, tx_power_dbm=20.0), 40000, seed=777)
    ref_mean = ref.mean(0)
    # the CLI reports means only; its standard error is bounded by the reference's own spread
    # (the same distribution) over EPISODES * SLOTS slots
    se = np.sqrt(ref.var(0) / (EPISODES * SLOTS) + ref.var(0) / len(ref)) / ref_mean
    assert np.all(se < MAX_SE)
    rel_err = sim_mean / ref_mean - 1
    assert np.all(np.abs(rel_err) < TOLERANCE), dict(zip(names, rel_err))
    assert summary["mean_sum_rate"] == pytest.approx(sim_mean.sum(), rel=1e-6)
