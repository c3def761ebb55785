"""AttentionValueOperator: inside ClipPPOLoss and GAE, live memory, no self-leakage, empty memory."""

import copy

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from pipeline import collect, make_actor, make_env, with_targets
from torchrl_attention import AttentionMemory, AttentionValueOperator, attention_value, make_encoder
from torchrl_attention.functional import calibrate_beta


def _setup(capacity=64, steps=40):
    env = make_env()
    actor = make_actor(env)
    memory = AttentionMemory(capacity)
    torch.manual_seed(1)
    critic = AttentionValueOperator(make_encoder(4, embed_dim=8), memory, beta=10.0)
    return env, actor, memory, critic, collect(env, actor, steps)


def test_critic_value_is_attention_over_memory():
    env, actor, memory, critic, batch = _setup()
    memory.extend(with_targets(batch))
    query = collect(env, actor, 10)
    out = critic(query.clone())["state_value"]
    stored = memory.read()
    with torch.no_grad():
        want = attention_value(critic.encoder(query["observation"]), critic.encoder(stored["observation"]),
                               stored["value_target"].reshape(-1), beta=10.0)
    torch.testing.assert_close(out.detach().reshape(-1), want)
    assert out.shape == (10, 1)
    # and its gradient is that of the same attention, through the query and the key embeddings
    params = list(critic.encoder.parameters())
    got = torch.autograd.grad(out.square().sum(), params)
    again = attention_value(critic.encoder(query["observation"]), critic.encoder(stored["observation"]),
                            stored["value_target"].reshape(-1), beta=10.0)
    for g, w in zip(got, torch.autograd.grad(again.square().sum(), params)):
        torch.testing.assert_close(g, w)


def test_critic_empty_memory_is_finite_and_defined():
    _, _, _, critic, batch = _setup()
    critic.empty_value = 0.5
    out = critic(batch.clone())["state_value"]
    assert torch.isfinite(out).all() and torch.all(out == 0.5)


def test_critic_values_over_memory_memory_states_leave_one_out():
    _, _, memory, critic, batch = _setup()
    memory.extend(with_targets(batch[:30]))
    stored = memory.read()
    obs = torch.cat([stored["observation"], batch["observation"][30:]])
    others = batch["next", "observation"][-3:]
    targets = stored["value_target"].reshape(-1)
    with torch.no_grad():
        value, next_value = critic.values_over_memory(obs, others, n_memory=30, memory_values=targets,
                                                      returns=torch.zeros(obs.shape[0]))
        keys = critic.encoder(stored["observation"])
        loo = attention_value(keys, keys, targets, beta=10.0, exclude=torch.arange(30))
        rest = attention_value(critic.encoder(obs[30:]), keys, targets, beta=10.0)
        dangling = attention_value(critic.encoder(others), keys, targets, beta=10.0)
    torch.testing.assert_close(value, torch.cat([loo, rest]))
    torch.testing.assert_close(next_value, dangling)


@pytest.mark.parametrize("rule", ["constant", "batch_returns"])
def test_critic_values_over_memory_empty_memory_rule(rule):
    _, _, _, critic, batch = _setup()
    critic.empty_memory, critic.empty_value = rule, 0.5
    obs, others = batch["observation"], batch["next", "observation"][-2:]
    returns = torch.arange(obs.shape[0], dtype=torch.float32)
    with torch.no_grad():
        value, next_value = critic.values_over_memory(obs, others, n_memory=0, memory_values=torch.zeros(0),
                                                      returns=returns)
        emb = critic.encoder(obs)
    if rule == "constant":
        assert torch.all(value == 0.5) and torch.all(next_value == 0.5)
    else:
        want = attention_value(emb, emb, returns, beta=10.0, exclude=torch.arange(obs.shape[0]))
        torch.testing.assert_close(value, want)
        torch.testing.assert_close(next_value, attention_value(critic.encoder(others), emb, returns, beta=10.0))
        with pytest.raises(ValueError, match="^returns is needed"):
            critic.values_over_memory(obs, others, n_memory=0, memory_values=torch.zeros(0))


def test_critic_empty_memory_loss_runs_backward():
    _, actor, _, critic, batch = _setup()
    loss = ClipPPOLoss(actor, critic, loss_critic_type="l2")
    batch["advantage"] = torch.randn(*batch.batch_size, 1)
    batch["value_target"] = torch.randn(*batch.batch_size, 1)
    out = loss(batch)
    total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
    total.backward()
    assert torch.isfinite(total)


@pytest.mark.parametrize("separate_losses", [False, True])
@pytest.mark.parametrize("clip_value", [None, 0.2])
def test_critic_gradient_of_clipppo_critic_term_reaches_every_encoder_parameter(separate_losses, clip_value):
    _, actor, memory, critic, batch = _setup()
    memory.extend(with_targets(batch))
    loss = ClipPPOLoss(actor, critic, loss_critic_type="l2", separate_losses=separate_losses, clip_value=clip_value)
    td = batch.clone()
    td["advantage"] = torch.randn(*td.batch_size, 1)
    td["value_target"] = torch.randn(*td.batch_size, 1)
    if clip_value is not None:
        with torch.no_grad():
            td["state_value"] = critic(td.clone())["state_value"]
    loss(td)["loss_critic"].backward()
    grads = list(loss.critic_network_params.values(include_nested=True, leaves_only=True))
    n_params = len(list(critic.encoder.parameters()))
    assert len(grads) == n_params
    for p in grads:
        assert p.grad is not None and p.grad.abs().sum() > 0


def test_critic_memory_inside_loss_is_the_live_memory_after_growth_and_wrap():
    env, actor, memory, critic, batch = _setup(capacity=30)
    loss = ClipPPOLoss(actor, critic, loss_critic_type="l2")
    for i in range(4):  # 4 x 20 transitions into 30 slots: grows, then wraps
        memory.extend(with_targets(collect(env, actor, 20), seed=i))
        assert loss.critic_network.memory is memory
        query = collect(env, actor, 5)
        with loss.critic_network_params.to_module(loss.critic_network):
            inside = loss.critic_network(query.clone())["state_value"]
        outside = critic(query.clone())["state_value"]
        torch.testing.assert_close(inside, outside)
    assert len(memory) == 30 and memory.write_count == 80


def test_critic_deepcopy_shares_memory():
    _, _, memory, critic, _ = _setup()
    assert copy.deepcopy(critic).memory is memory


def test_critic_no_self_leakage_batch_does_not_attend_to_itself():
    # the batch being optimised is not in the memory, so its values come from the past only
    env, actor, memory, critic, batch = _setup()
    past = with_targets(collect(env, actor, 30), seed=3)
    memory.extend(past)
    current = with_targets(batch, seed=4)
    before = critic(current.clone())["state_value"].detach()
    stored = memory.read()
    with torch.no_grad():
        want = attention_value(critic.encoder(current["observation"]), critic.encoder(stored["observation"]),
                               stored["value_target"].reshape(-1), beta=10.0)
    torch.testing.assert_close(before.reshape(-1), want)
    memory.extend(current)  # after the update the batch becomes keys, and the values move
    assert not torch.allclose(critic(current.clone())["state_value"].detach(), before)


def test_critic_under_stock_gae_vmap():
    _, _, memory, critic, batch = _setup()
    memory.extend(with_targets(batch))
    gae = GAE(gamma=0.99, lmbda=0.95, value_network=critic)
    out = gae(batch.clone())
    want = critic(batch.clone())["state_value"]
    torch.testing.assert_close(out["state_value"], want.detach())
    assert torch.isfinite(out["advantage"]).all()


def test_critic_bad_arguments_raise():
    memory = AttentionMemory(10)
    with pytest.raises(ValueError, match="encoder"):
        AttentionValueOperator("not a module", memory)
    with pytest.raises(ValueError, match="memory"):
        AttentionValueOperator(nn.Identity(), memory=[])
    with pytest.raises(ValueError, match="beta"):
        AttentionValueOperator(nn.Identity(), memory, beta=0.0)
    with pytest.raises(ValueError, match="beta_ker"):
        AttentionValueOperator(nn.Identity(), memory, beta_ker=-1.0)
    with pytest.raises(ValueError, match="in_keys"):
        AttentionValueOperator(nn.Identity(), memory, in_keys=["a", "b"])


def test_critic_configurable_keys():
    memory = AttentionMemory(10)
    memory.set_keys(observation="obs")
    critic = AttentionValueOperator(nn.Identity(), memory, in_keys=["obs"], out_keys=["v"])
    td = critic(TensorDict({"obs": torch.zeros(3, 2)}, batch_size=[3]))
    assert td["v"].shape == (3, 1)
    assert AttentionValueOperator(nn.Identity(), memory).in_keys == ["obs"]  # in_keys follow the memory


def test_critic_refuses_an_input_key_other_than_the_memorys():
    """Queries of one key against stored states of another would be silently wrong."""
    with pytest.raises(ValueError, match=r"in_keys \['obs_n'\] is not the memory's observation key 'observation'"):
        AttentionValueOperator(nn.Identity(), AttentionMemory(10), in_keys=["obs_n"])


def test_critic_missing_input_key_is_named_also_through_clip_ppo_loss():
    env = make_env()
    memory = AttentionMemory(10)
    memory.set_keys(observation="obs_n")
    critic = AttentionValueOperator(make_encoder(4), memory)
    with pytest.raises(ValueError, match="tensordict is missing the critic's input key 'obs_n'"):
        critic(TensorDict({"observation": torch.zeros(3, 4)}, batch_size=[3]))
    actor = make_actor(env)  # reads "observation"; the batch has no "obs_n"
    data = collect(env, actor, 3)
    data["advantage"], data["value_target"] = torch.zeros(3, 1), torch.zeros(3, 1)
    with pytest.raises(ValueError, match="tensordict is missing the critic's input key 'obs_n'"):
        ClipPPOLoss(actor, critic)(data)


def test_critic_takes_a_0_dim_tensor_beta():
    memory = AttentionMemory(10)
    assert AttentionValueOperator(nn.Identity(), memory, beta=torch.tensor(3.0)).beta == 3.0
    with pytest.raises(ValueError, match=r"beta must be a number or a 0-dim tensor .* shape \(2,\)"):
        AttentionValueOperator(nn.Identity(), memory, beta=torch.ones(2))


def test_critic_bad_empty_memory_raises():
    with pytest.raises(ValueError, match="empty_memory must be 'constant' or 'batch_returns'"):
        AttentionValueOperator(make_encoder(3), AttentionMemory(10), empty_memory="zeros")


def test_critic_reads_the_memory_again_after_every_write_and_load():
    # the critic caches what it read per memory version: a write or a load must be seen
    memory = AttentionMemory(8)
    critic = AttentionValueOperator(make_encoder(3), memory, beta=10.0)
    obs = TensorDict({"observation": torch.randn(4, 3)}, batch_size=[4])

    def batch(value):
        n = 8
        return TensorDict({
            "observation": torch.randn(n, 3), "value_target": torch.full((n, 1), value),
            "next": {"observation": torch.randn(n, 3), "reward": torch.zeros(n, 1),
                     "done": torch.zeros(n, 1, dtype=torch.bool), "terminated": torch.zeros(n, 1, dtype=torch.bool)},
        }, batch_size=[n])

    memory.extend(batch(1.0))
    torch.testing.assert_close(critic(obs.clone())["state_value"], torch.ones(4, 1))
    memory.extend(batch(2.0))
    torch.testing.assert_close(critic(obs.clone())["state_value"], torch.full((4, 1), 2.0))
    other = AttentionMemory(8)
    other.extend(batch(3.0))
    other.extend(batch(-5.0))  # the same write count as memory's
    memory.load_state_dict(other.state_dict())
    torch.testing.assert_close(critic(obs.clone())["state_value"], torch.full((4, 1), -5.0))


def test_critic_memory_sample_attends_over_a_fresh_random_subset_under_grad_only():
    env, actor, memory, critic, batch = _setup()
    memory.extend(with_targets(batch))
    query = collect(env, actor, 10)
    stored = memory.read()
    critic.memory_sample = 16  # of 40 stored
    torch.manual_seed(3)
    out = critic(query.clone())["state_value"].reshape(-1)
    torch.manual_seed(3)
    idx = torch.randperm(40)[:16]
    with torch.no_grad():
        want = attention_value(critic.encoder(query["observation"]), critic.encoder(stored["observation"][idx]),
                               stored["value_target"].reshape(-1)[idx], beta=10.0)
        exact = attention_value(critic.encoder(query["observation"]), critic.encoder(stored["observation"]),
                                stored["value_target"].reshape(-1), beta=10.0)
    torch.testing.assert_close(out.detach(), want)
    assert not torch.allclose(out.detach(), exact)  # the subset changed the values
    # a gradient reaches the encoder through the sampled keys, and the next call draws another subset
    out.sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in critic.encoder.parameters())
    assert not torch.equal(critic(query.clone())["state_value"].detach().reshape(-1), out.detach())
    with torch.no_grad():  # without gradients (an estimator's values, an evaluation): the whole memory
        torch.testing.assert_close(critic(query.clone())["state_value"].reshape(-1), exact)
    critic.memory_sample = 40  # a sample as large as the memory is the memory, in its own order
    torch.testing.assert_close(critic(query.clone())["state_value"].detach().reshape(-1), exact)


@pytest.mark.parametrize("bad", [0, -3, 1.5, True, "100"])
def test_critic_bad_memory_sample_raises(bad):
    with pytest.raises(ValueError, match="^memory_sample must be a positive int or None"):
        AttentionValueOperator(make_encoder(4), AttentionMemory(10), memory_sample=bad)


def test_critic_learn_beta_is_a_parameter_starting_at_beta_and_trained_by_the_critic_loss():
    env, actor, memory, _, batch = _setup()
    torch.manual_seed(1)
    critic = AttentionValueOperator(make_encoder(4, embed_dim=8), memory, beta=10.0, learn_beta=True)
    assert any(p is critic.log_beta for p in critic.parameters()) and critic.beta == pytest.approx(10.0)
    assert "temperature.log_beta" in critic.state_dict()  # the learned temperature is a submodule
    memory.extend(with_targets(batch))
    query = collect(env, actor, 10)
    stored = memory.read()
    obs, keys_obs, values = query["observation"], stored["observation"], stored["value_target"].reshape(-1)
    with torch.no_grad():  # at its initial value the learned critic is the fixed one
        fixed = attention_value(critic.encoder(obs), critic.encoder(keys_obs), values, beta=10.0)
        torch.testing.assert_close(critic(query.clone())["state_value"].reshape(-1), fixed, rtol=0, atol=0)
    # d loss / d log_beta = beta * d loss / d beta, by a central difference of the fixed-beta attention
    out = critic(query.clone())["state_value"].reshape(-1)
    (grad,) = torch.autograd.grad(out.square().sum(), critic.log_beta)
    with torch.no_grad():
        q, k = critic.encoder(obs).double(), critic.encoder(keys_obs).double()
        f = [attention_value(q, k, values.double(), beta=b).square().sum() for b in (10.0 * 1.0001, 10.0 / 1.0001)]
    torch.testing.assert_close(grad.double(), (f[0] - f[1]) / (2 * torch.log(torch.tensor(1.0001, dtype=torch.float64))),
                               rtol=1e-3, atol=1e-5)
    # inside ClipPPOLoss: the critic term reaches log_beta, and an Adam step over critic.parameters() moves it
    loss = ClipPPOLoss(actor, critic, loss_critic_type="l2")
    td = query.clone()
    td["advantage"], td["value_target"] = torch.randn(10, 1), torch.randn(10, 1) * 5
    loss(td)["loss_critic"].backward()
    assert critic.log_beta.grad is not None and critic.log_beta.grad.abs() > 0
    optimizer = torch.optim.Adam(critic.parameters(), lr=0.1)
    optimizer.step()
    assert critic.beta != pytest.approx(10.0)
    # without gradients (the estimator's values) the current value is used
    with torch.no_grad():
        now = attention_value(critic.encoder(obs), critic.encoder(keys_obs), values, beta=critic.beta)
        torch.testing.assert_close(critic(query.clone())["state_value"].reshape(-1), now, rtol=0, atol=0)


def test_critic_learn_beta_under_stock_gae_vmap():
    _, _, memory, _, batch = _setup()
    critic = AttentionValueOperator(make_encoder(4, embed_dim=8), memory, beta=10.0, learn_beta=True)
    memory.extend(with_targets(batch))
    out = GAE(gamma=0.99, lmbda=0.95, value_network=critic)(batch.clone())
    torch.testing.assert_close(out["state_value"], critic(batch.clone())["state_value"].detach())


def test_critic_gaussian_kernel_is_attention_with_the_gaussian_kernel():
    env, actor, memory, _, batch = _setup()
    critic = AttentionValueOperator(make_encoder(4, embed_dim=8), memory, beta=0.5, beta_ker=2.0, kernel="gaussian")
    memory.extend(with_targets(batch))
    query = collect(env, actor, 10)
    stored = memory.read()
    out = critic(query.clone())["state_value"].reshape(-1)
    args = (critic.encoder(query["observation"]), critic.encoder(stored["observation"]),
            stored["value_target"].reshape(-1))
    want = attention_value(*args, beta=0.5, beta_ker=2.0, kernel="gaussian")
    torch.testing.assert_close(out, want)
    assert not torch.allclose(out, attention_value(*args, beta=0.5, beta_ker=2.0))
    out.sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in critic.encoder.parameters())


@pytest.mark.parametrize("kwargs, match", [({"learn_beta": "yes"}, "^learn_beta must be a bool, got 'yes'"),
                                           ({"kernel": "laplace"}, r"^kernel must be one of \['rbf', 'gaussian'\]")])
def test_critic_bad_learn_beta_or_kernel_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AttentionValueOperator(make_encoder(4), AttentionMemory(10), **kwargs)


def test_critic_target_keys_calibrates_each_query_and_reports_the_mean_of_the_loss_calls():
    env, actor, memory, _, batch = _setup()
    critic = AttentionValueOperator(make_encoder(4, embed_dim=8), memory, target_keys=5.0, kernel="gaussian")
    assert critic.beta is None  # no call with gradient yet
    memory.extend(with_targets(batch))
    queries = [collect(env, actor, 10), collect(env, actor, 6)]
    stored = memory.read()
    keys, values = critic.encoder(stored["observation"]), stored["value_target"].reshape(-1)
    outs, betas = [], []
    for query in queries:
        outs.append(critic(query.clone())["state_value"].reshape(-1))
        emb = critic.encoder(query["observation"])
        betas.append(calibrate_beta(emb, keys, effective_keys=5.0, kernel="gaussian"))
        torch.testing.assert_close(outs[-1], attention_value(emb, keys, values, beta=betas[-1], kernel="gaussian"))
    assert critic.beta == pytest.approx(float(torch.cat(betas).mean()), rel=1e-6)
    outs[0].sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in critic.encoder.parameters())
    with torch.no_grad():  # the estimator's calls are calibrated too, and not counted
        critic(collect(env, actor, 4))
    assert critic.beta == pytest.approx(float(torch.cat(betas).mean()), rel=1e-6)
    memory.extend(with_targets(collect(env, actor, 20), seed=5))  # a new memory: a new mean from its first call
    assert critic.beta == pytest.approx(float(torch.cat(betas).mean()), rel=1e-6)
    critic(queries[1].clone())
    stored = memory.read()
    want = calibrate_beta(critic.encoder(queries[1]["observation"]), critic.encoder(stored["observation"]),
                          effective_keys=5.0, kernel="gaussian")
    assert critic.beta == pytest.approx(float(want.mean()), rel=1e-6)


def test_critic_target_keys_under_memory_sample_calibrates_to_the_sampled_share():
    env, actor, memory, _, batch = _setup()
    critic = AttentionValueOperator(make_encoder(4, embed_dim=8), memory, target_keys=8.0, kernel="gaussian",
                                    memory_sample=10)
    memory.extend(with_targets(batch))  # 40 stored: a sampled call sees a quarter, so it targets 2 keys
    query = collect(env, actor, 10)
    stored = memory.read()
    torch.manual_seed(3)
    out = critic(query.clone())["state_value"].reshape(-1)
    torch.manual_seed(3)
    idx = torch.randperm(40)[:10]
    both = critic.encoder(torch.cat([query["observation"], stored["observation"][idx]]))  # as forward runs it
    emb, keys = both[:10], both[10:]  # (under grad: the path forward took; calibrated betas reach ~1e4 here)
    beta = calibrate_beta(emb, keys, effective_keys=2.0, kernel="gaussian")
    want = attention_value(emb, keys, stored["value_target"].reshape(-1)[idx], beta=beta, kernel="gaussian")
    unscaled = calibrate_beta(emb, keys, effective_keys=8.0, kernel="gaussian")
    torch.testing.assert_close(out.detach(), want.detach())
    assert critic.beta == pytest.approx(float(beta.mean()), rel=1e-6)
    assert float(unscaled.mean()) < 0.5 * float(beta.mean())  # 8 of 10 keys would be a far blunter softmax


@pytest.mark.parametrize("kernel", ["rbf", "gaussian"])
def test_critic_target_keys_under_stock_gae_vmap(kernel):
    env, actor, memory, _, batch = _setup()
    critic = AttentionValueOperator(make_encoder(4, embed_dim=8), memory, target_keys=5.0, kernel=kernel)
    memory.extend(with_targets(collect(env, actor, 40), seed=3))
    out = GAE(gamma=0.99, lmbda=0.95, value_network=critic)(batch.clone())
    with torch.no_grad():
        want = critic(batch.clone())["state_value"]
    # under vmap the encoder's output differs in its last bits (no fused node); these embeddings lie close
    # (nearest key ~2e-3 away, median 0.1), where the rbf's calibrated beta is ~1e4 and float32 kernel values
    # near 1 fix it to ~3e-3 of itself only (against float64; docs/temperatures.md); the gaussian, fed
    # log k, is well conditioned
    tol = {"rbf": 5e-2, "gaussian": 1e-5}[kernel]
    torch.testing.assert_close(out["state_value"], want, rtol=tol, atol=tol)


@pytest.mark.parametrize("kwargs, match", [
    ({"target_keys": 0.5}, r"^target_keys must be a number >= 1 or None, got 0.5"),
    ({"target_keys": "64"}, r"^target_keys must be a number >= 1 or None, got '64'"),
    ({"target_keys": 64, "learn_beta": True}, "^learn_beta and target_keys exclude each other")])
def test_critic_bad_target_keys_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AttentionValueOperator(make_encoder(4), AttentionMemory(10), **kwargs)


def test_critic_effective_keys_reads_the_calibrated_temperature_and_target_keys_is_its_deprecated_alias():
    from torchrl_attention.temperature import CalibratedTemperature

    memory = AttentionMemory(10)
    calibrated = AttentionValueOperator(make_encoder(4), memory, temperature=CalibratedTemperature(5.0))
    older = AttentionValueOperator(make_encoder(4), memory, target_keys=5.0)  # the older argument: no warning
    fixed = AttentionValueOperator(make_encoder(4), memory)
    assert (calibrated.effective_keys, older.effective_keys, fixed.effective_keys) == (5.0, 5.0, None)
    for critic in (calibrated, fixed):
        with pytest.warns(DeprecationWarning) as record:
            assert critic.target_keys == critic.effective_keys
        assert [str(w.message) for w in record] == [
            "AttentionValueOperator.target_keys is deprecated: read effective_keys (the same number)"]
        assert record[0].filename == __file__  # the reader's line
