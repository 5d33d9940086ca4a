"""Rollout storage: a segment of up to T = ``train.rollout_slots`` slots of N environments,
preallocated on the training device.

Per learning group g with A agents, D observation values, H moves and C continuous pre-actions:

==================  =====================  =============================================
key                 shape                  meaning
==================  =====================  =============================================
``g/obs``           ``[T, N, A, D]``       normalised observation the action was taken on
``g/move``          ``[T, N, A, H]`` long  sampled moves
``g/u``             ``[T, N, A, C]``       sampled Gaussian pre-actions (before mapping)
``g/logp_old``      ``[T, N, A, 2]``       log pi_d_old of the moves, log pi_c_old of u
``state``           ``[T, N, S]``          normalised critic input
``value``           ``[T, N]``             V(s_t), denormalised
``reward``          ``[T, N]``             team reward r_t (eq. 12)
``truncated``       ``[T, N]`` bool        the episode ended (by truncation) after slot t
``final_value``     ``[T, N]``             V of the episode's final state where truncated
==================  =====================  =============================================

plus ``last_value [N]``, V of the state after the segment, for bootstrapping.
"""

from __future__ import annotations

from collections.abc import Iterator

import torch

from marl_aris.envs.vector import GroupSpec


class RolloutStorage:
    """Buffers of one rollout (see the module docstring).

    Args:
        groups: the learning groups.
        slots: T, the segment length.
        num_envs: N.
        state_dim: S.
        device: torch device.
    """

    def __init__(self, groups: dict[str, GroupSpec], slots: int, num_envs: int, state_dim: int,
                 device: torch.device):
        T, N = slots, num_envs
        f = dict(dtype=torch.float32, device=device)
        self.data: dict[str, torch.Tensor] = {
            "state": torch.zeros(T, N, state_dim, **f),
            "value": torch.zeros(T, N, **f),
            "reward": torch.zeros(T, N, **f),
            "truncated": torch.zeros(T, N, dtype=torch.bool, device=device),
            "final_value": torch.zeros(T, N, **f),
        }
        for name, g in groups.items():
            A = g.num_agents
            self.data[f"{name}/obs"] = torch.zeros(T, N, A, g.obs_dim, **f)
            self.data[f"{name}/move"] = torch.zeros(T, N, A, g.num_moves, dtype=torch.long,
                                                    device=device)
            self.data[f"{name}/u"] = torch.zeros(T, N, A, g.cont_dim, **f)
            self.data[f"{name}/logp_old"] = torch.zeros(T, N, A, 2, **f)
        self.last_value = torch.zeros(N, **f)

    def __getitem__(self, key: str) -> torch.Tensor:
        return self.data[key]

    def batch(self, slots: int, num_envs: int, **extra: torch.Tensor) -> dict[str, torch.Tensor]:
        """What the loss reads of the first ``slots`` slots of the first ``num_envs``
        environments (observations, actions, old log-probabilities, state), flattened to
        ``[slots * num_envs, ...]``; ``extra``: more ``[slots, num_envs]`` tensors (advantages,
        returns) flattened the same way."""
        items = {**self.data, **extra}
        return {k: v[:slots, :num_envs].flatten(0, 1) for k, v in items.items()
                if k not in ("value", "reward", "truncated", "final_value")}


class PackedBatch:
    """A flattened batch packed into one float matrix, so that a minibatch is one gather.

    The update draws about 30k minibatches (paper Table I); gathering each of the ~8 tensors of a
    transition separately costs more than the arithmetic. Every ``[M, ...]`` tensor of ``batch``
    becomes a column block of one ``[M, F]`` float matrix (long moves are stored as floats, exact
    for the 5 move indices), shuffled with one gather per epoch, and :meth:`minibatches` returns
    views of consecutive rows with the original shapes and dtypes.

    Args:
        batch: key -> ``[M, ...]`` tensor (from :meth:`RolloutStorage.batch`).
    """

    def __init__(self, batch: dict[str, torch.Tensor]):
        self.size = next(iter(batch.values())).shape[0]
        self.layout: list[tuple[str, int, int, tuple[int, ...], torch.dtype]] = []
        columns, start = [], 0
        for key, value in batch.items():
            width = value[0].numel()
            self.layout.append((key, start, start + width, tuple(value.shape[1:]), value.dtype))
            columns.append(value.reshape(self.size, width).float())
            start += width
        self.data = torch.cat(columns, 1)  # [M, F]

    def minibatches(self, perm: torch.Tensor, size: int) -> Iterator[dict[str, torch.Tensor]]:
        """The rows in the order ``perm [M]`` (one gather per epoch), in minibatches of ``size``
        rows, each as key -> ``[B, ...]`` tensors (views)."""
        rows = self.data[perm]
        for start in range(0, self.size, size):
            yield self._unpack(rows[start:start + size])

    def _unpack(self, rows: torch.Tensor) -> dict[str, torch.Tensor]:
        out = {}
        for key, start, stop, shape, dtype in self.layout:
            view = rows[:, start:stop].view(rows.shape[0], *shape)
            out[key] = view if dtype == rows.dtype else view.to(dtype)
        return out
