"""The kernel objects: each one's name and beta_ker, the critic and attention-GAE built from them equal to the
string and float they replace, bit for bit, the refusals."""

import pytest
import torch

from pipeline import collect, memory_and_queries, same_critics, seeded_critic
from torchrl_attention import AttentionGAE, AttentionMemory
from torchrl_attention.functional import attention_value
from torchrl_attention.kernel import GaussianKernel, Kernel, RBFKernel, as_kernel
from torchrl_attention.temperature import CalibratedTemperature


def test_kernel_objects_hold_their_name_and_beta_ker():
    assert (RBFKernel().name, RBFKernel().beta_ker) == ("rbf", 1.0)
    assert (GaussianKernel(0.7).name, GaussianKernel(0.7).beta_ker) == ("gaussian", 0.7)
    assert RBFKernel(torch.tensor(2.0)).beta_ker == 2.0 and isinstance(RBFKernel(2).beta_ker, float)
    assert RBFKernel(0.5) == RBFKernel(0.5) and RBFKernel(0.5) != GaussianKernel(0.5) != GaussianKernel(0.6)
    assert isinstance(RBFKernel(), Kernel) and isinstance(GaussianKernel(), Kernel)
    assert repr(GaussianKernel(0.5)) == "GaussianKernel(beta_ker=0.5)"


def test_kernel_as_kernel_turns_the_string_and_float_into_the_object():
    assert as_kernel("kernel", "rbf", None) == RBFKernel(1.0)
    assert as_kernel("kernel", None, 0.3) == RBFKernel(0.3)
    assert as_kernel("kernel", "gaussian", 0.7) == GaussianKernel(0.7)
    kernel = GaussianKernel(2.0)
    assert as_kernel("kernel", kernel) is kernel


def test_kernel_critic_from_objects_is_the_critic_from_the_string_bit_for_bit():
    env, actor, memory, queries = memory_and_queries()
    cases = [({}, {"kernel": RBFKernel()}),
             ({"beta_ker": 0.7}, {"kernel": RBFKernel(0.7)}),
             ({"kernel": "gaussian", "beta_ker": 0.7, "beta": 0.5}, {"kernel": GaussianKernel(0.7), "beta": 0.5}),
             ({"kernel": "gaussian", "beta_ker": 0.7, "memory_sample": 20},
              {"kernel": GaussianKernel(0.7), "memory_sample": 20}),
             ({"kernel": "gaussian", "beta_ker": 0.7, "temperature": CalibratedTemperature(5.0)},
              {"kernel": GaussianKernel(0.7), "temperature": CalibratedTemperature(5.0)})]
    for old_kwargs, new_kwargs in cases:
        old, new = same_critics(memory, queries, old_kwargs, new_kwargs)
        assert (old.kernel, old.beta_ker) == (new.kernel, new.beta_ker), old_kwargs
    # the default is the thesis's rbf at 1, and what is given is what is used
    default = seeded_critic(memory)
    assert default.kernel == RBFKernel(1.0) and default.kernel.name == "rbf" and default.beta_ker == 1.0
    stored = memory.read()
    with torch.no_grad():
        phi = default.encoder
        want = attention_value(phi(queries["observation"]), phi(stored["observation"]),
                               stored["value_target"].reshape(-1), beta=10.0, beta_ker=0.3, kernel="gaussian")
        got = seeded_critic(memory, kernel=GaussianKernel(0.3))(queries.clone())["state_value"].reshape(-1)
    torch.testing.assert_close(got, want, rtol=0, atol=0)
    assert not torch.equal(got, default(queries.clone())["state_value"].reshape(-1).detach())


def test_kernel_estimator_from_objects_is_the_estimator_from_the_string_bit_for_bit():
    env, actor, memory, _ = memory_and_queries()
    batch = collect(env, actor, 30)
    critic = seeded_critic(memory, kernel=GaussianKernel(0.5), beta=0.5)
    cases = [({}, {"kernel": RBFKernel()}),
             ({"beta_ker": 0.7}, {"kernel": RBFKernel(0.7)}),
             ({"kernel": "gaussian", "beta_ker": 0.7, "beta_ret": 3.0}, {"kernel": GaussianKernel(0.7), "beta_ret": 3.0}),
             ({"kernel": "gaussian", "beta_ker": 0.7, "target_keys": 4.0},
              {"kernel": GaussianKernel(0.7), "target_keys": 4.0})]
    for old_kwargs, new_kwargs in cases:
        old = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, **old_kwargs)
        new = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, **new_kwargs)
        a, b = old(batch.clone()), new(batch.clone())
        for key in ("advantage", "value_target", "state_value"):
            assert torch.equal(a[key], b[key]), (old_kwargs, key)
        assert (old.kernel, old.beta_ker, old.last_beta_ret) == (new.kernel, new.beta_ker, new.last_beta_ret)
    default = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic)
    assert default.kernel == RBFKernel(1.0) and default.beta_ker == 1.0  # not the critic's
    narrow = AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, beta_ret=3.0, kernel=GaussianKernel(5.0))
    assert not torch.equal(narrow(batch.clone())["advantage"], default(batch.clone())["advantage"])


def test_kernel_refusals_name_the_argument():
    memory = AttentionMemory(10)
    for bad in (0, -1.0, float("inf"), float("nan"), True, "1"):
        for cls in (RBFKernel, GaussianKernel):
            with pytest.raises(ValueError, match="^beta_ker must be a finite number > 0"):
                cls(bad)
    with pytest.raises(ValueError, match="^beta_ker must be a finite number > 0, got 0"):
        seeded_critic(memory, beta_ker=0)
    with pytest.raises(ValueError, match=r"^kernel must be one of \['rbf', 'gaussian'\], got 'laplace'"):
        seeded_critic(memory, kernel="laplace")
    with pytest.raises(ValueError, match="^kernel must be one of"):
        as_kernel("kernel", 3)
    with pytest.raises(ValueError, match="give beta_ker in the kernel"):
        seeded_critic(memory, kernel=GaussianKernel(0.5), beta_ker=0.5)
    critic = seeded_critic(memory)
    with pytest.raises(ValueError, match="give beta_ker in the kernel"):
        AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, kernel=RBFKernel(), beta_ker=1.0)
    with pytest.raises(ValueError, match="^beta_ker must be a finite number > 0"):
        AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, beta_ker=-1.0)
    with pytest.raises(ValueError, match=r"^kernel must be one of \['rbf', 'gaussian'\], got 'laplace'"):
        AttentionGAE(gamma=0.9, lmbda=0.8, value_network=critic, kernel="laplace")
