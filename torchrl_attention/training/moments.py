"""Running moments: the parallel merge both normalisers (rewards, observations) update with."""
from __future__ import annotations

import torch

__all__ = ["merge_moments"]


def merge_moments(mean: torch.Tensor, var: torch.Tensor, count: torch.Tensor,
                  batch_mean: torch.Tensor, batch_var: torch.Tensor, batch_count: float):
    """Merge running ``(mean, var, count)`` with a batch's moments (Chan et al.'s parallel update).

    ``var`` is the population variance (``unbiased=False``) of everything seen so far, and the
    result equals the moments of the concatenated data.

    Args:
        mean, var: running moments (any shape, elementwise).
        count: how many samples they summarise.
        batch_mean, batch_var: the batch's moments (population variance).
        batch_count: the batch's number of samples (> 0).

    Returns:
        ``(mean, var, count)`` of the merged data, new tensors.

    Examples:
        >>> a, b = torch.tensor([1.0, 2.0, 3.0]), torch.tensor([10.0, 20.0])
        >>> mean, var, count = merge_moments(a.mean(), a.var(unbiased=False), torch.tensor(3.0),
        ...                                  b.mean(), b.var(unbiased=False), 2.0)
        >>> all_ = torch.cat([a, b])
        >>> bool(torch.isclose(mean, all_.mean())), bool(torch.isclose(var, all_.var(unbiased=False))), float(count)
        (True, True, 5.0)
    """
    total = count + batch_count
    delta = batch_mean - mean
    merged_mean = mean + delta * batch_count / total
    m2 = var * count + batch_var * batch_count + delta.square() * count * batch_count / total
    return merged_mean, m2 / total, total
