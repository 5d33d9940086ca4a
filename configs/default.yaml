# The package's default: the paper's scenario with the marl_aris MO-PPO learner on top
# (marl_aris/config/learner.py, LEARNER; docs/learner.md measures each change). paper.yaml keeps
# the paper's MO-PPO exactly as published. `marl-aris config configs/default.yaml` prints every key.
# Train: `marl-aris train configs/default.yaml`; compare: `marl-aris evaluate RUN --policy checkpoint`
# beside `--policy los` (the best heuristic without CSI) and `--policy exhaustive`.
extends: paper.yaml
agents:
  phase_param: los_residual  # phases start at (and learn a residual on) LOS co-phasing (paper: elementwise)
  actor_rates: false         # actors do not see the last slot's rates, only the critic does (paper: true)
  move_prior: hover          # moves learn a residual on hovering, los's path (paper: none)
  move_prior_logit: 4.0      # nats on the hover move: an untrained policy hovers in 93% of its samples
train:
  advantage: gae             # one-step advantages (with gae_lambda 0) instead of eq. 14's n-step return
  gae_lambda: 0.0            # a slot's phases and lambdas change only that slot's reward
  gamma: 0.01                # the critic's next state (the slot's own lambdas and rates) weighs 1% in the advantage (paper: 0.98)
  log_std_init: -1.0         # lambdas explore sigma 0.37 on the pre-action (paper: 1)
  log_std_init_phase: -2.3   # phases explore 0.1 rad around LOS co-phasing (paper: 1 rad, log_std_init)
  lam_init: los              # lambda means start at the los baseline's searched constants (paper: 0.75)
  target_kl: 0.02            # KL early stopping: the update ends after the epoch whose KL exceeds 0.02 nats (paper: all 20)
