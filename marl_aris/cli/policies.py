"""``--policy NAME`` -> a :class:`~marl_aris.policies.Policy`."""

from __future__ import annotations

from collections.abc import Callable

from baselines import (
    ClosedFormPolicy,
    ExhaustivePolicy,
    HoverRandomPhasePolicy,
    NoRisPolicy,
    RandomPolicy,
)
from marl_aris.cli.common import Source
from marl_aris.errors import UserError
from marl_aris.policies import Policy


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
    "random": lambda src: RandomPolicy(),
    "hover_random_ps": lambda src: HoverRandomPhasePolicy(),
    "closed_form": lambda src: ClosedFormPolicy(),
    "exhaustive": lambda src: ExhaustivePolicy(),
    "no_ris": lambda src: NoRisPolicy(),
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
