"""Tests for torchrl_attention.memory.sampler: KeySampler, the keys a sampled softmax attends over."""
import pytest
import torch

from builders import episodes
from torchrl_attention.memory import AttentionMemory


def test_memory_sampler_draws_what_randperm_draws():
    from torchrl_attention.memory import KeySampler

    sampler = KeySampler()
    for n, k in ((10, 3), (40, 16), (5, 5), (3, 8)):
        torch.manual_seed(n)
        drawn = sampler.positions(n, k)
        torch.manual_seed(n)
        assert torch.equal(drawn, torch.randperm(n)[:k])
    memory = AttentionMemory(6, terminal_capacity=4)  # the reserve is read first: positions follow read order
    ids = torch.arange(20)
    memory.extend(episodes(ids, ids % 4 == 3, ids % 8 == 7))
    assert memory.terminal_len > 0
    torch.manual_seed(4)
    sampled = memory.sample(5)
    torch.manual_seed(4)
    assert (sampled == memory.read()[torch.randperm(len(memory))[:5]]).all()
    assert isinstance(memory.sampler, KeySampler)
    with pytest.raises(ValueError, match="the memory is empty"):
        AttentionMemory(4).sample(2)


# ----------------------------------------------------------------- the sampler on its own, without a memory
def _sampled_buffer(capacity, reserve_capacity, n):
    """A replay buffer of the memory's writer and sampler, holding rows ``x = 0 .. n - 1`` (every third flagged)."""
    from tensordict import TensorDict
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_attention.memory import KeySampler, TerminalReserveWriter

    writer = TerminalReserveWriter(capacity, reserve_capacity)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(capacity + reserve_capacity), writer=writer,
                                    sampler=KeySampler(writer))
    ids = torch.arange(n)
    buffer.extend(TensorDict({"x": ids, "keep_on_eviction": ids % 3 == 0}, batch_size=[n]))
    return writer, buffer


def test_sampler_sample_maps_positions_through_the_writers_read_order():
    writer, buffer = _sampled_buffer(5, 3, 12)
    assert writer.reserve_index.numel() > 0  # the read order is not the storage's: the reserve comes first
    held = buffer.storage[writer.read_index()]["x"]
    for k in (1, 4, 8, 20):
        torch.manual_seed(k)
        slots, info = buffer.sampler.sample(buffer.storage, k)
        torch.manual_seed(k)
        positions = torch.randperm(len(writer))[:k]
        assert info == {} and torch.equal(slots, writer.read_index()[positions])
        torch.manual_seed(k)
        assert torch.equal(buffer.sample(k)["x"], held[positions])


def test_sampler_draws_on_the_generator_the_buffer_gives_it():
    writer, buffer = _sampled_buffer(6, 0, 6)
    buffer.set_rng(torch.Generator().manual_seed(7))
    torch.manual_seed(0)
    drawn = buffer.sampler.positions(10, 4)
    assert torch.equal(drawn, torch.randperm(10, generator=torch.Generator().manual_seed(7))[:4])
    torch.manual_seed(0)
    assert not torch.equal(drawn, torch.randperm(10)[:4])  # not the global generator's draw


def test_sampler_of_an_empty_writer_refuses_to_sample():
    from torchrl_attention.memory import KeySampler, TerminalReserveWriter

    with pytest.raises(ValueError, match="^the memory is empty: there is nothing to sample"):
        KeySampler(TerminalReserveWriter(3)).sample(None, 2)


def test_sampler_keeps_no_state(tmp_path):
    writer, buffer = _sampled_buffer(4, 2, 6)
    assert buffer.sampler.state_dict() == {}
    buffer.sampler.load_state_dict({})
    buffer.sampler.dumps(tmp_path)
    buffer.sampler.loads(tmp_path)
    assert list(tmp_path.iterdir()) == []  # nothing written: there is nothing to restore
    torch.manual_seed(1)
    before = buffer.sample(3)["x"]
    torch.manual_seed(1)
    assert torch.equal(buffer.sample(3)["x"], before)  # a draw depends on the generator only
