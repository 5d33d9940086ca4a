# Scale-out in a city: configs/hex8_uav3.yaml (8 cells on a hexagonal lattice, 3 ARIS, the shared-critic
# marl_aris learner) in an ITU-R P.1410 urban city (alpha 0.3, beta 500 /km^2, gamma 15 m:
# marl_aris/scenario/city.py) whose buildings block the RIS hops (channel.blockage: a blocked hop
# Rayleigh with 20 dB NLoS excess loss, Al-Hourani 2014). resample_layout: a new city every episode;
# one city: `--set scenario.resample_layout=false`. Every other key is configs/hex8_uav3.yaml's.
# docs/urban.md.
scenario:
  layout: hex                # I BSs on a hexagonal lattice at isd_m, adjacent cells paired into CoMP clusters
  num_cells: 8               # I
  num_uavs: 3                # M
  ris_elements: 120          # K, the paper's
  num_obstacles: 12          # O: the paper's density, 2 per 150 x 150 m, over the grown 360 x 360 m area
  bs_positions: null         # generated sites, isd_m apart
  center_users: null         # drawn uniformly in each cell from layout_seed
  edge_users: null           # one per cluster, near the midpoint of its two BSs, outside every cell
  obstacles: null            # drawn uniformly over the grown area, clear of the UAV starts
  uav_start: null            # spread on a circle of radius L/4 around the centre
  clusters: null             # min-degree pairing of adjacent cells (marl_aris/scenario/grids.py)
  layout_seed: 0
  resample_layout: true      # urban: a new city every episode (false: one city, learned from experience)
  slots: 250                 # T
  step_m: 1.0                # unit moves
  area_m: 150.0              # L: grown by the layout to hold every cell (360 m here)
  cell_radius_m: 30.0        # r: not in the paper, our assumption
  bs_height_m: 25.0          # H_B
  uav_height_m: 50.0         # H_R
  obstacle_height_m: 30.0    # H_O: not in the paper (display only)
  forbidden_radius_m: 10.0   # d_min
  uav_separation_m: 5.0
  isd_m: 70.0                # inter-site distance: the paper's BSs are 70 m apart along each axis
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
  blockage: true             # urban: buildings block the BS -> ARIS and ARIS -> user hops
  nlos_excess_db: null       # eta_NLoS of a blocked hop: null takes the city's (20 dB urban, Al-Hourani 2014)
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
  mode: per_entity           # power_<i> and uav_<m> agents, shared actors, one critic on state()
  phase_mode: learned
  trajectory: learned
  phase_param: los_residual  # marl_aris learner
  los_targets: 2             # marl_aris learner at scale: los_residual on the superposed co-phasing toward the 2 nearest edge users
  obs_users: 3
  obs_obstacles: 2
  obs_uavs: 2
  obs_bs: 2
  lam_param: sigmoid         # lambda = 0.5 + 0.5 sigmoid(u) (fold: a triangle wave reaching the bounds)
  actor_rates: false         # marl_aris learner
  actor_lambdas: true        # actors see the last lambdas (paper); false: only the critic does
  agent_id_features: false   # off: one-hot ids would tie the observation size to I and M
  move_prior: none           # prior logits on the moves: none | edge_users (toward the assigned edge user)
  move_prior_logit: 2.0      # edge_users: nats on the prior move (0.65 of the probability at the start)
  mask_illegal_moves: true   # marl_aris learner at scale: moves that would be cancelled get prior logit -20 (an action mask)
  lam_prior: los             # marl_aris learner at scale: each lambda a residual on los's constant for its own BS
  power_credit: served       # marl_aris learner at scale: each power agent's lambda credited with its own BS's users' reward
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
  gae_lambda_moves: 0.95     # marl_aris learner at scale (SCALE_LEARNER): a move's effect lasts
  continuous_ratios: joint    # eq. 15: one ratio over phases and lambdas; split: one each
  vf_coef: 0.5
  ent_coef: 0.0
  max_grad_norm: 0.5
  gradient: fused            # closed-form gradient of the plain loss; or autograd
  adam_eps: 1.0e-5
  log_std_init: -1.0         # marl_aris learner at scale (the lambdas' initial log sigma; the phases' below)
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
