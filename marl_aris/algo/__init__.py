"""MO-PPO building blocks: networks, distributions and the action map, losses, rollout storage,
advantage estimators and running normalisers. :mod:`marl_aris.train.trainer` puts them together."""
