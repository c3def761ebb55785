"""Tests for torchrl_attention.memory.writer: TerminalReserveWriter, where each row goes (the recent rows
and the terminal reserve, as two FIFOs of storage slots), checked against slow one-row-at-a-time references."""
from collections import deque

import pytest
import torch
from tensordict import TensorDict

from builders import episodes
from torchrl_attention.memory import AttentionMemory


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
    memory.extend(episodes(ids, ids % 4 == 3, ids % 8 == 7))
    state = memory.state_dict()["buffer"]["_writer"]
    writer = TerminalReserveWriter(6, 4)
    writer.load_state_dict(state)
    assert torch.equal(writer.read_index(), memory._buffer.writer.read_index())
    bad = dict(state, main_index=torch.tensor([0, 0]), main_keep=torch.tensor([True, True]))
    with pytest.raises(ValueError, match="the writer's state is inconsistent"):
        writer.load_state_dict(bad)
    with pytest.raises(ValueError, match="capacity and reserve_capacity"):
        TerminalReserveWriter(6, 3).load_state_dict(state)


# ------------------------------------------------------------------ the writer on its own, without a memory
def _writer_buffer(capacity, reserve_capacity=0, **kwargs):
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_attention.memory import TerminalReserveWriter

    writer = TerminalReserveWriter(capacity, reserve_capacity, **kwargs)
    return writer, TensorDictReplayBuffer(storage=LazyTensorStorage(capacity + reserve_capacity), writer=writer)


def test_writer_alone_is_the_fifo_of_a_deque():
    capacity, reserve_capacity = 5, 3
    writer, buffer = _writer_buffer(capacity, reserve_capacity)
    reference, start = deque(maxlen=capacity), 0
    for n in (2, 4, 1, 7, 3, 5):  # no keep flag: the reserve stays empty, the recent rows are a FIFO
        rows = torch.arange(start, start + n)
        index = buffer.extend(TensorDict({"x": rows}, batch_size=[n]))
        reference.extend(rows.tolist())
        start += n
        assert buffer.storage[writer.main_index]["x"].tolist() == list(reference)
        assert writer.reserve_index.numel() == 0 and len(writer) == len(reference)
        assert (index >= 0).sum() == min(n, capacity)  # the head of an oversized batch is not written
    assert buffer.write_count == sum(min(n, capacity) for n in (2, 4, 1, 7, 3, 5))


def test_writer_add_places_one_row_and_returns_its_slot():
    writer, buffer = _writer_buffer(2, 1)
    slots = [buffer.add(TensorDict({"x": torch.tensor(float(i)), "keep_on_eviction": torch.tensor(i == 0)},
                                   batch_size=[])) for i in range(3)]
    assert all(isinstance(slot, int) for slot in slots)
    assert slots == [0, 1, 2]  # the lowest free slot each time; row 0 is evicted into the reserve
    assert writer.reserve_index.tolist() == [0] and writer.main_index.tolist() == [1, 2]
    assert buffer.storage[writer.read_index()]["x"].tolist() == [0.0, 1.0, 2.0]


def test_writer_extend_of_no_rows_writes_nothing():
    writer, buffer = _writer_buffer(3)
    index = writer.extend(TensorDict({"x": torch.zeros(0)}, batch_size=[0]))
    assert index.shape == (0,) and index.dtype == torch.long
    assert len(writer) == 0 and buffer.write_count == 0 and not buffer.storage.initialized


def test_writer_keep_key_names_the_flag_and_it_is_not_stored():
    writer, buffer = _writer_buffer(2, 2, keep_key="fell")
    buffer.extend(TensorDict({"x": torch.arange(4), "fell": torch.tensor([True, False, False, False])},
                             batch_size=[4]))
    assert writer.reserve_index.numel() == 1 and buffer.storage[writer.read_index()]["x"].tolist() == [0, 2, 3]
    assert "fell" not in buffer.storage[writer.read_index()].keys()
    other, other_buffer = _writer_buffer(2, 2)  # the default key: "fell" is not its flag, and is stored
    other_buffer.extend(TensorDict({"x": torch.arange(4), "fell": torch.ones(4, dtype=torch.bool)}, batch_size=[4]))
    assert other.reserve_index.numel() == 0 and "fell" in other_buffer.storage[other.read_index()].keys()


def test_writer_empty_forgets_the_rows_and_the_write_count():
    writer, buffer = _writer_buffer(3, 2)
    buffer.extend(TensorDict({"x": torch.arange(5), "keep_on_eviction": torch.ones(5, dtype=torch.bool)},
                             batch_size=[5]))
    assert len(writer) == 5
    buffer.empty(empty_write_count=False)
    assert len(writer) == 0 and buffer.write_count == 3
    buffer.extend(TensorDict({"x": torch.arange(2), "keep_on_eviction": torch.zeros(2, dtype=torch.bool)},
                             batch_size=[2]))
    buffer.empty()
    assert len(writer) == 0 and buffer.write_count == 0


def test_writer_dumps_loads_round_trip_is_exact(tmp_path):
    writer, buffer = _writer_buffer(4, 3)
    ids = torch.arange(11)
    buffer.extend(TensorDict({"x": ids, "keep_on_eviction": ids % 3 == 0}, batch_size=[11]))
    writer.dumps(tmp_path / "writer")
    assert (tmp_path / "writer" / "terminal_reserve_writer.pt").is_file()
    restored, _ = _writer_buffer(4, 3)
    restored.loads(tmp_path / "writer")
    for name in ("main_index", "reserve_index"):
        assert torch.equal(getattr(restored, name), getattr(writer, name)), name
    assert restored.state_dict()["_write_count"] == writer.state_dict()["_write_count"] == 4
    assert torch.equal(restored.state_dict()["main_keep"], writer.state_dict()["main_keep"])


@pytest.mark.parametrize("capacity", [0, -1, 2.5, True, "3"])
def test_writer_rejects_bad_capacity(capacity):
    from torchrl_attention.memory import TerminalReserveWriter

    with pytest.raises(ValueError, match="^capacity must be a positive int"):
        TerminalReserveWriter(capacity)


def test_writer_load_state_dict_refuses_a_state_without_its_keys():
    from torchrl_attention.memory import TerminalReserveWriter

    with pytest.raises(ValueError, match="^the writer's state must be a dict with the keys"):
        TerminalReserveWriter(3).load_state_dict({"capacity": 3})
    with pytest.raises(ValueError, match="^the writer's state must be a dict with the keys"):
        TerminalReserveWriter(3).load_state_dict([])
