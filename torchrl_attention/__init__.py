"""TorchRL components that let a reinforcement-learning agent attend over its own past.

The attention critic (:class:`AttentionValueOperator`), the attention-GAE value estimator
(:class:`AttentionGAE`), the memory of past transitions (:class:`AttentionMemory`) and the pure
tensor math they share (:mod:`torchrl_attention.functional`).
"""

from torchrl_attention.critic import AttentionValueOperator, make_encoder
from torchrl_attention.estimator import AttentionGAE
from torchrl_attention.functional import attention_gae, attention_value, rbf_kernel
from torchrl_attention.memory import AttentionMemory

__all__ = [
    "AttentionGAE",
    "AttentionMemory",
    "AttentionValueOperator",
    "attention_gae",
    "attention_value",
    "make_encoder",
    "rbf_kernel",
]
