# Scale-out: 8 cells on a hexagonal lattice, 3 ARIS, shared-critic MO-PPO (per-entity agents), with
# the marl_aris learner at scale (marl_aris/config/learner.py, SCALE_LEARNER) on top of default.yaml.
# `marl-aris config configs/hex8_uav3.yaml` prints every key.
# Train: `marl-aris train configs/hex8_uav3.yaml --out runs/hex8_uav3`; the checkpoint acts at any other
# (I, M) with the same K: `marl-aris evaluate runs/hex8_uav3 --policy checkpoint --set ...`.
extends: default.yaml
scenario:
  layout: hex                # I BSs on a hexagonal lattice at isd_m, adjacent cells paired into CoMP clusters
  num_cells: 8               # I
  num_uavs: 3                # M
  num_obstacles: 12          # O: the paper's density, 2 per 150 x 150 m, over the grown 360 x 360 m area
system:
  cophase_targets: 2         # learner at scale: every ARIS co-phases toward its 2 nearest edge users (los_residual, los, closed_form)
agents:
  mode: per_entity           # power_<i> and uav_<m> agents, shared actors, one critic on state()
  mask_illegal_moves: true   # learner at scale: moves that would be cancelled get prior logit -20 (an action mask)
  lam_prior: los             # learner at scale: each lambda a residual on los's constant for its own BS
  power_credit: served       # learner at scale: each power agent's lambda credited with its own BS's users' reward
  move_prior: none           # learner at scale: no move prior (default.yaml's hover prior is not measured here)
  move_prior_logit: 2.0      # learner at scale: the key's default
train:
  gae_lambda_moves: 0.95     # learner at scale: the moves' own GAE(0.95) advantage (a move's effect lasts)
  gamma: 0.98                # learner at scale: the paper's discount (default.yaml's 0.01 is not measured here)
  target_kl: null            # learner at scale: all 20 epochs per update, as measured (KL early stopping not measured here yet)
