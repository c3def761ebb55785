"""RecentBatches: the last K collected batches, whole, for the policy update to reuse.

A TorchRL :class:`~torchrl.data.TensorDictReplayBuffer` over a
:class:`~torchrl.data.LazyTensorStorage` of K items, each one collected batch (``[num_envs, T]``):
the round-robin writer evicts the oldest batch. It stores and reads, oldest first; what the
batches are used for (advantages under the current critic, the clipped objective) is the
training loop's.
"""
from __future__ import annotations

import numbers
from typing import Any

import torch
from tensordict import NestedKey, TensorDict, TensorDictBase, unravel_key
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from torchrl_attention.memory.checkpoint import _clone_tree

__all__ = ["RecentBatches"]


class RecentBatches:
    """The ``batches`` most recent collected batches (whole, in the order extended), read oldest first.

    Args:
        batches (int): how many batches are kept (>= 1).

    Keyword Args:
        keys (list of NestedKey): the keys stored from each batch (others are dropped). Defaults to
            ``["observation", "action", "action_log_prob", ("next", "observation"), ("next", "reward"),
            ("next", "done"), ("next", "terminated")]``: what a policy update and an advantage estimator
            read.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> recent = RecentBatches(2, keys=["observation"])
        >>> for i in range(3):
        ...     recent.extend(TensorDict({"observation": torch.full((2, 4, 1), float(i))}, [2, 4]))
        >>> len(recent), recent.read().batch_size  # the last two, stacked on a leading dim
        (2, torch.Size([2, 2, 4]))
        >>> recent.read()["observation"][:, 0, 0, 0]
        tensor([1., 2.])
    """

    DEFAULT_KEYS = ("observation", "action", "action_log_prob", ("next", "observation"), ("next", "reward"),
                    ("next", "done"), ("next", "terminated"))

    def __init__(self, batches: int, *, keys: list[NestedKey] | tuple[NestedKey, ...] | None = None) -> None:
        if isinstance(batches, bool) or not isinstance(batches, numbers.Integral) or batches < 1:
            raise ValueError(f"batches must be an int >= 1, got {batches!r}")
        keys = self.DEFAULT_KEYS if keys is None else keys
        if not isinstance(keys, (list, tuple)) or not keys:
            raise ValueError(f"keys must be a non-empty list of NestedKey, got {keys!r}")
        self.keys = tuple(unravel_key(k) for k in keys)
        self._batches = int(batches)
        self._buffer = self._make_buffer()

    def _make_buffer(self) -> TensorDictReplayBuffer:
        return TensorDictReplayBuffer(storage=LazyTensorStorage(self._batches))

    @property
    def batches(self) -> int:
        """How many batches are kept."""
        return self._batches

    def __len__(self) -> int:
        """How many batches are stored (at most :attr:`batches`)."""
        return len(self._buffer)

    def extend(self, batch: TensorDictBase) -> None:
        """Store ``batch`` (its :attr:`keys`, detached and copied), evicting the oldest batch when full.

        Raises:
            ValueError: ``batch`` is not a TensorDict, lacks a key, or differs in batch shape from the
                batches stored.
        """
        if not isinstance(batch, TensorDictBase):
            raise ValueError(f"batch must be a TensorDictBase, got {type(batch).__name__}")
        present = set(batch.keys(include_nested=True, leaves_only=True))
        for key in self.keys:
            if key not in present:
                raise ValueError(f"batch is missing the key {key!r} (stored: {list(self.keys)})")
        if len(self) and tuple(batch.batch_size) != tuple(self._buffer.storage.get(0).batch_size):
            raise ValueError(f"batch has batch size {tuple(batch.batch_size)}, the stored batches "
                             f"{tuple(self._buffer.storage.get(0).batch_size)}")
        self._buffer.add(batch.select(*self.keys).detach().clone())

    def read(self) -> TensorDictBase:
        """The stored batches, oldest first, stacked: ``[len(self), *batch_size]`` (a copy).

        Returns:
            An empty TensorDict of batch size ``[0]`` before the first :meth:`extend`.
        """
        n = len(self)
        if n == 0:
            return TensorDict({}, batch_size=[0])
        start = self._buffer.write_count % self._batches if n == self._batches else 0
        order = (torch.arange(n) + start) % self._batches
        return self._buffer.storage.get(order).clone()

    def state_dict(self) -> dict[str, Any]:
        """The replay buffer's own state dict (copied), with the kept count and the keys."""
        return {"batches": self._batches, "keys": self.keys, "buffer": _clone_tree(self._buffer.state_dict())}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s content; on error nothing changes.

        Raises:
            ValueError: ``state_dict`` is not such a dict, or keeps another number of batches or other keys.
        """
        if not (isinstance(state_dict, dict) and {"batches", "keys", "buffer"} <= set(state_dict)):
            raise ValueError("state_dict must be a dict with the keys ['batches', 'buffer', 'keys'], as returned "
                             "by RecentBatches.state_dict()")
        if state_dict["batches"] != self._batches:
            raise ValueError(f"state_dict keeps {state_dict['batches']} batches, this store {self._batches}")
        keys = tuple(unravel_key(k) for k in state_dict["keys"])
        if keys != self.keys:
            raise ValueError(f"state_dict stores the keys {list(keys)}, this store {list(self.keys)}")
        buffer = self._make_buffer()
        buffer.load_state_dict(_clone_tree(state_dict["buffer"]))
        self._buffer = buffer
