"""``--policy NAME`` -> a :class:`~marl_aris.policies.Policy`, from the one registry
(:mod:`marl_aris.registry`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from marl_aris.cli.common import Source
from marl_aris.errors import UserError
from marl_aris.registry import POLICIES, TRAINED, policy_class

__all__ = ["POLICIES", "make_policy"]

if TYPE_CHECKING:  # the policies import torch; the CLI loads them only when one is made
    from marl_aris.policies import Policy


def make_policy(name: str, source: Source) -> Policy:
    """Build the policy registered as ``name`` (:data:`marl_aris.registry.POLICIES`) for the
    resolved CONFIG | RUN_DIR | CHECKPOINT, or a UserError (an unknown name lists the known ones;
    ``checkpoint`` needs a RUN_DIR with a checkpoint or a CHECKPOINT)."""
    cls = policy_class(name)
    if name != TRAINED:
        return cls()
    if source.checkpoint is None:
        if source.run_dir is not None:
            raise UserError(f"run folder {str(source.run_dir)!r} has no checkpoint yet")
        raise UserError("--policy checkpoint needs a RUN_DIR or a CHECKPOINT, not a config file")
    return cls(source.checkpoint, source.config)
