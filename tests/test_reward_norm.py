"""torchrl_attention.training.reward_norm: the running scale of the discounted return."""
import pytest
import torch

from torchrl_attention.training.reward_norm import RewardScaler


def test_reward_scaler_matches_per_step_running_std_of_discounted_return():
    torch.manual_seed(0)
    gamma = 0.9
    reward = torch.randn(3, 50, 1)
    done = torch.rand(3, 50, 1) < 0.1
    scaler = RewardScaler(3, gamma=gamma)
    scaled = scaler(reward[:, :20], done[:, :20])
    scaled = torch.cat([scaled, scaler(reward[:, 20:], done[:, 20:])], 1)
    # reference: the discounted returns of every step, as a loop
    returns, running = [], torch.zeros(3, dtype=torch.float64)
    for t in range(50):
        running = running * gamma + reward[:, t, 0].double()
        returns.append(running.clone())
        running = running * (~done[:, t, 0])
    returns = torch.stack(returns, 1)
    assert torch.allclose(scaler.var, returns.var(unbiased=False), rtol=1e-10)
    assert torch.allclose(scaler.mean, returns.mean(), rtol=1e-10)
    expected_last = reward[:, 20:] / (returns.var(unbiased=False) + 1e-8).sqrt().float()
    assert torch.allclose(scaled[:, 20:], expected_last, rtol=1e-5)


def test_reward_scaler_bad_shape_raises():
    with pytest.raises(ValueError, match="reward must be"):
        RewardScaler(2, gamma=0.9)(torch.zeros(3, 4), torch.zeros(3, 4, dtype=torch.bool))
    with pytest.raises(ValueError, match="gamma"):
        RewardScaler(2, gamma=1.5)
