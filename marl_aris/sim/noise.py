"""Seeded per-slot random draws for the batched simulator.

Every slot the simulator needs one block of standard complex Gaussians ``CN(0, 1)`` per
environment (direct and RIS fading) and, with ``phase_mode: random``, one block of uniform phases.
They come from torch generators in a fixed order, so a seed fixes the whole episode.

On the CPU torch's Gaussian sampler runs on one core (its Mersenne Twister is sequential), so the
next slot's block is drawn on a worker thread while the current slot is computed: the stream is
identical with and without prefetching, only faster. ``per_env=True`` gives every environment its
own generator, so environment j of a batch draws exactly what a single environment seeded the same
way draws (slower: one call per environment).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor

import torch

from marl_aris.seeding import env_seeds

PREFETCH_MIN_ENVS = 512
"""smallest batch whose noise is prefetched by default: below it the hand-off to the worker thread
(and its contention for the GIL) costs more than drawing the block in line saves (the crossover
measured with ``marl-aris bench --num-envs N`` on the 2-core development machine)"""


class NoiseStream:
    """Blocks of ``[N, width]`` complex normals (and ``[N, uniform_width]`` uniform phases).

    Args:
        num_envs: N.
        width: complex Gaussians per environment per slot.
        uniform_width: uniform phases in [-pi, pi) per environment per slot (0: none).
        dtype: complex dtype of the Gaussians (their real counterpart for the phases).
        device: torch device.
        per_env: one generator per environment instead of one for the batch.
        prefetch: draw the next block on a worker thread (default: on for the CPU with at least
            :data:`PREFETCH_MIN_ENVS` environments).
    """

    def __init__(
        self,
        num_envs: int,
        width: int,
        uniform_width: int,
        dtype: torch.dtype,
        device: torch.device,
        per_env: bool = False,
        prefetch: bool | None = None,
    ):
        self.num_envs = num_envs
        self.width = width
        self.uniform_width = uniform_width
        self.dtype = dtype
        self.real_dtype = torch.empty((), dtype=dtype).real.dtype
        self.device = device
        self.per_env = per_env
        count = num_envs if per_env else 1
        self.generators = [torch.Generator(device=device) for _ in range(count)]
        if prefetch is None:
            prefetch = device.type == "cpu" and num_envs >= PREFETCH_MIN_ENVS
        self.prefetch = prefetch
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="marl-aris-noise") if self.prefetch else None
        self._pending: Future | None = None
        self.seed(0)

    # -- seeding ---------------------------------------------------------------------------------

    def seed(self, seed: int | Sequence[int], env_ids: Sequence[int] | None = None) -> None:
        """Reseed. One int seeds the batch (per-env: env j gets ``seed + j``); a sequence gives
        one seed per environment in ``env_ids`` (per-env streams only)."""
        pending = self._take()
        if self.per_env:
            ids = list(range(self.num_envs)) if env_ids is None else list(env_ids)
            seeds = env_seeds(seed, ids)
            if len(seeds) != len(ids):
                raise ValueError(f"got {len(seeds)} seeds for {len(ids)} environments")
            for j, s in zip(ids, seeds):
                self.generators[j].manual_seed(s)
            if pending is not None and len(ids) < self.num_envs:
                # the other rows of the block already drawn stay valid; redraw the reseeded ones
                for j in ids:
                    self._state_before_pending[j] = self.generators[j].get_state()  # for get_state
                    self._fill_row(*pending, j)
                self._pending = _done(pending)
                return
        else:
            if env_ids is not None and len(env_ids) != self.num_envs:
                raise ValueError(
                    "a batch noise stream is seeded for all environments at once; "
                    "use per_env=True to seed environments separately"
                )
            if not isinstance(seed, int):
                raise ValueError("a batch noise stream takes a single int seed")
            self.generators[0].manual_seed(int(seed))
        self._launch()

    # -- drawing ---------------------------------------------------------------------------------

    def next(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The next slot's ``normal [N, width]`` complex and ``uniform [N, uniform_width]``."""
        if self._pool is None:
            return self._draw()
        block = self._take()
        self._launch()
        return block

    def _fill_row(self, normal: torch.Tensor, uniform: torch.Tensor | None, j: int) -> None:
        gen = self.generators[j]
        normal[j].normal_(generator=gen)
        if uniform is not None:
            uniform[j].uniform_(-math.pi, math.pi, generator=gen)

    def _draw(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        normal = torch.empty(self.num_envs, self.width, dtype=self.dtype, device=self.device)
        uniform = (
            torch.empty(self.num_envs, self.uniform_width, dtype=self.real_dtype, device=self.device)
            if self.uniform_width
            else None
        )
        if self.per_env:
            for j in range(self.num_envs):
                self._fill_row(normal, uniform, j)
        else:
            gen = self.generators[0]
            normal.normal_(generator=gen)
            if uniform is not None:
                uniform.uniform_(-math.pi, math.pi, generator=gen)
        return normal, uniform

    def _launch(self) -> None:
        if self._pool is not None:
            self._state_before_pending = [g.get_state() for g in self.generators]
            self._pending = self._pool.submit(self._draw)

    def get_state(self) -> list[torch.Tensor]:
        """Generator states as of the next block to be consumed (a prefetched block that has not
        been handed out yet is not counted), for exact checkpoint / resume."""
        if self._pending is not None:
            self._pending.result()
            return [s.clone() for s in self._state_before_pending]
        return [g.get_state() for g in self.generators]

    def set_state(self, states: list[torch.Tensor]) -> None:
        """Restore :meth:`get_state`: the next block drawn is the one that was next then."""
        if len(states) != len(self.generators):
            raise ValueError(f"got {len(states)} generator states for {len(self.generators)}")
        self._take()
        for g, s in zip(self.generators, states):
            g.set_state(s)
        self._launch()

    def _take(self) -> tuple[torch.Tensor, torch.Tensor | None] | None:
        pending, self._pending = self._pending, None
        return pending.result() if pending is not None else None

    def close(self) -> None:
        """Stop the worker thread (the stream can no longer prefetch)."""
        if self._pool is not None:
            self._take()
            self._pool.shutdown(wait=True)
            self._pool = None

    def __del__(self):
        pool = getattr(self, "_pool", None)
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)


def _done(value) -> Future:
    fut: Future = Future()
    fut.set_result(value)
    return fut
