"""``marl-aris reproduce paper|scale|robustness [--out DIR] [--quick]``: the paper's Figs. 2-5 in
one command, or the scale-out study (``scale``: shared-critic MO-PPO, closed form and no RIS vs
the number of cells I and ARIS M, and zero-shot transfer across sizes; files ``scale.csv``,
``scale.png``, ``scale.md``, see :mod:`marl_aris.reproduce.scale`), or the robustness study
(``robustness``: the learned policy, LOS, closed form and no RIS as the CSI NMSE goes from perfect
to -5 dB and users walk at up to a few m/s, at the paper size and at hex 8/3; files
``robustness.csv``, ``robustness.png``, ``robustness.md``, see
:mod:`marl_aris.reproduce.robustness`; ``--quick`` under 15 minutes on 2 cores), or the city check
(``urban``: the LoS probability of straight UAV -> ground links in drawn ITU-R P.1410 cities by
elevation, beside the Al-Hourani S-curves; files ``los_probability.csv``,
``los_probability.png``, ``urban.md``, see :mod:`marl_aris.reproduce.urban`; trains nothing), or
the learner in the city (``urban_learner``: the learner trained at the paper point and at hex-8/3
in urban cities, evaluated on held-out cities beside ``los``, ``los_map``, ``exhaustive`` and
``closed_form``, and zero-shot at hex-16/4; files ``urban_learner.csv``, ``urban_learner.md``, see
:mod:`marl_aris.reproduce.urban_learner`).

``paper`` writes into DIR (default ``results/paper``, or ``results/paper_quick`` with ``--quick``):
``fig2_reward.csv``, ``fig3_rate_vs_pt.csv``, ``fig4_rate_vs_k.csv``, ``fig5_trajectory.csv``,
a PNG per figure, ``summary.md`` (every method at every point, mean +- 95% CI over seeds, and the
paper's findings checked on the data) and ``results.json``; training runs under ``DIR/runs``,
evaluation results under ``DIR/points``. A second call with the same DIR recomputes nothing that
finished. ``--layouts N`` repeats it over N layout seeds (:mod:`marl_aris.reproduce.layouts`).
``--quick`` (about 8 minutes on 2 cores, measured) runs fewer points, seeds and
episodes; see ``marl_aris/reproduce/points.py`` for both budgets. Exit status 1 when a training run failed
(the others still run and the figures show what finished).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from marl_aris.cli.common import (
    add_device_argument,
    add_set_argument,
    check_out_dir,
)
from marl_aris.config import load_config
from marl_aris.device import resolve_device
from marl_aris.errors import UserError
from marl_aris.runlock import hold_run_folder

REPO_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "paper.yaml"
"""the paper config of a source checkout, the default ``--config``"""
TARGET_NAMES = ("paper", "scale", "robustness", "urban", "urban_learner")
"""the targets of :data:`marl_aris.reproduce.TARGETS` (imported when a target runs, so that
``marl-aris --help`` does not load the training stack)"""
DEFAULT_OUT = Path("results")
"""parent of the default output folders ``results/<target>[_quick]``"""


def register(sub) -> None:
    p = sub.add_parser(
        "reproduce", help="reproduce the paper's figures (CSVs, PNGs, summary.md)", description=__doc__
    )
    p.add_argument(
        "target",
        choices=TARGET_NAMES,
        help="what to reproduce: paper = Figs. 2-5, scale = the scale-out study, "
        "robustness = imperfect CSI and moving users, urban = LoS probability "
        "of drawn cities vs the standard's curves, urban_learner = the learner in cities",
    )
    p.add_argument(
        "--out", default=None, help="output folder (default results/<target>, results/<target>_quick)"
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="the quick budget: fewer points, 2 seeds, shorter training (about 8 min on 2 cores)",
    )
    p.add_argument(
        "--config", default=None, help=f"paper config every method starts from (default {REPO_CONFIG})"
    )
    p.add_argument(
        "--layouts",
        type=int,
        default=1,
        metavar="N",
        help="paper: repeat the reproduction over N layout seeds (scenario.layout_seed "
        "+ 0..N-1, each in DIR/layout<seed>/) and report every method over "
        "layouts x seeds and each finding as 'holds on X of N layouts' "
        "(layouts.md, layouts.csv); default 1, one layout",
    )
    p.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="sweep backend of the training runs (default local)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local backend: training runs at a time (default: cores / 2)",
    )
    add_set_argument(p)
    add_device_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from marl_aris.reproduce import TARGET_BUDGETS, TARGET_SUMMARIES, TARGETS

    config = Path(args.config) if args.config else REPO_CONFIG
    if not config.is_file():
        raise UserError(
            f"--config {str(config)!r} does not exist (give the paper config, "
            "configs/paper.yaml of the repository)"
        )
    if args.layouts < 1:
        raise UserError(f"--layouts must be >= 1, got {args.layouts}")
    if args.layouts > 1 and args.target != "paper":
        raise UserError(f"--layouts applies to reproduce paper, not {args.target}")
    base = load_config(config, args.overrides)
    budget = TARGET_BUDGETS[args.target]["quick" if args.quick else "full"]
    default = DEFAULT_OUT / (args.target + ("_quick" if args.quick else ""))
    out = check_out_dir(str(default) if args.out is None else args.out)
    from marl_aris.sweep.jobs import make_backend

    make_backend(args.backend, None, args.workers)  # bad options fail before any work
    device = resolve_device(args.device, base)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    with hold_run_folder(out):  # one reproduction per folder (each training run locks its own)
        if args.layouts > 1:
            from marl_aris.reproduce.layouts import SUMMARY_NAME, reproduce_paper_layouts

            report = reproduce_paper_layouts(
                out, budget, base, device, args.backend, args.workers, args.layouts
            )
            summary = SUMMARY_NAME
        else:
            report = TARGETS[args.target](out, budget, base, device, args.backend, args.workers)
            summary = TARGET_SUMMARIES[args.target]
    print(
        f"reproduce {args.target} ({budget.name}): {report.wall_s / 60:.1f} min, "
        f"files in {report.out}/ ({summary})"
    )
    mark = {True: "holds", False: "DOES NOT HOLD", None: "not measured"}
    for f in report.findings:
        print(f"  [{mark[f.holds]}] {f.claim}: {f.detail}")
    if report.failed:
        print(f"  {len(report.failed)} training run(s) failed: {', '.join(report.failed)}")
        return 1
    return 0
