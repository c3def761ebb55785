"""The variants of the thesis experiments, named once (``torchrl_attention/conf/variant/<name>.yaml``).

- ``ppo``: MLP critic + TorchRL GAE (the baseline);
- ``att_critic``: attention critic + TorchRL GAE;
- ``att_ppo``: attention critic + ``AttentionGAE`` (thesis Algorithm 1).

Dependency-free, so that the experiment tooling can order its tables by it.
"""

__all__ = ["VARIANTS"]

#: The variants, in the order tables and figures show them.
VARIANTS = ("ppo", "att_critic", "att_ppo")
