"""merge_moments: merged running moments equal the moments of the concatenated data."""

import pytest
import torch

from torchrl_attention.training.moments import merge_moments


@pytest.mark.parametrize("shape", [(), (3,)])
def test_merge_moments_equals_moments_of_the_concatenation(shape):
    g = torch.Generator().manual_seed(0)
    chunks = [torch.randn(n, *shape, generator=g, dtype=torch.float64) * s + m
              for n, s, m in [(5, 1.0, 0.0), (17, 3.0, 2.0), (1, 1.0, -4.0), (40, 0.5, 1.0)]]
    mean, var, count = chunks[0].mean(0), chunks[0].var(0, unbiased=False), torch.tensor(5.0, dtype=torch.float64)
    for chunk in chunks[1:]:
        mean, var, count = merge_moments(mean, var, count, chunk.mean(0), chunk.var(0, unbiased=False),
                                         float(chunk.shape[0]))
    everything = torch.cat(chunks)
    torch.testing.assert_close(mean, everything.mean(0), rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(var, everything.var(0, unbiased=False), rtol=1e-12, atol=1e-12)
    assert float(count) == everything.shape[0]


def test_merge_moments_returns_new_tensors():
    mean, var, count = torch.zeros(2), torch.ones(2), torch.tensor(4.0)
    out = merge_moments(mean, var, count, torch.ones(2), torch.ones(2), 4.0)
    assert all(o is not i for o, i in zip(out, (mean, var, count)))
    assert torch.equal(mean, torch.zeros(2)) and torch.equal(var, torch.ones(2))
