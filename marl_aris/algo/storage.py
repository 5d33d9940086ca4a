"""Rollout storage and the typed batches the loss reads.

A rollout is a segment of up to T^ = ``train.rollout_slots`` slots of N environments, preallocated
on the training device. Per learning group g with A agents, D observation values, H discrete
decisions of n choices and C continuous pre-actions, a :class:`GroupBatch` holds (leading
dimensions ``[T^, N]`` in the storage, ``[B]`` in a batch):

=======================  =================  ==================================================
field                    shape per sample   meaning
=======================  =================  ==================================================
``obs``                  ``[A, D]``         normalised observation the action was taken on
``discrete``             ``[A, H]`` long    sampled choices (the moves)
``u``                    ``[A, C]``         sampled Gaussian pre-actions (before the map to bounds)
``logp_discrete_old``    ``[A]``            log pi_d_old of the sampled choices
``logp_cont_old``        ``[A]``            log pi_c_old of u
``logp_values_old``      ``[A, C]``         its terms, one per value of u (they sum to
                                            ``logp_cont_old``; filled where the continuous
                                            policy has more than one ratio)
``prior``                ``[A, H, n]``      the environment's prior logits of the discrete
                                            decisions (groups with ``prior_logits``; else None)
``prior_mean``           ``[A, C]``         its prior means of the pre-actions (groups with
                                            ``prior_means``; else None)
``adv``                  ``[A]``            the agents' own advantages of their continuous
                                            values (groups with ``own_rewards``, in a batch
                                            only; else None: the team's ``adv``)
=======================  =================  ==================================================

and a :class:`Batch` adds, per sample, ``state [S]`` (normalised critic input), ``adv`` (the
advantage), ``ret`` (the critic target) and, where the discrete policy has an advantage of its
own, ``adv_discrete`` (else None: both policies use ``adv``). The storage also holds, per slot
and environment, ``value`` (V(s_t), denormalised), ``reward`` (team reward r_t), ``truncated``
(the episode ended after slot t) and ``final_value`` (V of the episode's final state where
truncated), and ``last_value [N]``, V of the state after the segment, for bootstrapping;
``own_reward`` holds, per group with ``own_rewards``, the agents' own rewards ``[T^, N, A]``.

A new per-sample quantity (say an old value for value clipping) is one field of
:class:`GroupBatch` or :class:`Batch`; :class:`PackedBatch` packs every field it finds.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, fields, replace
from typing import Any

import torch
import torch.nn.functional as F

from marl_aris.spec import GroupSpec


@dataclass
class GroupBatch:
    """Samples of one agent group (see the module docstring for the fields).

    ``onehot`` ``[..., A, H, n]`` float is the one-hot of ``discrete`` where a consumer asked for
    it (:meth:`Batch.with_onehot`: the closed-form gradient reads it), else None.
    """

    obs: torch.Tensor
    discrete: torch.Tensor
    u: torch.Tensor
    logp_discrete_old: torch.Tensor
    logp_cont_old: torch.Tensor
    onehot: torch.Tensor | None = None
    logp_values_old: torch.Tensor | None = None
    prior: torch.Tensor | None = None
    prior_mean: torch.Tensor | None = None
    adv: torch.Tensor | None = None


@dataclass
class Batch:
    """B transitions: the critic's ``state [B, S]``, ``adv [B]``, ``ret [B]``, the groups'
    :class:`GroupBatch` es (group name -> ``[B, A, ...]``) and ``adv_discrete [B]``, the
    discrete policy's own advantage (None: ``adv``)."""

    state: torch.Tensor
    adv: torch.Tensor
    ret: torch.Tensor
    groups: dict[str, GroupBatch]
    adv_discrete: torch.Tensor | None = None

    def map(self, fn) -> Batch:
        """A batch of ``fn(tensor)`` for every tensor (None stays None)."""

        def one(obj):
            return replace(
                obj,
                **{
                    f.name: None if getattr(obj, f.name) is None else fn(getattr(obj, f.name))
                    for f in fields(obj)
                    if f.name != "groups"
                },
            )

        return replace(one(self), groups={n: one(g) for n, g in self.groups.items()})

    def with_onehot(self, specs: dict[str, GroupSpec]) -> Batch:
        """The batch with ``onehot`` filled for every group with discrete decisions."""
        return replace(
            self,
            groups={
                n: replace(g, onehot=F.one_hot(g.discrete, specs[n].num_choices).float())
                if specs[n].num_heads
                else g
                for n, g in self.groups.items()
            },
        )


class RolloutStorage:
    """Buffers of one rollout (see the module docstring).

    Args:
        groups: the learning groups.
        slots: T^, the segment length.
        num_envs: N.
        state_dim: S.
        device: torch device.
    """

    def __init__(
        self, groups: dict[str, GroupSpec], slots: int, num_envs: int, state_dim: int, device: torch.device
    ):
        T, N = slots, num_envs
        f: dict[str, Any] = dict(dtype=torch.float32, device=device)
        self.state = torch.zeros(T, N, state_dim, **f)
        self.value = torch.zeros(T, N, **f)
        self.reward = torch.zeros(T, N, **f)
        self.truncated = torch.zeros(T, N, dtype=torch.bool, device=device)
        self.final_value = torch.zeros(T, N, **f)
        self.last_value = torch.zeros(N, **f)
        self.groups = {
            name: GroupBatch(
                obs=torch.zeros(T, N, g.num_agents, g.obs_dim, **f),
                discrete=torch.zeros(T, N, g.num_agents, g.num_heads, dtype=torch.long, device=device),
                u=torch.zeros(T, N, g.num_agents, g.cont_dim, **f),
                logp_discrete_old=torch.zeros(T, N, g.num_agents, **f),
                logp_cont_old=torch.zeros(T, N, g.num_agents, **f),
                logp_values_old=torch.zeros(T, N, g.num_agents, g.cont_dim, **f),
                prior=(
                    torch.zeros(T, N, g.num_agents, g.num_heads, g.num_choices, **f)
                    if g.prior_logits and g.num_heads
                    else None
                ),
                prior_mean=(
                    torch.zeros(T, N, g.num_agents, g.cont_dim, **f) if g.prior_means and g.cont_dim else None
                ),
            )
            for name, g in groups.items()
        }
        self.own_reward = {
            name: torch.zeros(T, N, g.num_agents, **f) for name, g in groups.items() if g.own_rewards
        }

    def batch(
        self,
        slots: int,
        num_envs: int,
        adv: torch.Tensor,
        ret: torch.Tensor,
        adv_discrete: torch.Tensor | None = None,
        own_adv: dict[str, torch.Tensor] | None = None,
    ) -> Batch:
        """The first ``slots`` slots of the first ``num_envs`` environments as a :class:`Batch`
        of ``slots * num_envs`` samples, with advantages and returns ``[slots, num_envs]`` (and
        the discrete policy's own advantages, if any, and group -> the agents' own advantages
        ``[slots, num_envs, A]`` of the groups that have them)."""
        own_adv = own_adv or {}
        groups = {n: replace(g, adv=own_adv.get(n)) for n, g in self.groups.items()}
        full = Batch(self.state, adv, ret, groups, adv_discrete)
        return full.map(lambda v: v[:slots, :num_envs].flatten(0, 1))


class PackedBatch:
    """A :class:`Batch` packed into one float matrix, so that a minibatch is one gather.

    The update draws about 30k minibatches (paper Table I); gathering each of the ~10 tensors of a
    transition separately costs more than the arithmetic. Every ``[M, ...]`` tensor of the batch
    becomes a column block of one ``[M, F]`` float matrix (long choices are stored as floats,
    exact for small integers), shuffled with one gather per epoch, and :meth:`minibatches`
    returns :class:`Batch` es of views of consecutive rows with the original shapes and dtypes.

    Args:
        batch: ``[M, ...]`` tensors (from :meth:`RolloutStorage.batch`).
    """

    def __init__(self, batch: Batch):
        self.size = batch.state.shape[0]
        columns: list[torch.Tensor] = []
        start = 0

        def plan(obj) -> dict[str, tuple[int, int, tuple[int, ...], torch.dtype] | None]:
            """field -> its column block (None for a None field)."""
            nonlocal start
            out: dict[str, tuple[int, int, tuple[int, ...], torch.dtype] | None] = {}
            for f in fields(obj):
                v = getattr(obj, f.name)
                if f.name == "groups" or v is None:
                    out[f.name] = None
                    continue
                width = v[0].numel()
                out[f.name] = (start, start + width, tuple(v.shape[1:]), v.dtype)
                columns.append(v.reshape(self.size, width).float())
                start += width
            return out

        self._top = plan(batch)
        del self._top["groups"]
        self._groups = {name: plan(g) for name, g in batch.groups.items()}
        self.data = torch.cat(columns, 1)  # [M, F]

    def minibatches(self, perm: torch.Tensor, size: int) -> Iterator[Batch]:
        """The rows in the order ``perm [M]`` (one gather per epoch), in minibatches of ``size``
        rows, each a :class:`Batch` of ``[B, ...]`` views."""
        rows = self.data[perm]
        for start in range(0, self.size, size):
            yield self._unpack(rows[start : start + size])

    def _unpack(self, rows: torch.Tensor) -> Batch:
        B = rows.shape[0]

        def views(plan: dict) -> dict[str, Any]:
            out: dict[str, Any] = {}
            for name, slot in plan.items():
                if slot is None:
                    out[name] = None
                    continue
                start, stop, shape, dtype = slot
                v = rows[:, start:stop].view(B, *shape)
                out[name] = v if dtype == rows.dtype else v.to(dtype)
            return out

        return Batch(**views(self._top), groups={n: GroupBatch(**views(p)) for n, p in self._groups.items()})
