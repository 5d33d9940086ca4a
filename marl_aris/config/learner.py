"""The package's own MO-PPO learner: the overrides that turn the paper's algorithm into it.

``configs/paper.yaml`` runs MO-PPO exactly as published (Table I, two ratios, eq. 14);
``configs/default.yaml`` is the same scenario with :data:`LEARNER` on top (a test keeps the two
equal), and so are the scale-out configs and ``reproduce``'s "MO-PPO (marl_aris)" rows. It stays
MO-PPO (SPEC.md section 3): a discrete and a continuous policy with their own clipped
objectives, a shared trunk and one critic. What each change is worth is measured in ``docs/learner.md``
(ablation table).
"""

from __future__ import annotations

LEARNER: dict[str, object] = {
    # the phases start at (and learn a residual on) line-of-sight co-phasing from the known
    # positions: no CSI, and no need to discover a K-dimensional phase front by exploration
    "agents.phase_param": "los_residual",
    # one-step advantages: the phases and lambdas of a slot change only that slot's reward
    # (fading is redrawn every slot), so returns to the segment's end add only noise
    "train.advantage": "gae",
    "train.gae_lambda": 0.0,
    # the actors do not see the last slot's rates (that slot's fading: noise to the next
    # decision); the centralised critic still does
    "agents.actor_rates": False,
}
"""config key -> value of the marl_aris learner, on top of the paper's MO-PPO"""
