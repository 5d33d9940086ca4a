"""``reproduce robustness``: the learned policy against CSI-based optimisation as CSI degrades and
users move (beyond the paper: imperfect CSI is the paper's future work, its users stand still).

Two sizes: the paper's (I = 2, M = 1, the joint agent) and the scale-out ``hex`` point with
I = 8 cells and M = 3 ARIS (per-entity agents, :class:`~marl_aris.reproduce.scale.ScalePoint`).
Two axes, one at a time from the paper's setting (perfect CSI, standing users):

* the NMSE of the CSI that closed form and no RIS optimise on (``channel.csi_nmse_db``, from
  perfect to -5 dB), users standing;
* the users' speed (``scenario.user_mobility: random_walk``, ``scenario.user_speed_mps``, 0 = the
  paper's standing users), perfect CSI.

Methods, all on the same evaluation episodes of a seed (common random numbers):

* ``mo_ppo`` -- the package's learner (:data:`~marl_aris.config.learner.LEARNER` on the paper
  config, ``configs/default.yaml``; at hex 8/3 with the scale-out study's per-entity agents),
  **trained once per size and user speed** (moving users add their positions to the global
  state, so a policy trained on standing users does not fit), and evaluated at every NMSE with the
  same checkpoint: it sees no CSI and its rates are those of the true channel, so the NMSE cannot
  change what it does (its rows are equal along the CSI axis, exactly);
* ``los`` (no CSI), ``closed_form`` and ``no_ris`` (both optimise on the estimate), the baselines of
  :mod:`baselines`.

Files in the output folder (every one written atomically):

* ``robustness.csv`` -- a row per method, size, setting and seed: method, size, csi_nmse_db
  (empty: perfect CSI), user_speed_mps, seed, reward (eq.-12 episode reward), sum_rate (mean
  R_sum per slot, bps/Hz), qos_violation_rate;
* ``robustness.png`` -- episode reward and sum rate against each axis, one row per size, mean and
  95% CI over seeds;
* ``robustness.md`` -- the tables (mean ± Student-t 95% CI over seeds) and where learning
  overtakes CSI-based optimisation, if it does;
* ``runs/mo_ppo/<size>/v<speed>/seed<s>`` training runs, ``points/<method>/<size>/<setting>/...``
  evaluation results (reused when their settings match: a second call recomputes nothing that
  finished).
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
from marl_aris.config.learner import LEARNER  # noqa: E402
from marl_aris.io import atomic_write, atomic_write_text  # noqa: E402
from marl_aris.policies import Policy  # noqa: E402
from marl_aris.reproduce.figures import DPI, write_csv  # noqa: E402
from marl_aris.reproduce.jobs import run_info, train_all  # noqa: E402
from marl_aris.reproduce.paper import Report  # noqa: E402
from marl_aris.reproduce.points import METHODS  # noqa: E402
from marl_aris.reproduce.protocol import cached, evaluate_policy, trained_policy  # noqa: E402
from marl_aris.reproduce.results import POINTS_DIR  # noqa: E402
from marl_aris.reproduce.scale import ScalePoint  # noqa: E402
from marl_aris.reproduce.tables import Finding, fmt, run_line  # noqa: E402
from marl_aris.seeding import eval_seed  # noqa: E402
from marl_aris.sweep import TrainJob  # noqa: E402
from marl_aris.sweep.aggregate import ci95_t  # noqa: E402

log = logging.getLogger("marl_aris.reproduce")

LEARNED = "mo_ppo"
BASELINES = ("los", "closed_form", "no_ris")
"""the baselines at every size and setting (policies of :data:`~marl_aris.reproduce.points.METHODS`)"""
CSI_BASELINES = ("closed_form", "no_ris")
"""the baselines that optimise on (estimated) CSI: what learning has to overtake"""
LABELS = {LEARNED: "MO-PPO (marl_aris learner)", **{m: METHODS[m].label for m in BASELINES}}
COLORS = {LEARNED: "C0", "los": "C5", "closed_form": "C4", "no_ris": "C7"}
RESULT_FORMAT = 1
"""version of the robustness result files; bump it when their fields change"""
CSV_NAME, PNG_NAME, SUMMARY_NAME = "robustness.csv", "robustness.png", "robustness.md"
CSV_COLUMNS = (
    "method",
    "size",
    "csi_nmse_db",
    "user_speed_mps",
    "seed",
    "reward",
    "sum_rate",
    "qos_violation_rate",
)
"""columns of robustness.csv (see the module docstring)"""


@dataclass(frozen=True)
class Size:
    """One network size of the study."""

    key: str
    """folder name: ``paper`` or ``hex8_uav3``"""
    label: str
    scale_point: ScalePoint | None = None
    """the scale-out point (None: the paper's scenario with the joint agent)"""

    def overrides(self, base: Config) -> dict:
        """Config overrides that put the paper config at this size with the marl_aris learner."""
        if self.scale_point is None:
            return dict(LEARNER)  # configs/default.yaml
        return self.scale_point.overrides(base)  # per-entity agents, LEARNER, grown area


SIZES = {
    s.key: s
    for s in (Size("paper", "paper (I = 2, M = 1)"), Size("hex8_uav3", "hex I = 8, M = 3", ScalePoint(8, 3)))
}
"""the sizes by key"""


@dataclass(frozen=True)
class Setting:
    """One point of an axis: the CSI NMSE of the CSI-aware methods and the users' speed."""

    csi_nmse_db: float | None
    """``channel.csi_nmse_db`` (None: perfect CSI)"""
    speed_mps: float
    """``scenario.user_speed_mps`` (0: standing users, ``user_mobility: none``)"""

    @property
    def key(self) -> str:
        csi = "perfect" if self.csi_nmse_db is None else f"{self.csi_nmse_db:g}dB"
        return f"csi_{csi}_v{self.speed_mps:g}"

    @property
    def overrides(self) -> dict:
        moving = self.speed_mps > 0
        return {
            "channel.csi_nmse_db": self.csi_nmse_db,
            "scenario.user_mobility": "random_walk" if moving else "none",
            **({"scenario.user_speed_mps": self.speed_mps} if moving else {}),
        }


@dataclass(frozen=True)
class RobustnessBudget:
    """How much ``reproduce robustness`` runs."""

    name: str
    """``full`` or ``quick``"""
    seeds: int
    """seeds per method, size and setting (training seed s, evaluation seed
    :func:`~marl_aris.seeding.eval_seed` of s)"""
    train_episodes: int
    """training episodes of every MO-PPO run (``train.episodes``)"""
    eval_episodes: int
    """evaluation episodes per method, size, setting and seed"""
    sizes: tuple[str, ...]
    """keys of :data:`SIZES`"""
    csi_nmse_db: tuple[float | None, ...]
    """the CSI axis (users standing), None = perfect first"""
    speeds_mps: tuple[float, ...]
    """the speed axis (perfect CSI), 0 = standing first"""

    def settings(self) -> list[Setting]:
        """Every setting: the CSI axis at speed 0, then the speed axis at perfect CSI."""
        out = [Setting(e, 0.0) for e in self.csi_nmse_db]
        out += [Setting(None, v) for v in self.speeds_mps if Setting(None, v) not in out]
        return out


FULL = RobustnessBudget(
    name="full",
    seeds=3,
    train_episodes=750,
    eval_episodes=20,
    sizes=("paper", "hex8_uav3"),
    csi_nmse_db=(None, -20.0, -15.0, -10.0, -5.0),
    speeds_mps=(0.0, 1.0, 2.0, 4.0),
)
"""the paper's N = 750 training episodes, 3 seeds, five CSI qualities and four speeds (24 training
runs: 2 sizes x 4 speeds x 3 seeds; about an hour or two on 2 cores)"""
QUICK = RobustnessBudget(
    name="quick",
    seeds=2,
    train_episodes=150,
    eval_episodes=3,
    sizes=("paper", "hex8_uav3"),
    csi_nmse_db=(None, -10.0, -5.0),
    speeds_mps=(0.0, 3.0),
)
"""budgeted for under 15 minutes on 2 cores: 2 seeds, MO-PPO trained for 150 episodes per size
and speed (8 runs, two at a time), three CSI qualities and two speeds, 3 evaluation episodes per
seed"""
BUDGETS = {b.name: b for b in (FULL, QUICK)}
"""budgets by name"""


# ---------------------------------------------------------------------------------------------
# configs, training jobs and evaluation results
# ---------------------------------------------------------------------------------------------


def robustness_config(
    base: Config, size: Size, setting: Setting, budget: RobustnessBudget, seed: int = 0
) -> Config:
    """The config of a size and setting (training run ``seed``'s; seed 0 for evaluation)."""
    return load_config(
        base,
        {
            **size.overrides(base),
            **setting.overrides,
            "train.episodes": budget.train_episodes,
            "train.seed": seed,
        },
    )


def run_dir(out: Path, size: Size, speed_mps: float, seed: int) -> Path:
    """The run folder of the learner trained at ``size`` with users at ``speed_mps``."""
    return out / "runs" / LEARNED / size.key / f"v{speed_mps:g}" / f"seed{seed}"


def training_jobs(base: Config, budget: RobustnessBudget, out: Path, device: str) -> list[TrainJob]:
    """One run per size, speed and seed (perfect CSI: the learner never sees CSI), the larger
    size first (it takes longest, so the pool of workers ends together)."""
    jobs = []
    for key in sorted(budget.sizes, key=lambda k: SIZES[k].scale_point is None):
        size = SIZES[key]
        for v in budget.speeds_mps:
            for s in range(budget.seeds):
                cfg = robustness_config(base, size, Setting(None, v), budget, s)
                jobs.append(
                    TrainJob(
                        f"{LEARNED}_{size.key}_v{v:g}_seed{s}",
                        cfg,
                        run_dir(out, size, v, s),
                        {"method": LEARNED, "size": size.key, "user_speed_mps": v},
                        device,
                    )
                )
    return jobs


def result_path(out: Path, method: str, size: Size, setting: Setting, seed: int) -> Path:
    return out / POINTS_DIR / method / size.key / setting.key / f"seed{seed}.json"


def evaluate(
    base: Config,
    method: str,
    size: Size,
    setting: Setting,
    seed: int,
    budget: RobustnessBudget,
    out: Path,
    device: str | torch.device = "cpu",
) -> dict | None:
    """The stored or freshly computed evaluation of one method, size, setting and seed (None when
    the learner's training run has not finished)."""
    settings = {
        "format": RESULT_FORMAT,
        "method": method,
        "size": size.key,
        "setting": setting.key,
        "seed": seed,
        "eval_seed": eval_seed(seed),
        "eval_episodes": budget.eval_episodes,
        "train_episodes": budget.train_episodes if method == LEARNED else None,
    }

    rdir = run_dir(out, size, setting.speed_mps, seed) if method == LEARNED else None

    def compute() -> dict | None:
        cfg = robustness_config(base, size, setting, budget)
        if rdir is not None:
            trained = trained_policy(rdir, cfg)
            if trained is None:
                return None
            policy: Policy = trained[1]
        else:
            policy = METHODS[method].policy(seed)
        tic = time.perf_counter()
        summary = evaluate_policy(cfg, policy, method, seed, budget.eval_episodes, device)[1]
        log.info(
            "%s %s %s seed %d: reward %.1f, sum rate %.3f (%.1f s)",
            method,
            size.key,
            setting.key,
            seed,
            summary["mean_reward"],
            summary["mean_sum_rate"],
            time.perf_counter() - tic,
        )
        return summary

    return cached(result_path(out, method, size, setting, seed), settings, compute, run=rdir)


Key = tuple[str, str, Setting]
"""(method, size key, setting)"""


@dataclass
class Cell:
    """The results of one method at one size and setting, one per finished seed."""

    results: list[dict]
    missing: int = 0

    def stat(self, key: str) -> tuple[float, float]:
        """Mean over seeds and 95% CI half-width (NaN without results / with one seed)."""
        v = [float(r[key]) for r in self.results]
        if not v:
            return float("nan"), float("nan")
        return float(np.mean(v)), ci95_t(v)


def collect(
    base: Config, budget: RobustnessBudget, out: Path, device: torch.device, methods: tuple[str, ...]
) -> dict[Key, Cell]:
    """Evaluate (or load) ``methods`` at every size and setting."""
    cells: dict[Key, Cell] = {}
    for key in budget.sizes:
        for setting in budget.settings():
            for method in methods:
                cell = cells.setdefault((method, key, setting), Cell([]))
                for seed in range(budget.seeds):
                    res = evaluate(base, method, SIZES[key], setting, seed, budget, out, device)
                    if res is None:
                        cell.missing += 1
                    else:
                        cell.results.append(res)
    return cells


# ---------------------------------------------------------------------------------------------
# robustness.csv, robustness.png, robustness.md
# ---------------------------------------------------------------------------------------------


def write_robustness_csv(out: Path, cells: dict[Key, Cell]) -> None:
    rows = []
    for (method, size, setting), cell in cells.items():
        for r in cell.results:
            rows.append(
                (
                    method,
                    size,
                    "" if setting.csi_nmse_db is None else setting.csi_nmse_db,
                    setting.speed_mps,
                    r["settings"]["seed"],
                    r["mean_reward"],
                    r["mean_sum_rate"],
                    r["qos_violation_rate"],
                )
            )
    write_csv(out / CSV_NAME, CSV_COLUMNS, rows)


def _axes(budget: RobustnessBudget) -> list[tuple[str, list[Setting], list[str]]]:
    """The two axes: (title, settings in order, tick labels)."""
    csi = [Setting(e, 0.0) for e in budget.csi_nmse_db]
    speed = [Setting(None, v) for v in budget.speeds_mps]
    return [
        (
            "CSI NMSE of closed form / no RIS [dB] (users standing)",
            csi,
            ["perfect" if s.csi_nmse_db is None else f"{s.csi_nmse_db:g}" for s in csi],
        ),
        ("user speed [m/s] (perfect CSI)", speed, [f"{s.speed_mps:g}" for s in speed]),
    ]


def plot(out: Path, cells: dict[Key, Cell], budget: RobustnessBudget) -> None:
    """``robustness.png``: rows = sizes, columns = (reward, sum rate) x (CSI axis, speed axis)."""
    axes_def = _axes(budget)
    rows = len(budget.sizes)
    fig, axes = plt.subplots(rows, 4, figsize=(16.0, 3.6 * rows), squeeze=False)
    for r, key in enumerate(budget.sizes):
        for c, (metric, ylabel) in enumerate(
            (("mean_reward", "episode reward"), ("mean_sum_rate", "sum rate [bps/Hz]"))
        ):
            for a, (title, settings, ticks) in enumerate(axes_def):
                ax = axes[r, 2 * c + a]
                for method in (LEARNED, *BASELINES):
                    stats = [
                        cells[(method, key, s)].stat(metric)
                        if (method, key, s) in cells
                        else (np.nan, np.nan)
                        for s in settings
                    ]
                    ys, cis = (np.array(v) for v in zip(*stats))
                    ax.errorbar(
                        range(len(settings)),
                        ys,
                        yerr=np.nan_to_num(cis),
                        marker="o",
                        capsize=3,
                        color=COLORS[method],
                        label=LABELS[method],
                    )
                ax.set_xticks(range(len(settings)), ticks)
                ax.set_xlabel(title, fontsize=8)
                ax.set_ylabel(ylabel)
                ax.set_title(SIZES[key].label, fontsize=9)
                ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"Robustness ({budget.name} budget): mean and 95% CI over {budget.seeds} seeds")
    fig.tight_layout()
    atomic_write(out / PNG_NAME, lambda tmp: fig.savefig(tmp, dpi=DPI, format="png"))
    plt.close(fig)


def overtakes(cells: dict[Key, Cell], budget: RobustnessBudget) -> list[Finding]:
    """Per size, axis and CSI-based baseline: where the learner's mean episode reward rises above
    the baseline's (``holds`` at the first setting of the axis where it does, and there on)."""
    found = []
    for key in budget.sizes:
        for title, settings, ticks in _axes(budget):
            axis = title.split(" [")[0].split(" (")[0]
            for ref in (*CSI_BASELINES, "los"):
                claim = (
                    f"{SIZES[key].label}: {LABELS[LEARNED]} overtakes {LABELS[ref]} in "
                    f"episode reward along {axis}"
                )
                pairs = [
                    (t, cells.get((LEARNED, key, s)), cells.get((ref, key, s)))
                    for s, t in zip(settings, ticks)
                ]
                if not all(a and a.results and b and b.results for _, a, b in pairs):
                    found.append(Finding(claim, None, "not run"))
                    continue
                ahead = [a.stat("mean_reward")[0] > b.stat("mean_reward")[0] for _, a, b in pairs]
                detail = ", ".join(
                    f"{t}: {a.stat('mean_reward')[0]:,.0f} vs {b.stat('mean_reward')[0]:,.0f}"
                    for t, a, b in pairs
                )
                if all(ahead):
                    where = "everywhere"
                elif not any(ahead):
                    where = "nowhere"
                else:
                    first = ahead.index(True)
                    where = (
                        f"from {pairs[first][0]}"
                        if all(ahead[first:])
                        else "at " + ", ".join(t for (t, _, _), h in zip(pairs, ahead) if h)
                    )
                found.append(Finding(claim, any(ahead), f"{where} ({detail})"))
    return found


def summary_markdown(
    cells: dict[Key, Cell], budget: RobustnessBudget, found: list[Finding], info: dict
) -> str:
    lines = [
        f"# Robustness: learning vs CSI-based optimisation (`{budget.name}` budget)",
        "",
        run_line(info),
        "",
        f"{LABELS[LEARNED]}: trained once per size and user speed ({budget.train_episodes} "
        "episodes, perfect CSI, which it never sees) and evaluated with that checkpoint at every "
        "CSI quality: its numbers along the CSI axis are the same policy on the same episodes. "
        "Closed form and no RIS optimise phases and lambda on the estimate "
        "(`channel.csi_nmse_db`); LOS co-phasing uses positions only. Moving users: "
        "`scenario.user_mobility: random_walk` at the speed given, 1 s slots.",
        "",
        f"Every entry: mean ± 95% CI over {budget.seeds} seeds (Student t); each seed: the mean "
        f"of {budget.eval_episodes} evaluation episodes, the same fading and walks for every "
        "method of a seed.",
        "",
    ]
    for key in budget.sizes:
        for metric, what, digits in (
            ("mean_reward", "episode reward (eq. 12)", 0),
            ("mean_sum_rate", "sum rate [bps/Hz]", 2),
        ):
            for title, settings, ticks in _axes(budget):
                lines += [
                    f"## {SIZES[key].label}: {what} vs {title}",
                    "",
                    "| method | " + " | ".join(ticks) + " |",
                    "|---" * (len(ticks) + 1) + "|",
                ]
                for method in (LEARNED, *BASELINES):
                    entries = []
                    for s in settings:
                        c = cells.get((method, key, s))
                        entries.append(
                            "—" if c is None else fmt(*c.stat(metric), digits) if c.results else "failed"
                        )
                    lines.append(f"| {LABELS[method]} | " + " | ".join(entries) + " |")
                lines.append("")
    lines += ["## Where learning overtakes CSI-based optimisation", ""]
    mark = {True: "yes", False: "no", None: "not measured"}
    lines += [f"- **{mark[f.holds]}**: {f.claim} — {f.detail}" for f in found]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# the target
# ---------------------------------------------------------------------------------------------


def reproduce_robustness(
    out: str | Path,
    budget: RobustnessBudget,
    base: Config,
    device: torch.device,
    backend: str = "local",
    workers: int | None = None,
) -> Report:
    """Run (or resume) the robustness study into ``out`` and write its files.

    Order of work, each step resumable: the baselines at every size, setting and seed; the
    learner's training runs (:func:`~marl_aris.reproduce.jobs.train_all`, skipping finished
    ones); the checkpoints at every setting of their speed; then the files.
    """
    out = Path(out)
    tic = time.perf_counter()
    cells = collect(base, budget, out, device, BASELINES)
    jobs = training_jobs(base, budget, out, device.type)
    log.info("%d training runs (%d episodes each)", len(jobs), budget.train_episodes)
    results = train_all(jobs, backend, workers)
    cells.update(collect(base, budget, out, device, (LEARNED,)))
    write_robustness_csv(out, cells)
    plot(out, cells, budget)
    found = overtakes(cells, budget)
    info, failed = run_info(results, tic)
    atomic_write_text(out / SUMMARY_NAME, summary_markdown(cells, budget, found, info))
    return Report(out, found, failed, info["wall_s"])
