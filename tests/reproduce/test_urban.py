"""``reproduce urban``: the LoS probability of drawn cities has the standard's shape."""

from __future__ import annotations

import csv

import numpy as np

from marl_aris.config import load_config
from marl_aris.reproduce.urban import (
    CSV_NAME,
    PNG_NAME,
    S_CURVES,
    SUMMARY_NAME,
    UrbanBudget,
    city_links,
    reproduce_urban,
    s_curve,
)

TINY = UrbanBudget("tiny", cities=1, ground_points=300, seed=7)
SMALL = UrbanBudget("small", cities=1, ground_points=100, seed=7)


def test_s_curves_are_al_hourani_2014():
    # P_LoS = 1 / (1 + a exp(-b (theta - a))): 1 / (1 + a) at theta = a, -> 1 at high angles
    for env, (a, _) in S_CURVES.items():
        assert abs(s_curve(env, a) - 1 / (1 + a)) < 1e-12
        assert s_curve(env, 90.0) > s_curve(env, 10.0)
    assert abs(s_curve("urban", 45.0) - 1 / (1 + 9.61 * np.exp(-0.16 * (45 - 9.61)))) < 1e-12


def test_a_points_los_only_appears_as_elevation_rises():
    """Common random numbers across bins: per ground point, LoS never turns into NLoS as the
    elevation rises (the segment only gains height above every building it passes)."""
    los, theta = city_links("urban", SMALL, 0)
    assert los.shape == theta.shape == (100, 16)
    assert (np.diff(theta, axis=1) > 0).all()
    assert not (los[:, :-1] & ~los[:, 1:]).any()


def test_highrise_is_dense_urban_with_taller_buildings():
    dense, _ = city_links("dense_urban", SMALL, 0)
    high, _ = city_links("highrise_urban", SMALL, 0)
    assert not (high & ~dense).any() and (dense & ~high).any()


def test_quick_study_files_and_shape(tmp_path):
    report = reproduce_urban(tmp_path, TINY, load_config(None), None)
    rows = list(csv.DictReader((tmp_path / CSV_NAME).open()))
    assert list(rows[0]) == ["environment", "elevation_deg", "los_fraction", "links"]
    assert len(rows) == 4 * 16 and {r["links"] for r in rows} == {"300"}
    assert (tmp_path / PNG_NAME).stat().st_size > 10_000
    assert "| 47.5 |" in (tmp_path / SUMMARY_NAME).read_text()
    frac = np.array(
        [[float(r["los_fraction"]) for r in rows if r["environment"] == e] for e in S_CURVES]
    )  # [4, 16]
    assert (np.diff(frac, axis=1) >= 0).all()  # rises with elevation
    assert (np.diff(frac, axis=0) <= 0).all()  # falls from suburban to high-rise
    checked = {f.claim: f.holds for f in report.findings if f.holds is not None}
    assert all(checked.values()) and len(checked) == 5
