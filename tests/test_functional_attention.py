"""torchrl_attention.functional.attention (rbf_kernel, attention_weights, attention_value) against the slow float64
references in reference.py."""

import math

import pytest
import torch

import reference as ref
from torchrl_attention.functional import attention_value, attention_weights, rbf_kernel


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

