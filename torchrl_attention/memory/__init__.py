"""The attention memory: past transitions in a TorchRL replay buffer of storage, writer and sampler.

- :mod:`.buffer`: :class:`AttentionMemory`, the memory the critic and the estimator attend over
  (its writes and keys);
- :mod:`.reads`: its reads (oldest first, as a copy, or a uniform draw through the sampler);
- :mod:`.checks`: what it accepts (its key names, the checks of a batch before it is written);
- :mod:`.checkpoint`: its checkpoints, the replay buffer's own state dict;
- :mod:`.writer`: :class:`TerminalReserveWriter`, where each row goes (the recent rows and the
  terminal reserve, as two FIFOs of storage slots);
- :mod:`.sampler`: :class:`KeySampler`, the subset of keys a sampled softmax attends over;
- :mod:`.recent`: :class:`RecentBatches`, the last collected batches, whole, for the policy update to reuse.
"""

from torchrl_attention.memory.buffer import AttentionMemory
from torchrl_attention.memory.recent import RecentBatches
from torchrl_attention.memory.sampler import KeySampler
from torchrl_attention.memory.writer import TerminalReserveWriter

__all__ = ["AttentionMemory", "KeySampler", "RecentBatches", "TerminalReserveWriter"]
