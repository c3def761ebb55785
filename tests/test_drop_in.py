"""docs/drop_in.md is true: every argument of TorchRL's GAE is listed, and AttentionGAE does with each
what the table says (honoured, without effect, refused with the reason, or as GAE)."""
import inspect
import re
from pathlib import Path

import pytest
import torch
from torchrl.objectives.value import GAE

from pipeline import collect, make_actor, make_env, make_mlp_critic, with_targets
from torchrl_attention import AttentionGAE, AttentionMemory

DOC = Path(__file__).resolve().parents[1] / "docs" / "drop_in.md"
_ROW = re.compile(r"^\| `(?P<arg>\w+)` \| (?P<kind>[^|]+?) \| (?P<what>[^|]+) \|$")
ROWS = {m["arg"]: (m["kind"], m["what"]) for m in map(_ROW.match, DOC.read_text().splitlines()) if m}
KINDS = {arg: kind for arg, (kind, _) in ROWS.items()}


@pytest.fixture(scope="module")
def setup():
    env = make_env()
    actor = make_actor(env)
    batch = collect(env, actor, 60)
    memory = AttentionMemory(100)
    memory.extend(with_targets(collect(env, actor, 30)))
    return make_mlp_critic(env), memory, batch


def _estimate(setup, **kwargs):
    critic, memory, batch = setup
    base = dict(gamma=0.99, lmbda=0.95, value_network=critic, memory=memory)
    return AttentionGAE(**{**base, **kwargs})(batch.clone())


def test_every_gae_argument_is_in_the_table():
    gae_args = [name for name in inspect.signature(GAE.__init__).parameters if name != "self"]
    assert sorted(ROWS) == sorted(gae_args)
    assert set(KINDS.values()) == {"honoured", "no effect", "refused unless `False`", "refused unless `None`",
                                   "as `GAE`"}


# a value other than the default for each argument without effect: the result is the default's
NO_EFFECT = {"device": "cpu", "vectorized": False, "shifted": True, "deactivate_vmap": True, "value_chunk_size": 4,
             "num_chunks": 2, "num_chunk": 3, "value_chunk_dim": 1, "shifted_budget": 2}


@pytest.mark.parametrize("arg", sorted(a for a, k in KINDS.items() if k == "no effect"))
def test_an_argument_without_effect_is_taken_and_changes_nothing(setup, arg):
    default = _estimate(setup)
    taken = _estimate(setup, **{arg: NO_EFFECT[arg]})
    for key in ("advantage", "value_target", "state_value"):
        torch.testing.assert_close(taken[key], default[key], rtol=0, atol=0)


@pytest.mark.parametrize("arg, value", [("value_chunk_size", 0), ("shifted_budget", 0)])
def test_an_argument_without_effect_is_still_checked_as_gae_checks_it(setup, arg, value):
    with pytest.raises(ValueError) as ours:
        AttentionGAE(gamma=0.99, lmbda=0.95, value_network=setup[0], **{arg: value})
    with pytest.raises(ValueError) as stock:
        GAE(gamma=0.99, lmbda=0.95, value_network=setup[0], **{arg: value})
    assert str(ours.value) == str(stock.value)


REFUSED = {"differentiable": True, "skip_existing": True, "auto_reset_env": True, "group_key": "agents"}


@pytest.mark.parametrize("arg", sorted(a for a, k in KINDS.items() if k.startswith("refused")))
def test_a_refused_argument_is_named_with_the_reason_and_its_default_is_taken(setup, arg):
    default = "False" if "`False`" in KINDS[arg] else "None"
    _estimate(setup, **{arg: eval(default)})  # GAE's default is taken
    with pytest.raises(ValueError, match=rf"^{arg}={REFUSED[arg]!r} cannot hold here: ") as err:
        _estimate(setup, **{arg: REFUSED[arg]})
    unquoted = str.maketrans("", "", "`'\"")  # the table's reason is the message's, but for quotes
    assert str(err.value).split(": ", 1)[1].translate(unquoted) == ROWS[arg][1].translate(unquoted)


@pytest.mark.parametrize("arg", sorted(a for a, k in KINDS.items() if k == "as `GAE`"))
def test_a_deprecated_key_argument_is_refused_as_gae_refuses_it(setup, arg):
    with pytest.raises(RuntimeError) as ours:
        AttentionGAE(gamma=0.99, lmbda=0.95, value_network=setup[0], **{arg: "x"})
    with pytest.raises(RuntimeError) as stock:
        GAE(gamma=0.99, lmbda=0.95, value_network=setup[0], **{arg: "x"})
    assert str(ours.value) == str(stock.value) and "set_keys" in str(ours.value)


def test_honoured_gamma_and_lmbda_change_the_advantages_as_numbers_or_0_dim_tensors(setup):
    base = _estimate(setup)["advantage"]
    for arg, value in (("gamma", 0.9), ("lmbda", 0.5)):
        changed = _estimate(setup, **{arg: value})["advantage"]
        assert not torch.allclose(changed, base)
        torch.testing.assert_close(_estimate(setup, **{arg: torch.tensor(value)})["advantage"], changed)


def test_honoured_value_network_is_required_and_values_the_states(setup):
    critic, _, batch = setup
    out = _estimate(setup)
    with torch.no_grad():
        torch.testing.assert_close(out["state_value"], critic(batch.clone())["state_value"])
    with pytest.raises(ValueError, match="^value_network is required"):
        _estimate(setup, value_network=None)


def test_honoured_average_gae_normalises_the_batch_advantages(setup):
    adv = _estimate(setup, average_gae=True)["advantage"]
    assert abs(adv.mean().item()) < 1e-5 and abs(adv.std().item() - 1.0) < 1e-4
    assert not torch.allclose(adv, _estimate(setup)["advantage"])


def test_honoured_time_dim_is_the_last_batch_dim(setup):
    critic, memory, batch = setup
    rows = torch.stack([batch[:30], batch[30:]])  # [2, 30]: two rows, time last
    estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, memory=memory, time_dim=-1)
    torch.testing.assert_close(estimator(rows.clone())["advantage"],
                               AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic,
                                            memory=memory)(rows.clone())["advantage"], rtol=0, atol=0)
    with pytest.raises(ValueError, match=r"^time_dim must be None or -1 \(time is the last batch dim\), got 0"):
        AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, time_dim=0)
