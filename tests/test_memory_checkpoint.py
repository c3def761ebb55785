"""Tests for torchrl_attention.memory.checkpoint: the memory's state_dict / load_state_dict and
dumps / loads (its replay buffer's state: storage, writer, sampler)."""
import io

import pytest
import torch
from torch import nn

from builders import assert_holds, episodes, transitions
from torchrl_attention.memory import AttentionMemory


def test_state_dict_round_trip_exact_and_fifo_continues():
    memory = AttentionMemory(5)
    memory.extend(transitions(torch.arange(0, 3)))
    memory.extend(transitions(torch.arange(3, 7)))  # wrapped: cursor mid-ring
    buffer = io.BytesIO()
    torch.save(memory.state_dict(), buffer)
    buffer.seek(0)
    restored = AttentionMemory(5)
    restored.load_state_dict(torch.load(buffer, weights_only=True))
    assert restored.write_count == memory.write_count
    assert_holds(restored, [2, 3, 4, 5, 6])
    start = 7
    for n in (2, 1, 4, 9):
        ids = torch.arange(start, start + n)
        start += n
        memory.extend(transitions(ids))
        restored.extend(transitions(ids))
        assert (restored.read() == memory.read()).all()
    assert_holds(restored, list(range(start - 5, start)))


def test_state_dict_is_a_snapshot():
    memory = AttentionMemory(3)
    memory.extend(transitions(torch.arange(0, 2)))
    state = memory.state_dict()
    memory.extend(transitions(torch.arange(2, 6)))  # would overwrite shared tensors
    restored = AttentionMemory(3)
    restored.load_state_dict(state)
    assert_holds(restored, [0, 1])


def test_load_state_dict_replaces_content_and_keeps_identity():
    source = AttentionMemory(4)
    source.extend(transitions(torch.arange(10, 13)))
    target = AttentionMemory(4)
    target.extend(transitions(torch.arange(0, 6)))
    holder = nn.Module()
    holder.memory = target
    target.load_state_dict(source.state_dict())
    assert holder.memory is target
    assert_holds(target, [10, 11, 12])
    empty = AttentionMemory(4)
    target.load_state_dict(empty.state_dict())
    assert len(target) == 0 and target.read().batch_size == torch.Size([0])


def test_load_state_dict_rejects_other_capacity():
    source = AttentionMemory(4)
    source.extend(transitions(torch.arange(0, 3)))
    target = AttentionMemory(5)
    with pytest.raises(ValueError, match="capacity"):
        target.load_state_dict(source.state_dict())
    with pytest.raises(ValueError, match="state_dict"):
        target.load_state_dict({"write_count": 3})
    assert len(target) == 0


def test_terminal_reserve_state_dict_round_trip_and_continues():
    gen = torch.Generator().manual_seed(1)
    def batch(start):
        ids = torch.arange(start, start + 24).reshape(2, 12)
        done = torch.rand(2, 12, generator=gen) < 0.3
        return episodes(ids, done, done & (torch.rand(2, 12, generator=gen) < 0.6))
    memory = AttentionMemory(20, terminal_capacity=8)
    for start in (0, 24, 48):
        memory.extend(batch(start))
    restored = AttentionMemory(20, terminal_capacity=8)
    restored.load_state_dict(memory.state_dict())
    assert torch.equal(restored.read()["observation"], memory.read()["observation"])
    nxt = batch(72)
    memory.extend(nxt)
    restored.extend(nxt)  # the per-slot flags came back too: the same evictions are kept
    assert torch.equal(restored.read()["observation"], memory.read()["observation"])
    assert memory.terminal_len > 0


def test_terminal_reserve_load_rejects_other_terminal_capacity():
    memory = AttentionMemory(4, terminal_capacity=2)
    memory.extend(transitions(torch.arange(6)))
    with pytest.raises(ValueError, match="terminal_capacity"):
        AttentionMemory(4).load_state_dict(memory.state_dict())
    plain = AttentionMemory(4)
    plain.extend(transitions(torch.arange(6)))
    with pytest.raises(ValueError, match="terminal_capacity"):
        AttentionMemory(4, terminal_capacity=2).load_state_dict(plain.state_dict())


@pytest.mark.parametrize("terminal_capacity", [0, 8])
def test_memory_dumps_loads_round_trip_is_exact(tmp_path, terminal_capacity):
    gen = torch.Generator().manual_seed(2)
    def batch(start):
        ids = torch.arange(start, start + 24).reshape(2, 12)
        done = torch.rand(2, 12, generator=gen) < 0.3
        return episodes(ids, done, done & (torch.rand(2, 12, generator=gen) < 0.6))
    memory = AttentionMemory(20, terminal_capacity=terminal_capacity)
    for start in (0, 24, 48):  # wrapped: the cursor mid-ring
        memory.extend(batch(start))
    memory.dumps(tmp_path / "memory")
    restored = AttentionMemory(20, terminal_capacity=terminal_capacity)
    restored.loads(tmp_path / "memory")
    assert restored.write_count == memory.write_count and restored.terminal_len == memory.terminal_len
    assert (restored.read() == memory.read()).all()
    nxt = batch(72)
    memory.extend(nxt)
    restored.extend(nxt)  # the cursor and the reserve's flags came back: the FIFO continues alike
    assert (restored.read() == memory.read()).all()


def test_memory_loads_refuses_a_folder_without_a_dump_and_another_capacity(tmp_path):
    with pytest.raises(ValueError, match=r"^path '.*empty' holds no attention_memory.pt"):
        AttentionMemory(5).loads(tmp_path / "empty")
    memory = AttentionMemory(5)
    memory.extend(transitions(torch.arange(0, 3)))
    memory.dumps(tmp_path / "m")
    other = AttentionMemory(6)
    with pytest.raises(ValueError, match="state_dict has capacity 5, but this memory has capacity 6"):
        other.loads(tmp_path / "m")
    assert len(other) == 0


@pytest.mark.parametrize("terminal_capacity", [0, 2])
def test_memory_load_refuses_the_earlier_state_format_in_one_line(tmp_path, terminal_capacity):
    memory = AttentionMemory(4, terminal_capacity=terminal_capacity)
    memory.extend(transitions(torch.arange(3)))
    # the format before the memory was a storage-writer-sampler composition: its own write_count beside a
    # round-robin buffer's state, the terminal reserve a nested memory state with a flag per slot
    earlier = {"capacity": 4, "write_count": 3, "stored_keys": memory.stored_keys,
               "buffer": {"_storage": {}, "_writer": {"_cursor": 3, "_write_count": 3}, "_sampler": {}}}
    if terminal_capacity:
        earlier.update(terminal_capacity=2, terminal=dict(earlier, capacity=2),
                       ends_terminated=torch.zeros(4, dtype=torch.bool))
    for load in (memory.load_state_dict, lambda state: (torch.save(state, tmp_path / "attention_memory.pt"),
                                                          memory.loads(tmp_path))):
        with pytest.raises(ValueError, match="^state_dict is an AttentionMemory state of an earlier format") as info:
            load(earlier)
        assert "\n" not in str(info.value)
    assert_holds(memory, [0, 1, 2])  # nothing changed


def test_load_state_dict_rejects_other_keys_and_changes_nothing():
    source = AttentionMemory(4)
    source.set_keys(value_target="vt")
    batch = transitions(torch.arange(3))
    batch.rename_key_("value_target", "vt")
    source.extend(batch)
    target = AttentionMemory(4)
    target.extend(transitions(torch.arange(10, 12)))
    with pytest.raises(ValueError,
                       match=r"^state_dict stores the keys \[.*'vt'\], but this memory stores \[.*'value_target'\]"):
        target.load_state_dict(source.state_dict())
    assert_holds(target, [10, 11])


def test_clone_tree_copies_every_tensor_and_keeps_tensordict_metadata():
    from collections import OrderedDict

    from torchrl_attention.memory.checkpoint import _clone_tree

    inner = OrderedDict(x=torch.arange(3.0))
    inner._metadata = {"": {"batch_size": torch.Size([3])}}  # as TensorDict.state_dict keeps its batch sizes
    tree = {"a": inner, "b": {"c": torch.ones(2, requires_grad=True)}, "n": 4, "t": (1, 2)}
    copied = _clone_tree(tree)
    assert isinstance(copied["a"], OrderedDict) and copied["a"]._metadata == inner._metadata
    assert copied["a"]._metadata is not inner._metadata
    assert copied["n"] == 4 and copied["t"] == (1, 2)
    assert not copied["b"]["c"].requires_grad
    copied["a"]["x"].zero_()
    copied["b"]["c"].zero_()
    assert inner["x"].tolist() == [0.0, 1.0, 2.0] and tree["b"]["c"].tolist() == [1.0, 1.0]
