"""BisimulationLoss: the encoder objective's keys and wiring around functional.bisimulation."""
import math

import pytest
import torch
from tensordict import TensorDict
from torch import nn

from torchrl_attention.bisimulation import BisimulationLoss
from torchrl_attention.encoder import make_encoder
from torchrl_attention.functional.bisimulation import bisimulation_loss


def _batch(shape=(2, 6), obs_dim=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    return TensorDict({"observation": torch.randn(*shape, obs_dim, generator=g),
                       "next": {"observation": torch.randn(*shape, obs_dim, generator=g),
                                "reward": torch.randn(*shape, 1, generator=g),
                                "terminated": torch.rand(*shape, 1, generator=g) < 0.3}}, list(shape))


def test_loss_is_coeff_times_the_functional_loss_on_the_pairs_it_draws():
    torch.manual_seed(0)
    encoder = make_encoder(3)
    td = _batch()
    torch.manual_seed(7)
    got = BisimulationLoss(encoder, gamma=0.9, reward_scale=2.0, coeff=0.5)(td)["loss_bisim"]
    torch.manual_seed(7)
    pair = torch.randperm(12)
    flat = td.reshape(-1)
    want = bisimulation_loss(encoder(flat["observation"]), encoder(flat["next", "observation"]),
                             flat["next", "reward"].reshape(-1), flat["next", "terminated"].reshape(-1), pair,
                             gamma=0.9, reward_scale=2.0)
    torch.testing.assert_close(got, 0.5 * want)


def test_gradient_reaches_the_encoder_and_each_setting_counts():
    torch.manual_seed(1)
    encoder = make_encoder(3)
    td = _batch(seed=1)
    losses = {}
    for name, kwargs in {"base": {}, "gamma": {"gamma": 0.2}, "reward_scale": {"reward_scale": 4.0},
                         "coeff": {"coeff": 2.0}}.items():
        torch.manual_seed(3)
        losses[name] = BisimulationLoss(encoder, **{"gamma": 0.9, **kwargs})(td)["loss_bisim"]
    losses["base"].backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in encoder.parameters())
    for name in ("gamma", "reward_scale", "coeff"):
        assert not torch.allclose(losses[name], losses["base"]), name


def test_set_keys_reads_other_keys():
    encoder = make_encoder(3)
    td = _batch().rename_key_("observation", "pixels_state")
    loss = BisimulationLoss(encoder, gamma=0.9)
    loss.set_keys(observation="pixels_state")
    assert loss.in_keys[0] == "pixels_state"
    assert loss(td)["loss_bisim"].ndim == 0


@pytest.mark.parametrize("kwargs, message", [
    (dict(gamma=2.0), "gamma must be a number in [0, 1], got 2.0"),
    (dict(reward_scale=-1.0), "reward_scale must be a positive finite number, got -1.0"),
    (dict(coeff=0.0), "coeff must be a positive finite number, got 0.0"),
    (dict(encoder="mlp"), "encoder must be an nn.Module, got str"),
    (dict(validate=1), "validate must be a bool, got 1"),
])
def test_bad_settings_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError) as err:
        BisimulationLoss(**{"encoder": nn.Linear(3, 2), "gamma": 0.9, **kwargs})
    assert str(err.value) == message


def test_a_reward_of_the_wrong_shape_is_refused():
    td = _batch()
    td["next", "reward"] = torch.zeros(2, 6, 2)
    with pytest.raises(ValueError, match=r"reward \(\('next', 'reward'\)\) must hold one entry per transition"):
        BisimulationLoss(make_encoder(3), gamma=0.9)(td)


def test_validate_reaches_the_metric():
    td = _batch()
    td["next", "reward"] = torch.full_like(td["next", "reward"], math.nan)
    with pytest.raises(ValueError, match="reward holds NaN or inf"):
        BisimulationLoss(make_encoder(3), gamma=0.9)(td)
    assert math.isnan(BisimulationLoss(make_encoder(3), gamma=0.9, validate=False)(td)["loss_bisim"].item())


def test_a_torchrl_rollout_trains_the_critics_encoder_beside_clipppoloss():
    """In a user's own loop: a TorchRL rollout's keys as they come, the term added to ClipPPOLoss's, one step."""
    from torchrl.envs import DoubleToFloat, GymEnv, TransformedEnv
    from torchrl.objectives import ClipPPOLoss
    from torchrl.objectives.value import GAE
    from torchrl.modules import ProbabilisticActor, TanhNormal
    from tensordict.nn import NormalParamExtractor, TensorDictModule

    from torchrl_attention import AttentionMemory, AttentionValueOperator

    torch.manual_seed(0)
    env = TransformedEnv(GymEnv("InvertedPendulum-v5"), DoubleToFloat())
    env.set_seed(0)
    try:
        actor = ProbabilisticActor(
            TensorDictModule(nn.Sequential(nn.Linear(4, 2), NormalParamExtractor()), in_keys=["observation"],
                             out_keys=["loc", "scale"]),
            in_keys=["loc", "scale"], distribution_class=TanhNormal, spec=env.action_spec,
            distribution_kwargs={"low": -3.0, "high": 3.0}, return_log_prob=True)
        critic = AttentionValueOperator(make_encoder(4), AttentionMemory(100), beta=10.0)
        loss = ClipPPOLoss(actor, critic)
        bisim = BisimulationLoss(critic.encoder, gamma=0.99)
        with torch.no_grad():
            data = env.rollout(50, actor, break_when_any_done=False)
            GAE(gamma=0.99, lmbda=0.95, value_network=critic)(data)
        before = [p.detach().clone() for p in critic.encoder.parameters()]
        out, term = loss(data), bisim(data)
        (out["loss_objective"] + out["loss_critic"] + term["loss_bisim"]).backward()
        torch.optim.SGD(loss.parameters(), lr=0.1).step()
    finally:
        env.close()
    assert term["loss_bisim"] > 0  # the memory is empty: the critic's loss gives the encoder no gradient
    assert any(not torch.equal(a, b) for a, b in zip(before, critic.encoder.parameters()))
