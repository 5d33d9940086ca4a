"""``reproduce scale``: shared-critic MO-PPO at scale and zero-shot transfer across sizes.

Scale-out (docs/scale.md): I cells on the ``hex`` layout (adjacent cells paired into
CoMP clusters, one edge user per cluster), M aerial RIS, per-entity agents (``power_<i>``,
``uav_<m>``) with one shared actor per agent type and one centralised critic. For every size
point (I, M) of the budget:

* ``mo_ppo`` -- shared-critic MO-PPO trained at the point (through :func:`marl_aris.sweep.run_jobs`,
  resumable) and evaluated from its checkpoint (deterministic actions);
* ``mo_ppo_zero_shot`` -- the checkpoint trained at *another* point evaluated here unchanged (the
  local observations have a fixed size, :mod:`marl_aris.sim.observations`);
* ``closed_form`` (hover, CSI-aware co-phasing, best lambda), ``closed_form_superposed`` (the
  same with ``system.cophase_targets: 2``, the CSI counterpart of ``los_superposed``),
  ``los`` (hover, line-of-sight co-phasing and constant lambdas: no CSI, what MO-PPO sees),
  ``los_edge_users`` (the same along
  ``baseline.los_path: edge_users``: each UAV flies to its assigned edge user),
  ``los_superposed`` (hover, ``system.cophase_targets: 2``: each ARIS superposes its co-phasings
  toward its two nearest edge users) and ``no_ris`` (best lambda), the baselines of
  :mod:`baselines`.

A point's config is the paper config (``configs/paper.yaml``) with ``agents.mode: per_entity``, the
``hex`` layout at I and M, and the paper's obstacle density over the grown area
(:meth:`ScalePoint.overrides`; ``configs/hex8_uav3.yaml`` and ``configs/hex16_uav4.yaml`` are two
such points). Everything else, the training schedule included, is the paper's.

Files in the output folder (every one written atomically):

* ``scale.csv`` -- a row per method, point and seed: method, num_cells, num_uavs, seed,
  sum_rate_per_user (mean R_sum / |U| per slot, bps/Hz), qos_satisfaction (fraction of user-slots
  with R_u > R_u^min), then trained_num_cells / trained_num_uavs (where the policy was trained;
  empty for baselines), num_users, sum_rate, reward (eq.-12 episode reward), safety_violations
  (cancelled moves per episode);
* ``scale.png`` -- both metrics vs the size point, mean and 95% CI over seeds;
* ``scale.md`` -- the tables (mean +- Student-t 95% CI over seeds), the zero-shot transfer result
  and the training time per point;
* ``runs/mo_ppo/<point>/seed<s>`` training runs, ``points/<method>/<point>/...json`` evaluation
  results (reused when their settings match, so a second call recomputes nothing that finished).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - after selecting the backend
import numpy as np  # noqa: E402
import torch  # noqa: E402

from marl_aris.config import Config, load_config  # noqa: E402
from marl_aris.config.learner import LEARNER, SCALE_LEARNER  # noqa: E402
from marl_aris.io import atomic_write, atomic_write_text  # noqa: E402
from marl_aris.policies import Policy  # noqa: E402
from marl_aris.reproduce.figures import DPI, write_csv  # noqa: E402
from marl_aris.reproduce.jobs import run_dir, run_info, train_all  # noqa: E402
from marl_aris.reproduce.paper import Report  # noqa: E402
from marl_aris.reproduce.points import METHODS  # noqa: E402
from marl_aris.reproduce.protocol import cached, evaluate_policy, trained_policy  # noqa: E402
from marl_aris.reproduce.results import result_path  # noqa: E402
from marl_aris.reproduce.tables import Cell, Finding, finding_lines, fmt, run_line, training_cells  # noqa: E402
from marl_aris.run_dir import read_summary  # noqa: E402
from marl_aris.scenario.build import build_layout  # noqa: E402
from marl_aris.seeding import eval_seed  # noqa: E402
from marl_aris.sweep import TrainJob  # noqa: E402

log = logging.getLogger("marl_aris.reproduce")

LAYOUT = "hex"
"""``scenario.layout`` of every size point"""
SCALE_METHODS = {
    "mo_ppo": "MO-PPO (marl_aris, shared critic)",
    "mo_ppo_zero_shot": "MO-PPO zero-shot",
    "closed_form": METHODS["closed_form"].label,
    "closed_form_superposed": METHODS["closed_form_superposed"].label,
    "los": METHODS["los"].label,
    "los_edge_users": METHODS["los_edge_users"].label,
    "los_superposed": METHODS["los_superposed"].label,
    "no_ris": METHODS["no_ris"].label,
}
"""method name of scale.csv -> label"""
BASELINES = ("closed_form", "closed_form_superposed", "los", "los_edge_users", "los_superposed", "no_ris")
"""the baselines evaluated at every point (policies of :data:`~marl_aris.reproduce.points.METHODS`)"""
COLORS = {
    "mo_ppo": "C0",
    "mo_ppo_zero_shot": "C1",
    "closed_form": "C4",
    "closed_form_superposed": "C9",
    "los": "C5",
    "los_edge_users": "C6",
    "los_superposed": "C8",
    "no_ris": "C7",
}
"""one colour per method (the baselines as in the paper figures)"""
RESULT_FORMAT = 1
"""version of the scale result files; bump it when their fields change"""
TRANSFER_GOAL = 0.95
"""the zero-shot policy should keep this share of the sum rate per user of the policy trained at
the target size (our acceptance level, the same fraction as ``reproduce paper``'s quality goal)"""
CSV_NAME, PNG_NAME, SUMMARY_NAME = "scale.csv", "scale.png", "scale.md"
CSV_COLUMNS = (
    "method",
    "num_cells",
    "num_uavs",
    "seed",
    "sum_rate_per_user",
    "qos_satisfaction",
    "trained_num_cells",
    "trained_num_uavs",
    "num_users",
    "sum_rate",
    "reward",
    "safety_violations",
)
"""columns of scale.csv (see the module docstring)"""
FIGSIZE_IN = (10.0, 4.2)
"""width, height of scale.png in inches (two panels)"""


@dataclass(frozen=True)
class ScalePoint:
    """One size: I cells (hex layout) and M aerial RIS."""

    num_cells: int
    """I"""
    num_uavs: int
    """M"""

    @property
    def key(self) -> str:
        """Folder name, e.g. ``hex8_uav3``."""
        return f"{LAYOUT}{self.num_cells}_uav{self.num_uavs}"

    @property
    def label(self) -> str:
        return f"I = {self.num_cells}, M = {self.num_uavs}"

    def overrides(self, base: Config) -> dict:
        """Config overrides that put ``base`` (the paper config) at this size.

        The number of obstacles keeps the base config's density (paper: O = 2 in 150 x 150 m)
        over the area the layout grows to hold the cells; agent-id features stay off (they would
        tie the observation size to I and M and break transfer); the learner is the package's
        at scale (:data:`~marl_aris.config.learner.LEARNER` and
        :data:`~marl_aris.config.learner.SCALE_LEARNER`).
        """
        size = {
            "scenario.layout": LAYOUT,
            "scenario.num_cells": self.num_cells,
            "scenario.num_uavs": self.num_uavs,
            "agents.mode": "per_entity",
            "agents.agent_id_features": False,
            **LEARNER,
            **SCALE_LEARNER,
        }
        grown = build_layout(load_config(base, {**size, "scenario.num_obstacles": 0}).scenario)
        density = base.scenario.num_obstacles / base.scenario.area_m**2
        return {**size, "scenario.num_obstacles": round(density * grown.area_m**2)}


TRANSFER = (ScalePoint(8, 3), ScalePoint(16, 4))
"""the headline zero-shot transfer: trained at hex 8 cells / 3 ARIS, evaluated at 16 / 4"""


@dataclass(frozen=True)
class ScaleBudget:
    """How much ``reproduce scale`` runs."""

    name: str
    """``full`` or ``quick``"""
    seeds: int
    """seeds per method and point (training seed s, evaluation seed
    :func:`~marl_aris.seeding.eval_seed` of s)"""
    train_episodes: int
    """training episodes of every MO-PPO run (``train.episodes``)"""
    eval_episodes: int
    """evaluation episodes per method, point and seed"""
    points: tuple[ScalePoint, ...]
    """sizes where the baselines are evaluated (and the x axis of the figure)"""
    trained: tuple[ScalePoint, ...]
    """sizes where MO-PPO is trained; each checkpoint is also evaluated at the other trained
    sizes (zero-shot)"""

    def transfers(self) -> list[tuple[ScalePoint, ScalePoint]]:
        """Every (trained at, evaluated at) pair of distinct trained sizes."""
        return [(a, b) for a in self.trained for b in self.trained if a != b]

    def headline(self) -> tuple[ScalePoint, ScalePoint] | None:
        """The transfer the summary reports first: :data:`TRANSFER` when the budget trains both
        sizes, else its first transfer (None with fewer than two trained sizes)."""
        pairs = self.transfers()
        return TRANSFER if TRANSFER in pairs else (pairs[0] if pairs else None)


FULL = ScaleBudget(
    name="full",
    seeds=3,
    train_episodes=750,
    eval_episodes=20,
    points=(ScalePoint(4, 2), *TRANSFER),
    trained=(ScalePoint(4, 2), *TRANSFER),
)
"""three sizes, all trained with the paper's N = 750 episodes and 3 seeds (9 training runs of
about 3, 5 and 8 min on one core of the development machine: some 50 min of CPU time, two runs at
a time on 2 cores), 20 evaluation episodes per seed (the baselines' exact lambda search costs
about 6 s per episode at 16 cells: some 30 min for all baseline cells, both closed forms
included), every checkpoint also
evaluated zero-shot at the two other sizes; about 45-60 min on 2 cores"""
QUICK = ScaleBudget(
    name="quick",
    seeds=2,
    train_episodes=200,
    eval_episodes=5,
    points=(ScalePoint(4, 2), *TRANSFER),
    trained=TRANSFER,
)
"""about 10-15 minutes on 2 cores: 2 seeds, MO-PPO trained for 200 episodes only at the two
transfer sizes (4 runs of about 1 and 2 min, two at a time), the baselines at three sizes
with 5 evaluation episodes per seed (1,250 slots of i.i.d. fading each)"""
BUDGETS = {b.name: b for b in (FULL, QUICK)}
"""budgets by name"""


# ---------------------------------------------------------------------------------------------
# configs, training jobs and evaluation results
# ---------------------------------------------------------------------------------------------


def scale_config(base: Config, point: ScalePoint, budget: ScaleBudget, seed: int = 0) -> Config:
    """The config of a point: training run ``seed``'s, and (seed 0) what baselines run on."""
    return load_config(
        base, {**point.overrides(base), "train.episodes": budget.train_episodes, "train.seed": seed}
    )


def training_jobs(base: Config, budget: ScaleBudget, out: Path, device: str) -> list[TrainJob]:
    """One MO-PPO run per trained point and seed, largest sizes first (they take longest, so
    the pool of workers ends together)."""
    order = sorted(budget.trained, key=lambda p: -p.num_cells * p.num_uavs)
    return [
        TrainJob(
            f"mo_ppo_{p.key}_seed{s}",
            scale_config(base, p, budget, s),
            run_dir(out, "mo_ppo", p, s),
            {"method": "mo_ppo", "num_cells": p.num_cells, "num_uavs": p.num_uavs},
            device,
        )
        for p in order
        for s in range(budget.seeds)
    ]


def evaluate(
    base: Config,
    method: str,
    point: ScalePoint,
    seed: int,
    budget: ScaleBudget,
    out: Path,
    device: str | torch.device = "cpu",
    trained_at: ScalePoint | None = None,
) -> dict | None:
    """The stored or freshly computed evaluation of one method at one point and seed.

    Args:
        method: ``mo_ppo`` (``trained_at`` is the point itself), ``mo_ppo_zero_shot``
            (``trained_at``: another point) or a baseline.

    Returns:
        :func:`~marl_aris.evaluation.summarize`'s dict plus ``num_users``, ``sum_rate_per_user``,
        ``qos_satisfaction`` and the settings; None when the training run has not finished.
    """
    trained = method in ("mo_ppo", "mo_ppo_zero_shot")
    source = (trained_at or point) if trained else None
    settings = {
        "format": RESULT_FORMAT,
        "method": method,
        "point": point.key,
        "trained_at": source.key if source else None,
        "seed": seed,
        "eval_seed": eval_seed(seed),
        "eval_episodes": budget.eval_episodes,
        "train_episodes": budget.train_episodes if trained else None,
    }
    path = result_path(out, method, point, seed, trained_at if method == "mo_ppo_zero_shot" else None)

    rdir = run_dir(out, "mo_ppo", source, seed) if source is not None else None

    def compute() -> dict | None:
        cfg = scale_config(base, point, budget)
        if rdir is not None:
            # the actors, acting at `point`
            trained = trained_policy(rdir, cfg)
            if trained is None:
                return None
            policy: Policy = trained[1]
        else:
            policy = METHODS[method].policy(seed)
        tic = time.perf_counter()
        stats, summary = evaluate_policy(cfg, policy, method, seed, budget.eval_episodes, device)
        users = len(stats.user_names)
        result = {
            **summary,
            "num_users": users,
            "sum_rate_per_user": summary["mean_sum_rate"] / users,
            "qos_satisfaction": 1.0 - summary["qos_violation_rate"],
        }
        log.info(
            "%s at %s%s seed %d: %.3f bps/Hz per user, QoS %.3f (%.1f s)",
            method,
            point.key,
            f" (trained at {source.key})" if source else "",
            seed,
            result["sum_rate_per_user"],
            result["qos_satisfaction"],
            time.perf_counter() - tic,
        )
        return result

    return cached(path, settings, compute, run=rdir)


ScaleCells = dict[tuple[str, ScalePoint, ScalePoint | None], Cell]
"""(method, evaluated at, trained at or None) -> the results over seeds"""


def collect(base: Config, budget: ScaleBudget, out: Path, device: torch.device, trained: bool) -> ScaleCells:
    """Evaluate (or load) the baselines (``trained=False``) or the MO-PPO checkpoints."""
    wanted: list[tuple[str, ScalePoint, ScalePoint | None]]
    if trained:
        wanted = [("mo_ppo", p, p) for p in budget.trained]
        wanted += [("mo_ppo_zero_shot", b, a) for a, b in budget.transfers()]
    else:
        wanted = [(m, p, None) for p in budget.points for m in BASELINES]
    cells: ScaleCells = {}
    for method, point, source in wanted:
        cell = cells.setdefault((method, point, source), Cell(method, point))  # type: ignore[arg-type]
        for seed in range(budget.seeds):
            res = evaluate(base, method, point, seed, budget, out, device, source)
            if res is None:
                cell.missing += 1
            else:
                cell.results.append(res)
    return cells


# ---------------------------------------------------------------------------------------------
# scale.csv, scale.png, scale.md
# ---------------------------------------------------------------------------------------------


def write_scale_csv(out: Path, cells: ScaleCells) -> None:
    """``scale.csv``: a row per method, point, (training point) and seed."""
    rows = []
    for (method, point, source), cell in cells.items():
        for r in cell.results:
            rows.append(
                (
                    method,
                    point.num_cells,
                    point.num_uavs,
                    r["settings"]["seed"],
                    r["sum_rate_per_user"],
                    r["qos_satisfaction"],
                    source.num_cells if source else "",
                    source.num_uavs if source else "",
                    r["num_users"],
                    r["mean_sum_rate"],
                    r["mean_reward"],
                    r["safety_violations"],
                )
            )
    write_csv(out / CSV_NAME, CSV_COLUMNS, rows)


def plot(out: Path, cells: ScaleCells, budget: ScaleBudget) -> None:
    """``scale.png``: sum rate per user and QoS satisfaction vs size, 95% CI error bars."""
    fig, axes = plt.subplots(1, 2, figsize=FIGSIZE_IN)
    x_of = {p: i for i, p in enumerate(budget.points)}
    for ax, key, ylabel in (
        (axes[0], "sum_rate_per_user", "sum rate per user [bps/Hz]"),
        (axes[1], "qos_satisfaction", "QoS satisfaction (share of user-slots)"),
    ):
        series: dict[str, list[tuple[float, float, float]]] = {}
        for (method, point, source), cell in cells.items():
            if not cell.results or point not in x_of:
                continue
            label = SCALE_METHODS[method]
            if method == "mo_ppo_zero_shot":
                label += f" (trained at {source.label})"
            series.setdefault((method, label), []).append((x_of[point], *cell.stat(key)))
        markers = iter("sDv^P")
        for (method, label), pts in series.items():
            pts.sort()
            xs, ys, cis = (np.array(v) for v in zip(*pts))
            zero_shot = method == "mo_ppo_zero_shot"
            ax.errorbar(
                xs + (0.08 if zero_shot else 0.0),
                ys,
                yerr=np.nan_to_num(cis),
                color=COLORS[method],
                capsize=3,
                label=label,
                ms=6 if zero_shot else 4,
                marker=next(markers) if zero_shot else "o",
                ls="none" if zero_shot else "-",
            )
        ax.set_xticks(range(len(budget.points)), [p.label for p in budget.points])
        ax.set_xlabel(f"size: I cells ({LAYOUT} layout), M aerial RIS")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Scale-out ({budget.name} budget): mean and 95% CI over {budget.seeds} seeds")
    fig.tight_layout()
    atomic_write(out / PNG_NAME, lambda tmp: fig.savefig(tmp, dpi=DPI, format="png"))
    plt.close(fig)


def _entry(cells: ScaleCells, key: tuple, metric: str, digits: int) -> str:
    c = cells.get(key)
    if c is None:
        return "—"
    return fmt(*c.stat(metric), digits) if c.results else "failed"


def findings(cells: ScaleCells, budget: ScaleBudget) -> list[Finding]:
    """What the data say: MO-PPO against the baselines at each trained size, and transfer."""
    out = []
    compared = (
        ("sum_rate_per_user", "sum rate per user", 3, " bps/Hz"),
        ("mean_reward", "episode reward (eq. 12, the objective it is trained on)", 0, ""),
    )
    for p in budget.trained:
        mo = cells.get(("mo_ppo", p, p))
        for ref in BASELINES:
            c = cells.get((ref, p, None))
            for key, what, digits, unit in compared:
                claim = f"MO-PPO beats {SCALE_METHODS[ref]} in {what} at {p.label}"
                if not (mo and mo.results and c and c.results):
                    out.append(Finding(claim, None, "not run"))
                    continue
                a, b = mo.stat(key), c.stat(key)
                out.append(Finding(claim, a[0] > b[0], f"{fmt(*a, digits)} vs {fmt(*b, digits)}{unit}"))
    metric = "sum_rate_per_user"
    if budget.headline() is None:
        return out
    src, dst = budget.headline()
    zs, tr = cells.get(("mo_ppo_zero_shot", dst, src)), cells.get(("mo_ppo", dst, dst))
    claim = (
        f"the {src.label} checkpoint keeps >= {TRANSFER_GOAL:.0%} of the sum rate per user "
        f"of the policy trained at {dst.label}, zero-shot"
    )
    if zs and zs.results and tr and tr.results:
        r = zs.mean(metric) / tr.mean(metric)
        out.append(
            Finding(
                claim,
                r >= TRANSFER_GOAL,
                f"{r:.1%} ({fmt(*zs.stat(metric), 3)} vs {fmt(*tr.stat(metric), 3)} bps/Hz)",
            )
        )
    else:
        out.append(Finding(claim, None, "not run"))
    return out


def transfer_section(cells: ScaleCells, budget: ScaleBudget) -> list[str]:
    """The zero-shot part of ``scale.md``: the headline transfer next to the policy trained at
    the target and the baselines there, then every checkpoint at every trained size."""
    if budget.headline() is None:
        return ["## Zero-shot transfer", "", "Not measured: the budget trains fewer than two sizes."]
    src, dst = budget.headline()
    lines = [
        f"## Zero-shot transfer: trained at {src.label}, evaluated at {dst.label}",
        "",
        f"| policy at {dst.label} | sum rate per user [bps/Hz] | QoS satisfaction | "
        "episode reward | safety violations / episode |",
        "|---|---|---|---|---|",
    ]
    metrics = (
        ("sum_rate_per_user", 3),
        ("qos_satisfaction", 3),
        ("mean_reward", 0),
        ("safety_violations", 1),
    )
    for label, key in (
        (f"MO-PPO trained at {dst.label}", ("mo_ppo", dst, dst)),
        (f"MO-PPO trained at {src.label}, zero-shot", ("mo_ppo_zero_shot", dst, src)),
        *((SCALE_METHODS[b], (b, dst, None)) for b in BASELINES),
    ):
        lines.append(f"| {label} | " + " | ".join(_entry(cells, key, m, d) for m, d in metrics) + " |")
    lines += [
        "",
        "Every trained checkpoint at every trained size (sum rate per user, bps/Hz; the "
        "diagonal is the policy trained there):",
        "",
        "| trained at \\ evaluated at | " + " | ".join(p.label for p in budget.trained) + " |",
        "|---" * (len(budget.trained) + 1) + "|",
    ]
    for a in budget.trained:
        lines.append(
            f"| {a.label} | "
            + " | ".join(
                _entry(
                    cells, ("mo_ppo", b, b) if a == b else ("mo_ppo_zero_shot", b, a), "sum_rate_per_user", 3
                )
                for b in budget.trained
            )
            + " |"
        )
    return lines


def summary_markdown(
    cells: ScaleCells,
    budget: ScaleBudget,
    found: list[Finding],
    training: dict[ScalePoint, list[dict]],
    info: dict,
) -> str:
    """The text of ``scale.md``."""
    cols = list(budget.points)
    head = "| method | " + " | ".join(p.label for p in cols) + " |"
    rule = "|---" * (len(cols) + 1) + "|"
    lines = [
        f"# Scale-out: shared-critic MO-PPO vs closed form, LOS and no RIS (`{budget.name}` budget)",
        "",
        f"{run_line(info)} Layout `{LAYOUT}`, per-entity agents, the paper's config otherwise; MO-PPO: "
        f"{budget.train_episodes} training episodes per run.",
        "",
        f"Every entry: mean ± 95% CI over {budget.seeds} seeds (Student t); each seed: the mean of "
        f"{budget.eval_episodes} evaluation episodes (deterministic actions for MO-PPO; the same "
        "evaluation fading for every method of a seed).",
        "",
    ]
    for metric, title, digits in (
        ("sum_rate_per_user", "Sum rate per user [bps/Hz]", 3),
        ("qos_satisfaction", "QoS satisfaction (share of user-slots with R_u > R_u^min)", 3),
        ("mean_reward", "Episode reward (eq. 12 summed over T slots)", 0),
    ):
        lines += [f"## {title}", "", head, rule]
        for m in ("mo_ppo", *BASELINES):
            keys = [(m, p, p if m == "mo_ppo" else None) for p in cols]
            entries = [_entry(cells, k, metric, digits) for k in keys]
            lines.append(f"| {SCALE_METHODS[m]} | " + " | ".join(entries) + " |")
        for a, b in budget.transfers():
            if b in cols:
                lines.append(
                    f"| {SCALE_METHODS['mo_ppo_zero_shot']}, trained at {a.label} | "
                    + " | ".join(
                        _entry(cells, ("mo_ppo_zero_shot", b, a), metric, digits) if p == b else ""
                        for p in cols
                    )
                    + " |"
                )
        lines.append("")
    lines += transfer_section(cells, budget)
    lines += [
        "",
        "## Training",
        "",
        "| size | users | runs | wall time per run [min] | env-steps/s | training reward, "
        "first / last tenth |",
        "|---|---|---|---|---|---|",
    ]
    for p in budget.trained:
        runs = training.get(p, [])
        c = cells.get(("mo_ppo", p, p))
        users = c.results[0]["num_users"] if c and c.results else "—"
        if not runs:
            lines.append(f"| {p.label} | {users} | 0 | — | — | — |")
            continue
        wall, rewards = training_cells(runs)
        sps = np.mean([r["train_env_steps_per_s"] for r in runs])
        lines.append(f"| {p.label} | {users} | {len(runs)} | {wall} | {sps:,.0f} | {rewards} |")
    lines += ["", "## Findings", ""]
    lines += finding_lines(found)
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# the target
# ---------------------------------------------------------------------------------------------


def training_summaries(out: Path, budget: ScaleBudget) -> dict[ScalePoint, list[dict]]:
    """``summary.json`` of every finished training run, by point."""
    found: dict[ScalePoint, list[dict]] = {}
    for p in budget.trained:
        for s in range(budget.seeds):
            summary = read_summary(run_dir(out, "mo_ppo", p, s))
            if summary is not None:
                found.setdefault(p, []).append(summary)
    return found


def reproduce_scale(
    out: str | Path,
    budget: ScaleBudget,
    base: Config,
    device: torch.device,
    backend: str = "local",
    workers: int | None = None,
) -> Report:
    """Run (or resume) the scale-out study into ``out`` and write its files.

    Order of work, each step resumable: the baselines at every point and seed; every MO-PPO
    training run (:func:`~marl_aris.reproduce.jobs.train_all`, skipping finished runs); the
    checkpoints at their own and (zero-shot) the other trained points; then the files.

    Args:
        out: output folder.
        budget: :data:`FULL` or :data:`QUICK` (or a smaller one in tests).
        base: the paper config every point starts from.
        device: torch device of evaluation and training.
        backend, workers: of :func:`marl_aris.sweep.run_jobs` for the training runs.
    """
    out = Path(out)
    tic = time.perf_counter()
    cells = collect(base, budget, out, device, trained=False)
    jobs = training_jobs(base, budget, out, device.type)
    log.info("%d training runs (%d episodes each)", len(jobs), budget.train_episodes)
    results = train_all(jobs, backend, workers)
    cells.update(collect(base, budget, out, device, trained=True))
    write_scale_csv(out, cells)
    plot(out, cells, budget)
    found = findings(cells, budget)
    info, failed = run_info(results, tic)
    atomic_write_text(
        out / SUMMARY_NAME, summary_markdown(cells, budget, found, training_summaries(out, budget), info)
    )
    return Report(out, found, failed, info["wall_s"])
