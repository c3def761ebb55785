"""The residual critic, AttentionValueOperator(base=): an MLP corrected by attention over its residuals at the
memory's states, against the float64 reference, in every path of the critic (loss step, sampled step,
calibrated temperature, an estimator's leave-one-out values, the empty memory), its gradient, and the app's
residual_critic."""
import pytest
import torch
from tensordict import TensorDict
from torch import nn

import reference as ref
from configs import compose_config
from torchrl_attention import AttentionMemory, AttentionValueOperator, make_encoder
from torchrl_attention.functional.attention import residual_attention_value
from torchrl_attention.temperature import CalibratedTemperature


def _memory(n=30, d=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, d, generator=g, dtype=torch.float64)
    memory = AttentionMemory(n)
    memory.extend(TensorDict({"observation": obs, "value_target": torch.randn(n, 1, generator=g, dtype=torch.float64),
                              "next": {"observation": obs + 0.1, "reward": torch.zeros(n, 1, dtype=torch.float64),
                                       "done": torch.zeros(n, 1, dtype=torch.bool),
                                       "terminated": torch.zeros(n, 1, dtype=torch.bool)}}, [n]))
    return memory


def _critic(memory, **kw):
    torch.manual_seed(2)
    encoder, base = make_encoder(3, embed_dim=4).double(), nn.Sequential(nn.Linear(3, 8), nn.Tanh(), nn.Linear(8, 1)).double()
    return AttentionValueOperator(encoder, memory, base=base, **kw)


def _want(critic, query, exclude=None, beta=10.0):
    stored = critic.memory.read()
    with torch.no_grad():
        q, k = critic.encoder(query), critic.encoder(stored["observation"])
        bq, bk = critic.base(query).reshape(-1), critic.base(stored["observation"]).reshape(-1)
    return torch.tensor(ref.residual_attention_value(q.tolist(), k.tolist(), stored["value_target"].reshape(-1).tolist(),
                                                     bq.tolist(), bk.tolist(), beta, exclude=exclude), dtype=torch.float64)


def test_functional_matches_reference_and_has_its_gradient():
    g = torch.Generator().manual_seed(3)
    q, k = torch.randn(5, 2, generator=g, dtype=torch.float64), torch.randn(7, 2, generator=g, dtype=torch.float64)
    v, bq, bk = (torch.randn(n, generator=g, dtype=torch.float64) for n in (7, 5, 7))
    got = residual_attention_value(q, k, v, bq, bk, beta=3.0)
    want = ref.residual_attention_value(q.tolist(), k.tolist(), v.tolist(), bq.tolist(), bk.tolist(), 3.0)
    torch.testing.assert_close(got, torch.tensor(want, dtype=torch.float64), rtol=1e-12, atol=1e-12)
    inputs = tuple(x.clone().requires_grad_() for x in (q, k, v, bq, bk))
    assert torch.autograd.gradcheck(lambda *x: residual_attention_value(*x, beta=3.0), inputs)
    with pytest.raises(ValueError, match="base_keys has length 6, expected 7"):
        residual_attention_value(q, k, v, bq, bk[:6], beta=3.0)


def test_the_loss_step_is_the_reference_and_trains_the_base():
    critic = _critic(_memory())
    query = torch.randn(6, 3, dtype=torch.float64)
    out = critic(TensorDict({"observation": query}, [6]))["state_value"].reshape(-1)
    torch.testing.assert_close(out.detach(), _want(critic, query), rtol=1e-10, atol=1e-10)
    grads = torch.autograd.grad(out.sum(), list(critic.base.parameters()) + list(critic.encoder.parameters()))
    assert all(g.abs().sum() > 0 for g in grads)  # the MLP and the encoder both get the critic loss's gradient


def test_the_sampled_step_over_the_whole_memory_and_the_calibrated_path_are_the_same_formula():
    memory = _memory()
    query = torch.randn(6, 3, dtype=torch.float64)
    sampled = _critic(memory, memory_sample=30)  # a subset of all 30: the exact keys, shuffled
    torch.testing.assert_close(sampled(TensorDict({"observation": query}, [6]))["state_value"].reshape(-1).detach(),
                               _want(sampled, query), rtol=1e-10, atol=1e-10)
    calibrated = _critic(memory, temperature=CalibratedTemperature(5.0))
    with torch.no_grad():
        got = calibrated(TensorDict({"observation": query}, [6]))["state_value"].reshape(-1)
        stored = memory.read()
        q, k = calibrated.encoder(query), calibrated.encoder(stored["observation"])
        beta = calibrated.temperature(q, k, beta_ker=1.0, kernel="rbf")
        bq, bk = calibrated.base(query).reshape(-1), calibrated.base(stored["observation"]).reshape(-1)
    want = ref.residual_attention_value(q.tolist(), k.tolist(), stored["value_target"].reshape(-1).tolist(),
                                        bq.tolist(), bk.tolist(), beta.tolist())
    torch.testing.assert_close(got, torch.tensor(want, dtype=torch.float64), rtol=1e-9, atol=1e-9)


def test_an_estimators_values_are_leave_one_out_residual_values():
    critic = _critic(_memory())
    stored = critic.memory.read()
    batch_obs, dangling = torch.randn(4, 3, dtype=torch.float64), torch.randn(2, 3, dtype=torch.float64)
    obs = torch.cat([stored["observation"], batch_obs])
    with torch.no_grad():
        value, next_value = critic.values_over_memory(obs, dangling, n_memory=30,
                                                      memory_values=stored["value_target"].reshape(-1))
    exclude = list(range(30)) + [-1] * 4
    torch.testing.assert_close(value, _want(critic, obs, exclude=exclude), rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(next_value, _want(critic, dangling), rtol=1e-10, atol=1e-10)


def test_empty_memory_is_the_base_and_informative_neighbours_are_followed():
    critic = _critic(AttentionMemory(10))
    query = torch.randn(4, 3, dtype=torch.float64)
    with torch.no_grad():
        out = critic(TensorDict({"observation": query}, [4]))["state_value"].reshape(-1)
        value, _ = critic.values_over_memory(query, query[:0], n_memory=0, memory_values=query.new_zeros(0))
        torch.testing.assert_close(out, critic.base(query).reshape(-1))
        torch.testing.assert_close(value, critic.base(query).reshape(-1))
    # a memory whose targets are the base's own values: the correction is 0 and V is the base
    memory = _memory()
    critic = _critic(memory)
    stored = memory.read()
    with torch.no_grad():  # a sharp softmax on a stored state: V is that state's stored target, whatever the base
        sharp = _critic(memory, beta=1e4)
        torch.testing.assert_close(sharp(TensorDict({"observation": stored["observation"][:3]}, [3]))["state_value"],
                                   stored["value_target"][:3], rtol=1e-5, atol=1e-5)
        exact = critic.base(stored["observation"])
    memory2 = AttentionMemory(30)
    memory2.extend(stored.set("value_target", exact))
    critic.__dict__["memory"] = memory2
    with torch.no_grad():
        torch.testing.assert_close(critic(TensorDict({"observation": query}, [4]))["state_value"].reshape(-1),
                                   critic.base(query).reshape(-1), rtol=1e-10, atol=1e-10)
    plain = AttentionValueOperator(critic.encoder, memory2)  # must differ: without the base, the targets' average
    with torch.no_grad():
        assert not torch.allclose(plain(TensorDict({"observation": query}, [4]))["state_value"],
                                  critic(TensorDict({"observation": query}, [4]))["state_value"])


def test_bad_base_and_the_apps_option():
    with pytest.raises(ValueError, match="base must be an nn.Module"):
        AttentionValueOperator(make_encoder(3), AttentionMemory(4), base=lambda x: x)
    from torchrl_attention.training.agent import make_agent
    from torchrl_attention.training.config import validate_config

    with pytest.raises(ValueError, match="residual_critic=true corrects the attention critic's MLP"):
        validate_config(compose_config("variant=ppo", "residual_critic=true"))
    agent = make_agent(compose_config("residual_critic=true", "total_frames=400", "frames_per_batch=200", "num_envs=2",
                                      "obs_norm_warmup=100", "memory_capacity=400", "eval_episodes=1", "logger=none"))
    try:
        assert isinstance(agent.critic.base, nn.Module)
        names = {n for n, _ in agent.critic.named_parameters()}
        assert any(n.startswith("base.") for n in names)  # trained by the critic's optimiser group
        assert {id(p) for p in agent.optimizer.param_groups[1]["params"]} == {id(p) for p in agent.critic.parameters()}
    finally:
        agent.close()
