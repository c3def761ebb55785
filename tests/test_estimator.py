"""AttentionGAE: hard limit = TorchRL GAE, values over memory, and use by TorchRL's losses."""

import pytest
import torch
from torch import nn
from torchrl.objectives import A2CLoss, ClipPPOLoss, ReinforceLoss
from torchrl.objectives.utils import build_value_estimator
from torchrl.objectives.value import GAE

from pipeline import collect, make_actor, make_env, make_mlp_critic, with_targets
from torchrl_attention import AttentionGAE, AttentionMemory, AttentionValueOperator, attention_value, make_encoder


class _Scaled(nn.Module):
    """Identity embedding scaled up, so distinct states are far apart in kernel units."""

    def forward(self, x):
        return x * 30.0


def _batch_with_ends(steps=120, seed=0):
    env = make_env(seed=seed)
    actor = make_actor(env)
    batch = collect(env, actor, steps)
    return env, actor, batch


@pytest.mark.parametrize("recursion", ["implicit", "trajectory"])
@pytest.mark.parametrize("with_memory", [False, True])
def test_estimator_hard_limit_equals_torchrl_gae(recursion, with_memory):
    env, actor, batch = _batch_with_ends()
    assert batch["next", "terminated"].any() and (batch["next", "truncated"] & ~batch["next", "terminated"]).any()
    critic = make_mlp_critic(env)
    memory = AttentionMemory(200)
    if with_memory:  # other, earlier transitions must not pull the soft transitions in the hard limit
        memory.extend(with_targets(collect(env, actor, 60)))
    estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, memory=memory, encoder=_Scaled(),
                             beta_ret=1e7, recursion=recursion)
    ours = estimator(batch.clone())
    stock = GAE(gamma=0.99, lmbda=0.95, value_network=critic)(batch.clone())
    torch.testing.assert_close(ours["advantage"], stock["advantage"], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(ours["value_target"], stock["value_target"], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(ours["state_value"], stock["state_value"], rtol=1e-6, atol=1e-6)


def test_estimator_hard_limit_batched_env_rows():
    # [num_envs, T] batches: each row is its own segment, the last step of a row bootstraps
    rows = torch.stack([_batch_with_ends(steps=20, seed=seed)[2] for seed in range(3)])
    env = make_env()
    critic = make_mlp_critic(env)
    estimator = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, memory=AttentionMemory(10),
                             encoder=_Scaled(), beta_ret=1e7)
    ours = estimator(rows.clone())
    stock = GAE(gamma=0.9, lmbda=0.8, value_network=critic)(rows.clone())
    torch.testing.assert_close(ours["advantage"], stock["advantage"], rtol=1e-5, atol=1e-5)


def test_estimator_values_come_from_memory_leave_one_out():
    env, actor, batch = _batch_with_ends()
    memory = AttentionMemory(100)
    past = with_targets(collect(env, actor, 50))
    memory.extend(past)
    critic = AttentionValueOperator(make_encoder(4, embed_dim=8), memory, beta=10.0)
    estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic)
    obs = torch.cat([memory.read()["observation"], batch["observation"]])
    next_obs = torch.cat([memory.read()["next", "observation"], batch["next", "observation"]])
    dangling = torch.zeros(obs.shape[0], dtype=torch.bool)
    dangling[-1] = True
    with torch.no_grad():
        flags = torch.zeros_like(dangling)
        _, _, value, next_value = estimator._values(obs, next_obs, 50, dangling, obs[:, 0], flags)
        keys = critic.encoder(memory.read()["observation"])
        v = memory.read()["value_target"].reshape(-1)
        loo = attention_value(keys, keys, v, beta=10.0, exclude=torch.arange(50))
        batch_v = attention_value(critic.encoder(batch["observation"]), keys, v, beta=10.0)
        last_next = attention_value(critic.encoder(next_obs[-1:]), keys, v, beta=10.0)
    torch.testing.assert_close(value[:50], loo)
    torch.testing.assert_close(value[50:], batch_v)
    torch.testing.assert_close(next_value[-1:], last_next)
    assert torch.all(next_value[:-1] == 0)  # only dangling next states are valued


def test_estimator_does_not_add_the_batch_to_memory():
    env, actor, batch = _batch_with_ends()
    memory = AttentionMemory(500)
    memory.extend(with_targets(collect(env, actor, 30)))
    critic = AttentionValueOperator(make_encoder(4), memory)
    estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic)
    out = estimator(batch.clone())
    assert len(memory) == 30
    torch.testing.assert_close(out["state_value"], critic(batch.clone())["state_value"].detach())


def test_estimator_empty_memory_is_finite():
    _, _, batch = _batch_with_ends()
    critic = AttentionValueOperator(make_encoder(4), AttentionMemory(100))
    out = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic)(batch.clone())
    for key in ("advantage", "value_target", "state_value"):
        assert torch.isfinite(out[key]).all()
    assert torch.all(out["state_value"] == 0.0)


def test_estimator_empty_memory_batch_returns_is_leave_one_out_over_the_batch_returns():
    import reference as ref

    _, _, batch = _batch_with_ends()
    critic = AttentionValueOperator(make_encoder(4), AttentionMemory(100), beta=10.0,
                                    empty_memory="batch_returns")
    out = AttentionGAE(gamma=0.9, lmbda=0.95, value_network=critic)(batch.clone())
    flat = batch.reshape(-1)
    done = flat["next", "done"].reshape(-1).clone()
    done[-1] = True  # the batch end ends its segment
    returns = ref.segment_returns(flat["next", "reward"].reshape(-1).tolist(), done.tolist(), 0.9)
    with torch.no_grad():
        emb = critic.encoder(flat["observation"]).double()
    expected = ref.attention_value(emb.tolist(), emb.tolist(), returns, beta=10.0,
                                   exclude=list(range(len(returns))))
    torch.testing.assert_close(out["state_value"].reshape(-1).double(), torch.tensor(expected, dtype=torch.float64),
                               atol=1e-4, rtol=1e-4)
    assert len(critic.memory) == 0 and out["state_value"].std() > 0


def test_critic_empty_memory_batch_returns_keeps_the_loss_value_constant():
    critic = AttentionValueOperator(make_encoder(4), AttentionMemory(100), empty_memory="batch_returns")
    from tensordict import TensorDict
    td = TensorDict({"observation": torch.randn(6, 4), "value_target": torch.randn(6, 1)}, [6])
    assert torch.all(critic(td)["state_value"] == 0.0)  # no batch keys in its own regression


def test_estimator_average_gae_normalises():
    _, _, batch = _batch_with_ends()
    critic = AttentionValueOperator(make_encoder(4), AttentionMemory(100))
    out = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, average_gae=True)(batch.clone())
    assert abs(float(out["advantage"].mean())) < 1e-5
    assert abs(float(out["advantage"].std()) - 1.0) < 1e-4


def _losses(actor, critic):
    return [
        ClipPPOLoss(actor, critic, loss_critic_type="l2"),
        A2CLoss(actor, critic, loss_critic_type="l2"),
        ReinforceLoss(actor, critic),
    ]


@pytest.mark.parametrize("which", [0, 1, 2])
def test_estimator_inside_torchrl_losses_forward_backward(which):
    env, actor, batch = _batch_with_ends()
    memory = AttentionMemory(500)
    memory.extend(with_targets(collect(env, actor, 40)))
    critic = AttentionValueOperator(make_encoder(4), memory)
    loss = _losses(actor, critic)[which]
    estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic)
    loss.make_value_estimator(estimator)
    assert loss.value_estimator is estimator
    out = loss(batch.clone())  # no "advantage" in the batch: the loss calls the estimator
    assert estimator.last_solve is not None
    total = sum(v for k, v in out.items() if k.startswith("loss_"))
    total.backward()
    assert torch.isfinite(total)
    written = loss.value_estimator(batch.clone())
    assert all(key in written.keys() for key in ("advantage", "value_target", "state_value"))
    grads = [p.grad for p in loss.actor_network_params.values(True, True)]
    assert grads and all(g is not None and torch.isfinite(g).all() for g in grads)


@pytest.mark.parametrize("which", [0, 1, 2])
def test_estimator_by_registry_name(which):
    env, actor, batch = _batch_with_ends()
    memory = AttentionMemory(500)
    memory.extend(with_targets(collect(env, actor, 40)))
    critic = AttentionValueOperator(make_encoder(4), memory)
    loss = _losses(actor, critic)[which]
    estimator = build_value_estimator(loss, "attention_gae", value_network=critic, beta_ret=50.0)
    assert isinstance(estimator, AttentionGAE) and estimator.gamma == 0.99 and estimator.beta_ret == 50.0
    loss.make_value_estimator(estimator)
    out = loss(batch.clone())
    sum(v for k, v in out.items() if k.startswith("loss_")).backward()


def test_estimator_with_plain_mlp_critic_and_identity_encoder():
    env, actor, batch = _batch_with_ends()
    critic = make_mlp_critic(env)
    estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, memory=AttentionMemory(100),
                             encoder=nn.Identity(), beta_ret=100.0)
    loss = ClipPPOLoss(actor, critic, loss_critic_type="l2")
    loss.make_value_estimator(estimator)
    out = loss(batch.clone())
    (out["loss_objective"] + out["loss_critic"]).backward()
    assert all(p.grad is not None for p in loss.critic_network_params.values(True, True))


def test_estimator_set_keys():
    _, _, batch = _batch_with_ends()
    critic = AttentionValueOperator(make_encoder(4), AttentionMemory(100))
    estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic)
    estimator.set_keys(advantage="adv", value_target="vt")
    out = estimator(batch.clone())
    assert "adv" in out.keys() and "vt" in out.keys()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(gamma=1.5), "gamma"),
        (dict(lmbda=-0.1), "lmbda"),
        (dict(beta_ret=0.0), "beta_ret"),
        (dict(beta_ker=-1.0), "beta_ker"),
        (dict(recursion="nope"), "recursion"),
    ],
)
def test_estimator_bad_arguments_raise(kwargs, match):
    critic = AttentionValueOperator(make_encoder(4), AttentionMemory(100))
    base = dict(gamma=0.99, lmbda=0.95, value_network=critic)
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        AttentionGAE(**base)


def test_estimator_plain_critic_needs_memory_and_encoder():
    critic = make_mlp_critic(make_env())
    with pytest.raises(ValueError, match="memory"):
        AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic)
    with pytest.raises(ValueError, match="encoder"):
        AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, memory=AttentionMemory(10))


def test_estimator_missing_key_raises():
    _, _, batch = _batch_with_ends()
    critic = AttentionValueOperator(make_encoder(4), AttentionMemory(100))
    estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic)
    with pytest.raises(ValueError, match="reward"):
        estimator(batch.exclude(("next", "reward")))
