"""What is read of the memory's stored rows: oldest first, as a copy, or a uniform draw of them.

:class:`_Reads` gives :class:`~torchrl_attention.memory.AttentionMemory` its ``chronological_index``,
``read`` and ``sample``: gathers of the storage slots in the writer's read order (the terminal reserve,
then the recent rows), through its sampler for a draw. They change nothing of the memory.
"""
from __future__ import annotations

import numbers

import torch
from tensordict import NestedKey, TensorDict, TensorDictBase

from torchrl_attention.memory.checks import _check_key


class _Reads:
    """The read methods of :class:`~torchrl_attention.memory.AttentionMemory` (a base class of it:
    they use its replay buffer and stored keys)."""

    def chronological_index(self) -> torch.Tensor:
        """Storage slots of the recent transitions, oldest first (a long tensor; the
        terminal reserve, if any, is not in it): the writer's ``main_index``, copied.

        Examples:
            >>> from torchrl_attention.memory import AttentionMemory
            >>> memory = AttentionMemory(3)
            >>> memory.chronological_index()
            tensor([], dtype=torch.int64)
        """
        return self._buffer.writer.main_index.clone()

    def read(self, keys: list[NestedKey] | None = None) -> TensorDictBase:
        """The stored transitions, oldest first, as a copy.

        One gather per key (no Python loop over transitions), so it is cheap
        enough to call on every critic forward. The result owns its tensors:
        modifying it does not touch the memory.

        Args:
            keys (list of NestedKey, optional): a subset of
                :attr:`stored_keys` to gather (e.g. only the observation and
                the value target, for the critic). Defaults to all six.

        Returns:
            TensorDict of batch size ``[len(memory)]``. Before the first
            :meth:`extend` the memory does not know the observation shape yet:
            the result is then an empty TensorDict of batch size ``[0]`` with
            no keys, so check ``len(memory)`` before indexing it.

        Examples:
            >>> from torchrl_attention.memory import AttentionMemory
            >>> memory = AttentionMemory(5)
            >>> memory.read().batch_size
            torch.Size([0])
        """
        if keys is None:
            keys = self._stored_keys
        else:
            if not isinstance(keys, list):
                raise ValueError(
                    f"keys must be a list of NestedKey (e.g. ['observation']), got {keys!r}"
                )
            keys = [_check_key("keys", k) for k in keys]
            for key in keys:
                if key not in self._stored_keys:
                    raise ValueError(
                        f"keys: {key!r} is not stored (stored: {list(self._stored_keys)})"
                    )
        storage = self._buffer.storage
        if not storage.initialized:
            return TensorDict({}, batch_size=[0])
        stored = storage.get(slice(None)).select(*keys)  # a view of the slots
        return stored[self._buffer.writer.read_index()]  # advanced indexing: a copy

    def sample(self, batch_size: int) -> TensorDictBase:
        """``batch_size`` stored transitions drawn uniformly without replacement, through the
        replay buffer's :attr:`sampler`: the rows ``read()[sampler.positions(len(memory), batch_size)]``,
        one gather.

        Args:
            batch_size (int): how many to draw (all of them, shuffled, if it exceeds ``len(memory)``).

        Returns:
            TensorDict of batch size ``[min(batch_size, len(memory))]`` holding the :attr:`stored_keys`.

        Raises:
            ValueError: ``batch_size`` is not a positive int, or the memory is empty.

        Examples:
            >>> import torch
            >>> from tensordict import TensorDict
            >>> from torchrl_attention.memory import AttentionMemory
            >>> n = 6
            >>> batch = TensorDict({
            ...     "observation": torch.arange(n, dtype=torch.float32)[:, None], "value_target": torch.zeros(n, 1),
            ...     "next": {"observation": torch.zeros(n, 1), "reward": torch.zeros(n, 1),
            ...              "done": torch.zeros(n, 1, dtype=torch.bool),
            ...              "terminated": torch.zeros(n, 1, dtype=torch.bool)},
            ... }, batch_size=[n])
            >>> memory = AttentionMemory(4)
            >>> memory.extend(batch)
            >>> sorted(memory.sample(10)["observation"].reshape(-1).tolist())
            [2.0, 3.0, 4.0, 5.0]
        """
        if isinstance(batch_size, bool) or not isinstance(batch_size, numbers.Integral) or batch_size <= 0:
            raise ValueError(f"batch_size must be a positive int, got {batch_size!r}")
        if len(self) == 0:
            raise ValueError("the memory is empty: there is nothing to sample")
        return self._buffer.sample(int(batch_size)).select(*self._stored_keys)
