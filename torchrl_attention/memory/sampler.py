"""What is read of the memory for a sampled softmax: a TorchRL :class:`~torchrl.data.replay_buffers.Sampler`.

:class:`KeySampler` draws a uniform subset of the stored rows without replacement, anew at each
call: the keys a sampled critic call attends over (``AttentionValueOperator(memory_sample=)``).
"""
from __future__ import annotations

from typing import Any

import torch
from torchrl.data.replay_buffers.samplers import Sampler

__all__ = ["KeySampler"]


class KeySampler(Sampler):
    """A fresh uniform subset of the memory's rows, without replacement, at every call.

    :meth:`positions` is the draw: ``torch.randperm(length, device=device)[:batch_size]`` on the
    global generator (or on the generator a replay buffer gave it, ``ReplayBuffer.set_rng``),
    positions into the rows as the memory reads them (oldest first, the reserve before the
    recent ones). As a replay buffer's sampler, :meth:`sample` maps the positions to storage slots
    through the writer's read order. It keeps no state between calls.

    Args:
        writer: the :class:`~torchrl_attention.memory.TerminalReserveWriter` whose read order
            :meth:`sample` follows (only :meth:`sample` needs it).

    Examples:
        >>> import torch
        >>> sampler = KeySampler()
        >>> _ = torch.manual_seed(0)
        >>> drawn = sampler.positions(10, 4)
        >>> _ = torch.manual_seed(0)
        >>> torch.equal(drawn, torch.randperm(10)[:4])
        True
    """

    requires_shared_state = False

    def __init__(self, writer: Any = None) -> None:
        self._writer = writer

    def positions(self, length: int, batch_size: int, *, device: torch.device | str | None = None) -> torch.Tensor:
        """``batch_size`` distinct positions in ``range(length)``, uniformly at random (all of them,
        shuffled, when ``batch_size >= length``).

        Args:
            length (int): how many rows there are to draw from.
            batch_size (int): how many to draw.

        Keyword Args:
            device: where the positions are made (the rows' device). Defaults to the CPU.

        Returns:
            ``[min(batch_size, length)]`` long tensor.

        Examples:
            >>> KeySampler().positions(5, 8).sort().values
            tensor([0, 1, 2, 3, 4])
        """
        if self._rng is None:
            return torch.randperm(length, device=device)[:batch_size]
        return torch.randperm(length, generator=self._rng, device=device)[:batch_size]

    def sample(self, storage, batch_size: int) -> tuple[torch.Tensor, dict]:
        """Storage slots of ``batch_size`` rows drawn by :meth:`positions` over the writer's read order."""
        index = self._writer.read_index()
        if index.numel() == 0:
            raise ValueError("the memory is empty: there is nothing to sample")
        return index[self.positions(index.numel(), batch_size, device=index.device)], {}

    def _empty(self) -> None:
        return

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return

    def dumps(self, path) -> None:
        return

    def loads(self, path) -> None:
        return
