"""The closed-form baseline: hover, CSI-aware co-phasing, best lambda per slot.

Cheap and strong, the reference a learned policy has to beat (docs/baselines.md). With perfect CSI
at the CPU (the paper's assumption) every slot:

* every UAV hovers at its start;
* every ARIS co-phases its elements toward the edge user nearest to it, maximising the
  non-coherent JT signal of that edge user's cluster (:func:`marl_aris.physics.ris.cophase`:
  exact for a one-BS cluster, principal-eigenvector projection otherwise), or, with
  ``system.cophase_targets: J`` > 1, reflects the superposition of its co-phasings toward
  its J nearest edge users (the CSI counterpart of ``los`` with the same key);
* every cluster's lambdas maximise its share of the eq.-12 reward on the fine grid
  ``baseline.lam_grid_step`` (:class:`marl_aris.physics.power.LambdaSearch`).
"""

from __future__ import annotations

from functools import partial

from marl_aris.policies import Action, Policy
from marl_aris.sim.simulator import BatchedSimulator


class ClosedFormPolicy(Policy):
    """Hover + CSI-aware co-phasing + best lambda."""

    name = "closed_form"
    overrides = {"agents.phase_mode": "learned"}

    def __init__(self, targets: int | None = None):
        """``targets`` sets ``system.cophase_targets`` (edge users co-phased per ARIS) when
        given."""
        if targets is not None:
            self.overrides = {**ClosedFormPolicy.overrides, "system.cophase_targets": targets}

    def act(self, sim: BatchedSimulator) -> Action:
        return Action(
            sim.hover(), partial(sim.cophase, targets=sim.cfg.system.cophase_targets), sim.lambda_search
        )
