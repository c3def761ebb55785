"""AttentionGAE: hard limit = TorchRL GAE, values over memory, and use by TorchRL's losses."""

import pytest
import torch
from torch import nn
from torchrl.objectives import A2CLoss, ClipPPOLoss, ReinforceLoss
from torchrl.objectives.utils import build_value_estimator
from torchrl.modules import ValueOperator
from torchrl.objectives.value import GAE

import reference as ref
from pipeline import collect, make_actor, make_env, make_mlp_critic, with_targets
from torchrl_attention import AttentionGAE, AttentionMemory, AttentionValueOperator, attention_value, make_encoder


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
    # the drop-in constructor, GAE's arguments and the hard-limit temperature: the batch alone,
    # identity embedding of the observation
    kwargs = dict(gamma=0.99, lmbda=0.95, value_network=critic, beta_ret=1e7, recursion=recursion)
    if with_memory:  # other, earlier transitions must not pull the soft transitions in the hard limit
        memory = AttentionMemory(200)
        memory.extend(with_targets(collect(env, actor, 60)))
        kwargs["memory"] = memory
    estimator = AttentionGAE(**kwargs)
    assert isinstance(estimator.encoder, nn.Identity) and (estimator.memory is None) == (not with_memory)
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
    estimator = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, beta_ret=1e7)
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
        _, _, value, next_value = estimator._values(obs, next_obs, 50, memory.read()["value_target"].reshape(-1),
                                                   dangling, obs[:, 0], flags)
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
        (dict(kernel="laplace"), r"^kernel must be one of \['rbf', 'gaussian'\], got 'laplace'"),
        (dict(target_keys=0.5), r"^target_keys must be a number >= 1 or None, got 0.5"),
        (dict(target_keys="8"), r"^target_keys must be a number >= 1 or None, got '8'"),
        (dict(target_keys=True), r"^target_keys must be a number >= 1 or None, got True"),
        (dict(target_keys=float("inf")), r"^target_keys must be a number >= 1 or None, got inf"),
    ],
)
def test_estimator_bad_arguments_raise(kwargs, match):
    critic = AttentionValueOperator(make_encoder(4), AttentionMemory(100))
    base = dict(gamma=0.99, lmbda=0.95, value_network=critic)
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        AttentionGAE(**base)


def test_estimator_plain_critic_defaults_to_the_batch_alone_and_identity_embedding():
    env, actor, batch = _batch_with_ends()
    critic = make_mlp_critic(env)
    plain = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic)  # written as one writes GAE
    assert plain.memory is None and isinstance(plain.encoder, nn.Identity) and plain.beta_ret == 100.0
    # the same as an explicit empty memory and nn.Identity() (the documented long form)
    explicit = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, memory=AttentionMemory(10),
                            encoder=nn.Identity())
    torch.testing.assert_close(plain(batch.clone())["advantage"], explicit(batch.clone())["advantage"],
                               rtol=0, atol=0)
    # memory and encoder stay optional arguments that are used when given
    memory = AttentionMemory(200)
    memory.extend(with_targets(collect(env, actor, 60)))
    over_memory = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, memory=memory)
    assert over_memory.memory is memory
    assert not torch.allclose(over_memory(batch.clone())["advantage"], plain(batch.clone())["advantage"])
    encoder = make_encoder(4)
    assert AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, encoder=encoder).encoder is encoder


@pytest.mark.parametrize("kwargs, match", [(dict(memory=[]), "memory must be an AttentionMemory or None"),
                                           (dict(encoder=lambda x: x), "encoder must be an nn.Module")])
def test_estimator_bad_memory_or_encoder_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AttentionGAE(gamma=0.99, lmbda=0.95, value_network=make_mlp_critic(make_env()), **kwargs)


def test_estimator_missing_key_raises():
    _, _, batch = _batch_with_ends()
    critic = AttentionValueOperator(make_encoder(4), AttentionMemory(100))
    estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic)
    with pytest.raises(ValueError, match="reward"):
        estimator(batch.exclude(("next", "reward")))


def _reference_over_memory(estimator, past, batch, *, leave_one_out=True, stored_done=True):
    """advantage, value_target, state_value of the batch by reference.py, in float64, from the raw
    inputs: memory transitions first, then the batch (its last step ends its segment)."""
    critic = estimator.value_network
    mem_obs, obs = past["observation"], batch["observation"]
    all_obs = torch.cat([mem_obs, obs])
    all_next = torch.cat([past["next", "observation"], batch["next", "observation"]])
    reward = torch.cat([past["next", "reward"], batch["next", "reward"]]).reshape(-1)
    batch_done = batch["next", "done"].reshape(-1).clone()
    batch_done[-1] = True
    mem_done = past["next", "done"].reshape(-1) if stored_done else torch.zeros(len(past), dtype=torch.bool)
    done = torch.cat([mem_done, batch_done])
    terminated = torch.cat([past["next", "terminated"], batch["next", "terminated"]]).reshape(-1)
    assert done.dtype == terminated.dtype == torch.bool
    if estimator.recursion == "trajectory":  # the flat order is a trajectory only where states chain
        done[:-1] |= (all_next[:-1] != all_obs[1:]).any(-1)
    with torch.no_grad():
        emb = critic.encoder(all_obs).double().tolist()
        next_emb = critic.encoder(all_next).double().tolist()
    n_mem = len(past)
    keys, v_mem = emb[:n_mem], past["value_target"].reshape(-1).double().tolist()
    beta = critic.beta
    kernel = critic.kernel.name
    value = (ref.attention_value(keys, keys, v_mem, beta, exclude=list(range(n_mem)) if leave_one_out else None,
                                 kernel=kernel)
             + ref.attention_value(emb[n_mem:], keys, v_mem, beta, kernel=kernel))
    next_value = [ref.attention_value([next_emb[i]], keys, v_mem, beta, kernel=kernel)[0]
                  if done[i] and not terminated[i] else 0.0 for i in range(len(emb))]
    adv, target = ref.attention_gae(emb, next_emb, reward.double().tolist(), value, next_value, done.tolist(),
                                    terminated.tolist(), estimator.gamma, estimator.lmbda, estimator.beta_ret,
                                    recursion=estimator.recursion, kernel=estimator.kernel.name)
    as_batch = lambda x: torch.tensor(x[n_mem:], dtype=torch.float64).reshape(-1, 1)  # noqa: E731
    return as_batch(adv), as_batch(target), as_batch(value)


def _float64(td):
    return td.apply(lambda x: x.double() if x.is_floating_point() else x)


@pytest.mark.parametrize("recursion", ["implicit", "trajectory"])
def test_estimator_over_memory_matches_reference_at_finite_beta_ret(recursion):
    _check_over_memory(recursion)


@pytest.mark.parametrize("recursion", ["implicit", "trajectory"])
@pytest.mark.parametrize("critic_kernel, kernel", [("gaussian", "gaussian"), ("rbf", "gaussian"), ("gaussian", "rbf")])
def test_estimator_gaussian_kernels_over_memory_match_reference(recursion, critic_kernel, kernel):
    """The critic's kernel (its values) and the estimator's (the soft transitions), each on its own."""
    _check_over_memory(recursion, critic_kernel=critic_kernel, kernel=kernel)


def _check_over_memory(recursion, *, critic_kernel="rbf", kernel="rbf"):
    env, actor, batch = _batch_with_ends(steps=40)
    past = _float64(with_targets(collect(env, actor, 30)))  # stored transitions: truncations, terminations
    batch = _float64(batch)  # float64 end to end: the reference's own precision, a tight tolerance
    assert past["next", "done"].any() and not past["next", "done"][-1]
    memory = AttentionMemory(100)
    memory.extend(past)
    torch.manual_seed(0)
    encoder = nn.Linear(4, 3).double()  # spreads the states about a kernel width apart: weights not uniform
    with torch.no_grad():
        encoder.weight.mul_(10.0)
    # the gaussian's logits -beta * d^2 span these spread states at a smaller beta than the rbf's beta * k
    critic = AttentionValueOperator(encoder, memory, beta=10.0 if critic_kernel == "rbf" else 0.3,
                                    kernel=critic_kernel)
    estimator = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, beta_ret=5.0 if kernel == "rbf" else 0.5,
                             recursion=recursion, kernel=kernel)
    out = estimator(batch.clone())
    want = _reference_over_memory(estimator, past, batch)
    for key, expected in zip(("advantage", "value_target", "state_value"), want):
        assert out[key].dtype == torch.float64
        torch.testing.assert_close(out[key], expected, rtol=1e-8, atol=1e-8, msg=key)
    # the comparison can fail: a critic that does not leave memory states out of their own
    # attention, or memory done flags lost (implicit: the trajectory recursion cuts wherever the
    # states do not chain anyway), moves the batch's advantages far beyond the tolerance
    for wrong in [dict(leave_one_out=False)] + [dict(stored_done=False)] * (recursion == "implicit"):
        off = _reference_over_memory(estimator, past, batch, **wrong)[0]
        assert (off - out["advantage"]).abs().max() > 1e-4, wrong


def test_estimator_reuses_a_workspace_once_w_is_dense_and_answers_alike():
    env, actor, batch = _batch_with_ends(steps=40)
    memory = AttentionMemory(100)
    memory.extend(with_targets(collect(env, actor, 30)))
    critic = AttentionValueOperator(make_encoder(4, embed_dim=3), memory, beta=10.0)
    # beta_ret small: every weight of W' matters, so W' is dense
    estimator = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, beta_ret=0.5)
    outs = []
    for _ in range(3):
        outs.append(estimator(batch.clone()))
        assert not estimator.last_solve.sparse
        assert estimator._workspace is not None  # kept after the first dense call
    first = outs[0]
    for out in outs[1:]:  # calls 2 and 3 write W' into the workspace: the same answer, bit for bit
        for key in ("advantage", "value_target", "state_value"):
            assert torch.equal(out[key], first[key]), key
    estimator._workspace.fill_(float("nan"))  # nothing returned refers to it
    assert torch.isfinite(first["advantage"]).all()


# ------------------------------------------------------------- a calibrated beta_ret (docs/temperatures.md, 4)

def _soft_transition_inputs(estimator, past, batch):
    """embedding, next_embedding, done, terminated of memory + batch as attention_gae receives them (lists)."""
    all_obs = torch.cat([past["observation"], batch["observation"]])
    all_next = torch.cat([past["next", "observation"], batch["next", "observation"]])
    batch_done = batch["next", "done"].reshape(-1).clone()
    batch_done[-1] = True
    done = torch.cat([past["next", "done"].reshape(-1), batch_done])
    terminated = torch.cat([past["next", "terminated"], batch["next", "terminated"]]).reshape(-1)
    if estimator.recursion == "trajectory":
        done[:-1] |= (all_next[:-1] != all_obs[1:]).any(-1)
    with torch.no_grad():
        emb, next_emb = estimator.encoder(all_obs), estimator.encoder(all_next)
    return emb.double().tolist(), next_emb.double().tolist(), done.tolist(), terminated.tolist()


@pytest.mark.parametrize("recursion", ["implicit", "trajectory"])
@pytest.mark.parametrize("kernel", ["rbf", "gaussian"])
def test_estimator_target_keys_calibrates_beta_ret_and_is_attention_gae_at_it(recursion, kernel):
    env, actor, batch = _batch_with_ends(steps=40)
    past = _float64(with_targets(collect(env, actor, 30)))
    batch = _float64(batch)
    memory = AttentionMemory(100)
    memory.extend(past)
    torch.manual_seed(0)
    encoder = nn.Linear(4, 3).double()
    with torch.no_grad():
        encoder.weight.mul_(3.0)
    critic = AttentionValueOperator(encoder, memory, beta=10.0)
    estimator = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, recursion=recursion, kernel=kernel,
                             beta_ker=0.7, target_keys=4.0)
    assert estimator.last_beta_ret is None
    out = estimator(batch.clone())
    # the beta_ret used: the shared calibration (float64 reference) over memory + batch, attention_gae's keys
    want = ref.calibrate_beta_ret(*_soft_transition_inputs(estimator, past, batch), 4.0, 0.7, kernel)
    assert isinstance(estimator.last_beta_ret, float)
    assert estimator.last_beta_ret == pytest.approx(want, rel=1e-6) and estimator.last_beta_ret != 100.0
    # and the outputs: those of the fixed estimator at that beta_ret, bit for bit
    fixed = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, recursion=recursion, kernel=kernel,
                         beta_ker=0.7, beta_ret=estimator.last_beta_ret)
    again = fixed(batch.clone())
    for key in ("advantage", "value_target", "state_value"):
        assert torch.equal(out[key], again[key]), key
    assert not torch.allclose(out["advantage"], AttentionGAE(
        gamma=0.9, lmbda=0.8, value_network=critic, recursion=recursion, kernel=kernel, beta_ker=0.7)(
        batch.clone())["advantage"])


def test_estimator_target_keys_none_is_the_fixed_beta_ret_and_never_calibrates(monkeypatch):
    import torchrl_attention.temperature as module  # where the estimator's calibration is called

    env, actor, batch = _batch_with_ends(steps=40)
    memory = AttentionMemory(100)
    memory.extend(with_targets(collect(env, actor, 30)))
    critic = AttentionValueOperator(make_encoder(4, embed_dim=3), memory, beta=10.0)
    before = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic)(batch.clone())

    def refuse(*args, **kwargs):
        raise AssertionError("calibrate_beta_ret called with target_keys=None")

    monkeypatch.setattr(module, "calibrate_beta_ret", refuse)
    estimator = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic)
    assert estimator.effective_keys is None and estimator.last_beta_ret is None
    out = estimator(batch.clone())
    assert estimator.last_beta_ret == 100.0
    for key in ("advantage", "value_target", "state_value"):
        assert torch.equal(out[key], before[key]), key
    with pytest.raises(AssertionError, match="calibrate_beta_ret called"):
        AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, target_keys=8)(batch.clone())


def test_estimator_effective_keys_reads_the_calibrated_ret_temperature_and_target_keys_is_its_deprecated_alias():
    from torchrl_attention.temperature import CalibratedTemperature

    critic = AttentionValueOperator(make_encoder(4), AttentionMemory(10))
    calibrated = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, ret_temperature=CalibratedTemperature(8.0))
    older = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, target_keys=8.0)  # the older argument: no warning
    fixed = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic)
    assert (calibrated.effective_keys, older.effective_keys, fixed.effective_keys) == (8.0, 8.0, None)
    for estimator in (calibrated, fixed):
        with pytest.warns(DeprecationWarning) as record:
            assert estimator.target_keys == estimator.effective_keys
        assert [str(w.message) for w in record] == [
            "AttentionGAE.target_keys is deprecated: read effective_keys (the same number)"]
        assert record[0].filename == __file__  # the reader's line


def _renamed(batch):
    """The batch with a normalised copy of its observations under "obs_n" (root and "next")."""
    out = batch.clone()
    out["obs_n"] = (batch["observation"] - 0.1) * 3.0
    out["next", "obs_n"] = (batch["next", "observation"] - 0.1) * 3.0
    return out


@pytest.mark.parametrize("critic_kind", ["attention", "mlp"])
def test_estimator_observation_key_follows_a_critic_on_a_renamed_key_and_matches_gae(critic_kind):
    """A critic reading "obs_n" (its memory stores "obs_n"), the estimator built as GAE is built: it reads
    "obs_n" too, so its state values are the critic's and, in the hard limit, its advantages GAE's."""
    env, actor, batch = _batch_with_ends()
    batch = _renamed(batch)
    memory = AttentionMemory(200)
    memory.set_keys(observation="obs_n")
    memory.extend(_renamed(with_targets(collect(env, actor, 60))))
    torch.manual_seed(0)
    if critic_kind == "attention":
        critic = AttentionValueOperator(make_encoder(4), memory, beta=10.0)
        estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, beta_ret=1e7)
    else:
        critic = ValueOperator(nn.Linear(4, 1), in_keys=["obs_n"])
        estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, memory=memory, beta_ret=1e7)
    assert estimator.observation_key == "obs_n"
    ours = estimator(batch.clone())
    with torch.no_grad():
        torch.testing.assert_close(ours["state_value"], critic(batch.clone())["state_value"], rtol=1e-5, atol=1e-5)
        stock = GAE(gamma=0.99, lmbda=0.95, value_network=critic)(batch.clone())
    torch.testing.assert_close(ours["advantage"], stock["advantage"], rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(ours["value_target"], stock["value_target"], rtol=1e-4, atol=1e-4)


def test_estimator_refuses_an_observation_key_other_than_the_critics_or_the_memorys():
    memory = AttentionMemory(10)
    memory.set_keys(observation="obs_n")
    critic = AttentionValueOperator(make_encoder(4), memory)
    with pytest.raises(ValueError, match=r"^observation_key 'observation' differs from the value_network's "
                                         r"input key 'obs_n'"):
        AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, observation_key="observation")
    mlp = ValueOperator(nn.Linear(4, 1), in_keys=["observation"])
    with pytest.raises(ValueError, match=r"^observation_key 'observation' differs from the memory's "
                                         r"observation key 'obs_n'"):
        AttentionGAE(gamma=0.99, lmbda=0.95, value_network=mlp, memory=memory)


def test_estimator_bad_calls_name_the_problem():
    _, _, batch = _batch_with_ends()
    memory = AttentionMemory(100)
    memory.extend(with_targets(batch[:10]))
    estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=AttentionValueOperator(make_encoder(4), memory))
    with pytest.raises(ValueError, match=r"^tensordict is empty \(batch size \(0,\)\): no transition to estimate"):
        estimator(batch[:0])
    wide = batch.clone()
    wide["observation"] = torch.zeros(batch.shape[0], 5)
    wide["next", "observation"] = torch.zeros(batch.shape[0], 5)
    with pytest.raises(ValueError, match=r"^the batch's 'observation' has per-transition shape \(5,\), but the "
                                         r"memory stores 'observation' of shape \(4,\)"):
        estimator(wide)
    with pytest.raises(ValueError, match=r"^value_network is required"):
        AttentionGAE(gamma=0.99, lmbda=0.95, value_network=None)


def test_estimator_takes_0_dim_tensor_hyperparameters_as_their_numbers():
    _, _, batch = _batch_with_ends()
    critic = make_mlp_critic(make_env())
    tensors = AttentionGAE(gamma=torch.tensor(0.9), lmbda=torch.tensor(0.8), value_network=critic,
                           beta_ret=torch.tensor(100.0), beta_ker=torch.tensor(2.0))
    floats = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, beta_ret=100.0, beta_ker=2.0)
    assert (tensors.gamma, tensors.lmbda, tensors.beta_ret, tensors.beta_ker) == (
        pytest.approx(0.9), pytest.approx(0.8), 100.0, 2.0)
    torch.testing.assert_close(tensors(batch.clone())["advantage"], floats(batch.clone())["advantage"])
    with pytest.raises(ValueError, match=r"^gamma must be a number or a 0-dim tensor"):
        AttentionGAE(gamma=torch.full((3,), 0.9), lmbda=0.8, value_network=critic)
