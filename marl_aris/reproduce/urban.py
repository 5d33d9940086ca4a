"""``reproduce urban``: line-of-sight probability in drawn cities against the Al-Hourani curves.

For each environment of :data:`~marl_aris.scenario.city.CITIES` the study draws cities by the
ITU-R P.1410 construction (:func:`~marl_aris.scenario.city.draw_city`), large enough that a link at
the lowest elevation from the highest UAV stays inside, and tests straight UAV -> ground links
against them with the simulator's blockage test
(:func:`~marl_aris.physics.blockage.segments_blocked`). Ground points are uniform over the
streets of the city's central square (points inside a footprint are redrawn), at 0 m like the
simulator's users; each one gets a uniform azimuth, a UAV altitude uniform in
``[UAV_HEIGHTS_M]`` and one elevation in every 5 degree bin from 10 to 90 degrees (the same
offset inside every bin: common random numbers, so that a point's LoS can only appear as the
elevation rises), and the UAV sits where that elevation reaches its altitude. Dense and
high-rise urban share their grid (the same alpha and beta), so their cities are drawn from the
same seed: the same grid, the same ground points, heights scaled by gamma.

The measured LoS fraction per bin is compared with the S-curve that Al-Hourani, Kandeepan and
Lardner ("Optimal LAP altitude for maximum coverage", IEEE WCL 3(6), 2014, eq. 5 and Fig. 2)
fitted to ray tracing in cities of the same parameters,
``P_LoS(theta) = 1 / (1 + a exp(-b (theta - a)))`` with theta in degrees and the (a, b) of
:data:`S_CURVES`. The construction is followed as written; nothing is tuned toward the curves.

Files in the output folder (written atomically):

* ``los_probability.csv``: environment, elevation_deg (the bin centre), los_fraction, links;
* ``los_probability.png``: the measured fractions beside the S-curves;
* ``urban.md``: the table, the largest difference from each S-curve between 15 and 85 degrees,
  and the checks (the fraction rises with elevation and falls from suburban to high-rise).
"""

from __future__ import annotations

import csv
import io
import math
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - after selecting the backend
import numpy as np  # noqa: E402
import torch  # noqa: E402

from marl_aris.config.schema import Config  # noqa: E402
from marl_aris.io import atomic_write, atomic_write_text  # noqa: E402
from marl_aris.physics.blockage import boxes_from_buildings, segments_blocked  # noqa: E402
from marl_aris.reproduce.paper import Report  # noqa: E402
from marl_aris.reproduce.tables import Finding  # noqa: E402
from marl_aris.scenario.city import CITIES, draw_city, footprint_distance  # noqa: E402

S_CURVES = {
    "suburban": (4.88, 0.43),
    "urban": (9.61, 0.16),
    "dense_urban": (12.08, 0.11),
    "highrise_urban": (27.23, 0.08),
}
"""environment -> (a, b) of the Al-Hourani et al. (2014) LoS S-curve"""
BIN_DEG = 5.0
"""width of the elevation bins, degrees"""
ELEVATION_RANGE_DEG = (10.0, 90.0)
"""the elevations measured, degrees (16 bins)"""
COMPARE_RANGE_DEG = (15.0, 85.0)
"""the bins (wholly inside this range) over which the largest difference is reported"""
UAV_HEIGHTS_M = (50.0, 300.0)
"""UAV altitudes, uniform, metres: from the simulator's H_R = 50 m to a high low-altitude
platform"""
GROUND_SQUARE_M = 200.0
"""side of the central square that holds the ground points, metres"""
TALL_EXCEEDANCE = 1e-6
"""probability that one building exceeds the height h_cap = gamma sqrt(-2 ln p) the city's extent
is sized for (5.3 gamma; Rayleigh tail ``P(h > x) = exp(-x^2 / (2 gamma^2))``), about 1e-3 for
any of a city's thousand buildings"""
CHUNK_TESTS = 500_000
"""link x building tests per batch of the blockage test (bounds its memory to ~100 MB)"""
CSV_NAME = "los_probability.csv"
PNG_NAME = "los_probability.png"
SUMMARY_NAME = "urban.md"


@dataclass(frozen=True)
class UrbanBudget:
    """How many links the study measures."""

    name: str
    """``full`` or ``quick``"""
    cities: int
    """cities drawn per environment"""
    ground_points: int
    """ground points per city (each linked at one elevation in every bin)"""
    seed: int = 0
    """seed of the first city (city c is drawn from seed + c)"""


FULL = UrbanBudget("full", cities=8, ground_points=3000)
QUICK = UrbanBudget("quick", cities=2, ground_points=1000)
BUDGETS = {b.name: b for b in (FULL, QUICK)}


def s_curve(env: str, theta_deg: np.ndarray) -> np.ndarray:
    """Al-Hourani's ``P_LoS(theta) = 1 / (1 + a exp(-b (theta - a)))``, theta in degrees."""
    a, b = S_CURVES[env]
    return 1.0 / (1.0 + a * np.exp(-b * (np.asarray(theta_deg) - a)))


def bin_edges() -> np.ndarray:
    """``[17]`` elevation bin edges, degrees."""
    lo, hi = ELEVATION_RANGE_DEG
    return np.arange(lo, hi + BIN_DEG / 2, BIN_DEG)


def city_side_m(env: str) -> float:
    """Side of a city large enough for every link: a link at the lowest elevation rises above
    the tallest building it can meet, ``min(H_max, h_cap) / tan(10 deg)`` from its ground
    point (:data:`TALL_EXCEEDANCE`), so the city extends that far beyond the central square,
    plus one pitch; farther buildings could not block it. Environments on the same grid (dense
    and high-rise urban) get the larger side, so that they are drawn alike."""
    p = CITIES[env]
    same_grid = [q for q in CITIES.values() if (q.alpha, q.beta) == (p.alpha, p.beta)]
    cap = max(q.gamma_m for q in same_grid) * math.sqrt(-2.0 * math.log(TALL_EXCEEDANCE))
    reach = min(UAV_HEIGHTS_M[1], cap) / math.tan(math.radians(ELEVATION_RANGE_DEG[0]))
    return 2.0 * (reach + GROUND_SQUARE_M / 2 + p.pitch_m)


def street_points(buildings: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """``[count, 2]`` points uniform over the central square outside every footprint."""
    half = GROUND_SQUARE_M / 2
    near = buildings[np.all(np.abs(buildings[:, :2]) < half + buildings[:, 2:4], axis=1)]
    out = np.zeros((0, 2))
    while len(out) < count:
        p = rng.uniform(-half, half, size=(2 * count, 2))
        clear = (footprint_distance(near, p) > 0).all(0) if len(near) else np.ones(len(p), bool)
        out = np.concatenate([out, p[clear]])
    return out[:count]


def city_links(env: str, budget: UrbanBudget, city: int) -> tuple[np.ndarray, np.ndarray]:
    """The links of one city: ``los [G, bins]`` bool and the elevation ``[G, bins]`` degrees."""
    seed = budget.seed + city
    if env == "highrise_urban":  # the dense-urban grid (same alpha, beta): the same draws
        seed_env = "dense_urban"
    else:
        seed_env = env
    rng = np.random.default_rng([seed, sorted(S_CURVES).index(seed_env)])
    buildings = draw_city(CITIES[env], city_side_m(env), rng)
    ground = street_points(buildings, budget.ground_points, rng)
    G, edges = len(ground), bin_edges()
    phi = rng.uniform(-math.pi, math.pi, size=G)
    height = rng.uniform(*UAV_HEIGHTS_M, size=G)
    offset = rng.uniform(0.0, BIN_DEG, size=G)
    theta = edges[:-1][None, :] + offset[:, None]  # [G, bins], one elevation per bin
    reach = height[:, None] / np.tan(np.radians(theta))
    uav = np.stack(
        [
            ground[:, None, 0] + reach * np.cos(phi)[:, None],
            ground[:, None, 1] + reach * np.sin(phi)[:, None],
            np.broadcast_to(height[:, None], reach.shape),
        ],
        -1,
    )  # [G, bins, 3]
    p0 = torch.as_tensor(np.concatenate([ground, np.zeros((G, 1))], -1), dtype=torch.float64)
    p0 = p0[:, None, :].expand(G, theta.shape[1], 3).reshape(-1, 3)
    p1 = torch.as_tensor(uav, dtype=torch.float64).reshape(-1, 3)
    boxes = boxes_from_buildings(torch.as_tensor(buildings, dtype=torch.float64))[None]
    step = max(CHUNK_TESTS // len(buildings), 1)
    blocked = torch.cat(
        [
            segments_blocked(p0[None, s : s + step], p1[None, s : s + step], boxes)[0]
            for s in range(0, len(p0), step)
        ]
    )
    return (~blocked).numpy().reshape(theta.shape), theta


def measure(budget: UrbanBudget) -> list[dict]:
    """Rows of ``los_probability.csv``: every environment and elevation bin."""
    rows = []
    edges = bin_edges()
    for env in S_CURVES:
        los = np.concatenate([city_links(env, budget, c)[0] for c in range(budget.cities)])
        for b in range(len(edges) - 1):
            rows.append(
                {
                    "environment": env,
                    "elevation_deg": (edges[b] + edges[b + 1]) / 2,
                    "los_fraction": float(los[:, b].mean()),
                    "links": int(los.shape[0]),
                }
            )
    return rows


def curves(rows: list[dict]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """environment -> (bin centres, LoS fractions)."""
    out = {}
    for env in S_CURVES:
        mine = [r for r in rows if r["environment"] == env]
        out[env] = (np.array([r["elevation_deg"] for r in mine]), np.array([r["los_fraction"] for r in mine]))
    return out


def largest_differences(rows: list[dict]) -> dict[str, tuple[float, float]]:
    """environment -> (measured - S-curve at the bin of largest |difference|, that bin's
    centre), over the bins wholly inside :data:`COMPARE_RANGE_DEG`."""
    lo, hi = COMPARE_RANGE_DEG
    out = {}
    for env, (theta, frac) in curves(rows).items():
        inside = (theta - BIN_DEG / 2 >= lo) & (theta + BIN_DEG / 2 <= hi)
        diff = frac[inside] - s_curve(env, theta[inside])
        j = int(np.argmax(np.abs(diff)))
        out[env] = (float(diff[j]), float(theta[inside][j]))
    return out


def checks(rows: list[dict]) -> list[Finding]:
    """The two shapes the standard predicts, checked on the measured fractions."""
    cur = curves(rows)
    found = []
    for env, (_, frac) in cur.items():
        drops = np.flatnonzero(np.diff(frac) < 0)
        found.append(
            Finding(
                f"{env}: the LoS fraction rises with elevation",
                not len(drops),
                f"{frac[0]:.3f} at {ELEVATION_RANGE_DEG[0] + BIN_DEG / 2:g} deg to "
                f"{frac[-1]:.3f} at {ELEVATION_RANGE_DEG[1] - BIN_DEG / 2:g} deg"
                + (f"; drops after bins {drops.tolist()}" if len(drops) else ""),
            )
        )
    envs = list(S_CURVES)
    stack = np.stack([cur[e][1] for e in envs])  # [4, bins]
    bad = np.flatnonzero((np.diff(stack, axis=0) > 0).any(0))
    theta = cur[envs[0]][0]
    found.append(
        Finding(
            "the LoS fraction falls from suburban to high-rise at every angle",
            not len(bad),
            "at every bin" if not len(bad) else "not at " + ", ".join(f"{t:g} deg" for t in theta[bad]),
        )
    )
    for env, (d, t) in largest_differences(rows).items():
        found.append(
            Finding(
                f"{env}: largest difference from the Al-Hourani S-curve, "
                f"{COMPARE_RANGE_DEG[0]:g}-{COMPARE_RANGE_DEG[1]:g} deg",
                None,
                f"{d:+.3f} at {t:g} deg (measured - curve)",
            )
        )
    return found


def write_csv(out: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(
        buf, fieldnames=["environment", "elevation_deg", "los_fraction", "links"], lineterminator="\n"
    )
    w.writeheader()
    for r in rows:
        w.writerow(
            {**r, "elevation_deg": f"{r['elevation_deg']:g}", "los_fraction": f"{r['los_fraction']:.4f}"}
        )
    atomic_write_text(out / CSV_NAME, buf.getvalue())


def plot(out: Path, rows: list[dict]) -> None:
    fig, ax = plt.subplots(figsize=(7, 4.5))
    fine = np.linspace(*ELEVATION_RANGE_DEG, 161)
    for k, (env, (theta, frac)) in enumerate(curves(rows).items()):
        color = f"C{k}"
        ax.plot(fine, s_curve(env, fine), color=color, lw=1.2, ls="--")
        ax.plot(
            theta,
            frac,
            color=color,
            marker="o",
            ms=3.5,
            lw=1.2,
            label=f"{env} (a, b = {S_CURVES[env][0]:g}, {S_CURVES[env][1]:g})",
        )
    ax.set_xlabel("elevation angle (deg)")
    ax.set_ylabel("LoS probability")
    ax.set_title("drawn ITU-R P.1410 cities (solid) vs Al-Hourani 2014 S-curves (dashed)")
    ax.set_xlim(*ELEVATION_RANGE_DEG)
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    atomic_write(out / PNG_NAME, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)


def summary_markdown(rows: list[dict], budget: UrbanBudget, found: list[Finding], wall_s: float) -> str:
    cur = curves(rows)
    envs = list(S_CURVES)
    links = {e: next(r["links"] for r in rows if r["environment"] == e) for e in envs}
    lines = [
        f"# LoS probability in drawn cities ({budget.name} budget)",
        "",
        "`marl-aris reproduce urban" + (" --quick" if budget.name == "quick" else "") + "`: "
        f"{budget.cities} cities per environment, {budget.ground_points} street-level ground "
        f"points per city, one link per point in each {BIN_DEG:g} deg bin; UAV altitudes "
        f"uniform in [{UAV_HEIGHTS_M[0]:g}, {UAV_HEIGHTS_M[1]:g}] m; {wall_s:.0f} s. "
        "Measured LoS fraction (Al-Hourani S-curve in brackets):",
        "",
        "| elevation (deg) | " + " | ".join(envs) + " |",
        "|---|" + "---|" * len(envs),
    ]
    theta = cur[envs[0]][0]
    for b, t in enumerate(theta):
        cells = [f"{cur[e][1][b]:.3f} ({s_curve(e, t):.3f})" for e in envs]
        lines.append(f"| {t:g} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Links per bin: " + ", ".join(f"{e} {links[e]}" for e in envs) + ".",
        "",
        "| check | holds | detail |",
        "|---|---|---|",
    ]
    mark = {True: "yes", False: "**no**", None: "-"}
    lines += [f"| {f.claim} | {mark[f.holds]} | {f.detail} |" for f in found]
    return "\n".join(lines) + "\n"


def reproduce_urban(
    out: str | Path,
    budget: UrbanBudget,
    base: Config,
    device: torch.device,
    backend: str = "local",
    workers: int | None = None,
) -> Report:
    """Measure the LoS probability of every environment and write the files (module docstring).

    ``base``, ``device``, ``backend`` and ``workers`` are the reproduce targets' common
    arguments; the study trains nothing and runs on the CPU.
    """
    out = Path(out)
    tic = time.perf_counter()
    rows = measure(budget)
    found = checks(rows)
    write_csv(out, rows)
    plot(out, rows)
    wall_s = time.perf_counter() - tic
    atomic_write_text(out / SUMMARY_NAME, summary_markdown(rows, budget, found, wall_s))
    return Report(out, found, [], wall_s)
