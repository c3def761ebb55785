"""torchrl_attention.functional.checks: bad input to attention_value, rbf_kernel and attention_gae raises one
ValueError naming the argument."""

import math

import pytest
import torch

from builders import segments
from torchrl_attention.functional import attention_gae, attention_value, rbf_kernel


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
        attention_gae(*segments(5, seed=0), **_kwargs(**over))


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
    data = list(segments(6, seed=0))
    data[index] = bad(data[index])
    with pytest.raises(ValueError, match=match):
        attention_gae(*data, **_kwargs())


def test_attention_gae_empty_raises():
    data = [x[:0] for x in segments(6, seed=0)]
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
    data = list(segments(6, seed=0))
    data[index] = bad(data[index])
    with pytest.raises(ValueError, match=f"^{message}"):
        attention_gae(*data, **_kwargs())


@pytest.mark.parametrize("beta_ret", [-1.0, -math.inf, math.nan])
def test_attention_gae_negative_or_nan_beta_ret_raises(beta_ret):
    with pytest.raises(ValueError, match="^beta_ret must be a finite number > 0"):
        attention_gae(*segments(5, seed=0), **_kwargs(beta_ret=beta_ret))


@pytest.mark.parametrize("workspace", [torch.zeros(10, 10, dtype=torch.float64), torch.zeros(100), [0.0] * 100])
def test_attention_gae_bad_workspace_raises(workspace):
    with pytest.raises(ValueError, match="^workspace must be a 1-D tensor"):
        attention_gae(*segments(5, seed=0), **_kwargs(), workspace=workspace)

