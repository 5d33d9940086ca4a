"""Every random stream of the package, derived from a seed in one place.

One scheme, four rules (the streams every measured number in the docs was drawn from; a change
here changes every number):

1. **Split** a seed into independent children with numpy's ``SeedSequence``
   (:func:`split`): a training run's ``train.seed`` into the environment noise, the policy's
   sampling (and the minibatch shuffles) and the network initialisation (:func:`train_seeds`);
   an evaluation seed into a simulator seed and a policy seed per batch of episodes
   (:func:`evaluation_seeds`); a run's environment and policy seeds into the noise and sampling
   seeds of each of its rollout shards (``train.rollout_workers``, :func:`shard_seeds`); a list
   of seeds stands for one seed through the same sequence (:func:`combined_seed`).
2. **Name** a stream that must not be any other (:func:`stream_seed`): the child of a seed with
   its own spawn key from :data:`STREAMS` -- a simulator's CSI-error and user-heading streams
   (from the simulator's seed: imperfect CSI or moving users never shift the fading draws), and
   the ``los`` lambda search (from ``baseline.los_search_seed``: never an evaluation episode).
3. **Offset** per environment (:func:`env_seeds`): environment j of a batch with per-environment
   streams draws with ``seed + j``, what a single environment seeded ``seed + j`` draws; a
   series of runs does the same, training seed ``train.seed + i`` and layout seed
   ``scenario.layout_seed + k`` (:func:`seed_range`), and the reproduction evaluates training
   seed s on evaluation seed ``EVAL_SEED_BASE + s`` (:func:`eval_seed`).
4. **Pair** a layout draw with its environment (:func:`layout_rng`): ``resample_layout`` draws
   each episode's positions from numpy ``default_rng([noise seed, scenario.layout_seed])``; the
   fixed layout from ``default_rng(scenario.layout_seed)``.

Torch streams are ``torch.Generator`` s seeded with one of these ints (:func:`generator`); the
network initialisation draws from torch's global generator inside ``torch.random.fork_rng``
seeded with the init seed (:func:`forked_torch_seed`), so it leaves the caller's global state as
it was.

Nothing here imports from the package (nor torch before a torch stream is made): every layer may
use it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # torch is imported where a torch stream is made: the CLI parser stays light
    import torch

CSI_STREAM = 0xC51
"""spawn key of a simulator's CSI-error stream"""
USER_STREAM = 0x05E
"""spawn key of a simulator's user-heading stream (``scenario.user_mobility``)"""
SEARCH_STREAM = 0x105
"""spawn key of the ``los`` baseline's lambda search (from ``baseline.los_search_seed``)"""
STREAMS = {"csi": CSI_STREAM, "users": USER_STREAM, "los_search": SEARCH_STREAM}
"""name -> spawn key of every named stream (rule 2)"""

EVAL_SEED_BASE = 1000
"""the reproduction evaluates training seed s on evaluation seed ``EVAL_SEED_BASE + s``: the
fading of evaluation episodes is independent of the training noise (seeded from
``train.seed = s``), and every method of one seed sees the same evaluation fading (common random
numbers between methods)"""


def split(seed: int, n: int) -> list[int]:
    """``n`` independent child seeds (uint32 ints) of ``seed`` (rule 1)."""
    return [int(s) for s in np.random.SeedSequence(int(seed)).generate_state(n)]


def train_seeds(seed: int) -> tuple[int, int, int]:
    """The seeds of a training run's environment noise, policy sampling and network init."""
    env, policy, init = split(seed, 3)
    return env, policy, init


def shard_seeds(env_seed: int, policy_seed: int, shards: int) -> list[tuple[int, int]]:
    """``(noise seed, sampling seed)`` of each of the ``shards`` rollout shards of a training run
    (``train.rollout_workers``): shard w's are child w of the run's environment seed and child w
    of its policy seed (rule 1), so shard w draws the same whichever process steps it."""
    noise, sampling = split(env_seed, shards), split(policy_seed, shards)
    return list(zip(noise, sampling, strict=True))


def evaluation_seeds(seed: int, batches: int) -> list[tuple[int, int]]:
    """``(simulator seed, policy seed)`` of each of ``batches`` batches of evaluation episodes."""
    s = split(seed, 2 * batches)
    return [(s[2 * b], s[2 * b + 1]) for b in range(batches)]


def combined_seed(seeds: Sequence[int]) -> int:
    """One seed in 0..2**63-1 standing for a whole list of seeds (rule 1 on the list): a batch
    that shares one noise stream, reset with one seed per environment."""
    state = np.random.SeedSequence([int(s) for s in seeds]).generate_state(2, np.uint64)[0]
    return int(state >> np.uint64(1))


def stream_seed(seed: int, key: int) -> int:
    """The seed of the named stream with spawn key ``key`` (:data:`STREAMS`) of ``seed`` (rule 2)."""
    return int(np.random.SeedSequence(int(seed), spawn_key=(key,)).generate_state(1)[0])


def env_seeds(seed: int | Sequence[int], ids: Sequence[int]) -> list[int]:
    """The seed of each environment in ``ids``: ``seed + j`` for an int (rule 3), else ``seed``
    itself (one seed per environment, in ``ids`` order)."""
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + int(j) for j in ids]
    return [int(s) for s in seed]


def seed_range(base: int, n: int) -> list[int]:
    """``base + 0 .. n-1``: the seeds of a series of runs or layouts (rule 3)."""
    return [base + k for k in range(n)]


def eval_seed(train_seed: int) -> int:
    """The reproduction's evaluation seed of training seed ``train_seed`` (rule 3)."""
    return EVAL_SEED_BASE + train_seed


def layout_rng(seed: int | None, layout_seed: int) -> np.random.Generator:
    """The numpy RNG of layout draws: ``default_rng([seed, layout_seed])`` of an environment's
    noise seed (``resample_layout``), or ``default_rng(layout_seed)`` for the fixed layout
    (``seed`` None; rule 4)."""
    if seed is None:
        return np.random.default_rng(layout_seed)
    return np.random.default_rng([int(seed), layout_seed])


def generator(seed: int, device: torch.device | str = "cpu") -> torch.Generator:
    """A torch generator on ``device`` seeded with ``seed``."""
    import torch

    return torch.Generator(device=device).manual_seed(int(seed))


@contextlib.contextmanager
def forked_torch_seed(seed: int) -> Iterator[None]:
    """Run the block on torch's global CPU generator seeded with ``seed``, restoring the caller's
    state afterwards (network initialisation from the run's seed only)."""
    import torch

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        yield
