"""training/shadow.py: the shadow critic regresses on the run's minibatches, draws nothing from the run's
random stream, and round-trips its state."""
import pytest
import torch
from tensordict import TensorDict

from torchrl_attention.training.shadow import ShadowCritic

KW = dict(seed=0, num_cells=(16,), beta=10.0, memory_capacity=50, lr=1e-2, eps=1e-5, max_grad_norm=0.5,
          loss_critic_type="l2")


def _batch(n=40, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, 3, generator=g)
    return TensorDict({"observation": obs, "value_target": obs.sum(-1, keepdim=True),
                       "next": {"observation": obs + 0.1, "reward": torch.ones(n, 1),
                                "done": torch.zeros(n, 1, dtype=torch.bool),
                                "terminated": torch.zeros(n, 1, dtype=torch.bool)}}, [n])


@pytest.mark.parametrize("kind", ["mlp", "attention"])
def test_shadow_built_and_trained_without_touching_the_global_random_stream(kind):
    torch.manual_seed(5)
    want = torch.rand(3)
    torch.manual_seed(5)
    shadow = ShadowCritic(kind, 3, **KW)
    batch = _batch()
    shadow.store(batch)  # an attention shadow attends over this; an MLP shadow stores nothing
    assert (shadow.memory is None) == (kind == "mlp")
    for _ in range(20):
        shadow.step(batch[:20])
    assert torch.equal(torch.rand(3), want)


@pytest.mark.parametrize("kind", ["mlp", "attention"])
def test_shadow_steps_regress_towards_the_value_targets(kind):
    shadow = ShadowCritic(kind, 3, **KW)
    memory_batch, batch = _batch(seed=1), _batch(seed=2)
    shadow.store(memory_batch)
    def error():
        return (shadow.values(batch) - batch["value_target"].reshape(-1)).square().mean().item()
    before = error()
    for _ in range(30):
        shadow.step(batch)
    assert error() < before and shadow.steps == 30
    assert shadow.mean_loss() > 0 and shadow.mean_loss() is None  # the mean since the last call, then reset


@pytest.mark.parametrize("kind", ["mlp", "attention"])
def test_shadow_state_dict_round_trip_continues_alike(kind):
    a, b = ShadowCritic(kind, 3, **KW), ShadowCritic(kind, 3, **{**KW, "seed": 1})
    a.store(_batch(seed=3))
    a.step(_batch(seed=4))
    b.load_state_dict(a.state_dict())
    for shadow in (a, b):
        shadow.step(_batch(seed=5))
    torch.testing.assert_close(a.values(_batch(seed=6)), b.values(_batch(seed=6)), rtol=0, atol=0)


def test_shadow_refuses_an_unknown_kind():
    with pytest.raises(ValueError, match="kind must be 'mlp' or 'attention', got 'gru'"):
        ShadowCritic("gru", 3, **KW)
