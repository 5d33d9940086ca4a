"""``reproduce paper --layouts N``: the paper's figures repeated over N layouts, findings as
"holds on X of N layouts".

The paper places "all remaining entities randomly" (users, obstacles): one layout seed decides
every figure of a single reproduction, and findings such as "trajectory learning pays" depend on
where the edge user is. Here the whole paper reproduction (:func:`~marl_aris.reproduce.paper.
reproduce_paper`, every method, point and seed of the budget) runs once per layout seed
``scenario.layout_seed + k``, k = 0..N-1, into ``OUT/layout<seed>/`` (each a complete, resumable
reproduction with its own figures and ``summary.md``), then:

* ``layouts.csv`` -- a row per method, point, layout and seed: method, tx_power_dbm,
  ris_elements, layout_seed, seed, reward (eq.-12 episode reward), sum_rate (bps/Hz);
* ``layouts.md`` -- every method at every point as mean ± Student-t 95% CI over the layouts x
  seeds (each a mean of the budget's evaluation episodes), and each of the paper's findings
  (:func:`~marl_aris.reproduce.tables.findings`) as "holds on X of N layouts", with the layout
  seeds where it does not.

The sample is layouts x seeds: the interval covers both the layout-to-layout spread and the
training / fading noise (it is wider than a one-layout interval, which says how much one layout
tells about the scenario).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import torch

from marl_aris.config import Config, load_config
from marl_aris.io import atomic_write_text
from marl_aris.reproduce.figures import write_csv
from marl_aris.reproduce.paper import Report, reproduce_paper
from marl_aris.reproduce.points import METHODS, Budget
from marl_aris.reproduce.protocol import load_result
from marl_aris.reproduce.results import cell_settings, result_path
from marl_aris.reproduce.tables import Finding, fmt
from marl_aris.seeding import seed_range
from marl_aris.sweep.aggregate import ci95_t

log = logging.getLogger("marl_aris.reproduce")

CSV_NAME, SUMMARY_NAME = "layouts.csv", "layouts.md"
CSV_COLUMNS = ("method", "tx_power_dbm", "ris_elements", "layout_seed", "seed", "reward", "sum_rate")
"""columns of layouts.csv (see the module docstring)"""


def layout_dir(out: Path, layout_seed: int) -> Path:
    """The reproduction folder of one layout."""
    return out / f"layout{layout_seed}"


def reproduce_paper_layouts(
    out: str | Path,
    budget: Budget,
    base: Config,
    device: torch.device,
    backend: str = "local",
    workers: int | None = None,
    layouts: int = 2,
) -> Report:
    """Run (or resume) the paper reproduction over ``layouts`` layout seeds and aggregate it.

    Args:
        out, budget, base, device, backend, workers: as :func:`reproduce_paper`.
        layouts: N >= 1, layout seeds ``base.scenario.layout_seed + 0..N-1``.
    """
    out = Path(out)
    tic = time.perf_counter()
    seeds = seed_range(base.scenario.layout_seed, layouts)
    reports = {}
    for ls in seeds:
        log.info("layout seed %d (%d of %d)", ls, seeds.index(ls) + 1, layouts)
        cfg = load_config(base, {"scenario.layout_seed": ls})
        reports[ls] = reproduce_paper(layout_dir(out, ls), budget, cfg, device, backend, workers)
    rows = []
    values: dict[tuple[str, object], dict[str, list[float]]] = {}
    for ls in seeds:
        for method, point in budget.cells():
            for s in range(budget.seeds):
                res = load_result(
                    result_path(layout_dir(out, ls), method, point, s),
                    cell_settings(method, point, s, budget),
                )
                if res is None:
                    continue
                rows.append(
                    (
                        method,
                        point.tx_power_dbm,
                        point.ris_elements,
                        ls,
                        s,
                        res["mean_reward"],
                        res["mean_sum_rate"],
                    )
                )
                v = values.setdefault((method, point), {"mean_reward": [], "mean_sum_rate": []})
                v["mean_reward"].append(res["mean_reward"])
                v["mean_sum_rate"].append(res["mean_sum_rate"])
    write_csv(out / CSV_NAME, CSV_COLUMNS, rows)
    found = count_findings(reports, seeds)
    failed = [f"layout{ls}/{name}" for ls, r in reports.items() for name in r.failed]
    wall = time.perf_counter() - tic
    atomic_write_text(out / SUMMARY_NAME, summary_markdown(values, found, budget, seeds, wall))
    return Report(out, found, failed, wall)


def count_findings(reports: dict[int, Report], seeds: list[int]) -> list[Finding]:
    """Each claim with ``holds`` = it holds on every layout where it was measured, and the detail
    "holds on X of N layouts" (None where no layout measured it)."""
    claims: dict[str, dict[int, bool | None]] = {}
    for ls in seeds:
        for f in reports[ls].findings:
            claims.setdefault(f.claim, {})[ls] = f.holds
    out = []
    for claim, by in claims.items():
        measured = [ls for ls, h in by.items() if h is not None]
        held = [ls for ls in measured if by[ls]]
        if not measured:
            out.append(Finding(claim, None, f"not measured on any of {len(seeds)} layouts"))
            continue
        fails = [ls for ls in measured if not by[ls]]
        detail = f"holds on {len(held)} of {len(measured)} layouts"
        if len(measured) < len(seeds):
            detail += f" ({len(seeds) - len(measured)} not measured)"
        if fails:
            detail += "; not on layout seed" + ("s " if len(fails) > 1 else " ") + ", ".join(map(str, fails))
        out.append(Finding(claim, len(held) == len(measured), detail))
    return out


def summary_markdown(
    values: dict, found: list[Finding], budget: Budget, seeds: list[int], wall_s: float
) -> str:
    lines = [
        f"# Paper reproduction over {len(seeds)} layouts (`{budget.name}` budget)",
        "",
        f"Layout seeds {', '.join(map(str, seeds))} (`scenario.layout_seed`), each a whole "
        f"reproduction in `layout<seed>/`; {wall_s / 60:.1f} min in this call.",
        "",
        f"Every entry: mean ± 95% CI (Student t) over layouts x seeds ({len(seeds)} x "
        f"{budget.seeds}); each value the mean of {budget.eval_episodes} evaluation episodes.",
        "",
        "| method | P_t [dBm] | K | runs | episode reward | sum rate [bps/Hz] |",
        "|---|---|---|---|---|---|",
    ]
    for (method, point), v in values.items():
        r, s = v["mean_reward"], v["mean_sum_rate"]
        lines.append(
            f"| {METHODS[method].label} | {point.tx_power_dbm:g} | {point.ris_elements} | "
            f"{len(r)} | {fmt(float(np.mean(r)), ci95_t(r), 0)} | "
            f"{fmt(float(np.mean(s)), ci95_t(s), 3)} |"
        )
    lines += ["", "## The paper's findings over layouts", ""]
    mark = {True: "holds on every layout", False: "does not hold on every layout", None: "not measured"}
    lines += [f"- **{mark[f.holds]}**: {f.claim} — {f.detail}" for f in found]
    return "\n".join(lines) + "\n"
