"""The closed-form baseline: hover, CSI-aware co-phasing, best lambda per slot.

Cheap and strong, the reference a learned policy has to beat (SPEC.md section 5). With perfect CSI
at the CPU (the paper's assumption) every slot:

* every UAV hovers at its start;
* every ARIS co-phases its elements toward the edge user nearest to it, maximising the
  non-coherent JT signal of that edge user's cluster (:func:`marl_aris.physics.ris.cophase`:
  exact for a one-BS cluster, principal-eigenvector projection otherwise);
* every cluster's lambdas maximise its share of the eq.-12 reward on the fine grid
  ``baseline.lam_grid_step`` (:class:`marl_aris.physics.power.LambdaSearch`).
"""

from __future__ import annotations

from marl_aris.policies import Action, Policy
from marl_aris.sim.simulator import BatchedSimulator


class ClosedFormPolicy(Policy):
    """Hover + CSI-aware co-phasing + best lambda."""

    name = "closed_form"
    overrides = {"agents.phase_mode": "learned"}

    def act(self, sim: BatchedSimulator) -> Action:
        return Action(sim.hover(), sim.cophase, sim.lambda_search)
