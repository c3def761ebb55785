"""The attention memory in TorchRL's trainers: its store after the update, as trainer ops.

TorchRL's :class:`~torchrl.trainers.algorithms.PPOTrainer` (and ``A2CTrainer``,
``ReinforceTrainer``, any :class:`~torchrl.trainers.Trainer`) takes the advantage module as
``gae=``: with ``gae=AttentionGAE(...)`` it estimates over the memory and the batch before each
epoch.  What it cannot know is that the batch must then join the memory, and only after the
update on it (the critic attends over the memory as it stood before the batch: no state sees its
own target).  :class:`AttentionMemoryHook` adds that, as :class:`~torchrl.trainers.ReplayBufferTrainer`
adds a replay buffer's ops, and puts the memory into the trainer's checkpoints.
"""

from __future__ import annotations

from typing import Any

from tensordict import TensorDictBase
from torchrl.trainers import TrainerHookBase

from torchrl_attention.memory import AttentionMemory


class AttentionMemoryHook(TrainerHookBase):
    """Store each collected batch, with its value targets, in the attention memory after its update.

    Two trainer ops: ``pre_epoch`` keeps the batch the value estimator has just written its
    value targets into (registered after the trainer's own ops, so after ``gae=``'s), and
    ``post_steps``, once the batch's epochs are done, extends the memory with it.  With TorchRL's
    on-policy trainers, which estimate before every epoch, the stored value targets are those of
    the last epoch's estimate.  The memory is part of the trainer's state (``state_dict``), so a
    trainer checkpoint saves and restores it.

    Args:
        memory: the memory the critic (and ``AttentionGAE``) attend over.

    Examples:
        >>> from torchrl_attention import AttentionMemory
        >>> hook = AttentionMemoryHook(AttentionMemory(capacity=6000))
        >>> hook.memory.capacity
        6000

        On a trainer (``PPOTrainer(..., gae=AttentionGAE(..., value_network=critic))``, the
        critic over ``memory``)::

            AttentionMemoryHook(memory).register(trainer)
            trainer.train()
    """

    def __init__(self, memory: AttentionMemory) -> None:
        if not isinstance(memory, AttentionMemory):
            raise ValueError(f"memory must be an AttentionMemory, got {type(memory).__name__}")
        self.memory = memory
        self._batch: TensorDictBase | None = None

    def remember(self, batch: TensorDictBase | None) -> TensorDictBase | None:
        """``pre_epoch`` op: keep the batch (with this epoch's value targets); returns it unchanged."""
        if batch is not None:
            self._batch = batch
        return batch

    def store(self) -> None:
        """``post_steps`` op: the kept batch joins the memory (nothing kept: nothing stored)."""
        if self._batch is not None:
            batch, self._batch = self._batch, None
            self.memory.extend(batch)

    def state_dict(self) -> dict[str, Any]:
        return {"memory": self.memory.state_dict()}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.memory.load_state_dict(state_dict["memory"])

    def register(self, trainer, name: str = "attention_memory") -> None:
        """Add the two ops to ``trainer`` and the memory to its state under ``name``."""
        trainer.register_op("pre_epoch", self.remember)
        trainer.register_op("post_steps", self.store)
        trainer.register_module(name, self)
