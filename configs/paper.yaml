# The paper's setup (Sec. IV-A and Table I): I = 2 cells, one CoMP cluster {0, 1}, one edge user,
# M = 1 ARIS with K = 120 elements, O = 2 obstacles, T = 250 slots, and MO-PPO as published.
# These are the typed config's defaults (marl_aris/config/, one docstring per key), so this file
# sets nothing: `marl-aris config configs/paper.yaml` prints every key it resolves to.
# Run `marl-aris evaluate configs/paper.yaml --policy closed_form` or
# `marl-aris train configs/paper.yaml`; the other configs extend this one.
{}
