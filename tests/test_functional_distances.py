"""torchrl_attention.functional.distances against float64 direct differences (reference.py)."""

import pytest
import torch

import reference as ref
from torchrl_attention.functional import squared_distances
from torchrl_attention.functional.distances import NEAREST, _augment, _nearest_needed


def _near_pairs(n_queries=40, n_far=300, d=64, seed=0):
    """float32 queries with entries of order one (an encoder's), and keys: ``n_far`` random ones, then
    for each query its true successor at squared distance ~1.7e-14 and a decoy at ~1.1e-7."""
    g = torch.Generator().manual_seed(seed)
    query = torch.randn(n_queries, d, generator=g)
    query[:, 0] = 0.0
    true = query.clone()
    true[:, 0] = 1.3e-7  # (1.3e-7)^2 = 1.7e-14
    decoy = query.clone()
    decoy[:, 1] += 3.3e-4  # (3.3e-4)^2 = 1.1e-7
    keys = torch.cat([torch.randn(n_far, d, generator=g), true, decoy])
    return query, keys, n_far + torch.arange(n_queries), n_far + n_queries + torch.arange(n_queries)


def _reference(a, b):
    return torch.tensor([[ref.squared_distance(x, y) for y in b.double().tolist()] for x in a.double().tolist()],
                        dtype=torch.float64)


def test_squared_distances_near_pairs_keep_their_order():
    query, keys, true, decoy = _near_pairs()
    want = _reference(query, keys)
    rows = torch.arange(query.shape[0])
    assert torch.all(want[rows, true] < 1e-13) and torch.all((want[rows, decoy] - 1.1e-7).abs() < 5e-9)
    product = squared_distances(query, keys, nearest=0)
    # the product alone: rounding of ~1e-5 (a few ulps of ||q||^2 ~ 64) swaps or ties the two in some rows
    assert bool((product[rows, true] >= product[rows, decoy]).any())
    got = squared_distances(query, keys)
    assert torch.all(got[rows, true] < got[rows, decoy])
    assert torch.equal(got.argmin(-1), want.argmin(-1))
    torch.testing.assert_close(got[rows, true].double(), want[rows, true], rtol=1e-5, atol=0)
    torch.testing.assert_close(got[rows, decoy].double(), want[rows, decoy], rtol=1e-5, atol=0)


def test_squared_distances_within_the_product_bound_elsewhere():
    query, keys, *_ = _near_pairs(n_queries=10)
    want = _reference(query, keys)
    got = squared_distances(query, keys).double()
    d, eps = query.shape[1], torch.finfo(torch.float32).eps
    bound = 1.5 * (d + 2) * eps * (query.double().square().sum(-1, keepdim=True)
                                    + keys.double().square().sum(-1))
    assert torch.all((got - want).abs() <= bound)


@pytest.mark.parametrize("nearest", [1, 4, 8])
def test_squared_distances_recomputes_each_rows_smallest_entries(nearest):
    # 1000 keys: 15 full blocks of 64 columns and a shorter last one, where some rows' nearest lie
    g = torch.Generator().manual_seed(1)
    keys = torch.randn(1000, 8, generator=g, dtype=torch.float64)
    query = keys[torch.tensor([0, 63, 64, 500, 959, 960, 999])] + 1e-3 * torch.randn(7, 8, generator=g,
                                                                                    dtype=torch.float64)
    got = squared_distances(query, keys, nearest=nearest)
    product = squared_distances(query, keys, nearest=0)
    cols = torch.topk(product, nearest, dim=-1, largest=False).indices
    exact = (query.unsqueeze(1) - keys[cols]).square().sum(-1)
    assert torch.equal(got.gather(1, cols), exact)
    rest = torch.ones_like(got, dtype=torch.bool).scatter_(1, cols, False)
    assert torch.equal(got[rest], product[rest])


def test_squared_distances_is_differentiable():
    g = torch.Generator().manual_seed(2)
    a = torch.randn(3, 4, generator=g, dtype=torch.float64, requires_grad=True)
    b = torch.randn(6, 4, generator=g, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda x, y: squared_distances(x, y, nearest=2), (a, b))


def test_squared_distances_bad_input():
    with pytest.raises(ValueError, match="nearest"):
        squared_distances(torch.zeros(2, 3), torch.zeros(4, 3), nearest=-1)
    with pytest.raises(ValueError, match="b"):
        squared_distances(torch.zeros(2, 3), torch.zeros(4, 2))


def test_nearest_needed_only_where_the_rounding_can_move_a_logit_by_one():
    g = torch.Generator().manual_seed(3)
    a, b = torch.randn(10, 16, generator=g), torch.randn(20, 16, generator=g)
    a_aug, b_aug = _augment(a, b)
    bound = 1.5 * 18 * torch.finfo(torch.float32).eps * float(a.square().sum(-1).max() + b.square().sum(-1).max())
    assert _nearest_needed(a_aug, b_aug.T, 0.99 / bound) == 0
    assert _nearest_needed(a_aug, b_aug.T, 1.01 / bound) == NEAREST
    assert _nearest_needed(a_aug, b_aug.T, 100.0) == 0  # the thesis's beta_ret: nothing recomputed
    assert _nearest_needed(a_aug, b_aug.T, 1e10) == NEAREST  # the hard-transition limit
