"""Reward normalisation by a running scale of the discounted return.

The rule of CleanRL's ``ppo_continuous_action.py`` (gym's ``NormalizeReward``)
and Tianshou: keep, per environment, the discounted return
``G <- gamma * G + r`` (reset at the end of each episode), track the running
variance of ``G`` over all steps seen so far, and divide every reward by
``sqrt(var + epsilon)``. The reward is scaled, never shifted, so the sign of a
reward and the optimal policy are unchanged.

Here it is applied to a whole collected batch at once (``[num_envs, T]``)
instead of one environment step at a time, so the collector's acting path
carries no extra transform: the running return is advanced over the batch's
time dim, the variance is updated with all of the batch's returns, and the
batch's rewards are divided by the updated scale. (Per-step wrappers divide
each reward by the scale known at that step; the difference is one batch of
lag in a statistic over the whole run.)
"""
from __future__ import annotations

import torch
from torch import nn

from torchrl_attention.training.moments import merge_moments

__all__ = ["RewardScaler"]


class RewardScaler(nn.Module):
    """Divides rewards by the running standard deviation of the discounted return.

    Args:
        num_envs (int): the number of environments a batch holds (its leading dim).

    Keyword Args:
        gamma (float): discount of the running return, in ``[0, 1]``.
        epsilon (float): added to the variance before the square root.
            Defaults to ``1e-8``.

    The state (per-environment running return, count, mean and variance of the
    returns) lives in buffers, so :meth:`state_dict` checkpoints it.

    Examples:
        >>> import torch
        >>> scaler = RewardScaler(2, gamma=0.99)
        >>> reward = torch.full((2, 100, 1), 5.0)
        >>> done = torch.zeros(2, 100, 1, dtype=torch.bool)
        >>> scaled = scaler(reward, done)
        >>> scaled.shape, bool((scaled < reward).all())
        (torch.Size([2, 100, 1]), True)
    """

    def __init__(self, num_envs: int, *, gamma: float, epsilon: float = 1e-8) -> None:
        super().__init__()
        if not isinstance(num_envs, int) or num_envs <= 0:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
        if epsilon <= 0:
            raise ValueError(f"epsilon must be positive, got {epsilon!r}")
        self.gamma = float(gamma)
        self.epsilon = float(epsilon)
        self.register_buffer("running_return", torch.zeros(num_envs, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros((), dtype=torch.float64))
        self.register_buffer("var", torch.ones((), dtype=torch.float64))

    @property
    def scale(self) -> torch.Tensor:
        """The current divisor ``sqrt(var + epsilon)`` (a 0-dim float64 tensor)."""
        return (self.var + self.epsilon).sqrt()

    @torch.no_grad()
    def forward(self, reward: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """Update the statistics with a batch and return its scaled rewards.

        Args:
            reward (Tensor): ``[num_envs, T]`` or ``[num_envs, T, 1]`` rewards,
                time along dim 1 (a TorchRL collector's batch layout).
            done (Tensor): boolean, same shape: the episode ends after this step.

        Returns:
            ``reward / sqrt(var + epsilon)`` in ``reward``'s dtype and shape.
        """
        if reward.shape != done.shape:
            raise ValueError(
                f"reward and done must have the same shape, got {tuple(reward.shape)} "
                f"and {tuple(done.shape)}"
            )
        if reward.ndim not in (2, 3) or reward.shape[0] != self.running_return.shape[0]:
            raise ValueError(
                f"reward must be [num_envs={self.running_return.shape[0]}, T] or "
                f"[num_envs, T, 1], got {tuple(reward.shape)}"
            )
        r = reward.reshape(reward.shape[0], reward.shape[1]).to(torch.float64)
        keep = ~done.reshape(r.shape)
        returns = torch.empty_like(r)
        running = self.running_return
        for t in range(r.shape[1]):
            running = running * self.gamma + r[:, t]
            returns[:, t] = running
            running = running * keep[:, t]
        self.running_return.copy_(running)
        # Parallel (Chan et al.) merge of the batch's moments into the running ones.
        n = float(returns.numel())
        batch_mean = returns.mean()
        batch_var = returns.var(unbiased=False)
        mean, var, count = merge_moments(self.mean, self.var, self.count, batch_mean, batch_var, n)
        self.mean.copy_(mean)
        self.var.copy_(var)
        self.count.copy_(count)
        return (reward / self.scale.to(reward.dtype)).to(reward.dtype)
