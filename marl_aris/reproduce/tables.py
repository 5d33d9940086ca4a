"""Results over seeds: per-cell statistics, the paper's findings as checks, and ``summary.md``.

Every number is the mean over seeds of a per-seed value (itself the mean of the seed's evaluation
episodes) with the half-width of its 95% Student-t confidence interval over the seeds
(:func:`marl_aris.sweep.aggregate.ci95_t`); a single seed has no interval.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from marl_aris.reproduce.diagnosis import LABELS
from marl_aris.reproduce.points import (
    FIG3_METHODS,
    FIG4_METHODS,
    FIG4_TX_POWER_DBM,
    FIG5_EVERY_SLOTS,
    METHODS,
    PAPER_POINT,
    PAPER_POINT_METHODS,
    PAPER_RIS_ELEMENTS,
    Budget,
    Point,
)
from marl_aris.sweep.aggregate import ci95_t

QUALITY_GOAL = 0.95
"""MO-PPO's mean episode reward must reach this fraction of exhaustive search's (issue 5)"""
LEARNER_GOAL = 0.97
"""the marl_aris learner's goal: this fraction of exhaustive search's episode reward (issue 14)"""
CONVERGED_WITHIN = 0.02
"""a training curve has converged at the first episode where its smoothed mean comes within this
fraction of its final level (the mean over the last :data:`FINAL_FRACTION` of training)"""
FINAL_FRACTION = 0.1
"""share of the last training episodes whose mean reward is the curve's final level"""
NOMA_RIS_METHODS = ("mo_ppo", "h_ppo", "exhaustive", "closed_form")
"""methods with RIS and NOMA, each of which should beat the no-RIS baseline"""


@dataclass
class Cell:
    """The results of one method at one point, one per finished seed."""

    method: str
    point: Point
    results: list[dict] = field(default_factory=list)
    """evaluation results (:mod:`marl_aris.reproduce.results`), one per finished seed"""
    missing: int = 0
    """seeds without a result (their training failed)"""

    def values(self, key: str) -> list[float]:
        return [float(r[key]) for r in self.results]

    def stat(self, key: str) -> tuple[float, float]:
        """Mean over seeds and 95% CI half-width (NaN without results / with one seed)."""
        v = self.values(key)
        return (float(np.mean(v)), ci95_t(v)) if v else (math.nan, math.nan)

    def mean(self, key: str) -> float:
        return self.stat(key)[0]


Cells = dict[tuple[str, Point], Cell]
"""(method, point) -> :class:`Cell`"""


def fmt(mean: float, ci: float, digits: int) -> str:
    """``mean +- ci`` (``n/a`` without data, no interval for a single seed)."""
    if math.isnan(mean):
        return "n/a"
    return f"{mean:.{digits}f}" + ("" if math.isnan(ci) else f" ± {ci:.{digits}f}")


def run_line(info: dict) -> str:
    """The first sentence of a study's summary: when it finished, its wall time in this call and
    what its training did (:func:`~marl_aris.reproduce.jobs.train_all`'s info)."""
    return (
        f"Run: {info['finished']}, {info['wall_s'] / 60:.1f} min in this call ({info['trained']} "
        f"training runs trained now, {info['skipped']} found finished, {info['failed']} failed)."
    )


def training_cells(runs: list[dict]) -> tuple[str, str]:
    """``(wall time per run [min] as mean ± t CI, "first / last" mean training reward of the
    first and last tenth)`` over the ``summary.json`` of a point's finished training runs."""
    wall = [r["wall_s"] / 60 for r in runs]
    first = np.mean([r["reward_first_tenth"] for r in runs])
    last = np.mean([r["reward_last_tenth"] for r in runs])
    return fmt(float(np.mean(wall)), ci95_t(wall), 1), f"{first:,.0f} / {last:,.0f}"


def ratio(cells: Cells, num: str, den: str, point: Point, key: str) -> float:
    """Mean of ``num`` over mean of ``den`` at ``point`` (NaN when either is missing)."""
    a, b = cells.get((num, point)), cells.get((den, point))
    if a is None or b is None or not a.results or not b.results:
        return math.nan
    return a.mean(key) / b.mean(key)


def smoothed(curve: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over ``window`` episodes (shorter at the start)."""
    c = np.cumsum(np.insert(curve, 0, 0.0))
    n = np.arange(1, len(curve) + 1)
    lo = np.maximum(n - window, 0)
    return (c[n] - c[lo]) / (n - lo)


def convergence_episode(curves: Sequence[np.ndarray], window: int) -> int | None:
    """First episode (1-based) where the seed-mean smoothed curve is within
    :data:`CONVERGED_WITHIN` of its final level; None without curves."""
    if not curves:
        return None
    n = min(len(c) for c in curves)
    mean = np.mean([smoothed(c[:n], window) for c in curves], 0)
    tail = max(1, int(round(FINAL_FRACTION * n)))
    final = float(np.mean([c[n - tail : n].mean() for c in curves]))
    close = np.abs(mean - final) <= CONVERGED_WITHIN * abs(final)
    return int(np.argmax(close)) + 1


@dataclass
class Finding:
    """One of the paper's claims, checked on our data."""

    claim: str
    """the claim, in the paper's words or close"""
    holds: bool | None
    """whether our data show it (None: not measured under this budget)"""
    detail: str
    """the numbers behind the verdict"""


def finding_lines(found: list[Finding]) -> list[str]:
    """The findings as Markdown bullets, each led by its verdict (holds / does not hold / not
    measured)."""
    mark = {True: "holds", False: "does not hold", None: "not measured"}
    return [f"- **{mark[f.holds]}**: {f.claim} — {f.detail}" for f in found]


def _rises(cells: Cells, method: str, points: list[Point], label) -> Finding:
    claim = f"{METHODS[method].label}: sum rate rises with {label}"
    have = [p for p in points if (method, p) in cells and cells[(method, p)].results]
    if len(have) < 2:
        return Finding(claim, None, "fewer than two points")
    means = [cells[(method, p)].mean("mean_sum_rate") for p in have]
    holds = all(b > a for a, b in zip(means, means[1:]))
    return Finding(claim, holds, " < ".join(f"{m:.3f}" for m in means) + " bps/Hz")


def _greater(
    cells: Cells, a: str, b: str, point: Point, key: str, claim: str, allow_equal: bool = False
) -> Finding:
    ca, cb = cells.get((a, point)), cells.get((b, point))
    if ca is None or cb is None or not ca.results or not cb.results:
        return Finding(claim, None, "not run under this budget")
    ma, mb = ca.stat(key), cb.stat(key)
    holds = ma[0] >= mb[0] if allow_equal else ma[0] > mb[0]
    digits = 1 if key == "mean_reward" else 3
    return Finding(
        claim, holds, f"{METHODS[a].label} {fmt(*ma, digits)} vs {METHODS[b].label} {fmt(*mb, digits)}"
    )


def findings(cells: Cells, budget: Budget, curves: dict[str, list[np.ndarray]], window: int) -> list[Finding]:
    """The paper's Sec. IV claims, checked on the means over seeds."""
    fig3, fig4 = budget.fig3_points(), budget.fig4_points()
    out = [_rises(cells, m, fig3, "P_t (Fig. 3)") for m in ("exhaustive", "closed_form")] + [
        _rises(cells, m, fig4, "K (Fig. 4)") for m in ("exhaustive", "closed_form")
    ]
    top = max(fig3, key=lambda p: p.tx_power_dbm)
    at = f"at the highest P_t ({top.tx_power_dbm:g} dBm)"
    out += [
        _greater(
            cells,
            "exhaustive",
            "mo_ppo",
            top,
            "mean_sum_rate",
            f"exhaustive >= MO-PPO in sum rate {at}",
            allow_equal=True,
        ),
        _greater(
            cells,
            "mo_ppo",
            "h_ppo",
            top,
            "mean_sum_rate",
            f"MO-PPO > H-PPO in sum rate {at} (trajectory optimisation pays)",
        ),
        _greater(
            cells,
            "mo_ppo",
            "comp_oma",
            top,
            "mean_sum_rate",
            f"MO-PPO > CoMP-OMA in sum rate {at} (NOMA beats OMA)",
        ),
        _greater(
            cells,
            "mo_ppo",
            "comp_oma",
            PAPER_POINT,
            "mean_reward",
            "Fig. 2: CoMP-NOMA reaches a higher episode reward than CoMP-OMA",
        ),
        _greater(
            cells,
            "mo_ppo",
            "mo_ppo_random_ps",
            PAPER_POINT,
            "mean_reward",
            "Fig. 2: learned phases end above random phases (MO-PPO > MO-PPO, random PS)",
        ),
    ]
    beaten = []
    lost = []
    for (method, point), cell in sorted(cells.items(), key=lambda kv: (kv[0][0], kv[0][1].key)):
        ref = cells.get(("no_ris", point))
        if method not in NOMA_RIS_METHODS or ref is None or not cell.results or not ref.results:
            continue
        (beaten if cell.mean("mean_sum_rate") > ref.mean("mean_sum_rate") else lost).append(
            f"{method}@{point.key}"
        )
    out.append(
        Finding(
            "RIS beats no-RIS (every NOMA method with RIS, every point)",
            None if not beaten and not lost else not lost,
            f"{len(beaten)} of {len(beaten) + len(lost)} comparisons"
            + (f"; not at {', '.join(lost)}" if lost else ""),
        )
    )
    r = ratio(cells, "mo_ppo", "exhaustive", PAPER_POINT, "mean_reward")
    out.append(
        Finding(
            f"MO-PPO is near-optimal: >= {QUALITY_GOAL:.0%} of exhaustive search's mean "
            "episode reward (our number for the paper's claim)",
            None if math.isnan(r) else r >= QUALITY_GOAL,
            "n/a" if math.isnan(r) else f"{r:.1%}",
        )
    )
    r = ratio(cells, "mo_ppo_marl_aris", "exhaustive", PAPER_POINT, "mean_reward")
    out.append(
        Finding(
            f"MO-PPO (marl_aris) reaches >= {LEARNER_GOAL:.0%} of exhaustive search's mean episode reward",
            None if math.isnan(r) else r >= LEARNER_GOAL,
            "n/a" if math.isnan(r) else f"{r:.1%}",
        )
    )
    out.append(
        _greater(
            cells,
            "mo_ppo_marl_aris",
            "los",
            PAPER_POINT,
            "mean_reward",
            "MO-PPO (marl_aris) beats the best heuristic without CSI (los) in episode reward",
        )
    )
    conv = {m: convergence_episode(curves.get(m, []), window) for m in ("mo_ppo", "mo_ppo_random_ps")}
    out.append(
        Finding(
            "Fig. 2: MO-PPO with random PS converges faster than with learned PS",
            None if None in conv.values() else conv["mo_ppo_random_ps"] < conv["mo_ppo"],
            ", ".join(
                f"{METHODS[m].label} within {CONVERGED_WITHIN:.0%} of its final level at episode {e}"
                for m, e in conv.items()
            ),
        )
    )
    gaps = []
    for p in fig4:
        ce, cm = cells.get(("exhaustive", p)), cells.get(("mo_ppo", p))
        if ce and cm and ce.results and cm.results:
            gaps.append((p.ris_elements, ce.mean("mean_sum_rate") - cm.mean("mean_sum_rate")))
    out.append(
        Finding(
            "Fig. 4: the exhaustive - MO-PPO gap grows with K",
            None if len(gaps) < 2 else gaps[-1][1] > gaps[0][1],
            ", ".join(f"K={k}: {g:.3f}" for k, g in gaps)
            + (" bps/Hz" if gaps else "MO-PPO not run at two K"),
        )
    )
    return out


def _table(
    cells: Cells, methods: Sequence[str], points: list[Point], header: list[str], key: str, digits: int
) -> list[str]:
    lines = ["| method | " + " | ".join(header) + " |", "|---" * (len(header) + 1) + "|"]
    for m in methods:
        row = []
        for p in points:
            c = cells.get((m, p))
            row.append(
                fmt(*c.stat(key), digits) if c and c.results else ("failed" if c and c.missing else "—")
            )
        lines.append(f"| {METHODS[m].label} | " + " | ".join(row) + " |")
    ratios = [ratio(cells, "mo_ppo", "exhaustive", p, key) for p in points]
    if any(not math.isnan(r) for r in ratios):
        lines.append(
            "| MO-PPO / exhaustive | "
            + " | ".join("—" if math.isnan(r) else f"{r:.1%}" for r in ratios)
            + " |"
        )
    return lines


def diagnosis_table(cells: Cells, diagnoses: list[dict]) -> list[str]:
    """The MO-PPO ablations (:mod:`marl_aris.reproduce.diagnosis`) next to the CSI baselines."""
    if not diagnoses:
        return ["MO-PPO was not trained (no diagnosis)."]
    ex = cells.get(("exhaustive", PAPER_POINT))
    ex_reward = ex.mean("mean_reward") if ex and ex.results else math.nan
    lines = [
        "The trained MO-PPO policy of each seed with one decision replaced by a CSI-aware or "
        "line-of-sight reference, on the same evaluation episodes (see "
        "`marl_aris/reproduce/diagnosis.py`).",
        "",
        "| policy | episode reward | % of exhaustive | sum rate [bps/Hz] | edge-user rate "
        "[bps/Hz] | mean lambda per BS | QoS violations | safety violations / episode |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def row(label: str, entries: list[dict]) -> str:
        def stat(key: str) -> tuple[float, float]:
            return float(np.mean([e[key] for e in entries])), ci95_t([e[key] for e in entries])

        reward = stat("mean_reward")
        edge = [e["mean_rates"] for e in entries]
        f_rate = float(np.mean([sum(v for u, v in r.items() if u.startswith("f")) for r in edge]))
        lam = (
            ", ".join(f"{v:.3f}" for v in np.mean([e["mean_lambda"] for e in entries], 0))
            if "mean_lambda" in entries[0]
            else "—"
        )
        pct = "—" if math.isnan(ex_reward) else f"{reward[0] / ex_reward:.1%}"
        return (
            f"| {label} | {fmt(*reward, 1)} | {pct} | {fmt(*stat('mean_sum_rate'), 3)} | "
            f"{f_rate:.3f} | {lam} | {stat('qos_violation_rate')[0]:.4f} | "
            f"{stat('safety_violations')[0]:.1f} |"
        )

    for name, label in LABELS.items():
        lines.append(row(label, [d[name] for d in diagnoses]))
    for m in ("los", "closed_form", "exhaustive"):
        c = cells.get((m, PAPER_POINT))
        if c and c.results:
            lines.append(row(METHODS[m].label + " (reference)", c.results))
    return lines


def summary_markdown(
    cells: Cells,
    budget: Budget,
    found: list[Finding],
    curves_final: dict,
    trajectory: dict | None,
    diagnoses: list[dict],
    run_info: dict,
) -> str:
    """The text of ``summary.md``."""
    ci = (
        f"mean ± 95% CI over {budget.seeds} seeds (Student t); each seed: the mean of "
        f"{budget.eval_episodes} evaluation episodes (deterministic actions for trained "
        "methods)"
    )
    lines = [
        f"# Reproduction of the paper's Figs. 2-5 (`{budget.name}` budget)",
        "",
        f"{run_line(run_info)} Training: {budget.train_episodes} episodes per run. "
        f"Exhaustive search: {budget.exhaustive_grid_m:g} m grid, "
        f"{budget.exhaustive_mc_samples} Monte Carlo draws per cell.",
        "",
        f"Every entry: {ci}.",
        "",
        f"## Fig. 2: episode reward at P_t = {PAPER_POINT.tx_power_dbm:g} dBm, "
        f"K = {PAPER_POINT.ris_elements}",
        "",
        f"| method | evaluated episode reward | training reward, last {FINAL_FRACTION:.0%} of episodes |",
        "|---|---|---|",
    ]
    for m in PAPER_POINT_METHODS:
        c = cells.get((m, PAPER_POINT))
        ev = fmt(*c.stat("mean_reward"), 1) if c and c.results else "n/a"
        tr = curves_final.get(m)
        lines.append(f"| {METHODS[m].label} | {ev} | {fmt(*tr, 1) if tr else '— (not trained)'} |")
    ex = cells.get(("exhaustive", PAPER_POINT))
    lines.append("")
    for m, goal in (("mo_ppo", QUALITY_GOAL), ("mo_ppo_marl_aris", LEARNER_GOAL), ("los", None)):
        r = ratio(cells, m, "exhaustive", PAPER_POINT, "mean_reward")
        lines.append(
            f"**{METHODS[m].label} / exhaustive (mean episode reward): "
            f"{'n/a' if math.isnan(r) else f'{r:.1%}'}**" + (f" (goal >= {goal:.0%})." if goal else ".")
        )
    if ex and ex.results and "expected_reward" in ex.results[0]:
        lines.append(
            f"Exhaustive search's own Monte Carlo estimate of its path: "
            f"{fmt(*ex.stat('expected_reward'), 1)}."
        )
    fig3, fig4 = budget.fig3_points(), budget.fig4_points()
    lines += ["", f"## Fig. 3: sum rate [bps/Hz] vs P_t (K = {PAPER_RIS_ELEMENTS})", ""]
    lines += _table(cells, FIG3_METHODS, fig3, [f"{p.tx_power_dbm:g} dBm" for p in fig3], "mean_sum_rate", 3)
    lines += ["", f"## Fig. 4: sum rate [bps/Hz] vs K (P_t = {FIG4_TX_POWER_DBM:g} dBm)", ""]
    lines += _table(cells, FIG4_METHODS, fig4, [f"K = {p.ris_elements}" for p in fig4], "mean_sum_rate", 3)
    lines += ["", "Mean episode reward at the same points:", ""]
    lines += _table(cells, FIG3_METHODS, fig3, [f"{p.tx_power_dbm:g} dBm" for p in fig3], "mean_reward", 1)
    lines += [""]
    lines += _table(cells, FIG4_METHODS, fig4, [f"K = {p.ris_elements}" for p in fig4], "mean_reward", 1)
    lines += ["", "## Fig. 5: MO-PPO trajectory (top view)", ""]
    if trajectory is None:
        lines.append("MO-PPO was not trained (no trajectory).")
    else:
        dev = trajectory["max_deviation_m"]
        same = (
            "identical in every episode" if dev < 1e-6 else f"episodes stray up to {dev:.1f} m from the mean"
        )
        lines += [
            f"Position every {FIG5_EVERY_SLOTS} slots, mean of {trajectory['episodes']} deterministic "
            f"evaluation episodes of seed {trajectory['seed']} ({same}).",
            "",
            "| slot | " + " | ".join(str(s) for s in trajectory["slot"]) + " |",
            "|---" * (len(trajectory["slot"]) + 1) + "|",
            "| x [m] | " + " | ".join(f"{v:.1f}" for v in trajectory["x"]) + " |",
            "| y [m] | " + " | ".join(f"{v:.1f}" for v in trajectory["y"]) + " |",
        ]
    lines += ["", "## Where MO-PPO loses against exhaustive search (Fig. 2 point)", ""]
    lines += diagnosis_table(cells, diagnoses)
    lines += ["", "## The paper's findings on these data", ""]
    lines += finding_lines(found)
    return "\n".join(lines) + "\n"
