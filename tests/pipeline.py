"""A TorchRL user's own pipeline pieces for the tests: env, actor, a collected batch."""

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.envs import Compose, DoubleToFloat, GymEnv, StepCounter, TransformedEnv
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator

from torchrl_attention import AttentionMemory, AttentionValueOperator, make_encoder


def make_env(max_steps=7, seed=0):
    """InvertedPendulum-v5 with a short time limit, so batches hold truncations and terminations."""
    env = TransformedEnv(GymEnv("InvertedPendulum-v5"), Compose(DoubleToFloat(), StepCounter(max_steps=max_steps)))
    env.set_seed(seed)
    return env


def make_actor(env, seed=0):
    torch.manual_seed(seed)
    obs_dim = env.observation_spec["observation"].shape[-1]
    act_dim = env.action_spec.shape[-1]
    net = nn.Sequential(nn.Linear(obs_dim, 32), nn.Tanh(), nn.Linear(32, 2 * act_dim), NormalParamExtractor())
    module = TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"])
    return ProbabilisticActor(module, in_keys=["loc", "scale"], distribution_class=TanhNormal,
                              distribution_kwargs={"low": -2.0, "high": 2.0}, return_log_prob=True,
                              spec=env.action_spec)


def make_mlp_critic(env, seed=0):
    torch.manual_seed(seed)
    obs_dim = env.observation_spec["observation"].shape[-1]
    return ValueOperator(nn.Sequential(nn.Linear(obs_dim, 32), nn.Tanh(), nn.Linear(32, 1)), in_keys=["observation"])


def collect(env, actor, steps):
    with torch.no_grad():
        return env.rollout(steps, policy=actor, break_when_any_done=False)


def with_targets(batch, seed=0):
    """A copy of the batch with some value targets, ready for memory.extend."""
    out = batch.clone()
    g = torch.Generator().manual_seed(seed)
    out["value_target"] = torch.randn(*batch.batch_size, 1, generator=g)
    return out


def memory_and_queries(steps=40):
    """``(env, actor, memory, queries)``: a 64-transition memory holding ``steps`` collected transitions (with
    value targets), and 12 more transitions to query it with."""
    env = make_env()
    actor = make_actor(env)
    memory = AttentionMemory(64)
    memory.extend(with_targets(collect(env, actor, steps)))
    return env, actor, memory, collect(env, actor, 12)


def seeded_critic(memory, seed=1, **kwargs):
    """An attention critic over ``memory`` whose encoder (4 -> 8) is drawn at ``seed``; ``kwargs`` to the critic."""
    torch.manual_seed(seed)
    return AttentionValueOperator(make_encoder(4, embed_dim=8), memory, **kwargs)


def same_critics(memory, queries, old_kwargs, new_kwargs):
    """Two critics over ``memory`` built from ``old_kwargs`` and ``new_kwargs`` (same encoder draw): assert their
    values of ``queries`` and their gradients are bit-identical (one sampled-key draw each, at the same seed);
    return them."""
    old, new = seeded_critic(memory, **old_kwargs), seeded_critic(memory, **new_kwargs)
    torch.manual_seed(5)
    a = old(queries.clone())["state_value"]
    torch.manual_seed(5)
    b = new(queries.clone())["state_value"]
    assert torch.equal(a, b), old_kwargs
    ga = torch.autograd.grad(a.sum(), list(old.parameters()))
    gb = torch.autograd.grad(b.sum(), list(new.parameters()))
    assert all(torch.equal(x, y) for x, y in zip(ga, gb)), old_kwargs
    return old, new


def watch_trainer(trainer, estimator, critic, memory):
    """Register two ops on a TorchRL trainer that record, for the trainer-with-memory tests: each epoch
    (``pre_epoch``, after the trainer's own ops) the memory's size, whether the batch's advantages are
    ``estimator``'s (recomputed) and whether they are GAE's with the same critic; after each batch
    (``post_steps``) the memory's size. Returns the two lists ``(seen, sizes)``, filled as it trains."""
    from torchrl.objectives.value import GAE

    seen, sizes = [], []

    def check(batch):
        with torch.no_grad():
            again = estimator(batch.clone())
            stock = GAE(gamma=0.99, lmbda=0.95, value_network=critic)(
                batch.exclude("state_value", "advantage", "value_target").clone())
        seen.append((len(memory), torch.equal(again["advantage"], batch["advantage"]),
                     torch.allclose(stock["advantage"], batch["advantage"], atol=1e-3)))
        return batch

    trainer.register_op("pre_epoch", check)
    trainer.register_op("post_steps", lambda: sizes.append(len(memory)))
    return seen, sizes
