"""``reproduce urban_learner``: the learner trained in cities, evaluated on held-out cities beside
references that see the buildings, the CSI or nothing (docs/urban.md, "The learner in the city").

Points (:data:`POINTS`), each the paper config (``configs/paper.yaml``) plus overrides, in an
ITU-R P.1410 ``urban`` city whose buildings block the RIS hops, a new city every episode
(:data:`URBAN`, the keys ``configs/urban.yaml`` adds to ``configs/default.yaml``):

* ``paper_urban`` -- ``configs/urban.yaml``: the paper point (I = 2, M = 1, the joint agent,
  :data:`~marl_aris.config.learner.LEARNER`);
* ``hex8_urban`` -- ``configs/urban_hex8_uav3.yaml``: hex-8/3 (per-entity agents,
  :class:`~marl_aris.reproduce.scale.ScalePoint` (8, 3));
* ``hex16_urban`` -- hex-16/4 in the same city (``configs/hex16_uav4.yaml`` plus :data:`URBAN`),
  evaluated only: the hex-8/3 checkpoint acts there unchanged (zero-shot; its observations have a
  fixed size).

Methods: ``mo_ppo`` (:data:`LEARNED`), the package's learner trained at the point (or, zero-shot,
at ``trained_at``) and evaluated from its checkpoint (deterministic actions); the baselines
(:data:`BASELINES`) are what ``marl-aris evaluate --policy NAME`` runs on the point's config
(:func:`~marl_aris.registry.make_baseline` of the seed), ``los_edge_users`` the ``los`` policy
along its edge-user path (``--policy los --set baseline.los_path=edge_users``: blind, and the
policy of the paper point's move prior, ``agents.move_prior: edge_users``). :data:`SEES` says
what each one knows.

Held-out cities: training seed s draws the layouts of its training episodes from its
environments' noise seeds (:func:`~marl_aris.seeding.train_seeds`), evaluation runs on evaluation
seed :func:`~marl_aris.seeding.eval_seed` (s) = 1000 + s, whose simulator seeds are children of
that seed (:func:`~marl_aris.seeding.evaluation_seeds`); with ``resample_layout`` every episode's
city, users and obstacles come from ``default_rng([simulator seed + env, layout_seed])``
(:func:`~marl_aris.seeding.layout_rng`), so no evaluation city is one a policy trained on (two
64-bit seed sequences that would have to coincide). Every method of a seed sees the same
evaluation episodes: the same cities, users and fading (common random numbers).

Statistics: per seed, the mean of the budget's evaluation episodes; each table entry the mean
± Student-t 95% CI over seeds; each method's difference to ``los_map`` is also paired by episode
(the same city and fading), mean ± Student-t 95% CI over all seeds x episodes.

Files in the output folder (every one written atomically):

* ``urban_learner.csv`` -- a row per method, point, (training point) and seed: method, point,
  trained_at (empty for a baseline), seed, reward (mean eq.-12 episode reward), sum_rate (mean
  R_sum per slot, bps/Hz), qos_violation_rate, safety_violations (per episode), blocked_bs
  (share of the BS -> ARIS hops a building blocks, over slots), blocked_edge (the same for the
  ARIS -> edge-user hops), moved_m (mean distance of the UAVs from their starts at the episode's
  end, metres);
* ``urban_learner.md`` -- the tables (what each method sees, reward mean ± CI over seeds, the
  episode-paired difference to ``los_map``, the learner's share of the gap from ``los`` to
  ``los_map``, blocked hops) and the training runs;
* ``runs/mo_ppo/<point>/seed<s>`` training runs, ``points/<method>/<point>/...json`` evaluation
  results (reused when their settings match: a second call recomputes nothing that finished).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from marl_aris.config import Config, load_config
from marl_aris.config.learner import LEARNER, URBAN_LEARNER, URBAN_PAPER_LEARNER
from marl_aris.io import atomic_write_text
from marl_aris.policies import Policy
from marl_aris.registry import make_baseline, policy_class
from marl_aris.reproduce.figures import write_csv
from marl_aris.reproduce.jobs import run_info, train_all
from marl_aris.reproduce.paper import Report
from marl_aris.reproduce.protocol import cached, evaluate_policy, trained_policy
from marl_aris.reproduce.results import result_path
from marl_aris.reproduce.scale import ScalePoint
from marl_aris.reproduce.tables import Finding, finding_lines, fmt, run_line, training_cells
from marl_aris.run_dir import read_summary
from marl_aris.seeding import eval_seed
from marl_aris.sim.simulator import BatchedSimulator, StepOutput
from marl_aris.sweep import TrainJob
from marl_aris.sweep.aggregate import ci95_t

log = logging.getLogger("marl_aris.reproduce")

URBAN: dict[str, object] = {
    "scenario.city": "urban",
    "scenario.resample_layout": True,
    "channel.blockage": True,
    "agents.obs_buildings": 8,
    "agents.state_city_grid": 16,
}
"""the keys that put a shipped config in the city and let its agents see it (``configs/urban.yaml``
over ``configs/default.yaml``, ``configs/urban_hex8_uav3.yaml`` over ``configs/hex8_uav3.yaml``,
with :data:`~marl_aris.config.learner.URBAN_LEARNER`; a test keeps them equal): ITU-R P.1410
urban buildings, blockage of the RIS hops, a new city every episode, each UAV's 8 nearest
buildings in its observation and the city as a 16 x 16 grid in the critic's state"""
LEARNED = "mo_ppo"
"""the trained method"""
EDGE_PATH = "los_edge_users"
"""blind ``los`` along the edge-user path (``marl-aris evaluate --policy los --set
baseline.los_path=edge_users``): each UAV flies to its assigned edge user and hovers above it. It
sees what ``los`` sees, and it is the policy of ``agents.move_prior: edge_users`` (an untrained
learner's deterministic moves), so a learner with that prior stands beside it"""
BASELINES = ("los", EDGE_PATH, "los_map", "exhaustive", "closed_form")
"""the references, as ``marl-aris evaluate --policy NAME`` runs them on the point's config
(:data:`EDGE_PATH`: ``los`` with its edge-user path)"""
PLANNERS = ("los_map", "exhaustive")
"""the references that plan on a reward map of each city (:attr:`UrbanBudget.plan`)"""
REFERENCE = "los_map"
"""the reference every difference is paired against: the best no-CSI planner that knows the map"""
BLIND = "los"
"""the blind reference the learner's gap is measured from"""
SEES = {
    LEARNED: "positions and its 8 nearest buildings (the critic: the city grid); LOS phases",
    "los": "positions only (assumes free space)",
    EDGE_PATH: "positions only (assumes free space)",
    "los_map": "positions and the buildings",
    "exhaustive": "positions, buildings and CSI",
    "closed_form": "CSI (hovers)",
}
"""method -> what it knows when it acts"""
LABELS = {
    LEARNED: "MO-PPO (marl_aris learner)",
    "los": "`los` (hover, LOS co-phasing)",
    EDGE_PATH: "`los` along the edge-user path (`baseline.los_path: edge_users`, blind)",
    "los_map": "`los_map` (map-aware plan, LOS co-phasing of clear paths)",
    "exhaustive": "`exhaustive` (M > 1: per-UAV coordinate descent, approximate)",
    "closed_form": "`closed_form` (hover, CSI co-phasing)",
}
"""method -> table label"""
GAP_GOAL = 0.8
"""the learner should close this share of the gap from ``los`` to ``los_map`` (paper size)"""
RESULT_FORMAT = 1
"""version of the result files; bump it when their fields change"""
CSV_NAME, SUMMARY_NAME = "urban_learner.csv", "urban_learner.md"
CSV_COLUMNS = (
    "method",
    "point",
    "trained_at",
    "seed",
    "reward",
    "sum_rate",
    "qos_violation_rate",
    "safety_violations",
    "blocked_bs",
    "blocked_edge",
    "moved_m",
)
"""columns of urban_learner.csv (see the module docstring)"""


@dataclass(frozen=True)
class UrbanPoint:
    """One study point: a size in the urban city."""

    key: str
    """folder name and table label, e.g. ``hex8_urban``"""
    config: str
    """the shipped config it equals (for the docs)"""
    size: ScalePoint | None
    """the scale-out size (None: the paper's joint agent at I = 2, M = 1)"""

    def overrides(self, base: Config) -> dict:
        """Config overrides that put ``base`` (the paper config) at this point."""
        if self.size is None:
            return {**LEARNER, **URBAN, **URBAN_LEARNER, **URBAN_PAPER_LEARNER}
        return {**self.size.overrides(base), **URBAN, **URBAN_LEARNER}


PAPER_URBAN = UrbanPoint("paper_urban", "configs/urban.yaml", None)
HEX8_URBAN = UrbanPoint("hex8_urban", "configs/urban_hex8_uav3.yaml", ScalePoint(8, 3))
HEX16_URBAN = UrbanPoint("hex16_urban", "configs/hex16_uav4.yaml + the urban keys", ScalePoint(16, 4))
POINTS = {p.key: p for p in (PAPER_URBAN, HEX8_URBAN, HEX16_URBAN)}
"""every point, by key"""


@dataclass(frozen=True)
class Training:
    """The learner's training runs at one point."""

    point: UrbanPoint
    seeds: int
    """training seeds 0..seeds-1"""
    episodes: int
    """``train.episodes`` of each run"""


@dataclass(frozen=True)
class UrbanBudget:
    """How much ``reproduce urban_learner`` runs."""

    name: str
    """``full`` or ``quick``"""
    seeds: int
    """evaluation seeds of the baselines, :func:`~marl_aris.seeding.eval_seed` of 0..seeds-1,
    at a trained point those of its training seeds (a learner trained with seed s is evaluated
    on eval_seed(s): the same episodes), at a zero-shot point those of the checkpoints evaluated
    there"""
    eval_episodes: int
    """evaluation episodes per method, point and seed"""
    points: tuple[UrbanPoint, ...]
    """where every method is evaluated"""
    trained: tuple[Training, ...]
    """where, with how many seeds and for how long the learner is trained"""
    transfers: tuple[tuple[UrbanPoint, UrbanPoint], ...] = ()
    """(trained at, evaluated at): zero-shot evaluations of a checkpoint at another point"""
    baselines: tuple[str, ...] = BASELINES
    """the references evaluated at every point"""
    point_episodes: dict[str, int] = field(default_factory=dict)
    """point key -> its evaluation episodes per seed where they differ from ``eval_episodes``"""
    point_baselines: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """point key -> its references where they differ from ``baselines``"""

    def episodes(self, point: UrbanPoint) -> int:
        """Evaluation episodes per method and seed at ``point``."""
        return self.point_episodes.get(point.key, self.eval_episodes)

    plan: dict = field(default_factory=dict)
    """config overrides of the planning references (``los_map``, ``exhaustive``): their reward
    maps' grid and Monte Carlo draws (``baseline.grid_m``, ``baseline.mc_samples``)"""
    overrides: dict = field(default_factory=dict)
    """config overrides on every point (tests shorten the episodes with them)"""


PLANS = {"baseline.grid_m": 5.0, "baseline.mc_samples": 16}
"""the planners' maps on a 5 m grid of 16 fading draws, interpolated onto the 1 m move grid (as
``reproduce paper --quick``'s exhaustive search): a map per held-out city is their cost"""
FULL = UrbanBudget(
    name="full",
    seeds=3,
    eval_episodes=5,
    points=(PAPER_URBAN, HEX8_URBAN, HEX16_URBAN),
    trained=(Training(PAPER_URBAN, 3, 150), Training(HEX8_URBAN, 1, 150)),
    transfers=((HEX8_URBAN, HEX16_URBAN),),
    plan=PLANS,
    point_episodes={HEX8_URBAN.key: 2, HEX16_URBAN.key: 2},
    point_baselines={
        HEX8_URBAN.key: ("los", EDGE_PATH, "los_map", "closed_form"),
        HEX16_URBAN.key: ("los", EDGE_PATH, "los_map", "closed_form"),
    },
)
"""what docs/urban.md reports, sized for a 2-core machine shared with other jobs: 3 seeds of 150
training episodes at the paper point (its learner starts on the edge-user path, and more episodes
only drift it further below that path: docs/urban.md; the paper's N is 750), one seed of 150 at
hex-8/3, 5 held-out cities per seed at the paper point and 2 at hex-8/3 and hex-16/4 (the hex-8/3
checkpoint zero-shot), where ``los_map`` costs about 8 min per city at hex-8/3 (6 maps) and
about 14 at hex-16/4 (8 maps), and exhaustive search is left out"""
QUICK = UrbanBudget(
    name="quick",
    seeds=1,
    eval_episodes=2,
    points=(PAPER_URBAN,),
    trained=(Training(PAPER_URBAN, 1, 20),),
    baselines=("los", EDGE_PATH, "los_map", "closed_form"),
)
"""a smoke run of every step (about a minute): one seed at the paper point, 20 training
episodes, 2 evaluation cities, without exhaustive search (its plan is the slow part)"""
BUDGETS = {b.name: b for b in (FULL, QUICK)}
"""budgets by name"""


# ---------------------------------------------------------------------------------------------
# configs, training jobs and evaluation results
# ---------------------------------------------------------------------------------------------


def point_config(base: Config, point: UrbanPoint, budget: UrbanBudget, train: dict | None = None) -> Config:
    """The config of a point (what the baselines and the checkpoints act on), with a training
    run's ``train.*`` keys where given."""
    return load_config(base, {**point.overrides(base), **budget.overrides, **(train or {})})


def run_dir(out: Path, point: UrbanPoint, seed: int) -> Path:
    """The run folder of one training run."""
    return out / "runs" / LEARNED / point.key / f"seed{seed}"


def training_jobs(base: Config, budget: UrbanBudget, out: Path, device: str) -> list[TrainJob]:
    """One training run per trained point and seed, largest first (they take longest)."""
    order = sorted(budget.trained, key=lambda t: 0 if t.point.size is None else -t.point.size.num_cells)
    return [
        TrainJob(
            f"{LEARNED}_{t.point.key}_seed{s}",
            point_config(base, t.point, budget, {"train.episodes": t.episodes, "train.seed": s}),
            run_dir(out, t.point, s),
            {"method": LEARNED, "point": t.point.key},
            device,
        )
        for t in order
        for s in range(t.seeds)
    ]


class CityRecorder:
    """Step hook of :func:`~marl_aris.evaluation.run_episodes`: per episode, the share of BS ->
    ARIS and ARIS -> edge-user hops blocked over its slots and the UAVs' mean distance from their
    starts at its end (where the policy flies and what it finds there)."""

    def __init__(self, episodes: int):
        self.blocked_bs = np.zeros(episodes)
        """``[E]`` share of the BS -> ARIS hops blocked, over slots"""
        self.blocked_edge = np.zeros(episodes)
        """``[E]`` share of the ARIS -> edge-user hops blocked, over slots"""
        self.moved_m = np.zeros(episodes)
        """``[E]`` metres, mean over UAVs of the distance from the start after the last slot"""

    def __call__(self, sim: BatchedSimulator, out: StepOutput, first_episode: int) -> None:
        rows = slice(first_episode, first_episode + sim.num_envs)
        self.blocked_bs[rows] += out.blocked_br.double().mean((1, 2)).cpu().numpy() / sim.T
        edge = out.blocked_ru[..., sim.I :]
        if edge.numel():
            self.blocked_edge[rows] += edge.double().mean((1, 2)).cpu().numpy() / sim.T
        moved = (out.uav_xy - sim.uav_start_xy).norm(dim=-1).double().mean(-1)
        self.moved_m[rows] = moved.cpu().numpy()


def baseline_policy(method: str, seed: int) -> Policy:
    """The reference ``method`` for evaluation seed ``seed``: :func:`~marl_aris.registry.make_baseline`,
    :data:`EDGE_PATH` the ``los`` policy along its edge-user path."""
    if method == EDGE_PATH:
        return policy_class("los")(path="edge_users")
    return make_baseline(method, seed)


def evaluate(
    base: Config,
    method: str,
    point: UrbanPoint,
    seed: int,
    budget: UrbanBudget,
    out: Path,
    device: str | torch.device = "cpu",
    trained_at: UrbanPoint | None = None,
) -> dict | None:
    """The stored or freshly computed evaluation of one method at one point and seed.

    Args:
        method: :data:`LEARNED` (its checkpoint trained at ``trained_at``, the point itself
            when None) or a baseline.

    Returns:
        :func:`~marl_aris.evaluation.summarize`'s dict plus ``episode_reward`` (the E episode
        rewards, for the paired differences) and the :class:`CityRecorder` means; None while the
        training run has not finished.
    """
    source = (trained_at or point) if method == LEARNED else None
    training = next((t for t in budget.trained if t.point == source), None)
    settings = {
        "format": RESULT_FORMAT,
        "method": method,
        "point": point.key,
        "trained_at": source.key if source else None,
        "seed": seed,
        "eval_seed": eval_seed(seed),
        "eval_episodes": budget.episodes(point),
        "train_episodes": training.episodes if training else None,
        "overrides": budget.overrides,
        "plan": budget.plan if method in PLANNERS else None,
    }

    rdir = run_dir(out, source, seed) if source is not None else None

    def compute() -> dict | None:
        cfg = point_config(base, point, budget)
        if rdir is not None:
            trained = trained_policy(rdir, cfg)
            if trained is None:
                return None
            policy: Policy = trained[1]
        else:
            policy = baseline_policy(method, seed)
            if method in PLANNERS:
                cfg = load_config(cfg, budget.plan)
        tic = time.perf_counter()
        rec = CityRecorder(budget.episodes(point))
        stats, summary = evaluate_policy(cfg, policy, method, seed, budget.episodes(point), device, rec)
        log.info(
            "%s at %s%s seed %d: reward %.1f (%.1f s)",
            method,
            point.key,
            f" (trained at {source.key})" if source and source != point else "",
            seed,
            summary["mean_reward"],
            time.perf_counter() - tic,
        )
        return {
            **summary,
            "episode_reward": stats.reward.tolist(),
            "blocked_bs": float(rec.blocked_bs.mean()),
            "blocked_edge": float(rec.blocked_edge.mean()),
            "moved_m": float(rec.moved_m.mean()),
        }

    return cached(result_path(out, method, point, seed, source), settings, compute, run=rdir)


@dataclass
class Row:
    """One table row: a method at a point (trained at ``trained_at``), its results by seed."""

    method: str
    point: UrbanPoint
    trained_at: UrbanPoint | None = None
    results: dict[int, dict] = field(default_factory=dict)
    """seed -> evaluation result"""
    missing: int = 0
    """seeds without a result (their training failed or has not finished)"""

    def stat(self, key: str) -> tuple[float, float]:
        """Mean over seeds and Student-t 95% CI half-width (NaN without results / with one)."""
        v = [float(r[key]) for r in self.results.values()]
        return (float(np.mean(v)), ci95_t(v)) if v else (math.nan, math.nan)

    @property
    def episodes(self) -> int:
        return sum(len(r["episode_reward"]) for r in self.results.values())


def paired(row: Row, ref: Row | None) -> tuple[float, float, int]:
    """``row`` minus ``ref`` episode by episode over their common seeds: mean, Student-t 95% CI
    half-width and the number of pairs (NaN, NaN, 0 without common seeds)."""
    if ref is None:
        return math.nan, math.nan, 0
    d = [
        a - b
        for s in sorted(set(row.results) & set(ref.results))
        for a, b in zip(row.results[s]["episode_reward"], ref.results[s]["episode_reward"], strict=True)
    ]
    return (float(np.mean(d)), ci95_t(d), len(d)) if d else (math.nan, math.nan, 0)


Rows = dict[tuple[str, str, str | None], Row]
"""(method, point key, trained-at key or None) -> :class:`Row`"""


def collect(base: Config, budget: UrbanBudget, out: Path, device: torch.device, trained: bool) -> Rows:
    """Evaluate (or load) the baselines (``trained=False``) or the checkpoints, at their own
    points and zero-shot."""
    wanted: list[tuple[str, UrbanPoint, UrbanPoint | None]]
    seeds = {b: next(t.seeds for t in budget.trained if t.point == a) for a, b in budget.transfers}
    seeds.update({t.point: t.seeds for t in budget.trained})  # a point's own training seeds first
    if trained:
        wanted = [(LEARNED, t.point, t.point) for t in budget.trained]
        wanted += [(LEARNED, b, a) for a, b in budget.transfers]
    else:
        wanted = [
            (m, p, None) for p in budget.points for m in budget.point_baselines.get(p.key, budget.baselines)
        ]
    rows: Rows = {}
    for method, point, source in wanted:
        row = rows.setdefault((method, point.key, source.key if source else None), Row(method, point, source))
        for seed in range(seeds.get(source or point, budget.seeds)):
            res = evaluate(base, method, point, seed, budget, out, device, source)
            if res is None:
                row.missing += 1
            else:
                row.results[seed] = res
    return rows


# ---------------------------------------------------------------------------------------------
# urban_learner.csv, urban_learner.md
# ---------------------------------------------------------------------------------------------


def write_results_csv(out: Path, rows: Rows) -> None:
    """``urban_learner.csv``: a row per method, point, (training point) and seed."""
    lines = []
    for row in rows.values():
        for seed, r in row.results.items():
            lines.append(
                (
                    row.method,
                    row.point.key,
                    row.trained_at.key if row.trained_at else "",
                    seed,
                    r["mean_reward"],
                    r["mean_sum_rate"],
                    r["qos_violation_rate"],
                    r["safety_violations"],
                    r["blocked_bs"],
                    r["blocked_edge"],
                    r["moved_m"],
                )
            )
    write_csv(out / CSV_NAME, CSV_COLUMNS, lines)


def point_rows(rows: Rows, point: UrbanPoint) -> list[Row]:
    """The rows evaluated at ``point``: the learner trained there, zero-shot ones, the baselines."""
    mine = [r for r in rows.values() if r.point == point]
    order = {m: i for i, m in enumerate((LEARNED, *BASELINES))}
    return sorted(mine, key=lambda r: (order.get(r.method, len(order)), r.trained_at != point))


def label(row: Row) -> str:
    """The table label of a row (a zero-shot learner names where it was trained)."""
    if row.method == LEARNED and row.trained_at not in (None, row.point):
        return f"{LABELS[LEARNED]}, trained at `{row.trained_at.key}`, zero-shot"
    return LABELS[row.method]


def gap_closed(rows: Rows, point: UrbanPoint, learner: Row) -> tuple[float, float, float]:
    """The learner's share of the gap from ``los`` to ``los_map`` at ``point``, with the gap and
    the learner's gain over ``los`` (means over seeds; NaN where a row is missing)."""
    blind = rows.get((BLIND, point.key, None))
    ref = rows.get((REFERENCE, point.key, None))
    if blind is None or ref is None or not (blind.results and ref.results and learner.results):
        return math.nan, math.nan, math.nan
    gain, _, _ = paired(learner, blind)
    gap, _, _ = paired(ref, blind)
    return gain / gap if gap else math.nan, gap, gain


def point_table(rows: Rows, point: UrbanPoint, budget: UrbanBudget) -> list[str]:
    """The table of one point."""
    ref = rows.get((REFERENCE, point.key, None))
    lines = [
        f"### `{point.key}` ({point.config})",
        "",
        f"| method | sees | episode reward | minus `{REFERENCE}`, paired | seeds x episodes | "
        "QoS violations | blocked BS / edge hops | moved [m] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in point_rows(rows, point):
        if not row.results:
            lines.append(f"| {label(row)} | {SEES[row.method]} | not run | | 0 | | | |")
            continue
        d = "" if row.method == REFERENCE else fmt(*paired(row, ref)[:2], 1)
        blocked = f"{row.stat('blocked_bs')[0]:.1%} / {row.stat('blocked_edge')[0]:.1%}"
        lines.append(
            f"| {label(row)} | {SEES[row.method]} | {fmt(*row.stat('mean_reward'), 1)} | {d} | "
            f"{len(row.results)} x {budget.episodes(point)} | {row.stat('qos_violation_rate')[0]:.1%} | "
            f"{blocked} | {row.stat('moved_m')[0]:.1f} |"
        )
    return lines + [""]


def findings(rows: Rows, budget: UrbanBudget) -> list[Finding]:
    """The goals: the learner's share of the ``los`` -> ``los_map`` gap at the paper size, and
    the learner at or above ``los_map`` at the multi-UAV points (paired by episode); at every
    trained point where :data:`EDGE_PATH` ran, the learner at or above it (the policy of the
    ``edge_users`` move prior, blind: the strongest reference that sees no more than the
    learner)."""
    out = []
    for p in (t.point for t in budget.trained):
        learner = rows.get((LEARNED, p.key, p.key))
        edge = rows.get((EDGE_PATH, p.key, None))
        if learner is not None and edge is not None:
            d, ci, n = paired(learner, edge)
            out.append(
                Finding(
                    f"the learner is at or above the blind `{EDGE_PATH}` at `{p.key}`",
                    None if n == 0 else d >= 0.0,
                    f"{fmt(d, ci, 1)} over {n} paired episodes",
                )
            )
        if p.size is None:
            claim = f"the learner closes >= {GAP_GOAL:.0%} of the gap from `los` to `los_map` at `{p.key}`"
            if learner is None:
                out.append(Finding(claim, None, "not run"))
                continue
            share, gap, gain = gap_closed(rows, p, learner)
            holds = None if math.isnan(share) else share >= GAP_GOAL
            out.append(Finding(claim, holds, f"{share:.0%} (+{gain:.1f} of a {gap:.1f} gap, paired means)"))
        else:
            claim = f"the learner reaches `los_map` at `{p.key}`"
            if learner is None:
                out.append(Finding(claim, None, "not run"))
                continue
            d, ci, n = paired(learner, rows.get((REFERENCE, p.key, None)))
            holds = None if n == 0 else d >= 0.0
            out.append(Finding(claim, holds, f"{fmt(d, ci, 1)} over {n} paired episodes"))
    return out


def summary_markdown(
    rows: Rows, budget: UrbanBudget, found: list[Finding], training: dict[str, list[dict]], info: dict
) -> str:
    """The text of ``urban_learner.md``."""
    lines = [
        f"# The learner in the city (`{budget.name}` budget)",
        "",
        f"{run_line(info)} Training: "
        + ", ".join(f"{t.seeds} x {t.episodes} episodes at `{t.point.key}`" for t in budget.trained)
        + ", a new city every episode. "
        f"Evaluation: {budget.eval_episodes} held-out cities per seed (evaluation seed 1000 + s)"
        + "".join(f", {n} at `{k}`" for k, n in budget.point_episodes.items())
        + ".",
        "",
        "Episode reward: mean ± Student-t 95% CI over seeds (each seed the mean of its episodes). "
        f"Minus `{REFERENCE}`: the difference on the same episodes (city and fading), mean ± "
        "Student-t 95% CI over all seeds x episodes. Blocked hops: share of the BS -> ARIS and "
        "ARIS -> edge-user hops a building blocks, over slots; moved: the UAVs' mean distance "
        "from their starts at the episode's end.",
        "",
    ]
    for p in budget.points:
        lines += point_table(rows, p, budget)
    lines += [
        "## Training",
        "",
        "| point | runs | wall time per run [min] | training reward, first / last tenth |",
        "|---|---|---|---|",
    ]
    for p in (t.point for t in budget.trained):
        runs = training.get(p.key, [])
        if not runs:
            lines.append(f"| `{p.key}` | 0 | — | — |")
            continue
        wall, rewards = training_cells(runs)
        lines.append(f"| `{p.key}` | {len(runs)} | {wall} | {rewards} |")
    lines += ["", "## Findings", ""]
    lines += finding_lines(found)
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# the target
# ---------------------------------------------------------------------------------------------


def reproduce_urban_learner(
    out: str | Path,
    budget: UrbanBudget,
    base: Config,
    device: torch.device,
    backend: str = "local",
    workers: int | None = None,
) -> Report:
    """Run (or resume) the study into ``out`` and write its files.

    Order of work, each step resumable: the baselines at every point and seed; every training
    run (:func:`~marl_aris.reproduce.jobs.train_all`, skipping finished runs); the checkpoints at
    their own points and zero-shot; then the files.

    Args:
        out: output folder.
        budget: :data:`FULL` or :data:`QUICK` (or a smaller one in tests).
        base: the paper config every point starts from.
        device: torch device of evaluation and training.
        backend, workers: of :func:`marl_aris.sweep.run_jobs` for the training runs.
    """
    out = Path(out)
    tic = time.perf_counter()
    rows = collect(base, budget, out, device, trained=False)
    jobs = training_jobs(base, budget, out, device.type)
    log.info("%d training runs", len(jobs))
    results = train_all(jobs, backend, workers)
    rows.update(collect(base, budget, out, device, trained=True))
    write_results_csv(out, rows)
    found = findings(rows, budget)
    info, failed = run_info(results, tic)
    training = {
        t.point.key: [s for s in (read_summary(run_dir(out, t.point, k)) for k in range(t.seeds)) if s]
        for t in budget.trained
    }
    atomic_write_text(out / SUMMARY_NAME, summary_markdown(rows, budget, found, training, info))
    return Report(out, found, failed, info["wall_s"])
