# The paper point (configs/default.yaml: the paper's scenario, the marl_aris learner) in an
# ITU-R P.1410 urban city (alpha 0.3, beta 500 /km^2, gamma 15 m: marl_aris/scenario/city.py) whose
# buildings block the RIS hops (channel.blockage: a blocked hop Rayleigh with 20 dB NLoS excess loss,
# Al-Hourani 2014). resample_layout: a new city (and users, obstacles) every episode, so that a
# policy cannot memorise one map; the one-city variant (the radio map learned from experience, no
# 3-D map) is `--set scenario.resample_layout=false`. Every other key is configs/default.yaml's.
# Evaluate: `marl-aris evaluate configs/urban.yaml --policy los`; docs/urban.md.
scenario:
  layout: paper              # BS0 (-35,-35), BS1 (35,35), UAV start (0,35)
  num_cells: 2               # I
  num_uavs: 1                # M
  ris_elements: 120          # K (Fig. 2 and 3; Fig. 4 sweeps it)
  num_obstacles: 2           # O
  bs_positions: null         # paper layout: fixed BS positions above
  center_users: null         # drawn uniformly in each cell from layout_seed
  edge_users: null           # drawn uniformly in A outside every cell
  obstacles: null            # drawn uniformly in A, clear of the UAV start
  uav_start: null            # paper layout: (0, 35)
  clusters: null             # paper layout: [[0, 1]]
  layout_seed: 0
  resample_layout: true      # urban: a new city every episode (false: one city, learned from experience)
  slots: 250                 # T
  step_m: 1.0                # unit moves
  area_m: 150.0              # L: A = [-75, 75]^2 m
  cell_radius_m: 30.0        # r: not in the paper, our assumption
  bs_height_m: 25.0          # H_B
  uav_height_m: 50.0         # H_R
  obstacle_height_m: 30.0    # H_O: not in the paper (display only)
  forbidden_radius_m: 10.0   # d_min
  uav_separation_m: 5.0
  isd_m: 70.0
  user_mobility: none        # users stand still (paper); random_walk moves them (beyond the paper)
  user_speed_mps: 1.0        # with user_mobility only
  slot_duration_s: 1.0       # not in the paper: our assumption (UAV unit moves = 1 m/s)
  city: urban                # urban: ITU-R P.1410 (0.3, 500, 15) buildings, none on a user or BS
  buildings: null            # or [[x, y, width, depth, height], ...] in metres
channel:
  tx_power_dbm: 20.0         # P_t (Fig. 2; Fig. 3 sweeps it, Fig. 4 uses 10 dBm)
  bandwidth_hz: 10.0e+6      # BW
  noise_psd_dbm_hz: -174.0   # sigma^2 = -174 + 10 log10(BW) dBm
  rho0_db: -30.0             # rho_0
  kappa_db: 3.0              # Rician factor
  alpha_direct: 3.0
  alpha_interference: 3.5
  alpha_ris: 2.2
  alpha_edge_direct: 3.5     # only used when edge_direct_blocked is false
  edge_direct_blocked: true  # h_if = 0 (paper Sec. II-B)
  phase_bits: null           # continuous phases
  dtype: complex64
  csi_nmse_db: null          # perfect CSI (paper); e.g. -10: CSI-aware methods see estimates
  blockage: true             # urban: buildings block the BS -> ARIS and ARIS -> user hops
  nlos_excess_db: null       # eta_NLoS of a blocked hop: null takes the city's (Al-Hourani 2014)
system:
  access: noma
  ris: true
  enforce_sic: false
  interference_via_ris: false
  rate_min_center_bps_hz: 0.5   # R_c^min
  rate_min_edge_bps_hz: 0.2     # R_f^min
  k_viol: 7.0                   # K_viol
  initial_lam: 0.75
agents:
  mode: joint
  phase_mode: learned
  trajectory: learned
  phase_param: los_residual  # marl_aris learner
  los_targets: 1             # los_residual: edge users each ARIS's LOS co-phasing serves (J > 1: superposed)
  obs_users: 3
  obs_obstacles: 2
  obs_uavs: 2
  obs_bs: 2
  lam_param: sigmoid         # lambda = 0.5 + 0.5 sigmoid(u) (fold: a triangle wave reaching the bounds)
  actor_rates: false         # marl_aris learner
  actor_lambdas: true        # actors see the last lambdas (paper); false: only the critic does
  agent_id_features: false
  move_prior: none           # prior logits on the moves: none | edge_users (toward the assigned edge user)
  move_prior_logit: 2.0      # edge_users: nats on the prior move (0.65 of the probability at the start)
  mask_illegal_moves: false  # true: moves that would be cancelled get prior logit -20 (an action mask)
  lam_prior: none            # prior means of the lambdas: none | los (residuals on los's constant per BS)
  power_credit: team         # per_entity: served credits each power agent's lambda with its own BS's users' reward
train:                       # MO-PPO, Table I (marl_aris/config/train.py documents each key)
  episodes: 750              # N
  num_envs: 25               # paper: 1 -- 25 envs x 10 slots = the paper's 250 transitions
  rollout_slots: 10          # per update (T^; paper: 250); same updates and Adam steps in all
  lr: 2.75e-4
  clip_coef: 0.1
  gamma: 0.98
  epochs: 20                 # E
  target_kl: null            # KL early stopping after an epoch (nats); null: all E epochs
  minibatch_size: 128        # B
  hidden: 64
  advantage: gae             # marl_aris learner
  gae_lambda: 0.0            # marl_aris learner
  gae_lambda_moves: null     # the moves' own GAE lambda, if not the same advantage
  continuous_ratios: joint    # eq. 15: one ratio over phases and lambdas; split: one each
  vf_coef: 0.5
  ent_coef: 0.0
  max_grad_norm: 0.5
  gradient: fused            # closed-form gradient of the plain loss; or autograd
  adam_eps: 1.0e-5
  log_std_init: 0.0
  log_std_init_phase: -2.3   # marl_aris learner
  lam_init: los              # marl_aris learner
  norm_adv: true
  norm_obs: true
  norm_value: true
  checkpoint_every: 1        # rounds of num_envs episodes
  seed: 0
  device: auto
baseline:
  lam: 0.8                   # hover_random_ps
  lam_grid_step: 0.005
  grid_m: 1.0
  mc_samples: 32
  los_search_episodes: 16    # los: episodes its constant lambdas are chosen on
  los_search_seed: 1         # los: their seed (a stream of its own, never evaluated on)
  los_path: hover            # los: hover at the start, or edge_users (fly to the assigned edge user)
  los_targets: 1             # los: edge users each ARIS co-phases toward (J > 1: superposed, reproduce's los_superposed)
  closed_form_targets: 1     # closed_form: edge users each ARIS co-phases toward with CSI (J > 1: superposed)
