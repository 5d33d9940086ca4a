# Scale-out: 4 cells on a line, 2 ARIS: hex8_uav3.yaml (shared-critic MO-PPO, the marl_aris learner
# at scale) on a line layout. `marl-aris config configs/line4_uav2.yaml` prints every key.
# Train: `marl-aris train configs/line4_uav2.yaml --out runs/line4_uav2`; the checkpoint acts at any other
# (I, M) with the same K: `marl-aris evaluate runs/line4_uav2 --policy checkpoint --set ...`.
extends: hex8_uav3.yaml
scenario:
  layout: line               # I BSs on a line at isd_m, adjacent cells paired into CoMP clusters
  num_cells: 4               # I
  num_uavs: 2                # M
  num_obstacles: 7           # O: the paper's density, 2 per 150 x 150 m, over the grown 290 x 290 m area
