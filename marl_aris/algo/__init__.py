"""MO-PPO building blocks: networks, distributions, the loss (:mod:`~marl_aris.algo.losses`, one
function), rollout storage and typed batches, the update loop, advantage estimators and running
normalisers. The package imports only torch and :mod:`marl_aris.spec` (it sees
:class:`~marl_aris.spec.GroupSpec` s, nothing wireless; ``tests/algo/test_algo_contract.py``
trains it on a toy task); :mod:`marl_aris.train.trainer` puts it to work on the simulator."""
