"""torchrl_attention.memory.RecentBatches: the last K batches, whole and oldest first, through a checkpoint."""
import pytest
import torch
from tensordict import TensorDict

from torchrl_attention import RecentBatches


def _batch(i, envs=2, steps=3):
    return TensorDict({"observation": torch.full((envs, steps, 1), float(i)), "extra": torch.zeros(envs, steps),
                       "next": {"reward": torch.full((envs, steps, 1), float(i))}}, [envs, steps])


def test_keeps_the_last_batches_oldest_first_and_only_its_keys():
    recent = RecentBatches(3, keys=["observation", ("next", "reward")])
    seen = []
    for i in range(7):
        recent.extend(_batch(i))
        seen.append(recent.read()["observation"][:, 0, 0, 0].tolist())
    assert seen == [[0.0], [0.0, 1.0], [0.0, 1.0, 2.0], [1.0, 2.0, 3.0], [2.0, 3.0, 4.0], [3.0, 4.0, 5.0], [4.0, 5.0, 6.0]]
    read = recent.read()
    assert read.batch_size == (3, 2, 3) and "extra" not in read.keys() and len(recent) == 3


def test_a_read_is_a_copy_and_a_write_copies():
    recent = RecentBatches(2, keys=["observation"])
    batch = _batch(1)
    recent.extend(batch)
    batch["observation"] += 5.0
    read = recent.read()
    read["observation"] += 7.0
    assert recent.read()["observation"].unique().tolist() == [1.0]


def test_state_dict_round_trip_keeps_content_and_order():
    recent = RecentBatches(2, keys=["observation"])
    for i in range(5):
        recent.extend(_batch(i))
    restored = RecentBatches(2, keys=["observation"])
    restored.load_state_dict(recent.state_dict())
    assert torch.equal(restored.read()["observation"], recent.read()["observation"])
    recent.extend(_batch(9)), restored.extend(_batch(9))
    assert torch.equal(restored.read()["observation"], recent.read()["observation"])
    with pytest.raises(ValueError, match="keeps 2 batches"):
        RecentBatches(3, keys=["observation"]).load_state_dict(recent.state_dict())
    with pytest.raises(ValueError, match="keys"):
        RecentBatches(2, keys=["extra"]).load_state_dict(recent.state_dict())


@pytest.mark.parametrize("call, match", [
    (lambda: RecentBatches(0), "batches"),
    (lambda: RecentBatches(True), "batches"),
    (lambda: RecentBatches(2, keys=[]), "keys"),
    (lambda: RecentBatches(2, keys=["nope"]).extend(_batch(0)), "missing the key 'nope'"),
    (lambda: RecentBatches(2).extend(_batch(0).to_dict()), "TensorDictBase"),
])
def test_bad_inputs(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_a_batch_of_another_shape_is_refused():
    recent = RecentBatches(2, keys=["observation"])
    recent.extend(_batch(0))
    with pytest.raises(ValueError, match="batch size"):
        recent.extend(_batch(1, steps=4))
    assert RecentBatches(1).read().batch_size == (0,)
