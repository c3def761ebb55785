"""Running observation normalisation inside the networks (``obs_norm=running``).

With ``obs_norm=frozen`` (the default) the environment normalises observations
with statistics fixed after a warm-up, so what the attention memory stores is
already normalised and stays comparable with later queries. With
``obs_norm=running`` the statistics keep moving with training, and the rule
of docs/method.md#what-is-stored is then met by storing *raw* observations and
normalising at read time with the current statistics. This module is that read
time: the environment hands out raw observations, the memory stores them raw,
and one shared :class:`RunningObservationNorm` is the first layer of the actor,
the MLP critic and the attention encoder, so a stored state and the same state
queried later are normalised (and embedded) alike, with today's statistics.
"""
from __future__ import annotations

import torch
from torch import nn

from torchrl_attention.training.moments import merge_moments

__all__ = ["RunningObservationNorm"]


class RunningObservationNorm(nn.Module):
    """``(x - mean) / max(std, min_scale)``, optionally clamped, with statistics updated by :meth:`update`.

    Args:
        loc (Tensor): initial mean, ``[obs_dim]`` (e.g. from a warm-up).
        scale (Tensor): initial standard deviation, ``[obs_dim]``.
        count (int): how many observations the initial statistics summarise (> 0).

    Keyword Args:
        clip (float, optional): clamp the normalised observation to ``[-clip, clip]``.
        min_scale (float): floor of the divisor (default ``1e-2``).

    The statistics are float64 buffers (``state_dict`` checkpoints them); the forward
    never changes them, so one iteration (collect, estimate, optimise) sees one normalisation.

    Examples:
        >>> norm = RunningObservationNorm(torch.zeros(2), torch.ones(2), count=1)
        >>> norm.update(torch.tensor([[2.0, 2.0], [2.0, 2.0], [2.0, 2.0]]))
        >>> norm.mean
        tensor([1.5000, 1.5000], dtype=torch.float64)
        >>> norm(torch.tensor([[1.5, 1.5]]))
        tensor([[0., 0.]])
    """

    def __init__(self, loc: torch.Tensor, scale: torch.Tensor, count: int, *,
                 clip: float | None = None, min_scale: float = 1e-2) -> None:
        super().__init__()
        if loc.ndim != 1 or scale.shape != loc.shape:
            raise ValueError(f"loc and scale must be [obs_dim] vectors of one shape, got "
                             f"{tuple(loc.shape)} and {tuple(scale.shape)}")
        if not count > 0:
            raise ValueError(f"count must be positive, got {count!r}")
        if clip is not None and not clip > 0:
            raise ValueError(f"clip must be positive or None, got {clip!r}")
        self.clip = None if clip is None else float(clip)
        self.min_scale = float(min_scale)
        self.register_buffer("count", torch.tensor(float(count), dtype=torch.float64))
        self.register_buffer("mean", loc.detach().to(torch.float64).clone())
        self.register_buffer("var", scale.detach().to(torch.float64).square())

    @torch.no_grad()
    def update(self, obs: torch.Tensor) -> None:
        """Merge the moments of a batch of observations ``[..., obs_dim]`` (Chan et al.)."""
        x = obs.reshape(-1, self.mean.shape[0]).to(torch.float64)
        n = float(x.shape[0])
        batch_mean, batch_var = x.mean(0), x.var(0, unbiased=False)
        mean, var, count = merge_moments(self.mean, self.var, self.count, batch_mean, batch_var, n)
        self.mean.copy_(mean)
        self.var.copy_(var)
        self.count.copy_(count)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        scale = self.var.sqrt().clamp_min(self.min_scale)
        out = (obs - self.mean.to(obs.dtype)) / scale.to(obs.dtype)
        return out if self.clip is None else out.clamp(-self.clip, self.clip)
