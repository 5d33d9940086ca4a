# The paper point (configs/default.yaml: the paper's scenario, the marl_aris learner) in an
# ITU-R P.1410 urban city (alpha 0.3, beta 500 /km^2, gamma 15 m: marl_aris/scenario/city.py) whose
# buildings block the RIS hops (channel.blockage: a blocked hop Rayleigh with 20 dB NLoS excess loss,
# Al-Hourani 2014). resample_layout: a new city (and users, obstacles) every episode, so that a
# policy cannot memorise one map; the one-city variant (the radio map learned from experience, no
# 3-D map) is `--set scenario.resample_layout=false`. docs/urban.md.
# Evaluate: `marl-aris evaluate configs/urban.yaml --policy los`.
extends: default.yaml
scenario:
  resample_layout: true      # urban: a new city every episode (false: one city, learned from experience)
  city: urban                # urban: ITU-R P.1410 (0.3, 500, 15) buildings, none on a user or BS
channel:
  blockage: true             # urban: buildings block the BS -> ARIS and ARIS -> user hops
agents:
  obs_buildings: 8           # urban: each UAV sees its 8 nearest buildings (in the 44.7 m grid: every footprint within ~50 m)
  state_city_grid: 16        # urban: the critic's state holds the city as 16 x 16 cells of mean building height
  phase_mode: los            # urban learner: LOS co-phasing by the simulator, the learner decides moves and lambdas (URBAN_LEARNER)
  move_prior: edge_users     # urban learner: the moves start on los's edge-user path (+613 over hovering in the city, blind), a residual learned on it (URBAN_PAPER_LEARNER; not at hex-8/3, where it ties hovering)
  move_prior_logit: 6.0      # urban learner: 6 nats on the prior move; at 2 or 4 the learned residual drifts below the prior path (URBAN_PAPER_LEARNER)
  mask_illegal_moves: true   # urban learner: moves that would be cancelled are masked (URBAN_LEARNER)
train:
  gae_lambda_moves: 0.95     # urban learner: the moves' own GAE(0.95) advantage, a move's effect lasts (URBAN_LEARNER)
  target_kl: null            # urban: all 20 epochs per update (default.yaml's KL early stopping leaves the moves untrained: docs/learner.md)
  gamma: 0.98                # urban learner: the paper's discount, as measured (default.yaml's 0.01 would hide a move's lasting effect: URBAN_PAPER_LEARNER)
  log_std_init: 0.0          # urban learner: the paper's lambda exploration, as measured (URBAN_PAPER_LEARNER)
