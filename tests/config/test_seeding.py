"""The one seeding scheme (:mod:`marl_aris.seeding`): each derivation is the one every measured
number was drawn with (the values below are those streams' first draws), and the streams are
independent of one another."""

from __future__ import annotations

import numpy as np
import torch

from marl_aris import seeding


def test_split_is_numpys_seed_sequence_and_training_takes_three_children():
    assert seeding.split(0, 3) == [int(s) for s in np.random.SeedSequence(0).generate_state(3)]
    assert seeding.train_seeds(0) == tuple(seeding.split(0, 3))
    assert seeding.train_seeds(0) == (2968811710, 3677149159, 745650761)
    env, policy, init = seeding.train_seeds(7)
    assert len({env, policy, init}) == 3


def test_evaluation_seeds_pair_a_simulator_and_a_policy_seed_per_batch():
    pairs = seeding.evaluation_seeds(1000, 2)
    flat = seeding.split(1000, 4)
    assert pairs == [(flat[0], flat[1]), (flat[2], flat[3])]


def test_named_streams_have_their_own_spawn_keys_and_differ_from_the_parent():
    keys = list(seeding.STREAMS.values())
    assert len(set(keys)) == len(keys)
    seeds = {seeding.stream_seed(5, k) for k in keys}
    assert len(seeds) == len(keys) and not seeds & set(seeding.split(5, 8))
    expected = np.random.SeedSequence(5, spawn_key=(seeding.CSI_STREAM,)).generate_state(1)[0]
    assert seeding.stream_seed(5, seeding.CSI_STREAM) == int(expected)


def test_env_offsets_series_and_evaluation_seeds():
    assert seeding.env_seeds(10, [0, 2, 3]) == [10, 12, 13]
    assert seeding.env_seeds(np.int64(10), [1]) == [11]
    assert seeding.env_seeds([4, 9], [0, 1]) == [4, 9]
    assert seeding.seed_range(3, 3) == [3, 4, 5]
    assert seeding.eval_seed(2) == seeding.EVAL_SEED_BASE + 2 == 1002


def test_layout_rng_pairs_the_noise_seed_with_the_layout_seed():
    a = seeding.layout_rng(None, 7).random(3)
    np.testing.assert_array_equal(a, np.random.default_rng(7).random(3))
    b = seeding.layout_rng(4, 7).random(3)
    np.testing.assert_array_equal(b, np.random.default_rng([4, 7]).random(3))
    assert not np.array_equal(a, b)


def test_torch_generators_and_the_forked_global_seed():
    g = seeding.generator(3)
    torch.testing.assert_close(
        torch.rand(4, generator=g), torch.rand(4, generator=torch.Generator().manual_seed(3))
    )
    before = torch.random.get_rng_state()
    with seeding.forked_torch_seed(11):
        inside = torch.rand(2)
    assert torch.equal(torch.random.get_rng_state(), before)  # the caller's state is untouched
    torch.manual_seed(11)
    torch.testing.assert_close(inside, torch.rand(2))
    torch.random.set_rng_state(before)


def test_a_list_of_seeds_combines_into_one_through_the_seed_sequence():
    s = seeding.combined_seed([3, 9, 1])
    state = np.random.SeedSequence([3, 9, 1]).generate_state(2, np.uint64)[0]
    assert s == int(state >> np.uint64(1)) and 0 <= s < 2**63
    assert seeding.combined_seed([3, 9, 2]) != s
