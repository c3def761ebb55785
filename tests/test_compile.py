"""``validate=``: the value checks of the functional kernels can be turned off, and are off while
``torch.compile`` traces; the dense soft-transition rows compile as one graph.

Compiling costs seconds: the graph-break checks use the ``aot_eager`` backend (Dynamo's capture and
AOTAutograd's forward and backward graphs, no code generation).
"""
import math

import pytest
import torch
import torch._dynamo

from torchrl_attention import make_encoder
from torchrl_attention.functional import (attention_gae, attention_value, attention_weights, calibrate_beta,
                                          calibrate_beta_ret, calibrate_beta_shared, rbf_kernel, segment_returns)
from torchrl_attention.functional.soft_transitions import _dense_rows


def _nan_at(x, row=0):
    x = x.clone()
    x[row] = math.nan
    return x


_Q, _K, _V = torch.randn(3, 2), torch.randn(5, 2), torch.randn(5)
_E = torch.randn(6, 2)
_DONE = torch.tensor([False] * 5 + [True])
_NO = torch.zeros(6, dtype=torch.bool)
_GAE = dict(gamma=0.9, lmbda=0.5, beta_ret=10.0, recursion="trajectory")  # no solver: NaN flows to the output

#: (call, error without validate=False): each reads a bad value, checked by default
CHECKED = {
    "rbf_kernel": (lambda **kw: rbf_kernel(_nan_at(_Q), _K, **kw), "a contains NaN or inf"),
    "attention_weights": (lambda **kw: attention_weights(_Q, _nan_at(_K), beta=1.0, **kw), "keys contains NaN"),
    "attention_weights beta": (lambda **kw: attention_weights(_Q, _K, beta=torch.tensor(-1.0), **kw),
                               r"beta must be finite and > 0"),
    "attention_value": (lambda **kw: attention_value(_Q, _K, _nan_at(_V), beta=1.0, **kw), "values must be a finite"),
    "attention_value grad": (lambda **kw: attention_value(_nan_at(_Q).requires_grad_(), _K, _V, beta=1.0, **kw),
                             "query contains NaN"),
    "calibrate_beta": (lambda **kw: calibrate_beta(_nan_at(_Q), _K, target_keys=2.0, **kw), "query contains NaN"),
    "calibrate_beta_shared": (lambda **kw: calibrate_beta_shared(_nan_at(_Q), _K, target_keys=2.0, **kw),
                              "query contains NaN"),
    "calibrate_beta_ret": (lambda **kw: calibrate_beta_ret(_E, _nan_at(_E), _DONE, _NO, target_keys=2.0, **kw),
                           "next_embedding contains NaN"),
    "segment_returns": (lambda **kw: segment_returns(_nan_at(torch.ones(6)), _DONE, gamma=0.9, **kw),
                        "reward must be a finite"),
    "attention_gae": (lambda **kw: attention_gae(_E, _E + 0.1, _nan_at(torch.ones(6)), torch.zeros(6), torch.zeros(6),
                                                 _DONE, _NO, **_GAE, **kw), "reward must be a finite"),
    "attention_gae done": (lambda **kw: attention_gae(_E, _E + 0.1, torch.ones(6), torch.zeros(6), torch.zeros(6),
                                                      _DONE.float() * 2, _NO, **_GAE, **kw),
                           r"done must be boolean \(or 0/1\)"),
}


@pytest.mark.parametrize("name", CHECKED)
def test_validate_false_skips_the_value_checks(name):
    call, error = CHECKED[name]
    with pytest.raises(ValueError, match=error):
        call()
    with pytest.raises(ValueError, match=error):
        call(validate=True)
    call(validate=False)  # computed (NaN in, NaN out): no check read the values


def test_validate_false_keeps_the_shape_checks():
    with pytest.raises(ValueError, match=r"query must have shape \[N, d\]"):
        attention_value(torch.zeros(3), _K, _V, beta=1.0, validate=False)
    with pytest.raises(ValueError, match="values has length 4, expected 5"):
        attention_value(_Q, _K, _V[:4], beta=1.0, validate=False)


def test_validate_false_gives_the_checked_answer_on_good_inputs():
    for validate in (True, False):
        assert torch.equal(attention_value(_Q, _K, _V, beta=3.0, validate=validate),
                           attention_value(_Q, _K, _V, beta=3.0))


# ------------------------------------------------------------------ graphs


def _breaks(fn, *args, **kwargs):
    explained = torch._dynamo.explain(fn)(*args, **kwargs)
    return explained.graph_count, explained.graph_break_count


def test_value_checks_are_skipped_while_compiling():
    """A NaN that the eager call refuses goes through a compiled one: no check reads a value in a graph."""
    compiled = torch.compile(attention_value, fullgraph=True, backend="aot_eager")
    query = _nan_at(_Q)
    with pytest.raises(ValueError, match="query contains NaN"):
        attention_value(query, _K, _V, beta=1.0)
    assert compiled(query, _K, _V, beta=1.0)[0].isnan()


def test_encoder_under_vmap_compiles_to_one_graph():
    """While compiling, the encoder still sees vmap's batching (and runs layer by layer, as in eager)."""
    encoder = make_encoder(3, embed_dim=4)
    x = torch.randn(2, 5, 3)

    def batched(x):
        return torch.vmap(encoder)(x)

    torch.testing.assert_close(torch.compile(batched, fullgraph=True, backend="aot_eager")(x), batched(x))


@pytest.mark.parametrize("kernel", ["rbf", "gaussian"])
def test_dense_soft_transition_rows_compile_to_one_graph(kernel):
    """attention-GAE's graph-shaped kernel: a chunk of dense rows of W' from its squared distances (in
    place). The rest of attention_gae is not one graph: the sparse rows' sizes depend on the data
    (nonzero, boolean indexing) and GMRES and the backward recurrence stop on values (float(), .any())."""
    torch.manual_seed(0)
    d2 = torch.rand(16, 40) * 4
    assert _breaks(_dense_rows, d2.clone(), 100.0, 1.0, kernel) == (1, 0)
    compiled = torch.compile(_dense_rows, fullgraph=True, backend="aot_eager")
    got, want = d2.clone(), d2.clone()
    compiled(got, 100.0, 1.0, kernel)
    _dense_rows(want, 100.0, 1.0, kernel)
    torch.testing.assert_close(got, want)
    torch.testing.assert_close(got.sum(-1), torch.ones(16))
