"""``--policy NAME`` -> a :class:`~marl_aris.policies.Policy`."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from marl_aris.cli.common import Source
from marl_aris.errors import UserError

if TYPE_CHECKING:  # the policies import torch; the CLI loads them only when one is made
    from marl_aris.policies import Policy


def _baseline(class_name: str) -> Callable[[Source], Policy]:
    """A factory for the parameterless baseline ``baselines.<class_name>``."""

    def make(source: Source) -> Policy:
        import baselines

        return getattr(baselines, class_name)()

    return make


def checkpoint_policy(source: Source) -> Policy:
    """The trained actors of a RUN_DIR's latest checkpoint or of a CHECKPOINT file."""
    from marl_aris.train.policy import CheckpointPolicy

    if source.checkpoint is None:
        if source.run_dir is not None:
            raise UserError(f"run folder {str(source.run_dir)!r} has no checkpoint yet")
        raise UserError("--policy checkpoint needs a RUN_DIR or a CHECKPOINT, not a config file")
    return CheckpointPolicy(source.checkpoint, source.config)


POLICIES: dict[str, Callable[[Source], Policy]] = {
    "checkpoint": checkpoint_policy,
    "random": _baseline("RandomPolicy"),
    "hover_random_ps": _baseline("HoverRandomPhasePolicy"),
    "closed_form": _baseline("ClosedFormPolicy"),
    "exhaustive": _baseline("ExhaustivePolicy"),
    "los": _baseline("LosPolicy"),
    "no_ris": _baseline("NoRisPolicy"),
}
"""policy name -> factory taking the resolved CONFIG | RUN_DIR | CHECKPOINT"""


def make_policy(name: str, source: Source) -> Policy:
    """Build the named policy, or a UserError listing the known names."""
    try:
        factory = POLICIES[name]
    except KeyError:
        raise UserError(f"--policy {name!r} is not known; choose one of "
                        + ", ".join(sorted(POLICIES))) from None
    return factory(source)
