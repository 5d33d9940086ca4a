"""Baseline policies of the paper and beyond (docs/baselines.md).

Each is a :class:`marl_aris.policies.Policy`, usable by ``marl-aris evaluate --policy NAME`` and
``marl-aris record``.
"""

from baselines.closed_form import ClosedFormPolicy
from baselines.exhaustive import ExhaustivePolicy
from baselines.los import LosPolicy
from baselines.los_map import LosMapPolicy
from baselines.no_ris import NoRisPolicy
from baselines.simple import HoverRandomPhasePolicy, RandomPolicy

__all__ = [
    "ClosedFormPolicy",
    "ExhaustivePolicy",
    "HoverRandomPhasePolicy",
    "LosMapPolicy",
    "LosPolicy",
    "NoRisPolicy",
    "RandomPolicy",
]
