"""One-command reproduction of the paper's results: ``marl-aris reproduce TARGET``.

Targets (:data:`TARGETS`): ``paper``, the paper's Figs. 2-5 (:mod:`marl_aris.reproduce.paper`);
``scale``, shared-critic MO-PPO vs the baselines over sizes and zero-shot transfer
(:mod:`marl_aris.reproduce.scale`, its own budgets); ``robustness``, the learned policy vs
CSI-based optimisation as CSI degrades and users move (:mod:`marl_aris.reproduce.robustness`);
``urban``, the LoS probability of drawn cities against the standard's curves
(:mod:`marl_aris.reproduce.urban`); ``urban_learner``, the learner trained in cities against
references that see the buildings, the CSI or nothing (:mod:`marl_aris.reproduce.urban_learner`).
What runs is in :mod:`marl_aris.reproduce.points` (methods, sweep points, the ``full`` and
``quick`` budgets); training goes through :mod:`marl_aris.sweep`, evaluation results are stored
one file per method, point and seed (:mod:`marl_aris.reproduce.results`), so a second call
recomputes nothing that finished.
"""

from marl_aris.reproduce.paper import SUMMARY_NAME, Report, reproduce_paper
from marl_aris.reproduce.points import BUDGETS, FULL, QUICK, Budget
from marl_aris.reproduce.robustness import BUDGETS as ROBUSTNESS_BUDGETS
from marl_aris.reproduce.robustness import SUMMARY_NAME as ROBUSTNESS_SUMMARY_NAME
from marl_aris.reproduce.robustness import reproduce_robustness
from marl_aris.reproduce.scale import BUDGETS as SCALE_BUDGETS
from marl_aris.reproduce.scale import SUMMARY_NAME as SCALE_SUMMARY_NAME
from marl_aris.reproduce.scale import reproduce_scale
from marl_aris.reproduce.urban import BUDGETS as URBAN_BUDGETS
from marl_aris.reproduce.urban import SUMMARY_NAME as URBAN_SUMMARY_NAME
from marl_aris.reproduce.urban import reproduce_urban
from marl_aris.reproduce.urban_learner import BUDGETS as URBAN_LEARNER_BUDGETS
from marl_aris.reproduce.urban_learner import SUMMARY_NAME as URBAN_LEARNER_SUMMARY_NAME
from marl_aris.reproduce.urban_learner import reproduce_urban_learner

TARGETS = {
    "paper": reproduce_paper,
    "scale": reproduce_scale,
    "robustness": reproduce_robustness,
    "urban": reproduce_urban,
    "urban_learner": reproduce_urban_learner,
}
"""reproduction target name -> ``fn(out, budget, base, device, backend, workers) -> Report``"""
TARGET_BUDGETS = {
    "paper": BUDGETS,
    "scale": SCALE_BUDGETS,
    "robustness": ROBUSTNESS_BUDGETS,
    "urban": URBAN_BUDGETS,
    "urban_learner": URBAN_LEARNER_BUDGETS,
}
"""reproduction target name -> its budgets by name (``full``, ``quick``)"""
TARGET_SUMMARIES = {
    "paper": SUMMARY_NAME,
    "scale": SCALE_SUMMARY_NAME,
    "robustness": ROBUSTNESS_SUMMARY_NAME,
    "urban": URBAN_SUMMARY_NAME,
    "urban_learner": URBAN_LEARNER_SUMMARY_NAME,
}
"""reproduction target name -> the markdown file it writes"""

__all__ = [
    "BUDGETS",
    "FULL",
    "QUICK",
    "ROBUSTNESS_BUDGETS",
    "SCALE_BUDGETS",
    "TARGETS",
    "TARGET_BUDGETS",
    "TARGET_SUMMARIES",
    "URBAN_BUDGETS",
    "URBAN_LEARNER_BUDGETS",
    "Budget",
    "Report",
    "reproduce_paper",
    "reproduce_robustness",
    "reproduce_scale",
    "reproduce_urban",
    "reproduce_urban_learner",
]
