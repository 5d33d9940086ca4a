"""The CSV files and PNG plots of Figs. 2-5 (``marl-aris reproduce``).

CSV columns (every file written atomically):

* ``fig2_reward.csv``: method, seed, episode, reward -- the training curve of every run
  (``metrics.csv``: cumulative eq.-12 reward per training episode); the exhaustive level as one row
  per seed with an empty ``episode`` and its mean evaluated episode reward.
* ``fig3_rate_vs_pt.csv``: method, tx_power_dbm, sum_rate, seed, reward -- one row per method,
  point and seed: mean sum rate per slot (bps/Hz) and mean episode reward of its evaluation.
* ``fig4_rate_vs_k.csv``: method, ris_elements, sum_rate, seed, reward -- the same for Fig. 4.
* ``fig5_trajectory.csv``: slot, x, y -- MO-PPO's mean position (metres) every 25 slots;
  ``fig5_trajectory_exhaustive.csv`` the same for the exhaustive-search path, for reference.

Plots use matplotlib's Agg backend (no display needed).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - after selecting the backend
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from marl_aris.io import atomic_write, atomic_write_text  # noqa: E402
from marl_aris.reproduce.points import (  # noqa: E402
    FIG2_METHODS,
    FIG3_METHODS,
    FIG4_METHODS,
    FIG4_TX_POWER_DBM,
    FIG5_EVERY_SLOTS,
    METHODS,
    PAPER_POINT,
    PAPER_RIS_ELEMENTS,
    Budget,
)
from marl_aris.reproduce.tables import Cells, smoothed  # noqa: E402
from marl_aris.scenario.layout import Layout  # noqa: E402
from marl_aris.sweep.aggregate import ci95_t  # noqa: E402

DPI = 150
"""resolution of the PNG files"""
FIGSIZE_IN = (6.4, 4.4)
"""width, height of Figs. 2-4 in inches"""
FIG5_SIZE_IN = (8.6, 6.0)
"""width, height of Fig. 5 in inches (a square map and its legend beside it)"""
LABEL_SPACING_M = 6.0
"""Fig. 5 labels a marker with its slot only this far (metres) from the last labelled one"""
COLORS = {
    "mo_ppo": "C0",
    "mo_ppo_marl_aris": "C8",
    "mo_ppo_random_ps": "C1",
    "h_ppo": "C2",
    "comp_oma": "C3",
    "exhaustive": "k",
    "closed_form": "C4",
    "los": "C5",
    "no_ris": "C7",
}
"""one colour per method, the same in every figure"""


def write_csv(path: Path, columns: Sequence[str], rows: Sequence[Sequence]) -> None:
    """A CSV file with a header row, written atomically."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=DPI, format="png"))
    plt.close(fig)


def _band(ax, x, curves: np.ndarray, color: str, label: str) -> None:
    """Mean over the rows of ``curves`` with its 95% CI over them as a shaded band."""
    mean = curves.mean(0)
    ax.plot(x, mean, color=color, label=label, lw=1.4)
    if len(curves) > 1:
        ci = np.array([ci95_t(col) for col in curves.T])
        ax.fill_between(x, mean - ci, mean + ci, color=color, alpha=0.2, lw=0)


def fig2(out: Path, curves: dict[str, list[np.ndarray]], cells: Cells, window: int) -> None:
    """Training reward vs episode (smoothed, mean and CI over seeds) and the exhaustive level."""
    rows = [
        (m, s, e + 1, float(v))
        for m in FIG2_METHODS
        for s, c in enumerate(curves.get(m, []))
        for e, v in enumerate(c)
    ]
    ex = cells.get(("exhaustive", PAPER_POINT))
    ex_results = ex.results if ex else []
    rows += [("exhaustive", r["settings"]["seed"], "", r["mean_reward"]) for r in ex_results]
    levels = [r["mean_reward"] for r in ex_results]
    write_csv(out / "fig2_reward.csv", ("method", "seed", "episode", "reward"), rows)
    fig, ax = plt.subplots(figsize=FIGSIZE_IN)
    for m in FIG2_METHODS:
        cs = curves.get(m, [])
        if cs:
            n = min(len(c) for c in cs)
            _band(
                ax,
                np.arange(1, n + 1),
                np.array([smoothed(c[:n], window) for c in cs]),
                COLORS[m],
                METHODS[m].label,
            )
    if levels:
        ax.axhline(
            float(np.mean(levels)),
            color=COLORS["exhaustive"],
            ls="--",
            label=METHODS["exhaustive"].label + " (evaluated)",
        )
    ax.set_xlabel("training episode")
    ax.set_ylabel(f"episode reward (eq. 12 summed over T slots)\n{window}-episode trailing mean")
    ax.set_title(
        f"Fig. 2: training reward, $P_t$ = {PAPER_POINT.tx_power_dbm:g} dBm, K = {PAPER_POINT.ris_elements}"
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, out / "fig2_reward.png")


def _point_rows(cells: Cells, methods: Sequence[str], points, coord) -> list[tuple]:
    rows = []
    for m in methods:
        for p in points:
            c = cells.get((m, p))
            for r in c.results if c else []:
                rows.append((m, coord(p), r["mean_sum_rate"], r["settings"]["seed"], r["mean_reward"]))
    return rows


def fig3(out: Path, cells: Cells, budget: Budget) -> None:
    """Sum rate vs P_t, error bars = 95% CI over seeds."""
    points = budget.fig3_points()
    write_csv(
        out / "fig3_rate_vs_pt.csv",
        ("method", "tx_power_dbm", "sum_rate", "seed", "reward"),
        _point_rows(cells, FIG3_METHODS, points, lambda p: p.tx_power_dbm),
    )
    fig, ax = plt.subplots(figsize=FIGSIZE_IN)
    for m in FIG3_METHODS:
        have = [p for p in points if (m, p) in cells and cells[(m, p)].results]
        if not have:
            continue
        stats = np.array([cells[(m, p)].stat("mean_sum_rate") for p in have])
        ax.errorbar(
            [p.tx_power_dbm for p in have],
            stats[:, 0],
            yerr=np.nan_to_num(stats[:, 1]),
            color=COLORS[m],
            marker="o",
            ms=4,
            capsize=3,
            label=METHODS[m].label,
            ls="--" if m == "exhaustive" else "-",
        )
    ax.set_xlabel("transmit power per BS $P_t$ [dBm]")
    ax.set_ylabel("sum rate [bps/Hz]")
    ax.set_title(f"Fig. 3: sum rate vs transmit power, K = {PAPER_RIS_ELEMENTS}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, out / "fig3_rate_vs_pt.png")


def fig4(out: Path, cells: Cells, budget: Budget) -> None:
    """Sum rate vs K as grouped bars, error bars = 95% CI over seeds."""
    points = budget.fig4_points()
    write_csv(
        out / "fig4_rate_vs_k.csv",
        ("method", "ris_elements", "sum_rate", "seed", "reward"),
        _point_rows(cells, FIG4_METHODS, points, lambda p: p.ris_elements),
    )
    shown = [m for m in FIG4_METHODS if any((m, p) in cells and cells[(m, p)].results for p in points)]
    fig, ax = plt.subplots(figsize=FIGSIZE_IN)
    width = 0.8 / max(len(shown), 1)
    lo = np.inf
    for j, m in enumerate(shown):
        xs, means, cis = [], [], []
        for i, p in enumerate(points):
            c = cells.get((m, p))
            if c and c.results:
                mean, ci = c.stat("mean_sum_rate")
                xs.append(i + (j - (len(shown) - 1) / 2) * width)
                means.append(mean)
                cis.append(0.0 if np.isnan(ci) else ci)
        lo = min(lo, min(means))
        ax.bar(xs, means, width, yerr=cis, capsize=2, color=COLORS[m], label=METHODS[m].label)
    ax.set_xticks(range(len(points)), [str(p.ris_elements) for p in points])
    if np.isfinite(lo):  # bars differ by a few per cent: start the axis near the lowest
        ax.set_ylim(bottom=0.9 * lo)
    ax.set_xlabel("RIS elements K")
    ax.set_ylabel("sum rate [bps/Hz]")
    ax.set_title(f"Fig. 4: sum rate vs RIS elements, $P_t$ = {FIG4_TX_POWER_DBM:g} dBm")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    _save(fig, out / "fig4_rate_vs_k.png")


def fig5(out: Path, layout: Layout, trajectory: dict | None, exhaustive: dict | None) -> None:
    """Top view: area, cells, BSs, users, obstacles with forbidden disks, the mean trajectory."""
    cols = ("slot", "x", "y")
    for name, traj in (("fig5_trajectory.csv", trajectory), ("fig5_trajectory_exhaustive.csv", exhaustive)):
        write_csv(out / name, cols, list(zip(traj["slot"], traj["x"], traj["y"])) if traj else [])
    half = layout.area_m / 2.0
    fig, ax = plt.subplots(figsize=FIG5_SIZE_IN)
    ax.add_patch(Rectangle((-half, -half), layout.area_m, layout.area_m, fill=False, color="0.3"))
    for i, (x, y) in enumerate(layout.bs_xy):
        ax.add_patch(Circle((x, y), layout.cell_radius_m, color="C0", alpha=0.08))
        ax.plot(
            x,
            y,
            "^",
            color="C0",
            ms=10,
            label=f"BS, cell disk r = {layout.cell_radius_m:g} m" if i == 0 else None,
        )
    ax.plot(*layout.center_xy.T, "o", color="C2", label="centre users")
    ax.plot(*layout.edge_xy.T, "*", color="C3", ms=12, label="edge user")
    for o, (x, y) in enumerate(layout.obstacles_xy):
        ax.add_patch(
            Circle(
                (x, y),
                layout.forbidden_radius_m,
                color="C7",
                alpha=0.35,
                label="obstacle, forbidden disk" if o == 0 else None,
            )
        )
        ax.plot(x, y, "s", color="0.2", ms=5)
    ax.plot(*layout.uav_start_xy[0], "D", color="k", mfc="none", ms=8, label="UAV start")
    for traj, color, label in (
        (exhaustive, COLORS["exhaustive"], "exhaustive-search path"),
        (trajectory, COLORS["mo_ppo"], "MO-PPO (mean of episodes)"),
    ):
        if traj:
            ax.plot(
                traj["x"],
                traj["y"],
                marker="o",
                color=color,
                ms=4,
                lw=1.2,
                label=label,
                ls="--" if traj is exhaustive else "-",
            )
    if trajectory:
        last = None
        for s, x, y in zip(trajectory["slot"], trajectory["x"], trajectory["y"]):
            if s and (last is None or math.dist(last, (x, y)) >= LABEL_SPACING_M):
                ax.annotate(str(s), (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
                last = (x, y)
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"Fig. 5: UAV trajectory every {FIG5_EVERY_SLOTS} slots (top view)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    _save(fig, out / "fig5_trajectory.png")
