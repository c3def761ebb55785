"""Find the operations that produce subnormal floats: a ``TorchDispatchMode`` that counts them.

A subnormal (denormal) float is a nonzero number below the dtype's smallest normal one
(``torch.finfo(dtype).tiny``, ``1.2e-38`` in float32).  A CPU computes with them through a slow
path, ~10-100x an ordinary operation, in every product and sum they enter.  The library keeps
its own math free of them (``torchrl_attention.functional.attention``'s floors);
:class:`SubnormalCounter` is how that is checked, on a critic step or an estimator call, in the
tests and in ``scripts/bench_critic.py --subnormals``.
"""
from __future__ import annotations

import collections

import torch
from torch.utils._python_dispatch import TorchDispatchMode

__all__ = ["SubnormalCounter"]

# operations whose outputs are views or uninitialised memory: their "values" are not computed
_SKIPPED = ("empty", "slice", "select", "view", "as_strided", "alias", "detach", "unsqueeze", "squeeze",
            "expand", "permute", "transpose", "t.default", "unbind", "split", "chunk")


class SubnormalCounter(TorchDispatchMode):
    """Count, per operation, the subnormal floating-point values in the outputs it computes.

    Views and uninitialised allocations (``empty``, ``slice``, ``view``, ...) are skipped: they
    compute nothing.  Counting reads every output once more, so it slows what it watches.

    Attributes:
        counts: ``Counter`` of subnormal values per operation name (``"aten.mul.Tensor"``).
        sizes: ``Counter`` of all values those operations output (the same names).

    Examples:
        >>> with SubnormalCounter() as counter:
        ...     x = torch.tensor([1e-30, 1.0]) * torch.tensor([1e-10, 1.0])
        >>> dict(counter.counts)
        {'aten.mul.Tensor': 1}
        >>> counter.total
        1
    """

    def __init__(self):
        super().__init__()
        self.counts: collections.Counter[str] = collections.Counter()
        self.sizes: collections.Counter[str] = collections.Counter()

    @property
    def total(self) -> int:
        """Subnormal values counted over every operation."""
        return sum(self.counts.values())

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        out = func(*args, **(kwargs or {}))
        name = str(func)
        if any(skip in name for skip in _SKIPPED):
            return out
        for tensor in out if isinstance(out, (tuple, list)) else (out,):
            if isinstance(tensor, torch.Tensor) and tensor.is_floating_point() and tensor.numel() \
                    and not tensor.is_sparse and tensor.layout == torch.strided:
                magnitude = tensor.detach().abs()
                count = int(((magnitude > 0) & (magnitude < torch.finfo(tensor.dtype).tiny)).sum())
                if count:
                    self.counts[name] += count
                    self.sizes[name] += tensor.numel()
        return out
