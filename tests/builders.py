"""Builders of torchrl_attention.functional test data, shared by the tests/test_functional_*.py files: flat
float tensors of transitions (``segments``, ``random_walk``) and their lists for reference.py (``as_lists``)."""

import torch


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

