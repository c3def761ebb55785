"""What the memory accepts: its key names, and the checks of a batch before it is written.

TorchRL's storages have no such checks: a :class:`~torchrl.data.LazyTensorStorage` allocates with
``torch.empty_like`` at the first write and casts or zero-fills a later one that does not match.
The memory refuses such a batch instead, with a ``ValueError`` naming the key.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import torch
from tensordict import NestedKey, TensorDictBase, unravel_key

#: The per-row flag the memory hands its writer: the row's episode ended in a termination.
KEEP_KEY = "keep_on_eviction"


@dataclasses.dataclass
class _AcceptedKeys:
    """The key names an :class:`AttentionMemory` stores (its ``tensor_keys``, renamed by ``set_keys``).

    ``reward``, ``done`` and ``terminated`` are looked up under ``"next"``
    (as in :class:`torchrl.objectives.value.GAE`); ``observation`` is stored
    both at the root and under ``"next"``; ``value_target`` at the root.
    """

    observation: NestedKey = "observation"
    reward: NestedKey = "reward"
    done: NestedKey = "done"
    terminated: NestedKey = "terminated"
    value_target: NestedKey = "value_target"


def _check_key(name: str, key: Any) -> NestedKey:
    message = f"{name} must be a str or a tuple of str (a NestedKey), got {key!r}"
    try:
        unravelled = unravel_key(key)
    except Exception as err:  # tensordict raises TypeError / ValueError / RuntimeError
        raise ValueError(message) from err
    if unravelled in ("", ()):  # unravel_key drops a non-str part of a tuple without a word: ("next", 3) -> ()
        raise ValueError(message)
    return unravelled


def _stored_keys(keys: _AcceptedKeys) -> tuple[NestedKey, ...]:
    """The six keys stored under ``keys``' names, in :attr:`AttentionMemory.stored_keys`'s order."""
    stored = tuple(unravel_key(k) for k in (
        keys.observation, ("next", keys.observation), ("next", keys.reward),
        ("next", keys.done), ("next", keys.terminated), keys.value_target,
    ))
    if len(set(stored + (KEEP_KEY,))) != len(stored) + 1:
        raise ValueError(f"the memory keys must be distinct (and not {KEEP_KEY!r}), got {stored}")
    return stored


def _schema(storage, keys: tuple[NestedKey, ...]) -> dict[NestedKey, tuple[tuple[int, ...], torch.dtype]] | None:
    """Per-transition shape and dtype of each stored key (None before the first write)."""
    if not storage.initialized:
        return None
    empty = storage.get(slice(0, 0))
    return {key: (tuple(empty.get(key).shape[1:]), empty.get(key).dtype) for key in keys}


def _checked_batch(tensordict: Any, keys: tuple[NestedKey, ...], storage) -> tuple[TensorDictBase, TensorDictBase]:
    """``(the stored keys of tensordict, the same flattened row-major)``, or a ``ValueError`` naming
    what is missing or does not match what ``storage`` holds (see :meth:`AttentionMemory.extend`)."""
    if not isinstance(tensordict, TensorDictBase):
        raise ValueError(f"tensordict must be a TensorDictBase, got {type(tensordict).__name__}")
    present = set(tensordict.keys(include_nested=True, leaves_only=True))
    for key in keys:
        if key not in present:
            raise ValueError(f"tensordict is missing the key {key!r} (the memory stores {list(keys)})")
    selected = tensordict.select(*keys)
    batch = selected.reshape(-1)
    obs_key, next_obs_key = keys[0], keys[1]
    for key in keys[2:]:
        if tuple(batch.get(key).shape[1:]) != (1,):
            raise ValueError(
                f"{key!r} must have a trailing [..., 1] dim (batch shape + (1,)), "
                f"got per-transition shape {tuple(batch.get(key).shape[1:])}"
            )
    for key in keys:
        value = batch.get(key)
        if value.is_floating_point() and not bool(torch.isfinite(value).all()):
            raise ValueError(f"{key!r} contains NaN or inf: the memory does not store it")
    obs, next_obs = batch.get(obs_key), batch.get(next_obs_key)
    if obs.shape != next_obs.shape or obs.dtype != next_obs.dtype:
        raise ValueError(
            f"{next_obs_key!r} has per-transition shape {tuple(next_obs.shape[1:])} "
            f"and dtype {next_obs.dtype}, but {obs_key!r} has "
            f"{tuple(obs.shape[1:])} and {obs.dtype}"
        )
    stored = _schema(storage, keys)
    for key in keys if stored is not None else ():
        value = batch.get(key)
        shape, dtype = stored[key]
        if tuple(value.shape[1:]) != shape or value.dtype != dtype:
            raise ValueError(
                f"{key!r} has per-transition shape {tuple(value.shape[1:])} and "
                f"dtype {value.dtype}, but the memory stores shape {shape} and "
                f"dtype {dtype}"
            )
    return selected, batch
