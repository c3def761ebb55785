"""AttentionMemory: the N most recent transitions, read back oldest-first.

The memory B of the thesis (docs/method.md#objects), a TorchRL
:class:`~torchrl.data.TensorDictReplayBuffer` composed of a
:class:`~torchrl.data.LazyTensorStorage` (holds the rows), a
:class:`~torchrl_attention.memory.TerminalReserveWriter` (decides where each row goes) and a
:class:`~torchrl_attention.memory.KeySampler` (draws a sampled softmax's keys); it stores and reads,
and does no math. What it adds to the composition: checked writes, chronological reads, the
episode flag the terminal reserve keeps by, and identity under copy (see :class:`AttentionMemory`).

This module holds its construction, keys, sizes and writes; its reads are in :mod:`.reads`, its
checkpoints in :mod:`.checkpoint` (base classes of it).
"""
from __future__ import annotations

import dataclasses
import numbers
import warnings

import torch
from tensordict import NestedKey, TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from torchrl_attention.functional import episode_ends_terminated
from torchrl_attention.memory.checkpoint import _Checkpointed
from torchrl_attention.memory.checks import KEEP_KEY, _AcceptedKeys, _check_key, _checked_batch, _stored_keys
from torchrl_attention.memory.reads import _Reads
from torchrl_attention.memory.sampler import KeySampler
from torchrl_attention.memory.writer import TerminalReserveWriter

__all__ = ["AttentionMemory"]


class AttentionMemory(_Reads, _Checkpointed):
    """The ``capacity`` most recent transitions (FIFO), read back oldest-first.

    Stores, for every transition, the observation, the next observation, the
    reward, the done and terminated flags and the value target, under TorchRL
    keys: ``"observation"``, ``("next", "observation")``, ``("next", "reward")``,
    ``("next", "done")``, ``("next", "terminated")`` and ``"value_target"``.
    Reward, flags and value target keep their trailing ``[..., 1]`` dim, as
    TorchRL has them.

    Order. A batch of any batch shape is flattened row-major before it is
    stored. A TorchRL collector over a batched environment returns
    ``[num_envs, T]``, so row-major keeps each environment's trajectory
    contiguous and time-ordered: env 0's ``T`` steps, then env 1's, and so on.
    Batches are stored in the order they are extended; when the memory is full
    the oldest transitions are evicted first. :meth:`read` returns exactly this
    order.

    Composition. The memory is a TorchRL ``TensorDictReplayBuffer``: one
    ``LazyTensorStorage`` of ``capacity + terminal_capacity`` rows, a
    :class:`~torchrl_attention.memory.TerminalReserveWriter` that keeps the
    storage slots of the recent rows and of the reserve as two FIFOs (an
    evicted row joins the reserve with its slot: nothing is copied) and a
    :class:`~torchrl_attention.memory.KeySampler` (:attr:`sampler`), whose draw
    the critic's sampled softmax uses. A read is one gather of the writer's
    slots. What it adds to them: the checks of what is written (TorchRL's
    storages cast or zero-fill a mismatching write), the episode flag of the
    terminal reserve, and identity under copy.

    Sharing. The memory is shared state: the critic and the estimator hold it
    by reference, and the training loop extends it after each update.
    ``copy.deepcopy(memory)`` and ``copy.copy(memory)`` therefore return
    ``memory`` itself (see :meth:`__deepcopy__`). It is not an ``nn.Module``, so
    a module holding it does not register its tensors as buffers; checkpoint it
    with :meth:`state_dict` / :meth:`load_state_dict`.

    Terminal reserve. With ``terminal_capacity > 0`` a transition evicted from the
    ``capacity`` most recent is not dropped if its episode ended in termination
    (``terminated``, not a time-limit truncation) within the batch that brought
    it: it moves to a second FIFO of ``terminal_capacity`` transitions, which
    :meth:`read` returns before the recent ones. Episodes are told apart within
    each batch's trajectories (the batch's last dim is time: ``[T]`` or
    ``[num_envs, T]``); a segment cut by the end of its batch row counts as
    ended only if it terminates in that row
    (:func:`~torchrl_attention.functional.episode_ends_terminated`).
    ``len(memory)`` counts both parts.

    Keys. ``tensor_keys`` holds the key names and :meth:`set_keys` renames them,
    as in TorchRL's value estimators (``memory.set_keys(observation="pixels")``,
    before the first :meth:`extend`). The ``*_key`` constructor arguments do the
    same but are deprecated, as TorchRL's ``GAE`` deprecates its own: one given
    with a value other than its default warns (``DeprecationWarning``) and names
    the :meth:`set_keys` call that replaces it.

    Args:
        capacity (int): the number of most recent transitions kept (the thesis
            uses 6000).

    Keyword Args:
        terminal_capacity (int): room for evicted transitions of terminated
            episodes, read before the recent ones. Defaults to ``0`` (none: the
            thesis's FIFO).
        observation_key, reward_key, done_key, terminated_key, value_target_key
            (NestedKey): deprecated, use :meth:`set_keys` (``observation=``,
            ``reward=``, ``done=``, ``terminated=``, ``value_target=``), which
            they call. Default to the names of :attr:`tensor_keys`.
        device (torch.device or str): where the storage lives; batches are moved
            there and reads come back there. Defaults to ``"cpu"``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> def batch(start, n):
        ...     obs = torch.arange(start, start + n, dtype=torch.float32)[:, None]
        ...     return TensorDict({
        ...         "observation": obs,
        ...         "value_target": 10 * obs,
        ...         "next": {"observation": obs + 1, "reward": torch.ones(n, 1),
        ...                  "done": torch.zeros(n, 1, dtype=torch.bool),
        ...                  "terminated": torch.zeros(n, 1, dtype=torch.bool)},
        ...     }, batch_size=[n])
        >>> memory = AttentionMemory(4)
        >>> memory.extend(batch(0, 3))
        >>> memory.extend(batch(3, 3))  # evicts transitions 0 and 1
        >>> len(memory), memory.capacity
        (4, 4)
        >>> memory.read()["observation"].squeeze(-1)
        tensor([2., 3., 4., 5.])
        >>> memory.read()["value_target"].shape
        torch.Size([4, 1])

        With a terminal reserve, the evicted transitions of an episode that
        terminated stay (transitions 0-1 ended in a fall; 2 did not end):

        >>> kept = AttentionMemory(2, terminal_capacity=2)
        >>> first = batch(0, 3)
        >>> first["next", "done"][1] = first["next", "terminated"][1] = True
        >>> kept.extend(first)       # stores 1, 2; transition 0 is evicted but kept
        >>> kept.extend(batch(3, 2))  # evicts 1 (kept) and 2 (dropped)
        >>> len(kept), kept.read()["observation"].squeeze(-1)
        (4, tensor([0., 1., 3., 4.]))

        Renamed keys, TorchRL-style:

        >>> pixels = AttentionMemory(4)
        >>> pixels.set_keys(observation="pixels")
        >>> pixels.stored_keys[:2]
        ('pixels', ('next', 'pixels'))
    """

    def __init__(
        self,
        capacity: int,
        *,
        terminal_capacity: int = 0,
        observation_key: NestedKey = "observation",
        reward_key: NestedKey = "reward",
        done_key: NestedKey = "done",
        terminated_key: NestedKey = "terminated",
        value_target_key: NestedKey = "value_target",
        device: torch.device | str = "cpu",
    ) -> None:
        if (
            isinstance(capacity, bool)
            or not isinstance(capacity, numbers.Integral)
            or capacity <= 0
        ):
            raise ValueError(f"capacity must be a positive int, got {capacity!r}")
        self._capacity = int(capacity)
        if (
            isinstance(terminal_capacity, bool)
            or not isinstance(terminal_capacity, numbers.Integral)
            or terminal_capacity < 0
        ):
            raise ValueError(f"terminal_capacity must be an int >= 0, got {terminal_capacity!r}")
        self._terminal_capacity = int(terminal_capacity)
        self._device = torch.device(device)
        self.tensor_keys = _AcceptedKeys()
        self._stored_keys = _stored_keys(self.tensor_keys)
        self._buffer = self._make_buffer()
        self._version = 0  # bumped by every write: readers may cache what they read per version
        given = {"observation": observation_key, "reward": reward_key, "done": done_key,
                 "terminated": terminated_key, "value_target": value_target_key}
        keys = {name: _check_key(f"{name}_key", key) for name, key in given.items()}
        renamed = {name: key for name, key in keys.items() if key != getattr(self.tensor_keys, name)}
        if renamed:
            warnings.warn(
                f"AttentionMemory({', '.join(f'{name}_key={key!r}' for name, key in renamed.items())}): the "
                f"*_key arguments are deprecated; build the memory, then call memory.set_keys("
                f"{', '.join(f'{name}={key!r}' for name, key in renamed.items())})",
                DeprecationWarning, stacklevel=2)
        self.set_keys(**keys)

    def _make_buffer(self) -> TensorDictReplayBuffer:
        writer = TerminalReserveWriter(self._capacity, self._terminal_capacity, keep_key=KEEP_KEY)
        return TensorDictReplayBuffer(
            storage=LazyTensorStorage(self._capacity + self._terminal_capacity, device=self._device),
            writer=writer, sampler=KeySampler(writer),
        )

    # ------------------------------------------------------------------- keys
    def set_keys(self, **kwargs: NestedKey) -> None:
        """Rename the keys the memory stores, as TorchRL's value estimators' ``set_keys`` does.

        Keyword Args:
            observation (NestedKey): the observation key; the next observation is read from
                ``("next", *observation)``. Initially ``"observation"``.
            reward, done, terminated (NestedKey): the reward, done and terminated keys, under
                ``"next"``. Initially ``"reward"``, ``"done"`` and ``"terminated"``.
            value_target (NestedKey): the value-target key, at the root. Initially ``"value_target"``.

            A name left out keeps its key.

        Raises:
            ValueError: an unknown name, a key that is not a NestedKey, keys that are not
                distinct, or the memory has been written to (what it holds is stored under the
                old keys): set the keys before the first :meth:`extend`, and before a critic or
                an estimator is built over the memory (they take its observation key).

        Examples:
            >>> memory = AttentionMemory(10)
            >>> memory.set_keys(observation="pixels", value_target="vt")
            >>> memory.tensor_keys.observation, memory.stored_keys[-1]
            ('pixels', 'vt')
        """
        names = [f.name for f in dataclasses.fields(_AcceptedKeys)]
        for name in kwargs:
            if name not in names:
                raise ValueError(f"set_keys: {name!r} is not a key of the memory (its keys: {names})")
        keys = dataclasses.replace(self.tensor_keys, **{n: _check_key(n, k) for n, k in kwargs.items()})
        if keys == self.tensor_keys:
            return
        if self._buffer.storage.initialized:
            raise ValueError("set_keys: the memory has been written to under the keys "
                             f"{list(self._stored_keys)}; set the keys before the first extend")
        self._stored_keys = _stored_keys(keys)
        self.tensor_keys = keys

    # ------------------------------------------------------------------ sizes
    @property
    def capacity(self) -> int:
        """The maximum number of recent transitions kept."""
        return self._capacity

    @property
    def terminal_capacity(self) -> int:
        """Room for evicted transitions of terminated episodes (0: none)."""
        return self._terminal_capacity

    @property
    def terminal_len(self) -> int:
        """Transitions held in the terminal reserve (included in ``len``)."""
        return self._buffer.writer.reserve_index.numel()

    @property
    def device(self) -> torch.device:
        """The device of the storage and of what :meth:`read` returns."""
        return self._device

    @property
    def write_count(self) -> int:
        """Transitions written so far, evicted ones included (the replay buffer's ``write_count``).

        A batch larger than the capacity counts for ``capacity`` transitions
        (only those are written as recent ones).
        """
        return self._buffer.write_count

    @property
    def version(self) -> int:
        """A counter that changes whenever the stored transitions may have changed
        (:meth:`extend`, :meth:`load_state_dict`): what was read at one version is
        still what :meth:`read` returns while the version is the same."""
        return self._version

    @property
    def stored_keys(self) -> tuple[NestedKey, ...]:
        """The six keys stored and returned by :meth:`read`, in a fixed order:
        observation, next observation, reward, done, terminated, value target."""
        return self._stored_keys

    @property
    def sampler(self) -> KeySampler:
        """The replay buffer's sampler: its :meth:`~KeySampler.positions` draw a sampled softmax's keys."""
        return self._buffer.sampler

    def __len__(self) -> int:
        return len(self._buffer.writer)

    def __repr__(self) -> str:
        reserve = f", terminal_capacity={self._terminal_capacity}" if self._terminal_capacity else ""
        return (
            f"{type(self).__name__}(len={len(self)}, capacity={self._capacity}{reserve}, "
            f"keys={list(self._stored_keys)}, device={self._device})"
        )

    # ----------------------------------------------------------------- copies
    def __deepcopy__(self, memo: dict) -> "AttentionMemory":
        """Return ``self``: the memory is shared state held by reference.

        The critic holds the memory inside a torch module, and TorchRL deep-copies
        modules (e.g. ``LossModule.get_stateful_net`` in functional mode, target
        networks, policy copies). A deep copy of the memory would be a stale
        snapshot that stops seeing later :meth:`extend` calls; like a replay
        buffer, the memory must stay one object. Use :meth:`state_dict` for a
        snapshot.
        """
        memo[id(self)] = self
        return self

    def __copy__(self) -> "AttentionMemory":
        """Return ``self``, for the same reason as :meth:`__deepcopy__` (a shallow
        copy would share the storage but not the writer's FIFOs)."""
        return self

    # ----------------------------------------------------------------- writes
    def extend(self, tensordict: TensorDictBase) -> None:
        """Append a collected batch (with its value targets), evicting the oldest.

        Args:
            tensordict (TensorDictBase): a batch of any batch shape, holding the
                six :attr:`stored_keys` (other keys are ignored). It is flattened
                row-major (``[num_envs, T]`` keeps each env's trajectory
                contiguous), detached and copied; it is not modified. If it holds
                more than ``capacity`` transitions, only its last ``capacity``
                are kept.

        Raises:
            ValueError: a key is missing; reward, done, terminated or value
                target lack the trailing ``[..., 1]`` dim; the next observation
                differs in shape or dtype from the observation; a key's
                per-transition shape or dtype differs from what is stored; or a
                floating-point key holds NaN or inf (stored, it would make every
                later attention over the memory fail).

        Examples:
            >>> import torch
            >>> from tensordict import TensorDict
            >>> memory = AttentionMemory(10)
            >>> n = 2
            >>> batch = TensorDict({
            ...     "observation": torch.zeros(n, 3), "value_target": torch.zeros(n, 1),
            ...     "next": {"observation": torch.ones(n, 3), "reward": torch.ones(n, 1),
            ...              "done": torch.ones(n, 1, dtype=torch.bool),
            ...              "terminated": torch.zeros(n, 1, dtype=torch.bool)},
            ... }, batch_size=[n])
            >>> memory.extend(batch)
            >>> memory.extend(batch.exclude("value_target"))  # doctest: +ELLIPSIS
            Traceback (most recent call last):
            ...
            ValueError: tensordict is missing the key 'value_target' ...
        """
        selected, batch = _checked_batch(tensordict, self._stored_keys, self._buffer.storage)
        if batch.shape[0] == 0:
            return
        batch = batch.detach().to(self._device)
        if self._terminal_capacity:  # the writer keeps evicted rows of episodes that terminated
            keys, shape = self.tensor_keys, selected.batch_size if selected.batch_dims else torch.Size([1])
            done = selected.get(("next", keys.done)).reshape(shape).bool()
            terminated = selected.get(("next", keys.terminated)).reshape(shape).bool()
            batch.set(KEEP_KEY, episode_ends_terminated(done, terminated).reshape(-1).to(self._device))
        self._buffer.extend(batch)
        self._version += 1
