"""Tests for torchrl_attention.memory.buffer: AttentionMemory, its writes, reads, keys and terminal reserve.

The transitions carry their id (tests/builders.py's ``transitions``), so the content and order of a read
are checked exactly.
"""
import copy
import warnings
from collections import deque

import pytest
import torch
from torch import nn

from builders import assert_holds, episodes, transitions
from torchrl_attention.memory import AttentionMemory


def test_extend_fifo_order_after_wraparound():
    memory = AttentionMemory(5)
    start = 0
    for n in (3, 4, 2, 3):  # 12 transitions through a capacity of 5
        memory.extend(transitions(torch.arange(start, start + n)))
        start += n
    assert_holds(memory, [7, 8, 9, 10, 11])
    assert memory.write_count == 12


def test_extend_flattens_num_envs_by_time_env_major():
    # A TorchRL collector over a batched env returns [num_envs, T]; row-major
    # flattening keeps each env's trajectory contiguous and time-ordered.
    num_envs, steps = 3, 4
    ids = 100 * torch.arange(num_envs)[:, None] + torch.arange(steps)[None, :]
    memory = AttentionMemory(20)
    memory.extend(transitions(ids))
    assert_holds(memory, [0, 1, 2, 3, 100, 101, 102, 103, 200, 201, 202, 203])


def test_extend_keeps_last_capacity_of_oversized_batch():
    memory = AttentionMemory(4)
    memory.extend(transitions(torch.arange(0, 2)))
    memory.extend(transitions(torch.arange(2, 9)))  # 7 > capacity
    assert_holds(memory, [5, 6, 7, 8])
    assert memory.write_count == 6  # only the last `capacity` were written
    memory.extend(transitions(torch.tensor([9])))  # the cursor continues right after
    assert_holds(memory, [6, 7, 8, 9])


def test_extend_empty_batch_is_a_noop():
    memory = AttentionMemory(4)
    memory.extend(transitions(torch.arange(0, 3)))
    memory.extend(transitions(torch.arange(0)))
    assert_holds(memory, [0, 1, 2])


def test_extend_does_not_modify_input_and_ignores_other_keys():
    batch = transitions(torch.arange(0, 4).reshape(2, 2))
    before = batch.clone()
    memory = AttentionMemory(8)
    memory.extend(batch)
    assert set(batch.keys(True)) == set(before.keys(True))
    assert (batch == before).all()
    assert "action" not in memory.read().keys()
    assert set(memory.read().keys(True, True)) == set(memory.stored_keys)


def test_extend_stores_detached_copies():
    batch = transitions(torch.arange(0, 3))
    batch["value_target"] = batch["value_target"].clone().requires_grad_(True)
    memory = AttentionMemory(4)
    memory.extend(batch)
    batch["observation"].zero_()
    stored = memory.read()
    assert not stored["value_target"].requires_grad
    assert torch.equal(stored["observation"][:, 0], torch.arange(0.0, 3.0))


def renamed_transitions():
    """Three transitions under the keys pixels, ("next", "pixels"), ("next", "r") and vt."""
    batch = transitions(torch.arange(0, 3))
    batch.rename_key_("observation", "pixels")
    batch.rename_key_(("next", "observation"), ("next", "pixels"))
    batch.rename_key_(("next", "reward"), ("next", "r"))
    batch.rename_key_("value_target", "vt")
    return batch


def test_memory_custom_keys_are_stored_and_read():
    batch = renamed_transitions()
    memory = AttentionMemory(4)
    memory.set_keys(observation="pixels", reward="r", value_target="vt")
    memory.extend(batch)
    assert memory.stored_keys == (
        "pixels", ("next", "pixels"), ("next", "r"), ("next", "done"), ("next", "terminated"), "vt"
    )
    assert torch.equal(memory.read()["next", "r"], batch["next", "r"])
    assert memory.tensor_keys.observation == "pixels"


def test_memory_set_keys_renames_as_the_key_arguments_do():
    batch = renamed_transitions()
    with pytest.warns(DeprecationWarning, match="set_keys"):  # the deprecated arguments: the same memory
        by_arguments = AttentionMemory(4, observation_key="pixels", reward_key="r", value_target_key="vt")
    by_set_keys = AttentionMemory(4)
    by_set_keys.set_keys(observation="pixels", reward="r", value_target="vt")
    assert by_set_keys.tensor_keys == by_arguments.tensor_keys
    assert by_set_keys.stored_keys == by_arguments.stored_keys
    by_arguments.extend(batch)
    by_set_keys.extend(batch)
    assert (by_set_keys.read() == by_arguments.read()).all()
    by_set_keys.set_keys(observation="pixels")  # unchanged: fine after a write
    with pytest.raises(ValueError, match="^set_keys: the memory has been written to"):
        by_set_keys.set_keys(observation="obs")
    with pytest.raises(ValueError, match="^set_keys: 'obs' is not a key of the memory"):
        AttentionMemory(4).set_keys(obs="pixels")
    with pytest.raises(ValueError, match="^observation must be a str or a tuple of str"):
        AttentionMemory(4).set_keys(observation=3)
    with pytest.raises(ValueError, match="^the memory keys must be distinct"):
        AttentionMemory(4).set_keys(value_target="observation")



def test_memory_key_arguments_warn_naming_the_set_keys_call():
    with pytest.warns(DeprecationWarning) as caught:
        memory = AttentionMemory(4, observation_key="pixels", done_key=("flags", "done"))
    assert len(caught) == 1
    assert str(caught[0].message) == (
        "AttentionMemory(observation_key='pixels', done_key=('flags', 'done')): the *_key arguments are "
        "deprecated; build the memory, then call memory.set_keys(observation='pixels', done=('flags', 'done'))")
    assert caught[0].filename == __file__  # it points at the caller
    assert memory.stored_keys[:4] == ("pixels", ("next", "pixels"), ("next", "reward"), ("next", "flags", "done"))


def test_memory_key_arguments_at_their_defaults_do_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        memory = AttentionMemory(4, observation_key="observation", reward_key=("reward",), done_key="done",
                                 terminated_key="terminated", value_target_key="value_target")
    assert memory.stored_keys == AttentionMemory(4).stored_keys


def test_memory_bad_key_argument_is_refused_by_name_before_any_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="^reward_key must be a str or a tuple of str"):
            AttentionMemory(4, reward_key=3)

@pytest.mark.parametrize("capacity", [0, -3, 2.5, True, "10", None])
def test_init_rejects_bad_capacity(capacity):
    with pytest.raises(ValueError, match="capacity must be a positive int"):
        AttentionMemory(capacity)


@pytest.mark.parametrize("terminal_capacity", [-1, 1.5, True, "3"])
def test_init_rejects_bad_terminal_capacity(terminal_capacity):
    with pytest.raises(ValueError, match="terminal_capacity"):
        AttentionMemory(4, terminal_capacity=terminal_capacity)


def test_deepcopy_is_identity():
    memory = AttentionMemory(4)
    memory.extend(transitions(torch.arange(0, 3)))
    assert copy.deepcopy(memory) is memory
    assert copy.copy(memory) is memory
    holder = nn.Module()
    holder.memory = memory
    holder.encoder = nn.Linear(2, 2)
    clone = copy.deepcopy(holder)
    assert clone.memory is memory
    assert clone.encoder is not holder.encoder
    memory.extend(transitions(torch.arange(3, 5)))  # the copy sees later writes
    assert len(clone.memory) == 4


def test_memory_is_not_a_module():
    memory = AttentionMemory(4)
    memory.extend(transitions(torch.arange(0, 3)))
    holder = nn.Module()
    holder.memory = memory
    assert not isinstance(memory, nn.Module)
    assert list(holder.buffers()) == [] and list(holder.state_dict()) == []


def test_version_changes_with_every_write_and_load():
    memory = AttentionMemory(4)
    seen = [memory.version]
    memory.extend(transitions(torch.arange(0, 3)))
    seen.append(memory.version)
    memory.read()  # reading is not a write
    assert memory.version == seen[-1]
    memory.extend(transitions(torch.arange(3, 6)))
    seen.append(memory.version)
    other = AttentionMemory(4)
    other.extend(transitions(torch.arange(10, 16)))
    memory.load_state_dict(other.state_dict())  # same write count, other content
    seen.append(memory.version)
    assert len(set(seen)) == len(seen)


# ------------------------------------------------------------ terminal reserve


def _reference_reserve(batches, capacity, terminal_capacity):
    """A slow reference: per row of each batch (last dim time), a transition's episode ends
    terminated if the first done at or after it in its row is a termination; evictions of
    such transitions (oldest first, the dropped head of an oversized batch last) go to a
    second deque.  Returns the ids the memory must read: reserve, then recent."""
    recent, reserve = deque(), deque(maxlen=terminal_capacity)
    for ids, done, terminated in batches:
        rows = ids.reshape(-1, ids.shape[-1]).tolist()
        done_rows = done.reshape(-1, ids.shape[-1]).tolist()
        term_rows = terminated.reshape(-1, ids.shape[-1]).tolist()
        flat = []
        for row, d_row, t_row in zip(rows, done_rows, term_rows):
            for t, i in enumerate(row):
                ends = next((t_row[u] for u in range(t, len(row)) if d_row[u]), False)
                flat.append((i, ends))
        for item in flat:
            recent.append(item)
            if len(recent) > capacity:
                i, ends = recent.popleft()
                if ends:
                    reserve.append(i)
    return list(reserve) + [i for i, _ in recent]


@pytest.mark.parametrize("shape", [(40,), (3, 17), (2, 2, 9)])
def test_terminal_reserve_matches_reference(shape):
    gen = torch.Generator().manual_seed(0)
    capacity, terminal_capacity = 30, 25
    memory = AttentionMemory(capacity, terminal_capacity=terminal_capacity)
    batches, start = [], 0
    for size in (shape, shape, shape, (5,), shape, (70,)):  # wraps; the last is oversized
        n = int(torch.tensor(size).prod())
        ids = torch.arange(start, start + n).reshape(size)
        start += n
        done = torch.rand(size, generator=gen) < 0.2
        terminated = done & (torch.rand(size, generator=gen) < 0.5)
        batches.append((ids, done, terminated))
        memory.extend(episodes(ids, done, terminated))
        expected = _reference_reserve(batches, capacity, terminal_capacity)
        got = memory.read()["observation"][:, 0].long().tolist()
        assert got == expected
        assert len(memory) == len(expected)
        assert memory.terminal_len == len(expected) - min(start, capacity)
    assert memory.terminal_len == terminal_capacity  # the reserve filled up and evicts too


def test_terminal_reserve_keeps_terminated_not_truncated_episodes():
    ids = torch.arange(8)
    done = torch.tensor([0, 1, 0, 1, 0, 0, 0, 0], dtype=torch.bool)
    terminated = torch.tensor([0, 1, 0, 0, 0, 0, 0, 0], dtype=torch.bool)  # 2-3: a time limit
    memory = AttentionMemory(4, terminal_capacity=10)
    memory.extend(episodes(ids, done, terminated))  # evicts 0-3
    got = memory.read()
    assert got["observation"][:, 0].tolist() == [0, 1, 4, 5, 6, 7]
    # what is kept is the transitions themselves, flags included
    assert got["next", "terminated"].squeeze(-1).tolist() == [False, True, False, False, False, False]
    assert torch.equal(got["value_target"].squeeze(-1), -torch.tensor([0.0, 1, 4, 5, 6, 7]))


def test_terminal_reserve_zero_is_the_plain_fifo():
    ids = torch.arange(20)
    done = ids % 4 == 3
    batch = episodes(ids, done, done)
    plain, zero = AttentionMemory(6), AttentionMemory(6, terminal_capacity=0)
    plain.extend(batch)
    zero.extend(batch)
    kept = AttentionMemory(6, terminal_capacity=3)
    kept.extend(batch)
    assert torch.equal(plain.read()["observation"], zero.read()["observation"])
    assert len(kept) == 9 and kept.terminal_len == 3
    assert torch.equal(kept.read()["observation"][3:], plain.read()["observation"])
    # the newest evicted: 11 (its episode ends terminated at 11), 12-13 (theirs at 15, still stored)
    assert kept.read()["observation"][:3, 0].tolist() == [11, 12, 13]
