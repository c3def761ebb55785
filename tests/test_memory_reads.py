"""Tests for torchrl_attention.memory.reads: what is read of the memory (oldest first, as a copy, a subset of
keys, a uniform draw)."""
from collections import deque

import pytest
import torch

from builders import assert_holds, episodes, transitions
from torchrl_attention.memory import AttentionMemory


def test_read_chronological_before_full():
    memory = AttentionMemory(10)
    memory.extend(transitions(torch.arange(0, 3)))
    memory.extend(transitions(torch.arange(3, 7)))
    assert_holds(memory, list(range(7)))


def test_read_matches_deque_reference_over_many_wraps():
    generator = torch.Generator().manual_seed(0)
    capacity = 7
    memory = AttentionMemory(capacity)
    reference = deque(maxlen=capacity)
    start = 0
    for _ in range(40):
        n = int(torch.randint(1, 2 * capacity, (1,), generator=generator))
        ids = torch.arange(start, start + n)
        start += n
        memory.extend(transitions(ids))
        reference.extend(ids.tolist())
        assert_holds(memory, list(reference))


def test_read_returns_a_copy():
    memory = AttentionMemory(4)
    memory.extend(transitions(torch.arange(0, 6)))  # wrapped
    memory.read()["observation"].fill_(-1.0)
    memory.read()["next", "reward"].fill_(-1.0)
    assert_holds(memory, [2, 3, 4, 5])


def test_read_empty_memory_has_batch_size_zero():
    memory = AttentionMemory(4)
    empty = memory.read()
    assert empty.batch_size == torch.Size([0])
    assert len(memory) == 0
    assert memory.chronological_index().shape == (0,)
    assert memory.read(keys=["observation"]).batch_size == torch.Size([0])


def test_read_subset_of_keys_matches_full_read():
    memory = AttentionMemory(5)
    memory.extend(transitions(torch.arange(0, 8)))
    full = memory.read()
    part = memory.read(keys=["observation", "value_target"])
    assert set(part.keys(True, True)) == {"observation", "value_target"}
    assert torch.equal(part["observation"], full["observation"])
    assert torch.equal(part["value_target"], full["value_target"])


def test_read_rejects_unknown_keys():
    memory = AttentionMemory(5)
    with pytest.raises(ValueError, match="keys.*'action'"):
        memory.read(keys=["action"])
    with pytest.raises(ValueError, match="keys must be a list"):
        memory.read(keys="observation")


def test_chronological_index_is_the_recent_slots_oldest_first_without_the_reserve():
    memory = AttentionMemory(4, terminal_capacity=3)
    ids = torch.arange(10)
    memory.extend(episodes(ids, ids % 4 == 1, ids % 4 == 1))  # 0-5 evicted, all terminated: 3-5 kept
    assert memory.terminal_len == 3
    index = memory.chronological_index()
    assert index.dtype == torch.long and index.numel() == 4
    stored = memory._buffer.storage.get(slice(None))
    assert stored["observation"][index][:, 0].tolist() == [6, 7, 8, 9]
    assert memory.read()["observation"][:, 0].tolist() == [3, 4, 5, 6, 7, 8, 9]  # the reserve first
    index.fill_(0)  # a copy: the memory's order is untouched
    assert memory.chronological_index().unique().numel() == 4


@pytest.mark.parametrize("batch_size", [0, -2, 1.5, True, "3"])
def test_sample_rejects_bad_batch_size(batch_size):
    memory = AttentionMemory(4)
    memory.extend(transitions(torch.arange(3)))
    with pytest.raises(ValueError, match="^batch_size must be a positive int"):
        memory.sample(batch_size)


def test_sample_holds_the_stored_keys_only_and_distinct_rows():
    memory = AttentionMemory(6, terminal_capacity=2)
    ids = torch.arange(9)
    memory.extend(episodes(ids, ids % 3 == 0, ids % 3 == 0))
    torch.manual_seed(0)
    drawn = memory.sample(5)
    assert drawn.batch_size == (5,) and set(drawn.keys(True, True)) == set(memory.stored_keys)
    ids_drawn = drawn["observation"][:, 0].tolist()
    assert len(set(ids_drawn)) == 5 and set(ids_drawn) <= set(memory.read()["observation"][:, 0].tolist())
    assert memory.sample(100).batch_size == (len(memory),)  # all of them when it asks for more
