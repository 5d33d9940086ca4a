"""The no-RIS baseline: the reflected paths removed, the best lambda every slot (CSI-aware).

Runs the scenario with ``system.ris: false`` (every reflected term dropped);
the UAV is irrelevant and hovers. With the paper's blocked BS -> edge-user links the edge user then
hears only noise and inter-cluster interference, so this is the floor that every RIS method
should clear. The lambda search (:class:`marl_aris.physics.power.LambdaSearch`) makes it the best
no-RIS operating point, not a strawman.
"""

from __future__ import annotations

from marl_aris.policies import Action, Policy
from marl_aris.sim.simulator import BatchedSimulator


class NoRisPolicy(Policy):
    """No RIS; hover; best lambda per slot."""

    name = "no_ris"
    overrides = {"system.ris": False, "agents.phase_mode": "learned"}

    def act(self, sim: BatchedSimulator) -> Action:
        lam = sim.lambda_search if sim.cfg.system.access == "noma" else None
        return Action(sim.hover(), None, lam)
