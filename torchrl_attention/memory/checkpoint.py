"""The memory's checkpoints: the state of its TorchRL replay buffer (storage, writer, sampler).

:class:`_Checkpointed` gives :class:`~torchrl_attention.memory.AttentionMemory` its
``state_dict`` / ``load_state_dict`` and ``dumps`` / ``loads``: the replay buffer's own state
dict, copied, with the stored keys; a load validates it against the memory and builds a fresh
buffer, so a refused state changes nothing.
"""
from __future__ import annotations

import copy
from collections import OrderedDict
from pathlib import Path
from typing import Any

import torch
from tensordict import unravel_key

#: The file :meth:`AttentionMemory.dumps` writes in its folder.
DUMP_FILE = "attention_memory.pt"


def _clone_tree(obj: Any, device: torch.device | None = None) -> Any:
    """Copy every tensor of a nested dict (a state dict) onto ``device``."""
    if isinstance(obj, torch.Tensor):
        return obj.detach().to(device, copy=True) if device is not None else obj.detach().clone()
    if isinstance(obj, OrderedDict):
        out = OrderedDict((k, _clone_tree(v, device)) for k, v in obj.items())
        # TensorDict.state_dict keeps batch sizes in the ``_metadata`` attribute
        out.__dict__.update(copy.deepcopy(obj.__dict__))
        return out
    if isinstance(obj, dict):
        return {k: _clone_tree(v, device) for k, v in obj.items()}
    return obj


class _Checkpointed:
    """The checkpoint methods of :class:`~torchrl_attention.memory.AttentionMemory` (a base class of it:
    they use its replay buffer, ``_make_buffer``, sizes, keys, device and version)."""

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to restore the memory exactly: the replay buffer's own state dict.

        That is its storage's, its writer's (the two FIFOs of slots, their flags, the write
        count) and its sampler's, with the stored keys. The tensors are copies (unlike
        ``nn.Module.state_dict``), so later :meth:`extend` calls do not alter a state dict
        already taken. It holds only dicts, tensors, ints, bools, None and tuples, so
        ``torch.load`` with ``weights_only=True`` reads it back.

        Returns:
            dict with ``"stored_keys"`` and ``"buffer"`` (``TensorDictReplayBuffer.state_dict()``,
            its writer's state holding the capacity and terminal capacity).

        Examples:
            >>> import torch
            >>> from tensordict import TensorDict
            >>> from torchrl_attention.memory import AttentionMemory
            >>> n = 3
            >>> batch = TensorDict({
            ...     "observation": torch.randn(n, 2), "value_target": torch.randn(n, 1),
            ...     "next": {"observation": torch.randn(n, 2), "reward": torch.randn(n, 1),
            ...              "done": torch.zeros(n, 1, dtype=torch.bool),
            ...              "terminated": torch.zeros(n, 1, dtype=torch.bool)},
            ... }, batch_size=[n])
            >>> memory = AttentionMemory(2)
            >>> memory.extend(batch)
            >>> restored = AttentionMemory(2)
            >>> restored.load_state_dict(memory.state_dict())
            >>> len(restored), torch.equal(restored.read()["observation"], batch["observation"][1:])
            (2, True)
        """
        return {"stored_keys": tuple(self._stored_keys), "buffer": _clone_tree(self._buffer.state_dict())}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Restore a state from :meth:`state_dict`, replacing the current content.

        The memory keeps its identity (modules holding it see the restored
        content) and its device. On error nothing is changed.

        Args:
            state_dict (dict): as returned by :meth:`state_dict`.

        Raises:
            ValueError: ``state_dict`` is not such a dict (a state of the earlier format, with its
                own ``write_count`` and a nested terminal reserve, is named as such), or its
                capacity, terminal capacity or keys differ from this memory's.
        """
        if isinstance(state_dict, dict) and {"write_count", "buffer"} <= set(state_dict):
            raise ValueError(
                "state_dict is an AttentionMemory state of an earlier format (its own write_count beside a "
                "round-robin buffer, the terminal reserve nested), which this version does not read: a "
                "memory's state is now its replay buffer's (storage, writer, sampler)"
            )
        expected = {"stored_keys", "buffer"}
        writer = state_dict.get("buffer", {}).get("_writer") if isinstance(state_dict, dict) else None
        if not (isinstance(state_dict, dict) and expected <= set(state_dict) and isinstance(writer, dict)
                and {"capacity", "reserve_capacity"} <= set(writer)):
            raise ValueError(
                f"state_dict must be a dict with the keys {sorted(expected)}, "
                f"as returned by AttentionMemory.state_dict()"
            )
        if writer["capacity"] != self._capacity:
            raise ValueError(
                f"state_dict has capacity {writer['capacity']}, "
                f"but this memory has capacity {self._capacity}"
            )
        if writer["reserve_capacity"] != self._terminal_capacity:
            raise ValueError(
                f"state_dict has terminal_capacity {writer['reserve_capacity']}, "
                f"but this memory has terminal_capacity {self._terminal_capacity}"
            )
        saved_keys = tuple(unravel_key(k) for k in state_dict["stored_keys"])
        if saved_keys != self._stored_keys:
            raise ValueError(
                f"state_dict stores the keys {list(saved_keys)}, "
                f"but this memory stores {list(self._stored_keys)}"
            )
        buffer = self._make_buffer()
        buffer_state = dict(state_dict["buffer"])
        buffer_state["_storage"] = _clone_tree(buffer_state["_storage"], self._device)
        buffer.load_state_dict(buffer_state)
        self._buffer = buffer
        self._version += 1

    def dumps(self, path: str | Path) -> None:
        """Save the memory into the folder ``path`` (made if missing), as TorchRL's replay buffers do.

        The folder holds one file, ``attention_memory.pt``: :meth:`state_dict` through ``torch.save``;
        :meth:`loads` reads it back exactly (content, order, the writer's FIFOs, write count).

        Args:
            path: a folder.

        Examples:
            >>> import tempfile, torch
            >>> from tensordict import TensorDict
            >>> from torchrl_attention.memory import AttentionMemory
            >>> n = 3
            >>> batch = TensorDict({
            ...     "observation": torch.randn(n, 2), "value_target": torch.randn(n, 1),
            ...     "next": {"observation": torch.randn(n, 2), "reward": torch.randn(n, 1),
            ...              "done": torch.zeros(n, 1, dtype=torch.bool),
            ...              "terminated": torch.zeros(n, 1, dtype=torch.bool)},
            ... }, batch_size=[n])
            >>> memory = AttentionMemory(5)
            >>> memory.extend(batch)
            >>> folder = tempfile.mkdtemp()
            >>> memory.dumps(folder)
            >>> restored = AttentionMemory(5)
            >>> restored.loads(folder)
            >>> len(restored), torch.equal(restored.read()["observation"], batch["observation"])
            (3, True)
        """
        folder = Path(path)
        folder.mkdir(parents=True, exist_ok=True)
        torch.save(self.state_dict(), folder / DUMP_FILE)

    def loads(self, path: str | Path) -> None:
        """Restore what :meth:`dumps` saved in the folder ``path``, replacing the current content.

        The memory keeps its identity (modules holding it see the restored content); as
        :meth:`load_state_dict`, nothing is changed on error.

        Args:
            path: a folder written by :meth:`dumps`.

        Raises:
            ValueError: the folder holds no ``attention_memory.pt``, or what it holds is not this
                memory's kind (another capacity, terminal capacity or keys).

        Examples:
            >>> from torchrl_attention.memory import AttentionMemory
            >>> AttentionMemory(3).loads("/nonexistent")  # doctest: +ELLIPSIS
            Traceback (most recent call last):
            ...
            ValueError: path '/nonexistent' holds no attention_memory.pt ...
        """
        file = Path(path) / DUMP_FILE
        if not file.is_file():
            raise ValueError(f"path {str(path)!r} holds no {DUMP_FILE} (written by AttentionMemory.dumps)")
        self.load_state_dict(torch.load(file, weights_only=True))
