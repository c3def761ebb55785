"""``validate=`` and ``torch.compile``: the value checks can be turned off (and are off while compiling), the
critic's step and the dense soft-transition rows compile as one graph each, and ``compile=true`` reaches
the critic of a training run.

Compiling costs seconds: the graph-break checks use the ``aot_eager`` backend (Dynamo's capture and
AOTAutograd's forward and backward graphs, no code generation); one test runs the default (inductor).
"""
import functools
import math
import tempfile
from pathlib import Path

import pytest
import torch
import torch._dynamo
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.modules import ValueOperator

from configs import compose_config
from torchrl_attention import AttentionGAE, AttentionMemory, AttentionValueOperator, make_encoder
from torchrl_attention.critic import critic_step
from torchrl_attention.functional import (attention_gae, attention_value, attention_weights, calibrate_beta,
                                          calibrate_beta_ret, calibrate_beta_shared, rbf_kernel, segment_returns)
from torchrl_attention.functional.soft_transitions import _dense_rows
from torchrl_attention.training.config import validate_config

ROOT = Path(__file__).resolve().parents[1]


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
    "calibrate_beta": (lambda **kw: calibrate_beta(_nan_at(_Q), _K, effective_keys=2.0, **kw), "query contains NaN"),
    "calibrate_beta_shared": (lambda **kw: calibrate_beta_shared(_nan_at(_Q), _K, effective_keys=2.0, **kw),
                              "query contains NaN"),
    "calibrate_beta_ret": (lambda **kw: calibrate_beta_ret(_E, _nan_at(_E), _DONE, _NO, effective_keys=2.0, **kw),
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


def _critic(**kwargs):
    torch.manual_seed(0)
    memory = AttentionMemory(capacity=32)
    n = 20
    memory.extend(TensorDict({"observation": torch.randn(n, 3), "value_target": torch.randn(n, 1),
                              "next": {"observation": torch.randn(n, 3), "reward": torch.randn(n, 1),
                                       "done": torch.zeros(n, 1, dtype=torch.bool),
                                       "terminated": torch.zeros(n, 1, dtype=torch.bool)}}, batch_size=[n]))
    return AttentionValueOperator(make_encoder(3, embed_dim=4), memory, **kwargs)


def test_critic_validate_false_lets_a_nan_observation_through():
    td = TensorDict({"observation": _nan_at(torch.randn(4, 3))}, batch_size=[4])
    with pytest.raises(ValueError, match="query contains NaN or inf"):
        _critic()(td.clone())
    value = _critic(validate=False)(td.clone())["state_value"]
    assert value[0].isnan().all() and value[1:].isfinite().all()


def test_estimator_validate_false_lets_a_nan_reward_through():
    n = 6
    batch = TensorDict({"observation": torch.randn(n, 3),
                        "next": {"observation": torch.randn(n, 3), "reward": _nan_at(torch.ones(n, 1)),
                                 "done": torch.zeros(n, 1, dtype=torch.bool),
                                 "terminated": torch.zeros(n, 1, dtype=torch.bool)}}, batch_size=[n])
    mlp = ValueOperator(torch.nn.Linear(3, 1), in_keys=["observation"])
    with pytest.raises(ValueError, match="reward must be a finite"):
        AttentionGAE(gamma=0.9, lmbda=0.5, value_network=mlp, recursion="trajectory")(batch.clone())
    out = AttentionGAE(gamma=0.9, lmbda=0.5, value_network=mlp, recursion="trajectory", validate=False)(batch.clone())
    assert out["advantage"][0].isnan().all()


@pytest.mark.parametrize("kwargs", [{"validate": "no"}, {"compile": 1}])
def test_critic_validate_and_compile_must_be_bools(kwargs):
    with pytest.raises(ValueError, match=f"{next(iter(kwargs))} must be a bool"):
        _critic(**kwargs)


def test_critic_compile_refuses_target_keys():
    with pytest.raises(ValueError, match="compile and target_keys exclude each other"):
        _critic(compile=True, target_keys=4.0)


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


# Dynamo reads .grad of each tensor it is given (a learned beta is exp(log_beta), no leaf) and hides torch's
# warning about it by replacing warnings.showwarning, which an "error" filter never calls
@pytest.mark.filterwarnings("ignore:The .grad attribute of a Tensor that is not a leaf Tensor:UserWarning")
@pytest.mark.parametrize("kernel, learned", [("rbf", False), ("gaussian", True)])
def test_critic_step_compiles_to_one_graph_with_its_backward(kernel, learned):
    """The encoder over queries and keys, the attention (its hand-written backward included): one graph, no
    break, with the value checks on (skipped while tracing) or off; values and gradients are the eager step's."""
    torch.manual_seed(0)
    encoder = make_encoder(5, embed_dim=4)
    obs, stored, values = torch.randn(8, 5), torch.randn(30, 5), torch.randn(30)
    log_beta = torch.tensor(math.log(3.0), requires_grad=True)
    beta = (lambda: log_beta.exp()) if learned else (lambda: 3.0)
    for validate in (True, False):
        assert _breaks(critic_step, encoder, obs, stored, values, beta(), kernel=kernel, validate=validate) == (1, 0)

    def value_and_grads(step):
        encoder.zero_grad(set_to_none=True)
        log_beta.grad = None
        value = step(encoder, obs, stored, values, beta(), kernel=kernel, validate=False)
        value.square().sum().backward()
        grads = [p.grad for p in encoder.parameters()] + ([log_beta.grad] if learned else [])
        return value.detach(), grads

    torch._dynamo.reset()
    compiled = torch.compile(critic_step, fullgraph=True, backend="aot_eager")
    (value, grads), (want, want_grads) = value_and_grads(compiled), value_and_grads(critic_step)
    torch.testing.assert_close(value, want)
    for grad, want_grad in zip(grads, want_grads, strict=True):
        torch.testing.assert_close(grad, want_grad)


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


def test_critic_compile_runs_the_calls_with_gradient_through_the_compiled_step():
    """``compile=True``: :attr:`step` is ``torch.compile(critic_step)`` (inductor, the default backend); the
    loss's calls (with gradient) run it and match the eager critic, calls without gradient run eagerly."""
    torch._dynamo.reset()
    compiled, eager = _critic(compile=True, memory_sample=12), _critic(memory_sample=12)
    assert eager.step is critic_step
    assert compiled.step is not critic_step and compiled.step._torchdynamo_orig_callable is critic_step
    compiled.encoder.load_state_dict(eager.encoder.state_dict())
    td = TensorDict({"observation": torch.randn(6, 3)}, batch_size=[6])
    for critic in (compiled, eager):
        torch.manual_seed(1)  # the same memory_sample draw
        critic(td.clone())["state_value"].square().sum().backward()
    torch.testing.assert_close(compiled.encoder[0].weight.grad, eager.encoder[0].weight.grad, rtol=1e-4, atol=1e-6)

    calls = []
    compiled.step = lambda *args, **kwargs: calls.append(1) or critic_step(*args, **kwargs)
    compiled(td.clone())
    with torch.no_grad():
        compiled(td.clone())
    assert len(calls) == 1


# ------------------------------------------------------------------ the training option


def test_config_compile_is_a_bool_for_the_attention_critic():
    cfg = compose_config("compile=true")
    validate_config(cfg)
    assert cfg.variant.critic.compile is True and compose_config().variant.critic.compile is False
    validate_config(compose_config("variant=att_critic", "compile=true"))
    with pytest.raises(ValueError, match="variant 'ppo' has none"):
        validate_config(compose_config("variant=ppo", "compile=true"))
    validate_config(compose_config("variant=ppo"))
    with pytest.raises(ValueError, match="exclude each other: the calibration is no part of the compiled step"):
        validate_config(compose_config("compile=true", "critic_temperature=calibrated"))
    bad = compose_config()
    OmegaConf.set_struct(bad, False)
    bad.variant.critic.compile = "yes"
    with pytest.raises(ValueError, match="variant.critic.compile='yes' must be true or false"):
        validate_config(bad)


BASE = ["total_frames=128", "frames_per_batch=64", "num_envs=4", "obs_norm_warmup=32", "memory_capacity=128",
        "eval_every=0", "eval_episodes=1", "checkpoint_every=0", "logger=none", "progress=none",
        "optim.epochs=1", "optim.minibatch_size=32", "variant=att_ppo"]


def test_train_compile_true_trains_with_the_compiled_critic_step(monkeypatch):
    """A two-iteration run with ``compile=true``: make_agent's critic holds the compiled step, and the second
    iteration's minibatch steps (the first has no memory yet) ran it as one graph. The backend is swapped for
    ``aot_eager`` (inductor's build of the same graphs is the test above's)."""
    from torchrl_attention.training.agent import make_agent

    monkeypatch.setattr(torch, "compile", functools.partial(torch.compile, backend="aot_eager"))
    agent = make_agent(compose_config(*BASE, "compile=true"))
    try:
        assert agent.critic.step._torchdynamo_orig_callable is critic_step
    finally:
        agent.close()
    agent = make_agent(compose_config(*BASE))
    assert agent.critic.step is critic_step
    agent.close()

    from torchrl_attention import app
    torch._dynamo.reset()
    counters = torch._dynamo.utils.counters
    counters.clear()
    validate_args = torch.distributions.Distribution._validate_args  # train() turns the checks off
    with tempfile.TemporaryDirectory() as tmp:
        app.train(compose_config(*BASE, "compile=true"), Path(tmp))
        rows = (Path(tmp) / "metrics.csv").read_text().splitlines()
    torch.distributions.Distribution.set_default_validate_args(validate_args)
    assert len(rows) == 3  # a header and two iterations
    assert counters["stats"]["unique_graphs"] >= 1 and not counters["graph_break"]
