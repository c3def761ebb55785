"""Tests for torchrl_attention.memory.AttentionMemory.

Every transition in these tests carries its id in the observation, so the
content and order of a read can be checked exactly: observation = [id, -id],
next observation = observation + 0.5, reward = 2 * id, done = (id % 3 == 0),
terminated = (id % 6 == 0), value_target = -id.
"""
import copy
import io
import re
from collections import deque

import pytest
import torch
from tensordict import TensorDict
from torch import nn

from torchrl_attention.memory import AttentionMemory


def _batch(ids: torch.Tensor, dtype=torch.float32) -> TensorDict:
    """Transitions whose content is a function of their id; any batch shape."""
    ids = ids.to(dtype)
    obs = torch.stack([ids, -ids], dim=-1)
    return TensorDict(
        {
            "observation": obs,
            "action": torch.zeros(*ids.shape, 1, dtype=dtype),
            "value_target": -ids.unsqueeze(-1),
            "next": {
                "observation": obs + 0.5,
                "reward": 2 * ids.unsqueeze(-1),
                "done": (ids.long() % 3 == 0).unsqueeze(-1),
                "terminated": (ids.long() % 6 == 0).unsqueeze(-1),
            },
        },
        batch_size=ids.shape,
    )


def _assert_holds(memory: AttentionMemory, ids) -> None:
    """The memory reads back exactly the transitions ``ids``, in that order."""
    expected = _batch(torch.as_tensor(ids))
    got = memory.read()
    assert got.batch_size == torch.Size([len(ids)])
    assert len(memory) == len(ids)
    for key in memory.stored_keys:
        assert got.get(key).dtype == expected.get(key).dtype, key
        assert torch.equal(got.get(key), expected.get(key)), key


def test_extend_fifo_order_after_wraparound():
    memory = AttentionMemory(5)
    start = 0
    for n in (3, 4, 2, 3):  # 12 transitions through a capacity of 5
        memory.extend(_batch(torch.arange(start, start + n)))
        start += n
    _assert_holds(memory, [7, 8, 9, 10, 11])
    assert memory.write_count == 12


def test_read_chronological_before_full():
    memory = AttentionMemory(10)
    memory.extend(_batch(torch.arange(0, 3)))
    memory.extend(_batch(torch.arange(3, 7)))
    _assert_holds(memory, list(range(7)))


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
        memory.extend(_batch(ids))
        reference.extend(ids.tolist())
        _assert_holds(memory, list(reference))


def test_extend_flattens_num_envs_by_time_env_major():
    # A TorchRL collector over a batched env returns [num_envs, T]; row-major
    # flattening keeps each env's trajectory contiguous and time-ordered.
    num_envs, steps = 3, 4
    ids = 100 * torch.arange(num_envs)[:, None] + torch.arange(steps)[None, :]
    memory = AttentionMemory(20)
    memory.extend(_batch(ids))
    _assert_holds(memory, [0, 1, 2, 3, 100, 101, 102, 103, 200, 201, 202, 203])


def test_extend_keeps_last_capacity_of_oversized_batch():
    memory = AttentionMemory(4)
    memory.extend(_batch(torch.arange(0, 2)))
    memory.extend(_batch(torch.arange(2, 9)))  # 7 > capacity
    _assert_holds(memory, [5, 6, 7, 8])
    assert memory.write_count == 6  # only the last `capacity` were written
    memory.extend(_batch(torch.tensor([9])))  # the cursor continues right after
    _assert_holds(memory, [6, 7, 8, 9])


def test_extend_empty_batch_is_a_noop():
    memory = AttentionMemory(4)
    memory.extend(_batch(torch.arange(0, 3)))
    memory.extend(_batch(torch.arange(0)))
    _assert_holds(memory, [0, 1, 2])


def test_extend_does_not_modify_input_and_ignores_other_keys():
    batch = _batch(torch.arange(0, 4).reshape(2, 2))
    before = batch.clone()
    memory = AttentionMemory(8)
    memory.extend(batch)
    assert set(batch.keys(True)) == set(before.keys(True))
    assert (batch == before).all()
    assert "action" not in memory.read().keys()
    assert set(memory.read().keys(True, True)) == set(memory.stored_keys)


def test_extend_stores_detached_copies():
    batch = _batch(torch.arange(0, 3))
    batch["value_target"] = batch["value_target"].clone().requires_grad_(True)
    memory = AttentionMemory(4)
    memory.extend(batch)
    batch["observation"].zero_()
    stored = memory.read()
    assert not stored["value_target"].requires_grad
    assert torch.equal(stored["observation"][:, 0], torch.arange(0.0, 3.0))


def test_read_returns_a_copy():
    memory = AttentionMemory(4)
    memory.extend(_batch(torch.arange(0, 6)))  # wrapped
    memory.read()["observation"].fill_(-1.0)
    memory.read()["next", "reward"].fill_(-1.0)
    _assert_holds(memory, [2, 3, 4, 5])


def test_read_empty_memory_has_batch_size_zero():
    memory = AttentionMemory(4)
    empty = memory.read()
    assert empty.batch_size == torch.Size([0])
    assert len(memory) == 0
    assert memory.chronological_index().shape == (0,)
    assert memory.read(keys=["observation"]).batch_size == torch.Size([0])


def test_read_subset_of_keys_matches_full_read():
    memory = AttentionMemory(5)
    memory.extend(_batch(torch.arange(0, 8)))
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


def test_memory_custom_keys_are_stored_and_read():
    batch = _batch(torch.arange(0, 3))
    batch.rename_key_("observation", "pixels")
    batch.rename_key_(("next", "observation"), ("next", "pixels"))
    batch.rename_key_(("next", "reward"), ("next", "r"))
    batch.rename_key_("value_target", "vt")
    memory = AttentionMemory(4, observation_key="pixels", reward_key="r", value_target_key="vt")
    memory.extend(batch)
    assert memory.stored_keys == (
        "pixels", ("next", "pixels"), ("next", "r"), ("next", "done"), ("next", "terminated"), "vt"
    )
    assert torch.equal(memory.read()["next", "r"], batch["next", "r"])
    assert memory.tensor_keys.observation == "pixels"


def test_state_dict_round_trip_exact_and_fifo_continues():
    memory = AttentionMemory(5)
    memory.extend(_batch(torch.arange(0, 3)))
    memory.extend(_batch(torch.arange(3, 7)))  # wrapped: cursor mid-ring
    buffer = io.BytesIO()
    torch.save(memory.state_dict(), buffer)
    buffer.seek(0)
    restored = AttentionMemory(5)
    restored.load_state_dict(torch.load(buffer, weights_only=True))
    assert restored.write_count == memory.write_count
    _assert_holds(restored, [2, 3, 4, 5, 6])
    start = 7
    for n in (2, 1, 4, 9):
        ids = torch.arange(start, start + n)
        start += n
        memory.extend(_batch(ids))
        restored.extend(_batch(ids))
        assert (restored.read() == memory.read()).all()
    _assert_holds(restored, list(range(start - 5, start)))


def test_state_dict_is_a_snapshot():
    memory = AttentionMemory(3)
    memory.extend(_batch(torch.arange(0, 2)))
    state = memory.state_dict()
    memory.extend(_batch(torch.arange(2, 6)))  # would overwrite shared tensors
    restored = AttentionMemory(3)
    restored.load_state_dict(state)
    _assert_holds(restored, [0, 1])


def test_load_state_dict_replaces_content_and_keeps_identity():
    source = AttentionMemory(4)
    source.extend(_batch(torch.arange(10, 13)))
    target = AttentionMemory(4)
    target.extend(_batch(torch.arange(0, 6)))
    holder = nn.Module()
    holder.memory = target
    target.load_state_dict(source.state_dict())
    assert holder.memory is target
    _assert_holds(target, [10, 11, 12])
    empty = AttentionMemory(4)
    target.load_state_dict(empty.state_dict())
    assert len(target) == 0 and target.read().batch_size == torch.Size([0])


def test_load_state_dict_rejects_other_capacity():
    source = AttentionMemory(4)
    source.extend(_batch(torch.arange(0, 3)))
    target = AttentionMemory(5)
    with pytest.raises(ValueError, match="capacity"):
        target.load_state_dict(source.state_dict())
    with pytest.raises(ValueError, match="state_dict"):
        target.load_state_dict({"write_count": 3})
    assert len(target) == 0


@pytest.mark.parametrize(
    "key",
    ["observation", ("next", "observation"), ("next", "reward"), ("next", "done"),
     ("next", "terminated"), "value_target"],
)
def test_extend_rejects_missing_key(key):
    memory = AttentionMemory(4)
    with pytest.raises(ValueError, match=f"missing the key {key!r}".replace("(", r"\(").replace(")", r"\)")):
        memory.extend(_batch(torch.arange(0, 3)).exclude(key))
    assert len(memory) == 0


def test_extend_rejects_other_observation_shape():
    memory = AttentionMemory(4)
    memory.extend(_batch(torch.arange(0, 3)))
    wider = _batch(torch.arange(3, 5))
    wider["observation"] = torch.zeros(2, 3)
    wider["next", "observation"] = torch.zeros(2, 3)
    with pytest.raises(ValueError, match=r"'observation' has per-transition shape \(3,\)"):
        memory.extend(wider)
    _assert_holds(memory, [0, 1, 2])


def test_extend_rejects_other_observation_dtype():
    memory = AttentionMemory(4)
    memory.extend(_batch(torch.arange(0, 3)))
    with pytest.raises(ValueError, match="'observation' .*torch.float64"):
        memory.extend(_batch(torch.arange(3, 5), dtype=torch.float64))
    _assert_holds(memory, [0, 1, 2])


def test_extend_rejects_other_done_dtype():
    memory = AttentionMemory(4)
    memory.extend(_batch(torch.arange(0, 3)))
    batch = _batch(torch.arange(3, 5))
    batch["next", "done"] = batch["next", "done"].float()
    with pytest.raises(ValueError, match=r"\('next', 'done'\).*torch.float32"):
        memory.extend(batch)


def test_extend_rejects_next_observation_unlike_observation():
    batch = _batch(torch.arange(0, 3))
    batch["next", "observation"] = torch.zeros(3, 5)
    with pytest.raises(ValueError, match=r"\('next', 'observation'\)"):
        AttentionMemory(4).extend(batch)


def test_extend_rejects_reward_without_trailing_dim():
    batch = _batch(torch.arange(0, 3))
    batch["next", "reward"] = batch["next", "reward"].squeeze(-1)
    with pytest.raises(ValueError, match=r"\('next', 'reward'\) must have a trailing \[\.\.\., 1\]"):
        AttentionMemory(4).extend(batch)


def test_extend_rejects_non_tensordict():
    with pytest.raises(ValueError, match="tensordict must be a TensorDictBase"):
        AttentionMemory(4).extend({"observation": torch.zeros(3, 2)})


@pytest.mark.parametrize("capacity", [0, -3, 2.5, True, "10", None])
def test_init_rejects_bad_capacity(capacity):
    with pytest.raises(ValueError, match="capacity must be a positive int"):
        AttentionMemory(capacity)


def test_deepcopy_is_identity():
    memory = AttentionMemory(4)
    memory.extend(_batch(torch.arange(0, 3)))
    assert copy.deepcopy(memory) is memory
    assert copy.copy(memory) is memory
    holder = nn.Module()
    holder.memory = memory
    holder.encoder = nn.Linear(2, 2)
    clone = copy.deepcopy(holder)
    assert clone.memory is memory
    assert clone.encoder is not holder.encoder
    memory.extend(_batch(torch.arange(3, 5)))  # the copy sees later writes
    assert len(clone.memory) == 4


def test_memory_is_not_a_module():
    memory = AttentionMemory(4)
    memory.extend(_batch(torch.arange(0, 3)))
    holder = nn.Module()
    holder.memory = memory
    assert not isinstance(memory, nn.Module)
    assert list(holder.buffers()) == [] and list(holder.state_dict()) == []


@pytest.mark.parametrize("key", ["observation", ("next", "observation"), ("next", "reward"), "value_target"])
def test_memory_extend_nonfinite_raises_and_stores_nothing(key):
    memory = AttentionMemory(10)
    batch = _batch(torch.arange(4))
    batch.get(key).view(-1)[1] = float("nan")
    with pytest.raises(ValueError, match=rf"^{re.escape(repr(key))} contains NaN or inf"):
        memory.extend(batch)
    assert len(memory) == 0


def test_version_changes_with_every_write_and_load():
    memory = AttentionMemory(4)
    seen = [memory.version]
    memory.extend(_batch(torch.arange(0, 3)))
    seen.append(memory.version)
    memory.read()  # reading is not a write
    assert memory.version == seen[-1]
    memory.extend(_batch(torch.arange(3, 6)))
    seen.append(memory.version)
    other = AttentionMemory(4)
    other.extend(_batch(torch.arange(10, 16)))
    memory.load_state_dict(other.state_dict())  # same write count, other content
    seen.append(memory.version)
    assert len(set(seen)) == len(seen)


# ------------------------------------------------------------ terminal reserve
def _episodes(ids: torch.Tensor, done: torch.Tensor, terminated: torch.Tensor) -> TensorDict:
    """``_batch(ids)`` with the given done / terminated flags (same shape as ids)."""
    batch = _batch(ids)
    batch["next", "done"] = done.unsqueeze(-1).clone()
    batch["next", "terminated"] = terminated.unsqueeze(-1).clone()
    return batch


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
        memory.extend(_episodes(ids, done, terminated))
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
    memory.extend(_episodes(ids, done, terminated))  # evicts 0-3
    got = memory.read()
    assert got["observation"][:, 0].tolist() == [0, 1, 4, 5, 6, 7]
    # what is kept is the transitions themselves, flags included
    assert got["next", "terminated"].squeeze(-1).tolist() == [False, True, False, False, False, False]
    assert torch.equal(got["value_target"].squeeze(-1), -torch.tensor([0.0, 1, 4, 5, 6, 7]))


def test_terminal_reserve_zero_is_the_plain_fifo():
    ids = torch.arange(20)
    done = ids % 4 == 3
    batch = _episodes(ids, done, done)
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


def test_terminal_reserve_state_dict_round_trip_and_continues():
    gen = torch.Generator().manual_seed(1)
    def batch(start):
        ids = torch.arange(start, start + 24).reshape(2, 12)
        done = torch.rand(2, 12, generator=gen) < 0.3
        return _episodes(ids, done, done & (torch.rand(2, 12, generator=gen) < 0.6))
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
    memory.extend(_batch(torch.arange(6)))
    with pytest.raises(ValueError, match="terminal_capacity"):
        AttentionMemory(4).load_state_dict(memory.state_dict())
    plain = AttentionMemory(4)
    plain.extend(_batch(torch.arange(6)))
    with pytest.raises(ValueError, match="terminal_capacity"):
        AttentionMemory(4, terminal_capacity=2).load_state_dict(plain.state_dict())


@pytest.mark.parametrize("terminal_capacity", [-1, 1.5, True, "3"])
def test_init_rejects_bad_terminal_capacity(terminal_capacity):
    with pytest.raises(ValueError, match="terminal_capacity"):
        AttentionMemory(4, terminal_capacity=terminal_capacity)


@pytest.mark.parametrize("terminal_capacity", [0, 8])
def test_memory_dumps_loads_round_trip_is_exact(tmp_path, terminal_capacity):
    gen = torch.Generator().manual_seed(2)
    def batch(start):
        ids = torch.arange(start, start + 24).reshape(2, 12)
        done = torch.rand(2, 12, generator=gen) < 0.3
        return _episodes(ids, done, done & (torch.rand(2, 12, generator=gen) < 0.6))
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
    memory.extend(_batch(torch.arange(0, 3)))
    memory.dumps(tmp_path / "m")
    other = AttentionMemory(6)
    with pytest.raises(ValueError, match="state_dict has capacity 5, but this memory has capacity 6"):
        other.loads(tmp_path / "m")
    assert len(other) == 0


# --------------------------------------------------- the composition: writer, sampler, keys, format
def _reference_placement(batches, capacity, reserve_capacity):
    """A slow reference of the writer's placement: per batch of keep flags (oldest row first), evict the
    oldest recent rows one by one, the flagged ones joining the reserve with their slot, then the flagged
    head rows of an oversized batch; the reserve drops its oldest beyond its room; the rows that stay get
    the lowest free slots, head rows first.  Returns, after each batch, (recent slots, reserve slots, the
    slot of each row or -1)."""
    recent, reserve, out = deque(), deque(), []  # recent: (slot, keep); reserve: slot or ("row", i)
    for keep in batches:
        n = len(keep)
        written = min(n, capacity)
        head = n - written
        while len(recent) + written > capacity:
            slot, kept = recent.popleft()
            if kept:
                reserve.append(slot)
        for i in range(head):
            if keep[i]:
                reserve.append(("row", i))
        while len(reserve) > reserve_capacity:
            reserve.popleft()
        used = {slot for slot, _ in recent} | {s for s in reserve if not isinstance(s, tuple)}
        free = [s for s in range(capacity + reserve_capacity) if s not in used]
        placed = [-1] * n
        for s in reserve:
            if isinstance(s, tuple):
                placed[s[1]] = free.pop(0)
        for i in range(head, n):
            placed[i] = free.pop(0)
            recent.append((placed[i], keep[i]))
        reserve = deque(placed[s[1]] if isinstance(s, tuple) else s for s in reserve)
        out.append(([s for s, _ in recent], list(reserve), placed))
    return out


@pytest.mark.parametrize("capacity, reserve_capacity", [(6, 0), (6, 4), (5, 12)])
def test_writer_placement_matches_reference(capacity, reserve_capacity):
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_attention.memory import TerminalReserveWriter

    gen = torch.Generator().manual_seed(capacity + reserve_capacity)
    writer = TerminalReserveWriter(capacity, reserve_capacity)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(capacity + reserve_capacity), writer=writer)
    batches, at_slot, start = [], {}, 0
    for n in (3, 4, 1, 9, 2, 6, 14, 5, 1, 7):  # wraps, and oversized batches
        keep = torch.rand(n, generator=gen) < 0.5
        batches.append(keep.tolist())
        rows = TensorDict({"x": torch.arange(start, start + n), "keep_on_eviction": keep}, batch_size=[n])
        index = buffer.extend(rows)
        recent, reserve, placed = _reference_placement(batches, capacity, reserve_capacity)[-1]
        assert writer.main_index.tolist() == recent
        assert writer.reserve_index.tolist() == reserve
        assert index.tolist() == placed
        at_slot.update((slot, start + i) for i, slot in enumerate(placed) if slot >= 0)
        start += n
        # a read gathers the reserve's rows, then the recent ones: each the row last written at its slot
        assert buffer.storage[writer.read_index()]["x"].tolist() == [at_slot[s] for s in reserve + recent]
        assert len(writer) == len(recent) + len(reserve)
    assert buffer.write_count == sum(min(len(b), capacity) for b in batches)


def test_writer_read_holds_the_reference_rows_in_read_order():
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_attention.memory import TerminalReserveWriter

    capacity, reserve_capacity = 7, 5
    gen = torch.Generator().manual_seed(3)
    writer = TerminalReserveWriter(capacity, reserve_capacity)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(capacity + reserve_capacity), writer=writer)
    recent, reserve, start = deque(), deque(maxlen=reserve_capacity), 0
    for n in (4, 4, 10, 3, 1, 8, 2):
        keep = torch.rand(n, generator=gen) < 0.4
        buffer.extend(TensorDict({"x": torch.arange(start, start + n), "keep_on_eviction": keep}, batch_size=[n]))
        for i, k in zip(range(start, start + n), keep.tolist()):  # one row at a time
            recent.append((i, k))
            if len(recent) > capacity:
                i_old, k_old = recent.popleft()
                if k_old:
                    reserve.append(i_old)
        start += n
        assert buffer.storage[writer.read_index()]["x"].tolist() == list(reserve) + [i for i, _ in recent]


def test_writer_without_flags_is_a_fifo_and_refuses_a_storage_of_another_size():
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_attention.memory import TerminalReserveWriter

    writer = TerminalReserveWriter(3, 2)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(5), writer=writer)
    buffer.extend(TensorDict({"x": torch.arange(5)}, batch_size=[5]))  # no keep flag: none is kept
    assert buffer.storage[writer.read_index()]["x"].tolist() == [2, 3, 4] and writer.reserve_index.numel() == 0
    assert "keep_on_eviction" not in buffer.storage[writer.read_index()].keys()
    with pytest.raises(ValueError, match=r"the storage holds 4 rows, the writer needs capacity \+ reserve_capacity = 5"):
        TensorDictReplayBuffer(storage=LazyTensorStorage(4), writer=TerminalReserveWriter(3, 2)).extend(
            TensorDict({"x": torch.arange(2)}, batch_size=[2]))
    with pytest.raises(ValueError, match="reserve_capacity must be an int >= 0"):
        TerminalReserveWriter(3, -1)


def test_writer_state_dict_round_trip_and_inconsistent_state_refused():
    from torchrl_attention.memory import TerminalReserveWriter

    memory = AttentionMemory(6, terminal_capacity=4)
    ids = torch.arange(20)
    memory.extend(_episodes(ids, ids % 4 == 3, ids % 8 == 7))
    state = memory.state_dict()["buffer"]["_writer"]
    writer = TerminalReserveWriter(6, 4)
    writer.load_state_dict(state)
    assert torch.equal(writer.read_index(), memory._buffer.writer.read_index())
    bad = dict(state, main_index=torch.tensor([0, 0]), main_keep=torch.tensor([True, True]))
    with pytest.raises(ValueError, match="the writer's state is inconsistent"):
        writer.load_state_dict(bad)
    with pytest.raises(ValueError, match="capacity and reserve_capacity"):
        TerminalReserveWriter(6, 3).load_state_dict(state)


def test_memory_sampler_draws_what_randperm_draws():
    from torchrl_attention.memory import KeySampler

    sampler = KeySampler()
    for n, k in ((10, 3), (40, 16), (5, 5), (3, 8)):
        torch.manual_seed(n)
        drawn = sampler.positions(n, k)
        torch.manual_seed(n)
        assert torch.equal(drawn, torch.randperm(n)[:k])
    memory = AttentionMemory(6, terminal_capacity=4)  # the reserve is read first: positions follow read order
    ids = torch.arange(20)
    memory.extend(_episodes(ids, ids % 4 == 3, ids % 8 == 7))
    assert memory.terminal_len > 0
    torch.manual_seed(4)
    sampled = memory.sample(5)
    torch.manual_seed(4)
    assert (sampled == memory.read()[torch.randperm(len(memory))[:5]]).all()
    assert isinstance(memory.sampler, KeySampler)
    with pytest.raises(ValueError, match="the memory is empty"):
        AttentionMemory(4).sample(2)


def test_memory_set_keys_renames_as_the_key_arguments_do():
    batch = _batch(torch.arange(0, 3))
    batch.rename_key_("observation", "pixels")
    batch.rename_key_(("next", "observation"), ("next", "pixels"))
    batch.rename_key_(("next", "reward"), ("next", "r"))
    batch.rename_key_("value_target", "vt")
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


@pytest.mark.parametrize("terminal_capacity", [0, 2])
def test_memory_load_refuses_the_earlier_state_format_in_one_line(tmp_path, terminal_capacity):
    memory = AttentionMemory(4, terminal_capacity=terminal_capacity)
    memory.extend(_batch(torch.arange(3)))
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
    _assert_holds(memory, [0, 1, 2])  # nothing changed
