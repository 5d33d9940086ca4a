"""The package's own MO-PPO learner: the overrides that turn the paper's algorithm into it.

``configs/paper.yaml`` runs MO-PPO exactly as published (Table I, two ratios, eq. 14);
``configs/default.yaml`` is the same scenario with :data:`LEARNER` on top (a test keeps the two
equal), and so are the scale-out configs (with :data:`SCALE_LEARNER` on top) and ``reproduce``'s
"MO-PPO (marl_aris)" rows. It stays
MO-PPO: a discrete and a continuous policy with their own clipped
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
    # the lambdas start at the constants the los baseline searches (on its own noise stream):
    # the optimum lies on the boundary (0.505 at the paper's BS0), where the sigmoid is flat
    "train.lam_init": "los",
    # the phases explore 0.1 rad around line-of-sight co-phasing instead of 1 rad: the best
    # lambda depends on the phases being coherent (0.945 at BS1 with coherent phases, about
    # 0.65 under 1 rad of phase noise), so lambdas learned under incoherent phases are wrong
    # for the deterministic policy
    "train.log_std_init_phase": -2.3,
    # KL early stopping: one ratio over 120 phases of sigma 0.1 and 2 lambdas leaves the clip
    # range after one Adam step (clip fraction 0.97), so the clip limited nothing and, over 20
    # epochs an update, the lambdas drifted from los's constants (seed 72 ended 21 below los,
    # 19 of it the lambdas'); the update now ends after the epoch whose KL exceeds 0.02 nats
    # (docs/learner.md, "No drift below los")
    "train.target_kl": 0.02,
    # the moves learn a residual on hovering (los's path), 4 nats on the hover move: with the
    # early stop the move policy hardly trains (approx. KL below 1e-4 per update), so without a
    # prior its near-uniform moves' argmax left los's hover point (fresh seeds 91, 93: -2.4 and
    # -5.1 below los from the path alone); with 2 nats a few states still crossed the margin
    # (seed 112: 3 moves an episode, -2.8) (docs/learner.md, "No drift below los")
    "agents.move_prior": "hover",
    "agents.move_prior_logit": 4.0,
    # the lambdas explore sigma 0.37 on the pre-action instead of 1 (the phases keep 0.1 rad),
    # as at scale: the sigmoid's optimum sits near its boundary (at the paper point alone it
    # did not stop the drift below: seed 113 still -27)
    "train.log_std_init": -1.0,
    # gamma 0.01 instead of the paper's 0.98: with the one-step advantage
    # r_t + gamma V(s_{t+1}) - V(s_t) the critic's next state holds the slot's own lambdas and
    # rates, so gamma V(s_{t+1}) (about 50 slots' worth of value at 0.98) credits a slot's
    # action with what the critic reads into them, not only with its reward: BS1's lambda
    # moved off los's 0.945 to 0.913-0.987 on seeds 111-114 (seed 113: 27 below los), further
    # with larger minibatches or per-value clipping (a biased gradient followed more
    # faithfully). At 0.01 it stays within 0.002 and the learner ends at los on seeds 111-113.
    # Fading is white across slots: only a move changes later slots, and the hover prior
    # holds the moves at the paper point (docs/learner.md, "No drift below los")
    "train.gamma": 0.01,
}
"""config key -> value of the marl_aris learner, on top of the paper's MO-PPO"""

SCALE_LEARNER: dict[str, object] = {
    # at scale the path is the lever: at hex-8/3 a UAV starts 50-63 m from the edge users, and
    # `los` earns 5% more above them than at the starts; a move's effect lasts every later slot,
    # so the moves' advantage is GAE(0.95) (the phases and lambdas keep one-step advantages).
    # At the paper point, where the path is worth about 0.3%, it did not help (docs/learner.md)
    "train.gae_lambda_moves": 0.95,
    # each power agent's lambda is credited with its own BS's two users' shares of the reward:
    # with 8-16 BSs, the other clusters' fading is noise in a lambda's team advantage
    "agents.power_credit": "served",
    # an ARIS between two clusters co-phases toward the superposition of its two nearest edge
    # users (at hex-16/4, 4 ARIS serve 8 edge users; `los` toward the nearest leaves half of them
    # below R_f^min)
    "system.cophase_targets": 2,
    # each BS's lambda is a residual on its own `los` constant (a power policy shared by 16 BSs
    # otherwise starts every BS at their mean), with LEARNER's narrower lambda exploration (sigma
    # 0.37 on the pre-action: the sigmoid's optimum sits near its boundary)
    "agents.lam_prior": "los",
    # the moves that would be cancelled are masked (a deterministic policy otherwise can keep
    # pushing against the area's edge: K_viol per slot)
    "agents.mask_illegal_moves": True,
    # the learner at scale was measured with all E epochs per update, no move prior and the
    # paper's gamma; KL early stopping, the hover prior and gamma 0.01 (LEARNER) are not
    # measured there (in free space the 2-nat hover prior scored below the learner:
    # docs/learner.md, ablation table)
    "train.target_kl": None,
    "agents.move_prior": "none",
    "agents.move_prior_logit": 2.0,
    # the moves' GAE(0.95) needs the paper's discount: a move's effect lasts every later slot
    "train.gamma": 0.98,
}
"""config key -> value of the marl_aris learner at scale (the multi-UAV configs
``configs/hex8_uav3.yaml``, ``configs/hex16_uav4.yaml``, ``configs/line4_uav2.yaml`` and
``reproduce scale``'s points), on top of :data:`LEARNER`"""

URBAN_LEARNER: dict[str, object] = {
    # in a city the phases are the simulator's line-of-sight co-phasing of the position after the
    # move, not learned: with the buildings observed (agents.obs_buildings, state_city_grid) the
    # 120 phase residuals of los_residual drift by about 0.6 rad per element and update (approx.
    # KL 460-2,400 per update against 4-29 without the city views: the move head's gradients
    # move the shared trunk, and a clipped ratio over 122 values holds nothing back), so the
    # learner loses the coherent phases it started with; no phase a policy without CSI picks
    # does better in expectation than co-phasing the line of sight (a blocked hop has none to
    # co-phase). The learner decides the moves and the lambdas (docs/urban.md)
    "agents.phase_mode": "los",
    # where the UAV flies is the lever in a city (blind `los` along the edge-user path earns
    # +613 over hovering at the paper point, 55% -> 14% of edge hops blocked): a move's effect
    # lasts, so the moves' own GAE(0.95) advantage, as at scale
    "train.gae_lambda_moves": 0.95,
    # the moves that would be cancelled are masked: with the city views and no mask the paper
    # point's deterministic policy pushed against the area's edge 43 times per episode (K_viol each)
    "agents.mask_illegal_moves": True,
    # all E epochs per update, as the learner at scale: LEARNER's KL early stopping (0.02 nats)
    # leaves the moves untrained in a city (docs/learner.md); the urban runs of docs/urban.md
    # were measured so
    "train.target_kl": None,
}
"""config key -> value of the marl_aris learner in a city (``configs/urban.yaml``,
``configs/urban_hex8_uav3.yaml``), on top of :data:`LEARNER` (and :data:`SCALE_LEARNER`)"""

URBAN_PAPER_LEARNER: dict[str, object] = {
    # the moves start on the edge-user path: prior logits (agents.move_prior_logit, 2 nats) on the
    # greedy legal move toward the UAV's assigned edge user, on which the learner learns a residual
    # (toward the clear spots its building views show). Without it the moves explored per slot do
    # not find the path that pays in a city (300 episodes closed 16% of the gap from `los` to
    # `los_map`), while the blind `los` along that path (the prior's own policy) earns +613 over
    # hovering on 20 held-out cities (edge hops blocked 55% -> 14%: a hop that leaves its user
    # steeply clears the buildings around it). Not at hex-8/3: there the same path ties hovering in
    # the city (-40 +- 233 on 20 held-out cities, paired), so the prior would hand the learner
    # nothing (docs/urban.md)
    "agents.move_prior": "edge_users",
    # 6 nats (the prior move's probability 0.99 of the 5 moves at the start), not the default 2: on
    # validation cities (evaluation seeds 2000 + s, 3 seeds x 10 cities, paired) the learner's
    # residual drifts below its prior's policy at 2 nats (-326 +- 191 after 150 episodes; KL
    # early stopping the same) and at 4 (-120 +- 133; -318 +- 196 after 450 episodes), and stays
    # on it at 6 (-11 +- 18; after 750 episodes -223 +- 178): the move policy learns no refinement
    # that pays, so the study trains 150
    "agents.move_prior_logit": 6.0,
    # the urban runs of docs/urban.md were measured with the paper's gamma 0.98 and lambda
    # exploration (log_std_init 0), not LEARNER's 0.01 and -1 (measured in free space, where a
    # slot's actions change only that slot's reward): in a city a move's effect lasts until the
    # UAV is over its user, 60-90 slots, which gamma 0.01 would hide from the moves' advantage
    "train.gamma": 0.98,
    "train.log_std_init": 0.0,
}
"""config key -> value of the marl_aris learner in a city at the paper point (``configs/urban.yaml``),
on top of :data:`URBAN_LEARNER`"""
