"""Where each row written to the memory goes: a TorchRL :class:`~torchrl.data.replay_buffers.Writer`.

:class:`TerminalReserveWriter` keeps two FIFOs of storage slot indices, the recent rows and a
reserve of evicted rows flagged to keep, and places every row of a batch with tensor operations
(no loop over rows). It moves no data: a row evicted into the reserve keeps its slot.
"""
from __future__ import annotations

import numbers
from pathlib import Path
from typing import Any

import torch
from tensordict import NestedKey, TensorDictBase
from torchrl.data.replay_buffers.writers import Writer

__all__ = ["TerminalReserveWriter"]

#: The file :meth:`TerminalReserveWriter.dumps` writes in its folder.
WRITER_FILE = "terminal_reserve_writer.pt"


def _check_count(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        kind = "a positive int" if low == 1 else f"an int >= {low}"
        raise ValueError(f"{name} must be {kind}, got {value!r}")
    return int(value)


class TerminalReserveWriter(Writer):
    """The ``capacity`` most recent rows (FIFO), and a reserve FIFO for evicted rows flagged to keep.

    The writer holds slot indices of its storage, which has room for ``capacity + reserve_capacity``
    rows: :attr:`main_index`, the slots of the recent rows, oldest first, and :attr:`reserve_index`,
    the slots of the reserve, oldest first. Writing ``n`` rows evicts the oldest recent rows beyond
    ``capacity``; an evicted row whose flag (``keep_key`` in the batch it came with) was set joins
    the reserve with its slot (no copy), the reserve then evicting its oldest beyond
    ``reserve_capacity``. Of a batch larger than ``capacity`` only the last ``capacity`` rows are
    recent; its flagged head rows join the reserve after the evicted stored ones. The new rows go to
    the lowest free slots, in one :meth:`~torchrl.data.replay_buffers.Storage.set`.

    ``write_count`` (``ReplayBuffer.write_count``) counts the rows written as recent ones (a batch
    larger than ``capacity`` counts ``capacity``).

    Args:
        capacity (int): how many recent rows are kept.
        reserve_capacity (int): room for evicted flagged rows. Defaults to ``0`` (a plain FIFO).

    Keyword Args:
        keep_key (NestedKey): the per-row bool flag in a written batch: whether the row joins the
            reserve when evicted. It is not stored; a batch without it flags no row.
            Defaults to ``"keep_on_eviction"``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> writer = TerminalReserveWriter(3, reserve_capacity=2)
        >>> buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(5), writer=writer)
        >>> rows = TensorDict({"x": torch.arange(5.0), "keep_on_eviction": torch.tensor([1, 0, 1, 0, 0]).bool()},
        ...                   batch_size=[5])
        >>> _ = buffer.extend(rows)  # 0, 1 are evicted at once: 0 is kept in the reserve, 1 is dropped
        >>> buffer.storage[writer.read_index()]["x"]
        tensor([0., 2., 3., 4.])
        >>> writer.main_index, writer.reserve_index, buffer.write_count
        (tensor([1, 2, 3]), tensor([0]), 3)
    """

    def __init__(self, capacity: int, reserve_capacity: int = 0, *,
                 keep_key: NestedKey = "keep_on_eviction") -> None:
        super().__init__()
        self._capacity = _check_count("capacity", capacity, 1)
        self._reserve_capacity = _check_count("reserve_capacity", reserve_capacity, 0)
        self.keep_key = keep_key
        self._main = torch.zeros(0, dtype=torch.long)
        self._main_keep = torch.zeros(0, dtype=torch.bool)
        self._reserve = torch.zeros(0, dtype=torch.long)
        self._write_count = 0

    @property
    def capacity(self) -> int:
        """How many recent rows are kept."""
        return self._capacity

    @property
    def reserve_capacity(self) -> int:
        """Room for evicted flagged rows."""
        return self._reserve_capacity

    @property
    def main_index(self) -> torch.Tensor:
        """Storage slots of the recent rows, oldest first (a long tensor: do not modify it)."""
        return self._main

    @property
    def reserve_index(self) -> torch.Tensor:
        """Storage slots of the reserve's rows, oldest first (a long tensor: do not modify it)."""
        return self._reserve

    def read_index(self) -> torch.Tensor:
        """The slots of every held row in read order: the reserve, then the recent rows (a new tensor)."""
        return torch.cat([self._reserve, self._main])

    def __len__(self) -> int:
        return self._main.numel() + self._reserve.numel()

    def register_storage(self, storage) -> None:
        size = getattr(storage, "max_size", None)
        if size != self._capacity + self._reserve_capacity:
            raise ValueError(f"the storage holds {size} rows, the writer needs capacity + reserve_capacity = "
                             f"{self._capacity + self._reserve_capacity}")
        super().register_storage(storage)
        self._to_device(self._device())

    def _device(self) -> torch.device:
        device = getattr(self._storage, "device", None)
        return torch.device("cpu") if device in (None, "auto") else torch.device(device)

    def _to_device(self, device: torch.device) -> None:
        self._main, self._main_keep, self._reserve = (x.to(device) for x in (self._main, self._main_keep, self._reserve))

    # ----------------------------------------------------------------- writes
    def add(self, data: Any) -> int:
        """Write one row (a tensordict of batch size ``[]``); return its slot."""
        return int(self.extend(data.unsqueeze(0))[0])

    def extend(self, data: TensorDictBase) -> torch.Tensor:
        """Place the rows of ``data`` (batch size ``[n]``, oldest first) and write them to the storage.

        Returns:
            ``[n]`` the slot of each row, ``-1`` for a row not written (the unflagged head of a batch
            larger than ``capacity``, or flagged head rows beyond the reserve's room).
        """
        n = data.shape[0]
        device = self._main.device
        if n == 0:  # nothing to place (TorchRL's storages cannot take an empty write)
            return torch.zeros(0, dtype=torch.long, device=device)
        keep = data.get(self.keep_key, None)
        if keep is not None:
            data = data.exclude(self.keep_key)
            keep = keep.reshape(n).to(device, torch.bool)
        capacity, reserve_capacity = self._capacity, self._reserve_capacity
        written = min(n, capacity)
        head = n - written  # the rows before the last `capacity`: never recent
        evict = max(0, self._main.numel() + written - capacity)
        main, main_keep = self._main[evict:], self._main_keep[evict:]
        reserve = self._reserve
        head_rows = torch.zeros(0, dtype=torch.long, device=device)
        if reserve_capacity:  # evicted flagged rows keep their slots; then the flagged head rows
            reserve = torch.cat([reserve, self._main[:evict][self._main_keep[:evict]]])
            if keep is not None and head:
                head_rows = keep[:head].nonzero().reshape(-1)[-reserve_capacity:]
            reserve = reserve[max(0, reserve.numel() + head_rows.numel() - reserve_capacity):]
        rows = torch.cat([head_rows, torch.arange(head, n, device=device)])
        used = torch.zeros(capacity + reserve_capacity, dtype=torch.int8, device=device)
        used[main] = 1
        used[reserve] = 1
        slots = torch.argsort(used, stable=True)[: rows.numel()]  # the lowest free slots
        self._reserve = torch.cat([reserve, slots[: head_rows.numel()]])
        self._main = torch.cat([main, slots[head_rows.numel():]])
        recent_keep = keep[head:] if keep is not None else torch.zeros(written, dtype=torch.bool, device=device)
        self._main_keep = torch.cat([main_keep, recent_keep])
        self._write_count += written
        self._storage.set(slots, data if head == 0 else data[rows])
        index = torch.full((n,), -1, dtype=torch.long, device=device)
        index[rows] = slots
        return index

    def _empty(self, empty_write_count: bool = True) -> None:
        device = self._main.device
        self._main = torch.zeros(0, dtype=torch.long, device=device)
        self._main_keep = torch.zeros(0, dtype=torch.bool, device=device)
        self._reserve = torch.zeros(0, dtype=torch.long, device=device)
        if empty_write_count:
            self._write_count = 0

    # ------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict[str, Any]:
        """The two FIFOs (copies), the main FIFO's flags, the sizes and ``_write_count``."""
        return {"capacity": self._capacity, "reserve_capacity": self._reserve_capacity,
                "main_index": self._main.clone(), "main_keep": self._main_keep.clone(),
                "reserve_index": self._reserve.clone(), "_write_count": self._write_count}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`; a ``ValueError`` says what does not fit this writer."""
        expected = {"capacity", "reserve_capacity", "main_index", "main_keep", "reserve_index", "_write_count"}
        if not isinstance(state_dict, dict) or not expected <= set(state_dict):
            raise ValueError(f"the writer's state must be a dict with the keys {sorted(expected)}, as "
                             f"TerminalReserveWriter.state_dict() returns it")
        sizes = (state_dict["capacity"], state_dict["reserve_capacity"])
        if sizes != (self._capacity, self._reserve_capacity):
            raise ValueError(f"the writer's state has capacity and reserve_capacity {sizes}, this writer "
                             f"{(self._capacity, self._reserve_capacity)}")
        main, keep, reserve = (state_dict[k] for k in ("main_index", "main_keep", "reserve_index"))
        slots = torch.cat([main.reshape(-1), reserve.reshape(-1)])
        if (main.ndim != 1 or reserve.ndim != 1 or keep.shape != main.shape or main.numel() > self._capacity
                or reserve.numel() > self._reserve_capacity
                or bool(((slots < 0) | (slots >= self._capacity + self._reserve_capacity)).any())
                or slots.unique().numel() != slots.numel()):
            raise ValueError(f"the writer's state is inconsistent: {main.numel()} recent and {reserve.numel()} "
                             f"reserve slots for capacity {self._capacity} and reserve_capacity "
                             f"{self._reserve_capacity}")
        device = self._main.device
        self._main = main.to(device, torch.long, copy=True)
        self._main_keep = keep.to(device, torch.bool, copy=True)
        self._reserve = reserve.to(device, torch.long, copy=True)
        self._write_count = int(state_dict["_write_count"])

    def dumps(self, path: str | Path) -> None:
        """Save :meth:`state_dict` into the folder ``path``, as ``terminal_reserve_writer.pt``."""
        folder = Path(path)
        folder.mkdir(parents=True, exist_ok=True)
        torch.save(self.state_dict(), folder / WRITER_FILE)

    def loads(self, path: str | Path) -> None:
        """Restore what :meth:`dumps` saved in the folder ``path``."""
        self.load_state_dict(torch.load(Path(path) / WRITER_FILE, weights_only=True))

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(capacity={self._capacity}, reserve_capacity={self._reserve_capacity}, "
                f"recent={self._main.numel()}, reserve={self._reserve.numel()})")
