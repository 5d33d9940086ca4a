"""The one registry of policies: ``--policy`` names, the reproduction's baselines and each
class's :attr:`~marl_aris.policies.Policy.name` (``tests/envs/test_registry.py`` checks that they
agree).

The classes are named by import path and loaded on first use, so the CLI lists the names
without importing torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from marl_aris.errors import UserError

if TYPE_CHECKING:
    from marl_aris.policies import Policy

POLICIES: dict[str, str] = {
    "checkpoint": "marl_aris.train.policy:CheckpointPolicy",
    "random": "baselines.simple:RandomPolicy",
    "hover_random_ps": "baselines.simple:HoverRandomPhasePolicy",
    "closed_form": "baselines.closed_form:ClosedFormPolicy",
    "exhaustive": "baselines.exhaustive:ExhaustivePolicy",
    "los": "baselines.los:LosPolicy",
    "los_map": "baselines.los_map:LosMapPolicy",
    "no_ris": "baselines.no_ris:NoRisPolicy",
}
"""policy name -> ``module:Class``; ``checkpoint`` is built from a checkpoint file, the others
(the baselines) from a seed (:func:`make_baseline`)"""

TRAINED = "checkpoint"
"""the name of the trained policy"""


def policy_class(name: str) -> type[Policy]:
    """The class registered as ``name``.

    Raises:
        UserError: an unknown name, listing the known ones.
    """
    try:
        module, cls = POLICIES[name].split(":")
    except KeyError:
        raise UserError(
            f"--policy {name!r} is not known; choose one of " + ", ".join(sorted(POLICIES))
        ) from None
    return getattr(importlib.import_module(module), cls)


def make_baseline(name: str, seed: int = 0) -> Policy:
    """The baseline ``name`` for evaluation seed ``seed`` (:meth:`Policy.from_seed`)."""
    if name == TRAINED:
        raise ValueError("the checkpoint policy is built from a checkpoint, not a seed")
    return policy_class(name).from_seed(seed)
