"""Tests for torchrl_attention.memory.checks: what the memory accepts, and the ValueError naming the key
of a batch it refuses (nothing is stored then)."""
import re

import pytest
import torch

from builders import assert_holds, transitions
from torchrl_attention.memory import AttentionMemory


@pytest.mark.parametrize(
    "key",
    ["observation", ("next", "observation"), ("next", "reward"), ("next", "done"),
     ("next", "terminated"), "value_target"],
)
def test_extend_rejects_missing_key(key):
    memory = AttentionMemory(4)
    with pytest.raises(ValueError, match=f"missing the key {key!r}".replace("(", r"\(").replace(")", r"\)")):
        memory.extend(transitions(torch.arange(0, 3)).exclude(key))
    assert len(memory) == 0


def test_extend_rejects_other_observation_shape():
    memory = AttentionMemory(4)
    memory.extend(transitions(torch.arange(0, 3)))
    wider = transitions(torch.arange(3, 5))
    wider["observation"] = torch.zeros(2, 3)
    wider["next", "observation"] = torch.zeros(2, 3)
    with pytest.raises(ValueError, match=r"'observation' has per-transition shape \(3,\)"):
        memory.extend(wider)
    assert_holds(memory, [0, 1, 2])


def test_extend_rejects_other_observation_dtype():
    memory = AttentionMemory(4)
    memory.extend(transitions(torch.arange(0, 3)))
    with pytest.raises(ValueError, match="'observation' .*torch.float64"):
        memory.extend(transitions(torch.arange(3, 5), dtype=torch.float64))
    assert_holds(memory, [0, 1, 2])


def test_extend_rejects_other_done_dtype():
    memory = AttentionMemory(4)
    memory.extend(transitions(torch.arange(0, 3)))
    batch = transitions(torch.arange(3, 5))
    batch["next", "done"] = batch["next", "done"].float()
    with pytest.raises(ValueError, match=r"\('next', 'done'\).*torch.float32"):
        memory.extend(batch)


def test_extend_rejects_next_observation_unlike_observation():
    batch = transitions(torch.arange(0, 3))
    batch["next", "observation"] = torch.zeros(3, 5)
    with pytest.raises(ValueError, match=r"\('next', 'observation'\)"):
        AttentionMemory(4).extend(batch)


def test_extend_rejects_reward_without_trailing_dim():
    batch = transitions(torch.arange(0, 3))
    batch["next", "reward"] = batch["next", "reward"].squeeze(-1)
    with pytest.raises(ValueError, match=r"\('next', 'reward'\) must have a trailing \[\.\.\., 1\]"):
        AttentionMemory(4).extend(batch)


def test_extend_rejects_non_tensordict():
    with pytest.raises(ValueError, match="tensordict must be a TensorDictBase"):
        AttentionMemory(4).extend({"observation": torch.zeros(3, 2)})


@pytest.mark.parametrize("key", ["observation", ("next", "observation"), ("next", "reward"), "value_target"])
def test_memory_extend_nonfinite_raises_and_stores_nothing(key):
    memory = AttentionMemory(10)
    batch = transitions(torch.arange(4))
    batch.get(key).view(-1)[1] = float("nan")
    with pytest.raises(ValueError, match=rf"^{re.escape(repr(key))} contains NaN or inf"):
        memory.extend(batch)
    assert len(memory) == 0


# ----------------------------------------------------------------- the checks on their own, without a memory
def test_stored_keys_are_the_six_keys_in_order_under_the_given_names():
    from torchrl_attention.memory.checks import _AcceptedKeys, _stored_keys

    assert _stored_keys(_AcceptedKeys()) == (
        "observation", ("next", "observation"), ("next", "reward"), ("next", "done"), ("next", "terminated"),
        "value_target")
    nested = _stored_keys(_AcceptedKeys(observation=("agent", "obs"), reward=("r",), value_target="vt"))
    assert nested == (("agent", "obs"), ("next", "agent", "obs"), ("next", "r"), ("next", "done"),
                      ("next", "terminated"), "vt")  # nested keys stay flat tuples; ("r",) is "r"


@pytest.mark.parametrize("names", [{"done": "terminated"}, {"value_target": "observation"},
                                   {"value_target": "keep_on_eviction"}])
def test_stored_keys_must_be_distinct_and_not_the_writers_flag(names):
    from torchrl_attention.memory.checks import _AcceptedKeys, _stored_keys

    with pytest.raises(ValueError, match=r"^the memory keys must be distinct \(and not 'keep_on_eviction'\)"):
        _stored_keys(_AcceptedKeys(**names))


def test_check_key_unravels_a_nested_key_and_names_the_argument():
    from torchrl_attention.memory.checks import _check_key

    assert _check_key("keys", ("next", ("obs",))) == ("next", "obs")
    assert _check_key("keys", ("obs",)) == "obs"
    for bad in (3, None, 2.5, ("next", 3), ("obs", None), (), ""):  # tensordict reads the tuples as ()
        with pytest.raises(ValueError, match="^observation_key must be a str or a tuple of str"):
            _check_key("observation_key", bad)


def test_checked_batch_selects_the_stored_keys_and_flattens_row_major():
    from torchrl.data import LazyTensorStorage

    from torchrl_attention.memory.checks import _AcceptedKeys, _checked_batch, _stored_keys

    keys = _stored_keys(_AcceptedKeys())
    batch = transitions(torch.arange(6).reshape(2, 3))
    selected, flat = _checked_batch(batch, keys, LazyTensorStorage(10))
    assert selected.batch_size == (2, 3) and flat.batch_size == (6,)
    assert set(selected.keys(True, True)) == set(keys)  # "action" is left out
    assert flat["observation"][:, 0].tolist() == [0, 1, 2, 3, 4, 5]  # env 0's steps, then env 1's
    assert "action" in batch.keys()  # the input is not modified


def test_checked_batch_holds_a_batch_to_what_the_storage_holds():
    from torchrl.data import LazyTensorStorage

    from torchrl_attention.memory.checks import _AcceptedKeys, _checked_batch, _stored_keys

    keys = _stored_keys(_AcceptedKeys())
    storage = LazyTensorStorage(10)
    _checked_batch(transitions(torch.arange(3), dtype=torch.float64), keys, storage)  # empty: any dtype is fine
    storage.set(torch.arange(3), transitions(torch.arange(3)).select(*keys))
    _checked_batch(transitions(torch.arange(3, 5)), keys, storage)  # as stored: fine
    doubled = transitions(torch.arange(3, 5))
    doubled["value_target"] = doubled["value_target"].double()
    with pytest.raises(ValueError, match=r"^'value_target' has per-transition shape \(1,\) and dtype torch.float64, "
                                         r"but the memory stores shape \(1,\) and dtype torch.float32"):
        _checked_batch(doubled, keys, storage)
