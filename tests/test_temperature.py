"""The temperature objects: each one's beta, the critic and attention-GAE built from them equal to the older
arguments they replace, bit for bit, an old learned critic's state dict loading, the refusals."""

import pytest
import torch
from torch import nn

from pipeline import collect, memory_and_queries, same_critics, seeded_critic
from torchrl_attention import AttentionGAE, AttentionMemory
from torchrl_attention.functional import attention_value, calibrate_beta, calibrate_beta_ret
from torchrl_attention.temperature import (CalibratedTemperature, FixedTemperature, LearnedTemperature, Temperature,
                                           as_temperature, temperature_from_older_arguments)


def test_temperature_fixed_is_its_beta_whatever_it_is_given():
    t = FixedTemperature(3.0)
    assert t() == 3.0 and t(torch.randn(5, 2), torch.randn(7, 2), share=0.1) == 3.0 and t.beta == 3.0
    assert t.soft_transitions(torch.zeros(3, 1), torch.zeros(3, 1), torch.ones(3, dtype=torch.bool),
                              torch.zeros(3, dtype=torch.bool)) == 3.0
    assert not t.per_query and not t.learned and list(t.parameters()) == []


def test_temperature_learned_is_exp_log_beta_with_its_gradient():
    t = LearnedTemperature(4.0)
    beta = t(torch.zeros(2, 3, dtype=torch.float64))
    assert beta.dtype == torch.float64 and beta.item() == pytest.approx(4.0)
    beta.backward()
    assert t.log_beta.grad.item() == pytest.approx(4.0)  # d exp(x) / dx = exp(x)
    assert t.learned and not t.per_query


def test_temperature_calibrated_is_calibrate_beta_scaled_by_the_share_and_traces_the_loss_calls():
    torch.manual_seed(0)
    query, keys = torch.randn(6, 3), torch.randn(40, 3)
    exclude = torch.tensor([0, -1, 2, -1, 4, 5])
    t = CalibratedTemperature(8.0)
    assert t.beta is None and t.per_query
    got = t(query, keys, exclude=exclude, share=0.5, beta_ker=0.7, kernel="gaussian", token=1)
    want = calibrate_beta(query, keys, effective_keys=4.0, beta_ker=0.7, kernel="gaussian", exclude=exclude)
    assert torch.equal(got, want)
    assert t.beta == pytest.approx(want.mean().item())
    t(query[:2], keys, token=1)  # same token: averaged with the first call's rows
    both = torch.cat([want, calibrate_beta(query[:2], keys, effective_keys=8.0)])
    assert t.beta == pytest.approx(both.mean().item())
    with torch.no_grad():  # a call without gradient (an estimator's) is not traced
        t(query, keys, token=1)
    assert t.beta == pytest.approx(both.mean().item())
    t(query[:1], keys, token=2)  # a new token (the memory changed): the trace restarts
    assert t.beta == pytest.approx(calibrate_beta(query[:1], keys, effective_keys=8.0).item())
    # a share so small that effective_keys * share < 1 asks for one key
    assert torch.equal(t(query, keys, share=1e-3), calibrate_beta(query, keys, effective_keys=1.0))


def test_temperature_calibrated_soft_transitions_is_calibrate_beta_ret():
    torch.manual_seed(0)
    e, ne = torch.randn(30, 2), torch.randn(30, 2)
    done, terminated = torch.rand(30) < 0.2, torch.rand(30) < 0.1
    t = CalibratedTemperature(3.0, max_rows=7)
    want = calibrate_beta_ret(e, ne, done, terminated, effective_keys=3.0, beta_ker=0.5, kernel="gaussian", max_rows=7)
    assert t.soft_transitions(e, ne, done, terminated, beta_ker=0.5, kernel="gaussian") == float(want)
    everything_ends = torch.ones(30, dtype=torch.bool)
    assert t.soft_transitions(e, ne, everything_ends, everything_ends) is None


def test_temperature_critic_from_objects_is_the_critic_from_the_older_arguments_bit_for_bit():
    env, actor, memory, queries = memory_and_queries()
    cases = [({"beta": 3.0}, {"temperature": FixedTemperature(3.0)}),
             ({"beta": 3.0}, {"temperature": 3.0}),
             ({"beta": 3.0, "learn_beta": True}, {"temperature": LearnedTemperature(3.0)}),
             ({"target_keys": 5.0}, {"temperature": CalibratedTemperature(5.0)}),
             ({"target_keys": 5.0, "memory_sample": 20}, {"temperature": CalibratedTemperature(5.0),
                                                          "memory_sample": 20})]
    for old_kwargs, new_kwargs in cases:
        old, new = same_critics(memory, queries, old_kwargs, new_kwargs)
        assert (old.beta, old.learn_beta, old.effective_keys) == (new.beta, new.learn_beta, new.effective_keys)
    # the default is the thesis's fixed 10, and what is given is what is used
    default = seeded_critic(memory)
    assert isinstance(default.temperature, FixedTemperature) and default.beta == 10.0
    stored = memory.read()
    with torch.no_grad():
        phi = default.encoder
        want = attention_value(phi(queries["observation"]), phi(stored["observation"]),
                               stored["value_target"].reshape(-1), beta=2.0)
        got = seeded_critic(memory, temperature=FixedTemperature(2.0))(queries.clone())["state_value"].reshape(-1)
    torch.testing.assert_close(got, want, rtol=0, atol=0)
    assert not torch.equal(got, default(queries.clone())["state_value"].reshape(-1).detach())


def test_temperature_learned_is_a_critic_parameter_trained_by_the_loss_and_an_old_state_dict_loads():
    _, _, memory, queries = memory_and_queries()
    temperature = LearnedTemperature(10.0)
    critic = seeded_critic(memory, temperature=temperature)
    assert critic.log_beta is temperature.log_beta
    assert [n for n, _ in critic.named_parameters()][0] == "temperature.log_beta"  # first, as the critic's own was
    critic(queries.clone())["state_value"].square().sum().backward()
    assert temperature.log_beta.grad is not None and temperature.log_beta.grad.abs() > 0
    # a state dict written when log_beta was the critic's own parameter loads into the temperature
    old = {k.replace("temperature.", ""): v.clone() for k, v in critic.state_dict().items()}
    old["log_beta"] = torch.tensor(1.5)
    fresh = seeded_critic(memory, seed=2, temperature=LearnedTemperature(10.0))
    fresh.load_state_dict(old)
    assert fresh.beta == pytest.approx(torch.tensor(1.5).exp().item())
    fixed = seeded_critic(memory)
    with pytest.raises(AttributeError, match="log_beta"):  # only a learned temperature has one
        fixed.log_beta


def test_temperature_estimator_from_objects_is_the_estimator_from_the_older_arguments_bit_for_bit():
    env, actor, memory, _ = memory_and_queries()
    batch = collect(env, actor, 30)
    critic = seeded_critic(memory)
    cases = [({"beta_ret": 30.0}, {"ret_temperature": FixedTemperature(30.0)}),
             ({"beta_ret": 30.0}, {"ret_temperature": 30.0}),
             ({"target_keys": 4.0}, {"ret_temperature": CalibratedTemperature(4.0)})]
    for old_kwargs, new_kwargs in cases:
        old = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, **old_kwargs)
        new = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, **new_kwargs)
        a, b = old(batch.clone()), new(batch.clone())
        for key in ("advantage", "value_target", "state_value"):
            assert torch.equal(a[key], b[key]), (old_kwargs, key)
        assert (old.last_beta_ret, old.beta_ret, old.effective_keys) == (new.last_beta_ret, new.beta_ret,
                                                                          new.effective_keys)
    default = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic)
    assert isinstance(default.ret_temperature, FixedTemperature) and default.beta_ret == 100.0
    # the temperature given is the one used
    hot = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, ret_temperature=FixedTemperature(1.0))
    assert not torch.equal(hot(batch.clone())["advantage"], default(batch.clone())["advantage"])
    assert hot.last_beta_ret == 1.0


def test_temperature_refusals_name_the_argument():
    memory = AttentionMemory(10)
    for kwargs in ({"beta": 3.0}, {"learn_beta": True}, {"target_keys": 4.0}):
        with pytest.raises(ValueError, match="^temperature and beta / learn_beta / target_keys set the same thing"):
            seeded_critic(memory, temperature=FixedTemperature(3.0), **kwargs)
    with pytest.raises(ValueError, match="^temperature must be a Temperature"):
        seeded_critic(memory, temperature="hot")
    with pytest.raises(ValueError, match=r"^compile and a calibrated temperature \(effective_keys\) exclude each other"):
        seeded_critic(memory, temperature=CalibratedTemperature(4.0), compile=True)
    critic = seeded_critic(memory)
    for kwargs in ({"beta_ret": 3.0}, {"target_keys": 4.0}):
        with pytest.raises(ValueError, match="^ret_temperature and beta_ret / target_keys set the same thing"):
            AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, ret_temperature=3.0, **kwargs)
    with pytest.raises(ValueError, match="^ret_temperature cannot be learned"):
        AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, ret_temperature=LearnedTemperature(3.0))
    with pytest.raises(ValueError, match="^a LearnedTemperature cannot set attention-GAE's soft transitions"):
        LearnedTemperature(3.0).soft_transitions(None, None, None, None)
    for bad in (0, -1.0, float("inf"), True):
        with pytest.raises(ValueError, match="^beta must be a finite number > 0"):
            FixedTemperature(bad)
        with pytest.raises(ValueError, match="^beta must be a finite number > 0"):
            LearnedTemperature(bad)
    for bad in (0.5, float("nan"), "3"):
        with pytest.raises(ValueError, match="^effective_keys must be a number >= 1"):
            CalibratedTemperature(bad)
    with pytest.raises(ValueError, match="max_rows"):
        CalibratedTemperature(3.0, max_rows=0)
    assert isinstance(as_temperature("t", torch.tensor(2.0)), FixedTemperature)
    with pytest.raises(NotImplementedError):
        Temperature()()
    assert isinstance(FixedTemperature(1.0), nn.Module)


def _critic_older(temperature=None, **kwargs):
    """The critic's older arguments (beta, learn_beta, target_keys) as temperature_from_older_arguments takes them."""
    return temperature_from_older_arguments("temperature", temperature, beta_name="beta", default_beta=10.0,
                                            **{"beta": None, **kwargs})


def _estimator_older(temperature=None, **kwargs):
    """The estimator's (beta_ret, target_keys): no learn_beta."""
    return temperature_from_older_arguments("ret_temperature", temperature, beta_name="beta_ret", default_beta=100.0,
                                            takes_learn_beta=False, **{"beta": None, **kwargs})


def test_temperature_from_older_arguments_builds_the_temperature_they_name():
    assert repr(_critic_older()) == "FixedTemperature(beta=10.0)"  # the default beta
    assert repr(_estimator_older()) == "FixedTemperature(beta=100.0)"
    assert repr(_critic_older(beta=3.0)) == repr(_critic_older(beta=torch.tensor(3.0))) == "FixedTemperature(beta=3.0)"
    learned = _critic_older(beta=3.0, learn_beta=True)
    assert isinstance(learned, LearnedTemperature) and learned.beta == pytest.approx(3.0)
    assert repr(_critic_older(target_keys=5)) == repr(_estimator_older(target_keys=5.0)) == \
        "CalibratedTemperature(effective_keys=5.0)"
    given = LearnedTemperature(2.0)
    assert _critic_older(given) is given  # a temperature as given, a number as the fixed one it is short for
    assert repr(_estimator_older(7)) == "FixedTemperature(beta=7.0)"


def test_temperature_from_older_arguments_refusals_name_the_arguments():
    cases = [
        (lambda: _critic_older(3.0, beta=3.0), "temperature and beta / learn_beta / target_keys set the same thing: "
         "give temperature alone (e.g. LearnedTemperature(beta), CalibratedTemperature(n))"),
        (lambda: _critic_older(3.0, learn_beta=True), "temperature and beta / learn_beta / target_keys set the same"),
        (lambda: _critic_older(3.0, learn_beta=None), "temperature and beta / learn_beta / target_keys set the same"),
        (lambda: _estimator_older(3.0, target_keys=4.0), "ret_temperature and beta_ret / target_keys set the same "
         "thing: give ret_temperature alone (e.g. CalibratedTemperature(n))"),
        (lambda: _estimator_older(beta=0.0), "beta_ret must be > 0, got 0.0"),
        (lambda: _critic_older(beta=-1.0), "beta must be > 0, got -1.0"),
        (lambda: _critic_older(learn_beta=None), "learn_beta must be a bool, got None"),
        (lambda: _critic_older(target_keys=0.5), "target_keys must be a number >= 1 or None, got 0.5"),
        (lambda: _critic_older(learn_beta=True, target_keys=4.0),
         "learn_beta and target_keys exclude each other: beta is learned or calibrated"),
        (lambda: _estimator_older("hot"), "ret_temperature must be a Temperature"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError) as info:
            call()
        assert str(info.value).startswith(message), (message, str(info.value))
