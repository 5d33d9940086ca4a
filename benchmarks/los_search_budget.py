"""How much the LOS lambda constants move when the search simulates fewer episodes.

The search (:mod:`marl_aris.task.los`) keeps the lambdas that maximise the mean reward share of
every cluster over its episodes' slots. This simulates ``--episodes`` episodes of the search's
own protocol on two search seeds (``baseline.los_search_seed`` 1 and 2) and on a third, held out
(3), and reports, for the first E episodes of seed 1 (E = 1, 2, 4, ... up to ``--episodes``):

* ``changed`` / ``mean_abs`` / ``max_abs`` -- how many BSs' constants differ from the
  ``--episodes``-episode constants of the same seed, the mean and largest |delta lambda|;
* ``held_out_J`` -- the search's objective (the sum over clusters of the mean per-slot reward
  share, :class:`~marl_aris.physics.power.LambdaSearch`) of those constants on the held-out
  seed's slots;

and, as the search's own noise, the same figures between the full constants of seeds 1 and 2
(``seed_spread``) and the held-out objective of seed 1's constants on seed 2's slots instead of
seed 3's (``evaluation_noise``: what two sets of episodes disagree on the same constants).

Sizes are the scale-out family of ``benchmarks/scaling.py``. One torch thread; 3 x ``--episodes``
episodes are simulated (about 3 CPU-min at hex-64/16 with 16).

Usage::

    python benchmarks/los_search_budget.py [--cells 64] [--uavs 16] [--episodes 16]
"""

from __future__ import annotations

import argparse
import json
import operator
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from scaling import BASE_CONFIG  # noqa: E402

from marl_aris.config import load_config  # noqa: E402
from marl_aris.physics.power import LambdaSearch  # noqa: E402
from marl_aris.physics.rates import NomaTerms  # noqa: E402
from marl_aris.scenario.build import build_layout  # noqa: E402
from marl_aris.task.los import search_terms  # noqa: E402


def first_episodes(terms: NomaTerms, episodes: int, E: int) -> NomaTerms:
    """The rows of the first ``E`` of ``episodes`` episodes."""
    rows = torch.arange(terms.own.shape[0]).view(-1, episodes)[:, :E].flatten()
    return terms.map_rows(lambda x: x.index_select(0, rows))


def objective(search: LambdaSearch, terms: NomaTerms, lam: torch.Tensor) -> float:
    """Sum over clusters of the mean over ``terms``' rows of J_f at the constants ``lam [I]``."""
    R, total = terms.own.shape[0], 0.0
    for a in range(0, R, 512):
        chunk = terms.map_rows(operator.itemgetter(slice(a, a + 512)))
        total += float(search._objective(chunk, lam.view(1, 1, -1)).sum())
    return total / R


def compare(lam: torch.Tensor, ref: torch.Tensor) -> dict:
    d = (lam - ref).abs()
    return {"changed": int((d > 1e-6).sum()), "mean_abs": float(d.mean()), "max_abs": float(d.max())}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cells", type=int, default=64, help="scenario.num_cells I (default 64)")
    p.add_argument("--uavs", type=int, default=16, help="scenario.num_uavs M (default 16)")
    p.add_argument("--episodes", type=int, default=16, help="episodes per seed (default 16)")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    over = {"scenario.num_cells": a.cells, "scenario.num_uavs": a.uavs, "channel.csi_nmse_db": None}
    cfg = load_config(BASE_CONFIG, over)
    layout = build_layout(cfg.scenario)
    search, rows1 = search_terms(cfg, layout, None, "cpu", a.episodes, 1)
    _, rows2 = search_terms(cfg, layout, None, "cpu", a.episodes, 2)
    _, rows3 = search_terms(cfg, layout, None, "cpu", a.episodes, 3)
    full1, full2 = search.best_constant_of(rows1), search.best_constant_of(rows2)
    out: dict = {"I": a.cells, "M": a.uavs, "episodes": a.episodes, "subsets": {}}
    E = 1
    while E <= a.episodes:
        lam = full1 if E == a.episodes else search.best_constant_of(first_episodes(rows1, a.episodes, E))
        out["subsets"][E] = {**compare(lam, full1), "held_out_J": objective(search, rows3, lam)}
        E *= 2
    out["seed_spread"] = {
        **compare(full2, full1),
        "held_out_J_seed1": objective(search, rows3, full1),
        "held_out_J_seed2": objective(search, rows3, full2),
    }
    out["evaluation_noise"] = abs(objective(search, rows2, full1) - objective(search, rows3, full1))
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
