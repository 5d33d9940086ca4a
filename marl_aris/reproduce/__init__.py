"""One-command reproduction of the paper's results: ``marl-aris reproduce TARGET``.

Targets (:data:`TARGETS`): ``paper``, the paper's Figs. 2-5 (:mod:`marl_aris.reproduce.paper`).
What runs is in :mod:`marl_aris.reproduce.points` (methods, sweep points, the ``full`` and
``quick`` budgets); training goes through :mod:`marl_aris.sweep`, evaluation results are stored
one file per method, point and seed (:mod:`marl_aris.reproduce.results`), so a second call
recomputes nothing that finished.
"""

from marl_aris.reproduce.paper import Report, reproduce_paper
from marl_aris.reproduce.points import BUDGETS, FULL, QUICK, Budget

TARGETS = {"paper": reproduce_paper}
"""reproduction target name -> ``fn(out, budget, base, device, backend, workers) -> Report``"""

__all__ = ["BUDGETS", "FULL", "QUICK", "TARGETS", "Budget", "Report", "reproduce_paper"]
