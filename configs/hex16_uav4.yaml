# Scale-out: 16 cells on a hexagonal lattice, 4 ARIS: hex8_uav3.yaml (shared-critic MO-PPO, the
# marl_aris learner at scale) at a larger size. `marl-aris config configs/hex16_uav4.yaml` prints every key.
# Train: `marl-aris train configs/hex16_uav4.yaml --out runs/hex16_uav4`; the checkpoint acts at any other
# (I, M) with the same K: `marl-aris evaluate runs/hex16_uav4 --policy checkpoint --set ...`.
extends: hex8_uav3.yaml
scenario:
  num_cells: 16              # I
  num_uavs: 4                # M
