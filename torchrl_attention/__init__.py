"""TorchRL components that let a reinforcement-learning agent attend over its own past.

The attention critic (:class:`AttentionValueOperator`), the attention-GAE value estimator
(:class:`AttentionGAE`), the memory of past transitions (:class:`AttentionMemory`), the default
encoder (:func:`make_encoder`), the recent batches a policy update reuses (:class:`RecentBatches`,
:class:`ReuseClipPPOLoss`), the encoder objective (:class:`BisimulationLoss`) and the pure tensor math they share
(:mod:`torchrl_attention.functional`).  Around this core: :mod:`torchrl_attention.training` (what
``scripts/train.py`` is assembled from), :mod:`torchrl_attention.analysis` (the thesis's
analyses) and :mod:`torchrl_attention.experiments` (reading and summarising run folders).
"""

from torchrl_attention.bisimulation import BisimulationLoss
from torchrl_attention.critic import AttentionValueOperator
from torchrl_attention.encoder import make_encoder
from torchrl_attention.estimator import AttentionGAE
from torchrl_attention.functional import attention_gae, attention_value, rbf_kernel
from torchrl_attention.loss import ReuseClipPPOLoss
from torchrl_attention.memory import AttentionMemory, RecentBatches

__all__ = [
    "AttentionGAE",
    "AttentionMemory",
    "AttentionValueOperator",
    "BisimulationLoss",
    "attention_gae",
    "attention_value",
    "RecentBatches",
    "ReuseClipPPOLoss",
    "make_encoder",
    "rbf_kernel",
]
