"""torchrl_attention.functional.gae (attention_gae, segment_returns, episode_ends_terminated) against the slow
float64 references in reference.py, and its limits: the hard-transition limit is (TorchRL's) GAE, lambda = 0 the
attention TD error, lambda = 1 the attention returns."""

import pytest
import torch
from torchrl.objectives.value.functional import generalized_advantage_estimate

import reference as ref
from builders import as_lists, segments
from torchrl_attention.functional import attention_gae, episode_ends_terminated, segment_returns


@pytest.mark.parametrize("gamma", [0.0, 0.9, 0.99])
@pytest.mark.parametrize("lmbda", [0.0, 0.5, 0.95, 1.0])
@pytest.mark.parametrize("beta_ret", [1.0, 30.0, 100.0])
def test_attention_gae_matches_reference(gamma, lmbda, beta_ret):
    data = segments(24, seed=int(gamma * 100 + lmbda * 10 + beta_ret))
    adv, target = attention_gae(*data, gamma=gamma, lmbda=lmbda, beta_ret=beta_ret, beta_ker=0.8)
    want_adv, want_target = ref.attention_gae(*as_lists(*data), gamma, lmbda, beta_ret, 0.8)
    torch.testing.assert_close(adv, torch.tensor(want_adv, dtype=torch.float64), rtol=1e-6, atol=1e-9)
    torch.testing.assert_close(target, torch.tensor(want_target, dtype=torch.float64), rtol=1e-6, atol=1e-9)


def test_attention_gae_float32_close_to_float64():
    data = segments(200, seed=8, d=3, scale=0.5)
    adv64, _ = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=100.0)
    data32 = [x.float() if x.is_floating_point() else x for x in data]
    adv32, _ = attention_gae(*data32, gamma=0.99, lmbda=0.95, beta_ret=100.0)
    assert adv32.dtype == torch.float32
    assert (adv32.double() - adv64).abs().max() / adv64.abs().max() < 1e-3


@pytest.mark.parametrize("gamma", [0.5, 0.99])
def test_attention_gae_trajectory_recursion_matches_reference(gamma):
    data = segments(30, seed=9)
    adv, _ = attention_gae(*data, gamma=gamma, lmbda=0.9, beta_ret=20.0, recursion="trajectory")
    want, _ = ref.attention_gae(*as_lists(*data), gamma, 0.9, 20.0, recursion="trajectory")
    torch.testing.assert_close(adv, torch.tensor(want, dtype=torch.float64), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("recursion", ["implicit", "trajectory"])
def test_attention_gae_lambda_zero_is_attention_td_error(recursion):
    data = segments(30, seed=10)
    adv, _ = attention_gae(*data, gamma=0.9, lmbda=0.0, beta_ret=10.0, recursion=recursion)
    emb, next_emb, reward, value, next_value, done, terminated = as_lists(*data)
    want = ref.attention_td_error(emb, next_emb, reward, value, next_value, done, terminated, 0.9, 10.0)
    torch.testing.assert_close(adv, torch.tensor(want, dtype=torch.float64), rtol=1e-10, atol=1e-12)


def test_attention_gae_lambda_one_is_attention_returns():
    data = segments(30, seed=11)
    _, target = attention_gae(*data, gamma=0.9, lmbda=1.0, beta_ret=10.0)
    emb, next_emb, reward, _, next_value, done, terminated = as_lists(*data)
    want = ref.attention_returns(emb, next_emb, reward, next_value, done, terminated, 0.9, 10.0)
    torch.testing.assert_close(target, torch.tensor(want, dtype=torch.float64), rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("recursion", ["implicit", "trajectory"])
def test_attention_gae_hard_limit_is_gae(recursion):
    data = segments(40, seed=12, d=2, scale=3.0)
    adv, _ = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=1e6, recursion=recursion)
    _, _, reward, value, next_value, done, terminated = as_lists(*data)
    # the true next value of a non-dangling transition is the value of the next transition's state
    next_true = [value[i + 1] if (not done[i] and i + 1 < len(value)) else next_value[i] for i in range(len(value))]
    want = ref.gae(reward, value, next_true, done, terminated, 0.99, 0.95)
    torch.testing.assert_close(adv, torch.tensor(want, dtype=torch.float64), rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("beta_ret", [1e9, 1e10, 1e12])
def test_attention_gae_hard_limit_float32_true_successor_beats_a_near_decoy(beta_ret):
    # 400 float32 transitions, embeddings of 64 entries of order one: a trajectory of 200 whose next
    # states lie 1.7e-14 (squared) from their successors, and 200 one-step terminated transitions,
    # each a decoy 1.1e-7 from one of those next states with a value 5 higher.  One matrix product
    # rounds by ~1e-5 here, so the decoy wins some rows unless the nearest distances are exact.
    g = torch.Generator().manual_seed(20)
    n, d = 200, 64
    walk = torch.randn(n + 1, d, generator=g)
    walk[:, 0] = 0.0
    embedding, next_embedding = walk[:-1], walk[1:].clone()
    next_embedding[:, 0] = 1.3e-7
    decoy = next_embedding.clone()
    decoy[:, 1] += 3.3e-4
    value = torch.randn(n, generator=g)
    emb = torch.cat([embedding, decoy])
    next_emb = torch.cat([next_embedding, torch.randn(n, d, generator=g)])
    reward = torch.randn(2 * n, generator=g)
    values = torch.cat([value, torch.cat([value[1:], value[-1:]]) + 5.0])
    next_value = torch.randn(2 * n, generator=g)
    done = torch.zeros(2 * n, dtype=torch.bool)
    done[n - 1:] = True  # the trajectory's last step dangles (a batch end); every decoy step ends
    terminated = torch.zeros_like(done)
    terminated[n:] = True
    adv, _ = attention_gae(emb, next_emb, reward, values, next_value, done, terminated, gamma=0.99, lmbda=0.95,
                           beta_ret=beta_ret)
    next_true = torch.cat([values[1:n], next_value[n - 1:]])  # the next transition's state, else V(s')
    want, _ = generalized_advantage_estimate(0.99, 0.95, values.unsqueeze(-1), next_true.unsqueeze(-1),
                                             reward.unsqueeze(-1), done.unsqueeze(-1), terminated.unsqueeze(-1))
    torch.testing.assert_close(adv, want.squeeze(-1), rtol=1e-4, atol=1e-4)


def test_attention_gae_known_chain_value():
    # one long chain with reward 1 everywhere, no end in sight: value 1 / (1 - gamma) in the limit
    n, gamma = 400, 0.9
    emb = torch.arange(n, dtype=torch.float64).unsqueeze(-1) * 10.0
    next_emb = emb + 10.0
    done = torch.zeros(n, dtype=torch.bool)
    done[-1] = True
    next_value = torch.full((n,), 1.0 / (1.0 - gamma), dtype=torch.float64)
    _, target = attention_gae(emb, next_emb, torch.ones(n, dtype=torch.float64), torch.zeros(n, dtype=torch.float64),
                              next_value, done, torch.zeros(n, dtype=torch.bool), gamma=gamma, lmbda=1.0,
                              beta_ret=100.0)
    torch.testing.assert_close(target, torch.full((n,), 10.0, dtype=torch.float64), rtol=1e-8, atol=1e-8)


def test_attention_gae_terminated_rows_carry_nothing():
    data = list(segments(20, seed=13))
    terminated = data[6]
    i = int(torch.nonzero(terminated)[0])
    adv, _ = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=10.0)
    assert adv[i] == pytest.approx(float(data[2][i] - data[3][i]))


def test_attention_gae_chunking_is_invisible():
    data = segments(50, seed=15)
    a, _ = attention_gae(*data, gamma=0.9, lmbda=0.9, beta_ret=10.0)
    b, _ = attention_gae(*data, gamma=0.9, lmbda=0.9, beta_ret=10.0, chunk_size=3)
    torch.testing.assert_close(a, b)


def test_attention_gae_does_not_modify_inputs():
    data = segments(20, seed=16)
    copies = [x.clone() for x in data]
    attention_gae(*data, gamma=0.9, lmbda=0.9, beta_ret=10.0)
    attention_gae(*data, gamma=0.9, lmbda=0.9, beta_ret=10.0, topk=3)
    for x, c in zip(data, copies):
        assert torch.equal(x, c)


def test_attention_gae_large_beta_is_finite():
    data = segments(30, seed=17)
    data32 = [x.float() if x.is_floating_point() else x for x in data]
    adv, target = attention_gae(*data32, gamma=0.99, lmbda=0.95, beta_ret=1e4)
    assert torch.isfinite(adv).all() and torch.isfinite(target).all()


@pytest.mark.parametrize("gamma", [0.0, 0.9, 1.0])
def test_segment_returns_matches_reference(gamma):
    g = torch.Generator().manual_seed(0)
    reward = torch.randn(40, generator=g, dtype=torch.float64)
    done = torch.rand(40, generator=g) < 0.2
    expected = ref.segment_returns(reward.tolist(), done.tolist(), gamma)
    torch.testing.assert_close(segment_returns(reward, done, gamma=gamma), torch.tensor(expected, dtype=torch.float64))


@pytest.mark.parametrize("reward, done, gamma, match", [
    (torch.ones(3, 1), torch.zeros(3, dtype=torch.bool), 0.9, "reward must be a flat"),
    (torch.tensor([1.0, float("nan")]), torch.zeros(2, dtype=torch.bool), 0.9, "reward must be a finite"),
    (torch.ones(3), torch.zeros(2, dtype=torch.bool), 0.9, "done has length 2, expected 3"),
    (torch.ones(3), torch.zeros(3, dtype=torch.bool), 1.5, r"gamma must be in \[0, 1\]"),
])
def test_segment_returns_bad_input_raises(reward, done, gamma, match):
    with pytest.raises(ValueError, match=match):
        segment_returns(reward, done, gamma=gamma)


@pytest.mark.parametrize("shape", [(1,), (30,), (4, 25), (2, 3, 7)])
def test_episode_ends_terminated_matches_reference(shape):
    g = torch.Generator().manual_seed(len(shape))
    done = torch.rand(shape, generator=g) < 0.25
    terminated = done & (torch.rand(shape, generator=g) < 0.5)
    rows = (done.reshape(-1, shape[-1]).tolist(), terminated.reshape(-1, shape[-1]).tolist())
    expected = torch.tensor(ref.episode_ends_terminated(*rows)).reshape(shape)
    done_before, terminated_before = done.clone(), terminated.clone()
    got = episode_ends_terminated(done, terminated)
    assert got.dtype == torch.bool and torch.equal(got, expected)
    assert torch.equal(done, done_before) and torch.equal(terminated, terminated_before)


def test_episode_ends_terminated_limit_cases():
    no_done = torch.zeros(2, 5, dtype=torch.bool)
    assert not episode_ends_terminated(no_done, no_done).any()  # no segment ends within its row
    every = torch.ones(6, dtype=torch.bool)
    assert torch.equal(episode_ends_terminated(every, every), every)  # each step ends in a fall
    assert not episode_ends_terminated(every, ~every).any()  # each step ends in a time limit


@pytest.mark.parametrize("done, terminated, match", [
    (torch.zeros(3), torch.zeros(3, dtype=torch.bool), "done must be a bool tensor"),
    (torch.zeros(3, dtype=torch.bool), torch.zeros((), dtype=torch.bool), "terminated must be a bool tensor"),
    (torch.zeros(3, dtype=torch.bool), torch.zeros(4, dtype=torch.bool), "different shapes"),
])
def test_episode_ends_terminated_bad_input_raises(done, terminated, match):
    with pytest.raises(ValueError, match=match):
        episode_ends_terminated(done, terminated)

