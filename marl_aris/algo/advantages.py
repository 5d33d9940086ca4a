"""Advantage estimators over a rollout segment of T^ slots of N environments.

A rollout holds ``[T^, N]`` tensors. An episode may end inside it: by *truncation* after T slots
(the episode is cut, the MDP goes on), so the value after the last slot of the
episode is bootstrapped from ``V(s_T)`` of its final state, never set to zero, and no return
crosses into the next episode. After the segment's last slot the value of the current state
bootstraps.

* ``nstep`` -- the paper's eq. 14 as A3C computes it (Mnih et al. 2016, the paper's reference):
  each slot uses the longest n-step return inside the segment (the PPO paper's eq. 10)::

      A_t = sum_{k=0}^{h-1} gamma^k r_{t+k} + gamma^h V(s_{t+h}) - V(s_t)

  where t + h is the end of the segment or of the episode, whichever comes first. This is GAE
  with lambda = 1.
* ``gae`` -- generalised advantage estimation (Schulman et al. 2016)::

      delta_t = r_t + gamma V(s_{t+1}) - V(s_t),   A_t = sum_k (gamma lambda)^k delta_{t+k}

:func:`advantages` computes both with the backward recursion ``A_t = delta_t + gamma lambda
A_{t+1}``, the recursion restarting where an episode was truncated.

* own (one-slot) advantages of agents with rewards of their own, for actions that change only
  their own slot's reward (:func:`own_advantages`): the reward against the leave-one-out mean of
  the same agent's rewards over the segment's other samples (the baseline of RLOO, Kool et al.
  2019), with no critic::

      A_{t,n,i} = r_{t,n,i} - (sum_{t',n'} r_{t',n',i} - r_{t,n,i}) / (T^ N - 1)
"""

from __future__ import annotations

import torch


def advantages(
    rewards: torch.Tensor,
    values: torch.Tensor,
    truncated: torch.Tensor,
    final_values: torch.Tensor,
    last_value: torch.Tensor,
    gamma: float,
    gae_lambda: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """GAE(gamma, lambda) over a segment; lambda = 1 is the eq.-14 n-step estimator.

    Args:
        rewards: ``[T^, N]``, r_t.
        values: ``[T^, N]``, V(s_t) (denormalised).
        truncated: ``[T^, N]`` bool, the episode ended after slot t.
        final_values: ``[T^, N]``, V of the final state where ``truncated`` (ignored elsewhere).
        last_value: ``[N]``, V of the state after the segment's last slot.
        gamma: discount factor.
        gae_lambda: lambda in [0, 1].

    Returns:
        advantages ``[T^, N]`` and returns ``[T^, N]`` (advantages + values, the critic target).
    """
    adv = torch.zeros_like(rewards)
    next_value, next_adv = last_value, torch.zeros_like(last_value)
    for t in reversed(range(rewards.shape[0])):  # loop over time, CleanRL ppo_continuous_action.py
        cut = truncated[t]
        next_value = torch.where(cut, final_values[t], next_value)
        delta = rewards[t] + gamma * next_value - values[t]
        adv[t] = delta + gamma * gae_lambda * torch.where(cut, 0.0, next_adv)
        next_value, next_adv = values[t], adv[t]
    return adv, adv + values


def own_advantages(rewards: torch.Tensor) -> torch.Tensor:
    """One-slot advantages of the agents' own rewards against the leave-one-out mean of each
    agent's rewards over the segment (module docstring).

    Args:
        rewards: ``[T^, N, A]``, r_{t,n,i} of each of A agents.

    Returns:
        ``[T^, N, A]`` advantages (the rewards minus their mean when there is one sample).
    """
    count = rewards.shape[0] * rewards.shape[1]
    total = rewards.sum((0, 1), keepdim=True)
    if count == 1:
        return rewards - total
    return rewards - (total - rewards) / (count - 1)
