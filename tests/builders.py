"""Builders of torchrl_attention.functional test data, shared by the tests/test_functional_*.py files: flat
float tensors of transitions (``segments``, ``random_walk``) and their lists for reference.py (``as_lists``).

And of the memory's, shared by the tests/test_memory*.py files: tensordicts of transitions that carry their
id (``transitions``, ``episodes``) and the check of what a memory reads back (``assert_holds``)."""

import torch
from tensordict import TensorDict


def segments(n, seed, *, d=2, scale=1.0):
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


def as_lists(*tensors):
    """Each tensor as nested Python lists, the float64 references' input."""
    return [t.tolist() for t in tensors]


def random_walk(n, d, seed, dtype, jitter=0.0):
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


# ------------------------------------------------------------------------------------------------ memory
def transitions(ids: torch.Tensor, dtype=torch.float32) -> TensorDict:
    """Transitions whose content is a function of their id; any batch shape.

    Each carries its id in the observation, so the content and order of a memory's read can be checked
    exactly: observation = [id, -id], next observation = observation + 0.5, reward = 2 * id,
    done = (id % 3 == 0), terminated = (id % 6 == 0), value_target = -id (and an "action" the memory
    does not store)."""
    ids = ids.to(dtype)
    obs = torch.stack([ids, -ids], dim=-1)
    return TensorDict(
        {
            "observation": obs,
            "action": torch.zeros(*ids.shape, 1, dtype=dtype),
            "value_target": -ids.unsqueeze(-1),
            "next": {
                "observation": obs + 0.5,
                "reward": 2 * ids.unsqueeze(-1),
                "done": (ids.long() % 3 == 0).unsqueeze(-1),
                "terminated": (ids.long() % 6 == 0).unsqueeze(-1),
            },
        },
        batch_size=ids.shape,
    )


def episodes(ids: torch.Tensor, done: torch.Tensor, terminated: torch.Tensor) -> TensorDict:
    """``transitions(ids)`` with the given done / terminated flags (same shape as ids)."""
    batch = transitions(ids)
    batch["next", "done"] = done.unsqueeze(-1).clone()
    batch["next", "terminated"] = terminated.unsqueeze(-1).clone()
    return batch


def assert_holds(memory, ids) -> None:
    """The memory (an AttentionMemory) reads back exactly the transitions ``ids``, in that order."""
    expected = transitions(torch.as_tensor(ids))
    got = memory.read()
    assert got.batch_size == torch.Size([len(ids)])
    assert len(memory) == len(ids)
    for key in memory.stored_keys:
        assert got.get(key).dtype == expected.get(key).dtype, key
        assert torch.equal(got.get(key), expected.get(key)), key
