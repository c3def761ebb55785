"""The temperatures in torchrl_attention.functional (docs/temperatures.md): a tensor beta (learned, with its
gradient), the gaussian kernel (critic and attention-GAE), per-row beta and its calibration; against the
float64 references in reference.py."""

import pytest
import torch

import reference as ref
from builders import as_lists, random_walk, segments  # the attention-GAE data builders
from torchrl_attention.functional import (attention_gae, attention_value, attention_weights, calibrate_beta,
                                          calibrate_beta_ret, calibrate_beta_shared, strided_rows,
                                          effective_keys)
from torchrl_attention.training.subnormals import SubnormalCounter


def _data(m=6, n=9, d=2, *, seed=1, scale=1.0, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    q, k = torch.randn(m, d, generator=g) * scale, torch.randn(n, d, generator=g) * scale
    return q.to(dtype), k.to(dtype), torch.randn(n, generator=g).to(dtype)


_EXCLUDE = torch.tensor([0, -1, 3, 8, -1, 2])


def _close(got, want, dtype):
    torch.testing.assert_close(got.detach().double(), torch.tensor(want, dtype=torch.float64),
                               rtol=1e-4 if dtype == torch.float32 else 1e-10,
                               atol=1e-5 if dtype == torch.float32 else 1e-12)


@pytest.mark.parametrize("beta", [0.05, 1.0, 10.0, 100.0])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("grad", [False, True])  # the no-grad path (estimator) and the autograd node
def test_attention_value_gaussian_matches_reference(beta, dtype, grad):
    q, k, v = (x.requires_grad_(grad) for x in _data(dtype=dtype))
    got = attention_value(q, k, v, beta=beta, beta_ker=1.3, exclude=_EXCLUDE, kernel="gaussian")
    want = ref.attention_value(q.double().tolist(), k.double().tolist(), v.double().tolist(), beta, 1.3,
                               _EXCLUDE.tolist(), kernel="gaussian")
    assert got.dtype == dtype
    _close(got, want, dtype)


@pytest.mark.parametrize("kernel", ["rbf", "gaussian"])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("grad", [False, True])
def test_attention_value_per_row_beta_matches_reference(kernel, dtype, grad):
    q, k, v = (x.requires_grad_(grad) for x in _data(dtype=dtype))
    beta = torch.tensor([0.3, 3.0, 30.0, 70.0, 300.0, 10.0], dtype=dtype)  # both sides of 64
    got = attention_value(q, k, v, beta=beta, beta_ker=0.8, exclude=_EXCLUDE, kernel=kernel, chunk_size=4)
    want = ref.attention_value(q.double().tolist(), k.double().tolist(), v.double().tolist(), beta.tolist(), 0.8,
                               _EXCLUDE.tolist(), kernel=kernel)
    _close(got, want, dtype)


@pytest.mark.parametrize("kernel", ["rbf", "gaussian"])
@pytest.mark.parametrize("beta", [3.0, 63.0, 64.0, 65.0, 100.0])  # the rbf's row-max shift starts above 64
def test_attention_value_tensor_beta_matches_reference_and_its_derivative(kernel, beta):
    q, k, v = _data(scale=0.1 if kernel == "rbf" else 0.3)
    b = torch.tensor(beta, dtype=torch.float64, requires_grad=True)
    out = attention_value(q, k, v, beta=b, beta_ker=1.3, exclude=_EXCLUDE, kernel=kernel)
    args = (q.tolist(), k.tolist(), v.tolist(), beta, 1.3, _EXCLUDE.tolist(), kernel)
    _close(out, ref.attention_value(*args), torch.float64)
    (grad,) = torch.autograd.grad(out.sum(), b)
    torch.testing.assert_close(grad, torch.tensor(sum(ref.attention_value_beta_derivative(*args)),
                                                  dtype=torch.float64), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("kernel", ["rbf", "gaussian"])
@pytest.mark.parametrize("beta", [3.0, 100.0])
@pytest.mark.parametrize("exclude", [None, torch.tensor([1, -1, 0, 5])])
def test_attention_value_gradcheck_with_tensor_beta(kernel, beta, exclude):
    g = torch.Generator().manual_seed(7)
    # rbf above 64: kernel values spread over ~0.02, so beta * k spans a few units (not a one-hot softmax)
    scale = {"rbf": 0.1 if beta == 100.0 else 1.0, "gaussian": 0.1 if beta == 100.0 else 0.5}[kernel]
    q = (torch.randn(4, 2, generator=g, dtype=torch.float64) * scale).requires_grad_()
    k = (torch.randn(6, 2, generator=g, dtype=torch.float64) * scale).requires_grad_()
    v = torch.randn(6, generator=g, dtype=torch.float64, requires_grad=True)
    b = torch.tensor(beta, dtype=torch.float64, requires_grad=True)
    w = attention_weights(q.detach(), k.detach(), beta=beta, kernel=kernel)
    assert 0.02 < float(w.max()) < 0.98
    assert torch.autograd.gradcheck(
        lambda q, k, v, b: attention_value(q, k, v, beta=b, exclude=exclude, kernel=kernel), (q, k, v, b))
    assert torch.autograd.gradcheck(lambda b: attention_value(q.detach(), k.detach(), v.detach(), beta=b,
                                                              exclude=exclude, kernel=kernel), (b,))
    # attention_weights: plain autograd through the same forward
    assert torch.autograd.gradcheck(lambda q, b: attention_weights(q, k.detach(), beta=b, exclude=exclude,
                                                                   kernel=kernel), (q, b))


@pytest.mark.parametrize("beta", [3.0, 100.0])
def test_attention_value_gaussian_gradcheck(beta):
    g = torch.Generator().manual_seed(5)
    q = (torch.randn(4, 3, generator=g, dtype=torch.float64) * 0.3).requires_grad_()
    k = (torch.randn(7, 3, generator=g, dtype=torch.float64) * 0.3).requires_grad_()
    v = torch.randn(7, generator=g, dtype=torch.float64, requires_grad=True)
    for exclude in (None, torch.tensor([1, -1, 0, 6])):
        assert torch.autograd.gradcheck(
            lambda q, k, v: attention_value(q, k, v, beta=beta / 30, beta_ker=30.0, exclude=exclude,
                                            kernel="gaussian"), (q, k, v))


def test_attention_value_tensor_beta_across_64_is_continuous():
    """A learned beta crossing 64 (where the float path starts its row-max shift) moves V and dV/dbeta smoothly."""
    q, k, v = _data(scale=0.1)
    outs, grads = [], []
    for beta in (63.999, 64.0, 64.001):
        b = torch.tensor(beta, dtype=torch.float64, requires_grad=True)
        out = attention_value(q, k, v, beta=b)
        outs.append(out.detach())
        grads.append(torch.autograd.grad(out.sum(), b)[0])
        torch.testing.assert_close(outs[-1], attention_value(q, k, v, beta=beta), rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(outs[0], outs[2], rtol=0, atol=1e-3 * float(grads[1].abs()) + 1e-9)
    torch.testing.assert_close(grads[0], grads[2], rtol=1e-3, atol=1e-9)


@pytest.mark.parametrize("beta", [10.0, 100.0])
def test_attention_value_tensor_beta_equals_the_float_path(beta):
    q, k, v = _data(40, 30, 3, dtype=torch.float32)
    q.requires_grad_()
    want = attention_value(q, k, v, beta=beta)
    b = torch.tensor(beta, requires_grad=True)
    torch.testing.assert_close(attention_value(q, k, v, beta=b), want, rtol=1e-6, atol=1e-6)
    (gq_float,) = torch.autograd.grad(want.sum(), q)
    (gq_tensor,) = torch.autograd.grad(attention_value(q, k, v, beta=b).sum(), q)
    torch.testing.assert_close(gq_tensor, gq_float, rtol=1e-5, atol=1e-6)
    with torch.no_grad():  # no gradient recorded: the float path itself, bit for bit
        assert torch.equal(attention_value(q, k, v, beta=b), attention_value(q, k, v, beta=beta))


def test_attention_value_gaussian_no_grad_path_equals_autograd_path_and_is_chunk_invariant():
    g = torch.Generator().manual_seed(8)
    q, k = torch.randn(300, 4, generator=g) * 0.4, torch.randn(500, 4, generator=g) * 0.4
    v = torch.randn(500, generator=g) * 10 + 50
    exclude = torch.randint(-1, 500, (300,), generator=g)
    for beta in (1.0, 30.0):
        with torch.no_grad():
            fast = attention_value(q, k, v, beta=beta, exclude=exclude, kernel="gaussian")
            chunked = attention_value(q, k, v, beta=beta, exclude=exclude, chunk_size=7, kernel="gaussian")
        node = attention_value(q.clone().requires_grad_(), k, v, beta=beta, exclude=exclude,
                               kernel="gaussian").detach()
        torch.testing.assert_close(fast, node, rtol=2e-5, atol=0)
        torch.testing.assert_close(chunked, fast, rtol=1e-6, atol=0)


def test_attention_weights_gaussian_is_not_capped_by_beta():
    """rbf logits lie in [0, beta]: at beta = 1 the farthest key keeps weight >= e^-1 of the nearest's;
    the gaussian's logits -beta * d^2 have no such floor."""
    q, k = torch.zeros(1, 1), torch.tensor([[0.0], [3.0]])
    rbf = attention_weights(q, k, beta=1.0)
    gaussian = attention_weights(q, k, beta=1.0, kernel="gaussian")
    assert float(rbf[0, 1] / rbf[0, 0]) >= torch.e ** -1
    torch.testing.assert_close(gaussian[0, 1] / gaussian[0, 0], torch.tensor(torch.e ** -9))
    torch.testing.assert_close(gaussian.sum(-1), torch.ones(1))


@pytest.mark.parametrize("grad", [False, True])
def test_attention_value_gaussian_all_excluded_is_zero_not_nan(grad):
    q = torch.zeros(2, 2, requires_grad=grad)
    out = attention_value(q, torch.zeros(1, 2), torch.ones(1), beta=10.0, exclude=torch.tensor([0, -1]),
                          kernel="gaussian")
    assert out.tolist() == [0.0, 1.0]


def test_attention_value_gaussian_and_tensor_beta_give_no_subnormal():
    g = torch.Generator().manual_seed(0)
    keys = torch.randn(300, 4, generator=g) * 6.0
    query = (keys[:64] + 0.1 * torch.randn(64, 4, generator=g)).requires_grad_()
    keys.requires_grad_()
    values = torch.randn(300, generator=g)
    for kernel, beta in (("gaussian", 1.0), ("gaussian", 100.0), ("rbf", torch.tensor(10.0, requires_grad=True)),
                         ("rbf", torch.tensor(100.0, requires_grad=True)),
                         ("gaussian", torch.tensor(3.0, requires_grad=True))):
        with SubnormalCounter() as counter:
            out = attention_value(query, keys, values, beta=beta, kernel=kernel)
            out.square().sum().backward()
            with torch.no_grad():
                attention_value(query, keys, values, beta=beta, kernel=kernel)
                attention_value(query, keys, values, beta=torch.full((64,), 50.0), kernel=kernel)
        assert counter.total == 0, (kernel, beta, counter.counts)


_Q, _K, _V = torch.zeros(2, 3), torch.zeros(4, 3), torch.zeros(4)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: attention_value(_Q, _K, _V, beta=1.0, kernel="laplace"),
         r"kernel must be one of \['rbf', 'gaussian'\], got 'laplace'"),
        (lambda: attention_weights(_Q, _K, beta=1.0, kernel=None), "kernel must be one of"),
        (lambda: attention_value(_Q, _K, _V, beta=torch.ones(3)),
         r"beta must be a number, a 0-dim tensor or a \[2\] tensor, got shape \(3,\)"),
        (lambda: attention_value(_Q, _K, _V, beta=torch.ones(2, 1)), "beta must be a number, a 0-dim tensor"),
        (lambda: attention_value(_Q, _K, _V, beta=torch.tensor(1.0, dtype=torch.float64)),
         "beta has dtype torch.float64, query has torch.float32"),
        (lambda: attention_value(_Q, _K, _V, beta=torch.tensor([1.0, -1.0])), r"beta must be finite and > 0"),
        (lambda: attention_value(_Q, _K, _V, beta=torch.tensor(float("nan"))), r"beta must be finite and > 0"),
    ],
)
def test_attention_value_bad_kernel_or_tensor_beta_raises(call, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        call()


@pytest.mark.parametrize("kernel", ["rbf", "gaussian"])
@pytest.mark.parametrize("target", [1.5, 3.0, 6.0])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_calibrate_beta_matches_reference_and_hits_the_target(kernel, target, dtype):
    q, k, _ = _data(6, 12, 2, seed=3, scale=0.4 if kernel == "rbf" else 1.0, dtype=dtype)
    exclude = torch.tensor([0, -1, 3, 11, -1, 2])
    beta = calibrate_beta(q, k, effective_keys=target, beta_ker=1.3, kernel=kernel, exclude=exclude, chunk_size=4)
    want = ref.calibrate_beta(q.double().tolist(), k.double().tolist(), target, 1.3, kernel, exclude.tolist())
    assert beta.dtype == dtype and not beta.requires_grad
    torch.testing.assert_close(beta.double(), torch.tensor(want, dtype=torch.float64),
                               rtol=1e-3 if dtype == torch.float32 else 1e-6, atol=0)
    w = attention_weights(q.double(), k.double(), beta=beta.double(), beta_ker=1.3, kernel=kernel, exclude=exclude)
    torch.testing.assert_close(effective_keys(w), torch.full((6,), target, dtype=torch.float64),
                               rtol=1e-4 if dtype == torch.float32 else 1e-6, atol=0)


def test_calibrate_beta_out_of_reach_ends_at_the_bracket_and_is_subnormal_free():
    q, k = torch.zeros(3, 2), torch.tensor([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    # row 0: 4 keys cannot give 9 (lower end); row 1: two tied nearest keys cannot give 1.2 (upper end)
    beta = calibrate_beta(q, k, effective_keys=9.0, beta_range=(0.01, 1e3))
    torch.testing.assert_close(beta, torch.full((3,), 0.01), rtol=1e-6, atol=0)
    beta = calibrate_beta(q, k, effective_keys=1.2, beta_range=(0.01, 1e3), kernel="gaussian")
    torch.testing.assert_close(beta, torch.full((3,), 1e3), rtol=1e-6, atol=0)
    g = torch.Generator().manual_seed(0)
    keys = torch.randn(300, 4, generator=g) * 6.0
    query = keys[:64] + 0.1 * torch.randn(64, 4, generator=g)
    for kernel in ("rbf", "gaussian"):
        with SubnormalCounter() as counter:
            beta = calibrate_beta(query, keys, effective_keys=20.0, kernel=kernel)
            attention_value(query.requires_grad_(), keys, torch.randn(300, generator=g), beta=beta,
                            kernel=kernel).sum().backward()
        assert counter.total == 0, (kernel, counter.counts)
        query = query.detach()


def test_attention_value_per_row_beta_gradcheck():
    g = torch.Generator().manual_seed(9)
    q = (torch.randn(4, 2, generator=g, dtype=torch.float64) * 0.5).requires_grad_()
    k = (torch.randn(6, 2, generator=g, dtype=torch.float64) * 0.5).requires_grad_()
    v = torch.randn(6, generator=g, dtype=torch.float64, requires_grad=True)
    beta = torch.tensor([0.5, 3.0, 70.0, 10.0], dtype=torch.float64)
    for kernel in ("rbf", "gaussian"):
        assert torch.autograd.gradcheck(lambda q, k, v: attention_value(
            q, k, v, beta=beta / (10.0 if kernel == "gaussian" else 1.0), kernel=kernel,
            exclude=torch.tensor([1, -1, 0, 5])), (q, k, v))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"effective_keys": 0.5}, "effective_keys must be a number >= 1, got 0.5"),
        ({"effective_keys": True}, "effective_keys must be a number >= 1, got True"),
        ({"effective_keys": 3.0, "beta_range": (1.0, 0.5)}, r"beta_range must be \(low, high\) with 0 < low < high < inf"),
        ({"effective_keys": 3.0, "steps": 0}, "steps must be a positive int, got 0"),
        ({"effective_keys": 3.0, "kernel": "laplace"}, "kernel must be one of"),
    ],
)
def test_calibrate_beta_bad_input_raises(kwargs, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        calibrate_beta(_Q, _K, **kwargs)


# --------------------------------------------------------------------------- attention-GAE's gaussian kernel

def _relative_error(got, want):
    want = torch.tensor(want, dtype=torch.float64)
    return float((got - want).abs().max() / want.abs().max())


@pytest.mark.parametrize("gamma, lmbda", [(0.0, 0.95), (0.9, 0.0), (0.99, 0.5), (0.99, 1.0)])
@pytest.mark.parametrize("beta_ret", [0.3, 3.0, 30.0])
@pytest.mark.parametrize("recursion", ["implicit", "trajectory"])
def test_attention_gae_gaussian_matches_reference(gamma, lmbda, beta_ret, recursion):
    data = segments(12, seed=4)
    adv, target = attention_gae(*data, gamma=gamma, lmbda=lmbda, beta_ret=beta_ret, beta_ker=0.7, recursion=recursion,
                                kernel="gaussian")
    want_adv, want_target = ref.attention_gae(*as_lists(*data), gamma, lmbda, beta_ret, 0.7, recursion, kernel="gaussian")
    torch.testing.assert_close(adv, torch.tensor(want_adv, dtype=torch.float64), rtol=1e-8, atol=1e-10)
    torch.testing.assert_close(target, torch.tensor(want_target, dtype=torch.float64), rtol=1e-8, atol=1e-10)
    rbf, _ = attention_gae(*data, gamma=gamma, lmbda=lmbda, beta_ret=beta_ret, beta_ker=0.7, recursion=recursion)
    assert gamma == 0.0 or not torch.allclose(adv, rbf)


@pytest.mark.parametrize("scale, sparse", [(0.3, False), (4.0, True)])
@pytest.mark.parametrize("chunk_size", [16, None])
def test_attention_gae_gaussian_dense_sparse_and_mixed_chunks_match_reference(scale, sparse, chunk_size):
    data = segments(80, seed=18, d=2, scale=scale)
    adv, _, info = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=30.0, kernel="gaussian",
                                 chunk_size=chunk_size, return_info=True)
    assert info.sparse is sparse and info.dropped_mass.max() < 1e-12
    assert _relative_error(adv, ref.attention_gae(*as_lists(*data), 0.99, 0.95, 30.0, kernel="gaussian")[0]) < 1e-6
    near, far = segments(60, seed=21, d=2, scale=0.3), segments(60, seed=22, d=2, scale=4.0)
    for parts in ((near, far), (far, near)):  # dense chunks and sparse chunks in one call, either first
        mixed = [torch.cat([a, b]) for a, b in zip(*parts)]
        adv = attention_gae(*mixed, gamma=0.99, lmbda=0.95, beta_ret=30.0, kernel="gaussian",
                            chunk_size=chunk_size)[0]
        assert _relative_error(adv, ref.attention_gae(*as_lists(*mixed), 0.99, 0.95, 30.0, kernel="gaussian")[0]) < 1e-6


def test_attention_gae_gaussian_topk_reports_dropped_mass_and_matches_when_k_covers_all():
    data = segments(30, seed=6, d=2)
    exact = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=3.0, kernel="gaussian")[0]
    full, _, info = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=3.0, kernel="gaussian", topk=40,
                                  return_info=True)
    torch.testing.assert_close(full, exact, rtol=1e-8, atol=1e-10)
    assert info.dropped_mass.max() < 1e-12
    cut, _, info = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=3.0, kernel="gaussian", topk=3,
                                 return_info=True)
    assert info.dropped_mass.max() > 1e-3 and not torch.allclose(cut, exact)


@pytest.mark.parametrize("recursion", ["implicit", "trajectory"])
def test_attention_gae_gaussian_hard_limit_is_gae(recursion):
    data = segments(40, seed=12, d=2, scale=3.0)
    adv, _ = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=1e4, kernel="gaussian", recursion=recursion)
    _, _, reward, value, next_value, done, terminated = as_lists(*data)
    # the true next value of a non-dangling transition is the value of the next transition's state
    next_true = [value[i + 1] if (not done[i] and i + 1 < len(value)) else next_value[i] for i in range(len(value))]
    want = ref.gae(reward, value, next_true, done, terminated, 0.99, 0.95)
    torch.testing.assert_close(adv, torch.tensor(want, dtype=torch.float64), rtol=1e-8, atol=1e-8)


def test_attention_gae_bad_kernel_raises():
    with pytest.raises(ValueError, match=r"^kernel must be one of \['rbf', 'gaussian'\], got 'laplace'"):
        attention_gae(*segments(5, seed=0), gamma=0.99, lmbda=0.95, beta_ret=3.0, kernel="laplace")


# --------------------------------------------------------------------------- one shared beta (beta_ret)

@pytest.mark.parametrize("kernel", ["rbf", "gaussian"])
@pytest.mark.parametrize("target", [1.5, 4.0])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("max_rows", [4, 512])  # a strided subset of the 10 rows, and all of them
def test_calibrate_beta_shared_matches_reference(kernel, target, dtype, max_rows):
    q, k, _ = _data(10, 14, 2, seed=5, scale=0.4 if kernel == "rbf" else 1.0, dtype=dtype)
    got = calibrate_beta_shared(q, k, effective_keys=target, beta_ker=1.3, kernel=kernel, max_rows=max_rows)
    want = ref.calibrate_beta_shared(q.double().tolist(), k.double().tolist(), target, 1.3, kernel, max_rows)
    assert got.shape == () and got.dtype == dtype and not got.requires_grad
    torch.testing.assert_close(got.double(), torch.tensor(want, dtype=torch.float64),
                               rtol=1e-3 if dtype == torch.float32 else 1e-6, atol=0)
    # the geometric mean, not the arithmetic one: the per-row betas differ enough to tell them apart
    per_row = calibrate_beta(q, k, effective_keys=target, beta_ker=1.3, kernel=kernel)[strided_rows(10, max_rows)]
    assert not torch.isclose(got, per_row.mean(), rtol=1e-2)


def test_strided_rows_is_evenly_strided_and_all_rows_when_few():
    assert strided_rows(10, 4).tolist() == [0, 2, 5, 7]
    assert strided_rows(4, 4).tolist() == [0, 1, 2, 3] and strided_rows(0, 4).tolist() == []
    rows = strided_rows(8000, 512)
    assert rows.dtype == torch.int64 and rows.shape == (512,) and rows[0] == 0 and rows[-1] == 7984
    gaps = rows.diff()
    assert set(gaps.tolist()) == {15, 16} and torch.equal(rows, strided_rows(8000, 512))  # 8000/512 = 15.625


def test_calibrate_beta_shared_reads_only_the_strided_rows():
    q, k, _ = _data(10, 14, 2, seed=5, scale=0.4)
    base = calibrate_beta_shared(q, k, effective_keys=3.0, max_rows=4)
    unread, read = q.clone(), q.clone()
    unread[[1, 3, 4, 6, 8, 9]] += 5.0  # rows outside [0, 2, 5, 7]: not read
    read[5] += 5.0
    assert torch.equal(calibrate_beta_shared(unread, k, effective_keys=3.0, max_rows=4), base)
    assert not torch.isclose(calibrate_beta_shared(read, k, effective_keys=3.0, max_rows=4), base)


@pytest.mark.parametrize("kernel", ["rbf", "gaussian"])
@pytest.mark.parametrize("max_rows", [5, 512])
def test_calibrate_beta_ret_matches_reference_over_the_soft_transitions(kernel, max_rows):
    emb, next_emb, _, _, _, done, terminated = segments(24, seed=7, scale=0.5)
    assert (done & ~terminated).sum() >= 2 and terminated.any()  # dangling keys and a terminated row
    got = calibrate_beta_ret(emb, next_emb, done, terminated, effective_keys=3.0, beta_ker=0.7, kernel=kernel,
                             max_rows=max_rows)
    want = ref.calibrate_beta_ret(*as_lists(emb, next_emb, done, terminated), 3.0, 0.7, kernel, max_rows)
    torch.testing.assert_close(got, torch.tensor(want, dtype=torch.float64), rtol=1e-6, atol=0)
    # the keys are attention_gae's: without the dangling keys (or with the terminated row) it differs
    no_dangling = ref.calibrate_beta_ret(*as_lists(emb, next_emb, torch.zeros_like(done), terminated), 3.0, 0.7,
                                         kernel, max_rows)
    assert abs(no_dangling / want - 1) > 1e-3


def test_calibrate_beta_ret_target_one_is_the_hard_limit_and_all_terminated_is_none():
    emb, next_emb, done, terminated = random_walk(200, 4, seed=2, dtype=torch.float64)
    keys = torch.cat([emb, next_emb[done & ~terminated]])

    def n_eff(beta):
        return effective_keys(attention_weights(next_emb[~terminated], keys, beta=float(beta), kernel="gaussian"))

    # n_eff -> 1: the typical row of W' is one-hot on its successor (distance 0), the hard-transition limit
    sharp = calibrate_beta_ret(emb, next_emb, done, terminated, effective_keys=1.0 + 1e-9, kernel="gaussian")
    assert float(n_eff(sharp).median()) < 1.0 + 1e-8
    soft = calibrate_beta_ret(emb, next_emb, done, terminated, effective_keys=8.0, kernel="gaussian")
    assert soft < sharp / 10 and 6.0 < float(n_eff(soft).log().mean().exp()) < 10.0  # about the target
    everything = torch.ones(200, dtype=torch.bool)
    assert calibrate_beta_ret(emb, next_emb, everything, everything, effective_keys=8.0) is None


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: calibrate_beta_shared(_Q[:0], _K, effective_keys=3.0), "query is empty"),
        (lambda: calibrate_beta_shared(_Q, _K, effective_keys=3.0, max_rows=0), "max_rows must be a positive int, got 0"),
        (lambda: calibrate_beta_shared(_Q, _K, effective_keys=0.5), "effective_keys must be a number >= 1, got 0.5"),
        (lambda: calibrate_beta_ret(_K, _K[:3], torch.zeros(4, dtype=torch.bool), torch.zeros(4, dtype=torch.bool),
                                    effective_keys=3.0), "next_embedding has length 3, expected 4"),
        (lambda: calibrate_beta_ret(_K, _K, torch.zeros(3, dtype=torch.bool), torch.zeros(4, dtype=torch.bool),
                                    effective_keys=3.0), "done has length 3, expected 4"),
        (lambda: strided_rows(10, 0), "max_rows must be a positive int, got 0"),
    ],
)
def test_calibrate_beta_shared_bad_input_raises(call, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        call()


def _calibrations():
    """Each calibration on one data set, as a call that takes the keyword arguments."""
    q, k, _ = _data()
    done = torch.tensor([False] * 8 + [True])
    return {"calibrate_beta": lambda **kw: calibrate_beta(q, k, **kw),
            "calibrate_beta_shared": lambda **kw: calibrate_beta_shared(q, k, max_rows=4, **kw),
            "calibrate_beta_ret": lambda **kw: calibrate_beta_ret(k, k + 0.25, done, torch.zeros_like(done), **kw)}


@pytest.mark.parametrize("name", ["calibrate_beta", "calibrate_beta_shared", "calibrate_beta_ret"])
def test_calibrate_beta_target_keys_is_a_deprecated_alias_of_effective_keys_bit_for_bit(name):
    call = _calibrations()[name]
    want = call(effective_keys=3.0)
    with pytest.warns(DeprecationWarning) as record:
        got = call(target_keys=3.0)
    assert [str(w.message) for w in record] == [
        f"{name}(target_keys=...) is deprecated: the keyword is effective_keys (the same number)"]
    assert record[0].filename == __file__  # the caller's line, not the package's
    assert torch.equal(got, want)
    with pytest.warns(DeprecationWarning), pytest.raises(ValueError, match="^effective_keys must be a number >= 1"):
        call(target_keys=0.5)


@pytest.mark.parametrize("name", ["calibrate_beta", "calibrate_beta_shared", "calibrate_beta_ret"])
def test_calibrate_beta_effective_keys_and_target_keys_together_or_neither_raise(name):
    call = _calibrations()[name]
    with pytest.raises(ValueError, match=r"^effective_keys and target_keys are one argument \(target_keys is its "
                                         r"older name\): give effective_keys alone$"):
        call(effective_keys=3.0, target_keys=3.0)
    with pytest.raises(TypeError, match=rf"^{name}\(\) missing the keyword argument 'effective_keys'$"):
        call()
