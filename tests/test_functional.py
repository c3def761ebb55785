"""torchrl_attention.functional against the slow float64 references in reference.py."""

import math

import pytest
import torch
from torchrl.objectives.value.functional import generalized_advantage_estimate

import reference as ref
from torchrl_attention.functional import (
    attention_gae,
    attention_value,
    attention_weights,
    rbf_kernel,
    episode_ends_terminated,
    segment_returns,
)


def _segments(n, seed, *, d=2, scale=1.0):
    """N transitions in a few trajectories with terminations, truncations and a batch end."""
    g = torch.Generator().manual_seed(seed)
    emb = torch.randn(n + 1, d, generator=g, dtype=torch.float64) * scale
    next_emb = emb[1:].clone()
    emb = emb[:-1].clone()
    done = torch.zeros(n, dtype=torch.bool)
    terminated = torch.zeros(n, dtype=torch.bool)
    done[n // 3] = True  # truncation: next state dangles
    terminated[(2 * n) // 3] = done[(2 * n) // 3] = True  # termination
    done[-1] = True  # end of batch
    # after a segment end the next state is a fresh (reset) state, not emb[i + 1]
    for i in torch.nonzero(done[:-1]).flatten().tolist():
        next_emb[i] = torch.randn(d, generator=g, dtype=torch.float64) * scale
    reward = torch.randn(n, generator=g, dtype=torch.float64)
    value = torch.randn(n, generator=g, dtype=torch.float64)
    next_value = torch.randn(n, generator=g, dtype=torch.float64)
    return emb, next_emb, reward, value, next_value, done, terminated


def _lists(*tensors):
    return [t.tolist() for t in tensors]


def test_rbf_kernel_matches_reference():
    g = torch.Generator().manual_seed(0)
    a, b = torch.randn(5, 3, generator=g, dtype=torch.float64), torch.randn(7, 3, generator=g, dtype=torch.float64)
    got = rbf_kernel(a, b, beta_ker=0.7)
    want = torch.tensor([[ref.kernel(x, y, 0.7) for y in b.tolist()] for x in a.tolist()], dtype=torch.float64)
    torch.testing.assert_close(got, want, rtol=1e-12, atol=0)


@pytest.mark.parametrize("beta", [0.5, 10.0, 100.0, 1e4])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("grad", [False, True])  # the no-grad path (estimator) and the autograd node
def test_attention_value_matches_reference(beta, dtype, grad):
    g = torch.Generator().manual_seed(1)
    q, k = torch.randn(6, 2, generator=g), torch.randn(9, 2, generator=g)
    v = torch.randn(9, generator=g)
    exclude = torch.tensor([0, -1, 3, 8, -1, 2])
    q, k, v = (x.to(dtype).requires_grad_(grad) for x in (q, k, v))
    got = attention_value(q, k, v, beta=beta, beta_ker=1.3, exclude=exclude).detach()
    want = ref.attention_value(q.double().tolist(), k.double().tolist(), v.double().tolist(), beta, 1.3,
                               exclude.tolist())
    assert got.dtype == dtype
    torch.testing.assert_close(got.double(), torch.tensor(want, dtype=torch.float64),
                               rtol=1e-4 if dtype == torch.float32 else 1e-10, atol=1e-5 if dtype == torch.float32 else 1e-12)


def test_attention_value_chunking_is_invisible():
    g = torch.Generator().manual_seed(2)
    q, k, v = torch.randn(50, 3, generator=g), torch.randn(40, 3, generator=g), torch.randn(40, generator=g)
    torch.testing.assert_close(attention_value(q, k, v, beta=10.0, chunk_size=7), attention_value(q, k, v, beta=10.0))


def test_attention_value_gradient_reaches_query_keys_values():
    g = torch.Generator().manual_seed(3)
    q = torch.randn(4, 2, generator=g, dtype=torch.float64, requires_grad=True)
    k = torch.randn(6, 2, generator=g, dtype=torch.float64, requires_grad=True)
    v = torch.randn(6, generator=g, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda q, k, v: attention_value(q, k, v, beta=3.0), (q, k, v))
    exclude = torch.tensor([1, -1, 0, 5])
    assert torch.autograd.gradcheck(lambda q, k, v: attention_value(q, k, v, beta=3.0, exclude=exclude), (q, k, v))
    for beta in (3.0, 100.0):  # attention_weights: plain autograd through the same forward
        assert torch.autograd.gradcheck(
            lambda q, k: attention_weights(q, k, beta=beta, exclude=exclude), (q * 0.1, k * 0.1))


@pytest.mark.parametrize("beta", [100.0, 1e3])  # beta > 87: the row-max shift and the -87 clamp
def test_attention_value_gradcheck_above_the_max_shift_threshold(beta):
    g = torch.Generator().manual_seed(7)
    # kernel values spread over ~0.02 so beta * k spans a few units (gradients neither zero nor saturated)
    scale = 0.1 if beta == 100.0 else 0.03
    q = (torch.randn(4, 2, generator=g, dtype=torch.float64) * scale).requires_grad_()
    k = (torch.randn(6, 2, generator=g, dtype=torch.float64) * scale).requires_grad_()
    v = torch.randn(6, generator=g, dtype=torch.float64, requires_grad=True)
    w = attention_weights(q.detach(), k.detach(), beta=beta)
    assert 0.02 < float(w.max()) < 0.98  # the regime tested is the shifted one, not a one-hot softmax
    assert torch.autograd.gradcheck(lambda q, k, v: attention_value(q, k, v, beta=beta), (q, k, v))
    exclude = torch.tensor([1, -1, 0, 5])
    assert torch.autograd.gradcheck(lambda q, k, v: attention_value(q, k, v, beta=beta, exclude=exclude), (q, k, v))


@pytest.mark.parametrize("grad", [False, True])
def test_attention_value_all_excluded_is_zero_not_nan(grad):
    q = torch.zeros(2, 2, requires_grad=grad)
    out = attention_value(q, torch.zeros(1, 2), torch.ones(1), beta=10.0, exclude=torch.tensor([0, -1]))
    assert out.tolist() == [0.0, 1.0]


@pytest.mark.parametrize("beta", [10.0, 100.0])
def test_attention_value_no_grad_path_equals_autograd_path_and_is_chunk_invariant(beta):
    g = torch.Generator().manual_seed(8)
    q, k = torch.randn(300, 4, generator=g) * 0.4, torch.randn(500, 4, generator=g) * 0.4
    v = torch.randn(500, generator=g) * 10 + 50
    exclude = torch.randint(-1, 500, (300,), generator=g)
    with torch.no_grad():
        fast = attention_value(q, k, v, beta=beta, exclude=exclude)
        chunked = attention_value(q, k, v, beta=beta, exclude=exclude, chunk_size=7)
    node = attention_value(q.requires_grad_(), k, v, beta=beta, exclude=exclude).detach()
    torch.testing.assert_close(fast, node, rtol=2e-5, atol=0)
    torch.testing.assert_close(chunked, fast, rtol=1e-6, atol=0)  # MKL blocks by rows: last-bit changes


def test_attention_weights_rows_sum_to_one():
    g = torch.Generator().manual_seed(4)
    w = attention_weights(torch.randn(8, 3, generator=g) * 5, torch.randn(30, 3, generator=g) * 5, beta=1e4)
    torch.testing.assert_close(w.sum(-1), torch.ones(8))


def test_attention_value_does_not_modify_inputs():
    g = torch.Generator().manual_seed(5)
    q, k, v = torch.randn(4, 2, generator=g), torch.randn(5, 2, generator=g), torch.randn(5, generator=g)
    copies = [x.clone() for x in (q, k, v)]
    attention_value(q, k, v, beta=10.0, exclude=torch.tensor([0, 1, -1, 2]))
    for x, c in zip((q, k, v), copies):
        assert torch.equal(x, c)


@pytest.mark.parametrize("gamma", [0.0, 0.9, 0.99])
@pytest.mark.parametrize("lmbda", [0.0, 0.5, 0.95, 1.0])
@pytest.mark.parametrize("beta_ret", [1.0, 30.0, 100.0])
def test_attention_gae_matches_reference(gamma, lmbda, beta_ret):
    data = _segments(24, seed=int(gamma * 100 + lmbda * 10 + beta_ret))
    adv, target = attention_gae(*data, gamma=gamma, lmbda=lmbda, beta_ret=beta_ret, beta_ker=0.8)
    want_adv, want_target = ref.attention_gae(*_lists(*data), gamma, lmbda, beta_ret, 0.8)
    torch.testing.assert_close(adv, torch.tensor(want_adv, dtype=torch.float64), rtol=1e-6, atol=1e-9)
    torch.testing.assert_close(target, torch.tensor(want_target, dtype=torch.float64), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("solver", ["gmres", "fixed_point", "dense"])
def test_attention_gae_solvers_match_dense_float64(solver):
    data = _segments(300, seed=7, d=3, scale=0.5)
    adv, _, info = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=100.0, solver=solver, return_info=True)
    want, _ = ref.attention_gae(*_lists(*data), 0.99, 0.95, 100.0)
    want = torch.tensor(want, dtype=torch.float64)
    rel = (adv - want).abs().max() / want.abs().max()
    assert rel < 1e-6, (solver, float(rel), info)


def test_attention_gae_float32_close_to_float64():
    data = _segments(200, seed=8, d=3, scale=0.5)
    adv64, _ = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=100.0)
    data32 = [x.float() if x.is_floating_point() else x for x in data]
    adv32, _ = attention_gae(*data32, gamma=0.99, lmbda=0.95, beta_ret=100.0)
    assert adv32.dtype == torch.float32
    assert (adv32.double() - adv64).abs().max() / adv64.abs().max() < 1e-3


@pytest.mark.parametrize("gamma", [0.5, 0.99])
def test_attention_gae_trajectory_recursion_matches_reference(gamma):
    data = _segments(30, seed=9)
    adv, _ = attention_gae(*data, gamma=gamma, lmbda=0.9, beta_ret=20.0, recursion="trajectory")
    want, _ = ref.attention_gae(*_lists(*data), gamma, 0.9, 20.0, recursion="trajectory")
    torch.testing.assert_close(adv, torch.tensor(want, dtype=torch.float64), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("recursion", ["implicit", "trajectory"])
def test_attention_gae_lambda_zero_is_attention_td_error(recursion):
    data = _segments(30, seed=10)
    adv, _ = attention_gae(*data, gamma=0.9, lmbda=0.0, beta_ret=10.0, recursion=recursion)
    emb, next_emb, reward, value, next_value, done, terminated = _lists(*data)
    want = ref.attention_td_error(emb, next_emb, reward, value, next_value, done, terminated, 0.9, 10.0)
    torch.testing.assert_close(adv, torch.tensor(want, dtype=torch.float64), rtol=1e-10, atol=1e-12)


def test_attention_gae_lambda_one_is_attention_returns():
    data = _segments(30, seed=11)
    _, target = attention_gae(*data, gamma=0.9, lmbda=1.0, beta_ret=10.0)
    emb, next_emb, reward, _, next_value, done, terminated = _lists(*data)
    want = ref.attention_returns(emb, next_emb, reward, next_value, done, terminated, 0.9, 10.0)
    torch.testing.assert_close(target, torch.tensor(want, dtype=torch.float64), rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("recursion", ["implicit", "trajectory"])
def test_attention_gae_hard_limit_is_gae(recursion):
    data = _segments(40, seed=12, d=2, scale=3.0)
    adv, _ = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=1e6, recursion=recursion)
    _, _, reward, value, next_value, done, terminated = _lists(*data)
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
    data = list(_segments(20, seed=13))
    terminated = data[6]
    i = int(torch.nonzero(terminated)[0])
    adv, _ = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=10.0)
    assert adv[i] == pytest.approx(float(data[2][i] - data[3][i]))


def test_attention_gae_topk_reports_dropped_mass_and_matches_when_k_covers_all():
    data = _segments(60, seed=14, d=2, scale=0.3)
    dense, _ = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=30.0)
    full, _, info_full = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=30.0, topk=1000, return_info=True)
    torch.testing.assert_close(full, dense, rtol=1e-8, atol=1e-8)
    assert info_full.dropped_mass.abs().max() < 1e-12
    _, _, info = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=30.0, topk=4, chunk_size=7, return_info=True)
    w = ref.soft_transitions(*_lists(data[0], data[1], data[5], data[6], data[3], data[4]), 30.0)[0]
    want = [0.0 if data[6][i] else 1.0 - sum(sorted(row, reverse=True)[:4]) for i, row in enumerate(w)]
    torch.testing.assert_close(info.dropped_mass, torch.tensor(want, dtype=torch.float64), rtol=1e-8, atol=1e-10)
    assert info.dropped_mass.max() > 0.1  # a top-4 cut at beta 30 leaves real mass out


def test_attention_gae_chunking_is_invisible():
    data = _segments(50, seed=15)
    a, _ = attention_gae(*data, gamma=0.9, lmbda=0.9, beta_ret=10.0)
    b, _ = attention_gae(*data, gamma=0.9, lmbda=0.9, beta_ret=10.0, chunk_size=3)
    torch.testing.assert_close(a, b)


def test_attention_gae_does_not_modify_inputs():
    data = _segments(20, seed=16)
    copies = [x.clone() for x in data]
    attention_gae(*data, gamma=0.9, lmbda=0.9, beta_ret=10.0)
    attention_gae(*data, gamma=0.9, lmbda=0.9, beta_ret=10.0, topk=3)
    for x, c in zip(data, copies):
        assert torch.equal(x, c)


def test_attention_gae_large_beta_is_finite():
    data = _segments(30, seed=17)
    data32 = [x.float() if x.is_floating_point() else x for x in data]
    adv, target = attention_gae(*data32, gamma=0.99, lmbda=0.95, beta_ret=1e4)
    assert torch.isfinite(adv).all() and torch.isfinite(target).all()


# ----------------------------------------------------------------------------- bad input


def _kwargs(**over):
    kw = dict(gamma=0.9, lmbda=0.9, beta_ret=10.0)
    kw.update(over)
    return kw


@pytest.mark.parametrize(
    "over, match",
    [
        (dict(gamma=1.5), "gamma"),
        (dict(gamma=-0.1), "gamma"),
        (dict(lmbda=2.0), "lmbda"),
        (dict(beta_ret=0.0), "beta_ret"),
        (dict(beta_ret=-1.0), "beta_ret"),
        (dict(beta_ker=0.0), "beta_ker"),
        (dict(recursion="backward"), "recursion"),
        (dict(solver="lu"), "solver"),
        (dict(topk=0), "topk"),
    ],
)
def test_attention_gae_bad_hyperparameters_raise(over, match):
    with pytest.raises(ValueError, match=match):
        attention_gae(*_segments(5, seed=0), **_kwargs(**over))


@pytest.mark.parametrize(
    "index, bad, match",
    [
        (0, lambda x: x[:-1], "next_embedding"),
        (1, lambda x: x[:, :1], "different embedding dims"),
        (0, lambda x: x.flatten(), "embedding"),
        (2, lambda x: x[:-1], "reward"),
        (2, lambda x: x.unsqueeze(-1), "reward"),
        (3, lambda x: torch.where(x > 0, torch.nan, x), "value"),
        (4, lambda x: x + torch.inf, "next_value"),
        (1, lambda x: x * torch.nan, "next_embedding"),
        (5, lambda x: x[:-1], "done"),
        (6, lambda x: x.float() * 2, "terminated"),
    ],
)
def test_attention_gae_bad_tensors_raise(index, bad, match):
    data = list(_segments(6, seed=0))
    data[index] = bad(data[index])
    with pytest.raises(ValueError, match=match):
        attention_gae(*data, **_kwargs())


def test_attention_gae_empty_raises():
    data = [x[:0] for x in _segments(6, seed=0)]
    with pytest.raises(ValueError, match="empty"):
        attention_gae(*data, **_kwargs())


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: attention_value(torch.zeros(2, 3), torch.zeros(0, 3), torch.zeros(0), beta=1.0), "keys is empty"),
        (lambda: attention_value(torch.zeros(2, 3), torch.zeros(4, 2), torch.zeros(4), beta=1.0), "embedding dims"),
        (lambda: attention_value(torch.zeros(2, 3), torch.zeros(4, 3), torch.zeros(3), beta=1.0), "values"),
        (lambda: attention_value(torch.zeros(2, 3), torch.zeros(4, 3), torch.zeros(4), beta=0.0), "beta"),
        (lambda: attention_value(torch.zeros(3), torch.zeros(4, 3), torch.zeros(4), beta=1.0), "query"),
        (lambda: attention_value(torch.full((2, 3), math.nan), torch.zeros(4, 3), torch.zeros(4), beta=1.0), "query"),
        (lambda: attention_value(torch.zeros(2, 3), torch.zeros(4, 3), torch.zeros(4), beta=1.0,
                                 exclude=torch.tensor([0, 4])), "exclude"),
        (lambda: attention_value(torch.zeros(2, 3), torch.zeros(4, 3), torch.zeros(4), beta=1.0,
                                 exclude=torch.tensor([0.0, 1.0])), "exclude"),
        (lambda: rbf_kernel(torch.zeros(2, 3), torch.zeros(4, 3), beta_ker=-1.0), "beta_ker"),
        (lambda: rbf_kernel(torch.zeros(2, 3), torch.zeros(4, 3, 1)), "b"),
    ],
)
def test_attention_value_bad_input_raises(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def _with(x, index, value):
    x = x.clone()
    x.view(-1)[index] = value
    return x


_Q, _K, _V = torch.zeros(2, 3), torch.zeros(4, 3), torch.zeros(4)
_NONFINITE = " must be a finite floating-point tensor: it contains NaN or inf"  # after a vector's name


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: attention_value(_Q, _with(_K, 1, math.nan), _V, beta=1.0), "keys contains NaN or inf"),
        (lambda: attention_value(_Q, _with(_K, 1, math.inf), _V, beta=1.0), "keys contains NaN or inf"),
        (lambda: attention_value(_with(_Q, 0, -math.inf), _K, _V, beta=1.0), "query contains NaN or inf"),
        (lambda: attention_value(_Q, _K, _with(_V, 2, math.nan), beta=1.0), "values" + _NONFINITE),
        (lambda: attention_value(_Q, _K, _with(_V, 2, -math.inf), beta=1.0), "values" + _NONFINITE),
        (lambda: attention_value(_Q, _K, _V, beta=-1.0), r"beta must be a finite number > 0, got -1.0"),
        (lambda: attention_value(_Q, _K, _V, beta=math.inf), r"beta must be a finite number > 0, got inf"),
        (lambda: attention_value(_Q, _K, _V, beta=1.0, beta_ker=-2.0), r"beta_ker must be a finite number > 0"),
        (lambda: attention_value(_Q.double(), _K, _V, beta=1.0),
         r"query and keys have different dtypes \(torch.float64 and torch.float32\)"),
        (lambda: attention_value(_Q, _K, _V.double(), beta=1.0), "values has dtype torch.float64, keys has torch.float32"),
        (lambda: attention_value(_Q, _K, _V.long(), beta=1.0), "values must be a finite floating-point tensor, got torch.int64"),
        (lambda: rbf_kernel(_Q, _K.double()), "a and b have different dtypes"),
    ],
)
def test_attention_value_nonfinite_negative_beta_or_dtype_mismatch_raises(call, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        call()


@pytest.mark.parametrize(
    "index, bad, message",
    [
        (2, lambda x: _with(x, 0, math.nan), "reward" + _NONFINITE),
        (2, lambda x: _with(x, 3, math.inf), "reward" + _NONFINITE),
        (0, lambda x: _with(x, 0, math.nan), "embedding contains NaN or inf"),
        (0, lambda x: _with(x, 5, math.inf), "embedding contains NaN or inf"),
        (1, lambda x: _with(x, 0, -math.inf), "next_embedding contains NaN or inf"),
        (3, lambda x: _with(x, 1, math.nan), "value" + _NONFINITE),
        (2, lambda x: x.float(), "reward has dtype torch.float32, embedding has torch.float64"),
        (1, lambda x: x.float(), r"embedding and next_embedding have different dtypes \(torch.float64 and torch.float32\)"),
        (4, lambda x: x.float(), "next_value has dtype torch.float32, embedding has torch.float64"),
    ],
)
def test_attention_gae_nonfinite_or_dtype_mismatch_raises(index, bad, message):
    data = list(_segments(6, seed=0))
    data[index] = bad(data[index])
    with pytest.raises(ValueError, match=f"^{message}"):
        attention_gae(*data, **_kwargs())


@pytest.mark.parametrize("beta_ret", [-1.0, -math.inf, math.nan])
def test_attention_gae_negative_or_nan_beta_ret_raises(beta_ret):
    with pytest.raises(ValueError, match="^beta_ret must be a finite number > 0"):
        attention_gae(*_segments(5, seed=0), **_kwargs(beta_ret=beta_ret))


@pytest.mark.parametrize("scale, sparse", [(0.05, False), (4.0, True)])
def test_attention_gae_dense_and_sparse_storage_match_reference(scale, sparse):
    data = _segments(80, seed=18, d=2, scale=scale)
    adv, _, info = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=100.0, return_info=True)
    assert info.sparse is sparse
    want, _ = ref.attention_gae(*_lists(*data), 0.99, 0.95, 100.0)
    want = torch.tensor(want, dtype=torch.float64)
    assert (adv - want).abs().max() / want.abs().max() < 1e-6
    assert info.dropped_mass.max() < 1e-12


def _random_walk(n, d, seed, dtype, jitter=0.0):
    """Trajectories of 50 steps of a random walk (close consecutive states), a quarter terminated."""
    g = torch.Generator().manual_seed(seed)
    steps = torch.randn(n // 50, 51, d, generator=g, dtype=dtype) * 0.15
    steps[:, 0] = torch.randn(n // 50, d, generator=g, dtype=dtype)
    walk = steps.cumsum(1)
    emb, next_emb = walk[:, :-1].reshape(n, d), walk[:, 1:].reshape(n, d).clone()
    next_emb += jitter * torch.randn(n, d, generator=g, dtype=dtype)  # successor no longer exact
    done = torch.zeros(n // 50, 50, dtype=torch.bool)
    done[:, -1] = True
    terminated = torch.zeros_like(done)
    terminated[::4, -1] = True
    return emb, next_emb, done.reshape(n), terminated.reshape(n)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("kernel, jitter, beta_ret", [
    ("rbf", 0.0, 100.0), ("rbf", 0.3, 100.0), ("rbf", 0.0, 3.0), ("rbf", 2.0, 1000.0),
    ("gaussian", 0.0, 100.0), ("gaussian", 0.3, 10.0), ("gaussian", 0.0, 0.3), ("gaussian", 2.0, 1000.0),
])
def test_soft_transitions_bound_first_cut_equals_row_minimum_cut(dtype, kernel, jitter, beta_ret):
    # the exact path cuts each row from an upper bound on its nearest key (the successor's
    # distance) before any row minimum: it must give the very matrix the row-minimum cut gives
    from torchrl_attention.functional.soft_transitions import build_soft_transitions

    emb, next_emb, done, terminated = _random_walk(600, 8, seed=3, dtype=dtype, jitter=jitter)
    dangling = done & ~terminated
    keys = torch.cat([emb, next_emb[dangling]])
    successor = torch.full((600,), -1, dtype=torch.long)
    successor[:-1][~done[:-1]] = torch.arange(1, 600)[~done[:-1]]
    successor[dangling] = torch.arange(600, keys.shape[0])
    args = (next_emb, keys, 600, terminated, beta_ret, 1.0, None, 1e-12, 128)
    plain = build_soft_transitions(*args, kernel=kernel)
    bounded = build_soft_transitions(*args, successor=successor, kernel=kernel)
    torch.testing.assert_close(bounded.dense_transitions(), plain.dense_transitions(), rtol=0, atol=0)
    torch.testing.assert_close(bounded.dense_dangling(), plain.dense_dangling(), rtol=0, atol=0)
    torch.testing.assert_close(bounded.dropped_mass, plain.dropped_mass, rtol=1e-12, atol=0)
    assert torch.isfinite(bounded.dropped_mass).all()


@pytest.mark.parametrize("dense_first", [True, False])
def test_attention_gae_chunks_of_mixed_density_match_reference(dense_first):
    # rows in a tight cluster (every weight matters: dense chunks) and rows spread far apart
    # (sparse chunks) in one call, in small chunks: W' must not depend on which kind came first
    near = _segments(60, seed=21, d=2, scale=0.05)
    far = _segments(60, seed=22, d=2, scale=4.0)
    parts = (near, far) if dense_first else (far, near)
    data = [torch.cat([a, b]) for a, b in zip(*parts)]
    for chunk_size in (16, None):
        adv, _, info = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=100.0, chunk_size=chunk_size,
                                     return_info=True)
        want, _ = ref.attention_gae(*_lists(*data), 0.99, 0.95, 100.0)
        want = torch.tensor(want, dtype=torch.float64)
        assert (adv - want).abs().max() / want.abs().max() < 1e-6, chunk_size
        assert info.residual < 1e-9


@pytest.mark.parametrize("solver", ["gmres", "fixed_point"])
def test_attention_gae_singular_system_raises_instead_of_returning(solver):
    # two states that lead to each other, no termination, gamma * lambda = 1: I - W'_TT is singular
    emb = torch.tensor([[0.0, 0.0], [5.0, 0.0]], dtype=torch.float64)
    data = (emb, emb.flip(0), torch.ones(2, dtype=torch.float64), torch.zeros(2, dtype=torch.float64),
            torch.zeros(2, dtype=torch.float64), torch.zeros(2, dtype=torch.bool), torch.zeros(2, dtype=torch.bool))
    with pytest.raises(RuntimeError, match=f"{solver} did not converge"):
        attention_gae(*data, gamma=1.0, lmbda=1.0, beta_ret=100.0, solver=solver, max_iter=500)
    if solver == "gmres":  # a breakdown, then stagnation: it stops at once, not after max_iter
        with pytest.raises(RuntimeError, match=r"gmres did not converge \(\d of at most 500"):
            attention_gae(*data, gamma=1.0, lmbda=1.0, beta_ret=100.0, solver=solver, max_iter=500)


def test_attention_gae_gmres_returns_nothing_unconverged():
    # max_iter too small for the tolerance: an error, never a silently inaccurate advantage
    data = _segments(120, seed=30, d=2, scale=0.3)
    with pytest.raises(RuntimeError, match="did not converge"):
        attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=10.0, max_iter=2)


@pytest.mark.parametrize("n", [1, 2, 7, 64, 1000])
def test_backward_recurrence_matches_loop(n):
    from torchrl_attention.functional import _backward_recurrence

    g = torch.Generator().manual_seed(n)
    b = torch.randn(n, generator=g, dtype=torch.float64)
    a = torch.rand(n, generator=g, dtype=torch.float64)
    a[torch.rand(n, generator=g) < 0.05] = 0.0  # segment ends
    want, acc = [0.0] * n, 0.0
    for t in range(n - 1, -1, -1):
        acc = b[t].item() + (a[t].item() * acc if t + 1 < n else 0.0)
        want[t] = acc
    torch.testing.assert_close(_backward_recurrence(b, a), torch.tensor(want, dtype=torch.float64),
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("scale, sparse", [(0.05, False), (4.0, True)])
def test_soft_transitions_successor_weight_is_the_successor_entry(scale, sparse):
    from torchrl_attention.functional.soft_transitions import build_soft_transitions

    emb, next_emb, _, _, _, done, terminated = _segments(80, seed=19, d=2, scale=scale)
    dangling = done & ~terminated
    keys = torch.cat([emb, next_emb[dangling]])
    successor = torch.full((80,), -1, dtype=torch.long)
    successor[:-1][~done[:-1]] = torch.arange(1, 80)[~done[:-1]]
    successor[dangling] = torch.arange(80, keys.shape[0])  # dangling keys: not on the diagonal
    w = build_soft_transitions(next_emb, keys, 80, terminated, 100.0, 1.0, None, 1e-15, None, successor=successor)
    assert w.sparse is sparse
    dense = w.dense_transitions()
    on = (successor >= 0) & (successor < 80)
    want = torch.where(on, dense[torch.arange(80), successor.clamp(0, 79)], 0.0)
    torch.testing.assert_close(w.successor_weight, want, rtol=0, atol=0)
    assert (w.successor_weight[on] > (0.5 if sparse else 0.0)).all()  # far apart: the successor carries the row
    assert (w.successor_weight[~on] == 0).all()


def test_attention_gae_gmres_preconditioner_solves_the_hard_limit_at_once():
    # one-hot soft transitions: the successor-diagonal preconditioner is the exact inverse, so
    # GMRES needs one product and the check of its residual (unpreconditioned: one per step of
    # the longest chain)
    data = _segments(200, seed=12, d=2, scale=3.0)
    _, _, info = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=1e6, return_info=True)
    assert info.iterations <= 2 and info.residual < 1e-10, info


def test_attention_value_leave_one_out_at_large_beta():
    # the excluded key is the query itself (kernel 1); the others have kernel 0.5 and 0.4: at
    # beta 1000 the answer is the first of them. A max shift taken over the excluded key too
    # would push both below exp's floor and average them.
    keys = torch.tensor([[0.0], [math.sqrt(math.log(2.0))], [math.sqrt(math.log(2.5))]], dtype=torch.float64)
    values = torch.tensor([9.0, 1.0, 3.0], dtype=torch.float64)
    out = attention_value(keys[:1], keys, values, beta=1000.0, exclude=torch.tensor([0]))
    want = ref.attention_value(keys[:1].tolist(), keys.tolist(), values.tolist(), 1000.0, 1.0, [0])
    torch.testing.assert_close(out, torch.tensor(want, dtype=torch.float64), rtol=1e-10, atol=1e-12)
    assert abs(out.item() - 1.0) < 1e-12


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


def test_attention_gae_workspace_gives_the_same_answer_and_is_not_referenced():
    data = _segments(80, seed=18, d=2, scale=0.05)  # a tight cluster: W' dense
    kw = dict(gamma=0.99, lmbda=0.95, beta_ret=100.0, return_info=True)
    adv, target, info = attention_gae(*data, **kw)
    assert not info.sparse
    n_keys = 80 + int((data[5] & ~data[6]).sum())
    for size in (80 * n_keys, 80 * n_keys + 100, 10):  # exact, larger, too small (ignored)
        workspace = torch.full((size,), float("nan"), dtype=torch.float64)
        got_adv, got_target, _ = attention_gae(*data, workspace=workspace, **kw)
        assert torch.equal(got_adv, adv) and torch.equal(got_target, target)
        workspace.fill_(float("nan"))
        assert torch.isfinite(got_adv).all()


@pytest.mark.parametrize("workspace", [torch.zeros(10, 10, dtype=torch.float64), torch.zeros(100), [0.0] * 100])
def test_attention_gae_bad_workspace_raises(workspace):
    with pytest.raises(ValueError, match="^workspace must be a 1-D tensor"):
        attention_gae(*_segments(5, seed=0), **_kwargs(), workspace=workspace)
