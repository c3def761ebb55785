"""torchrl_attention.functional.soft_transitions: the soft-transition matrix W' of attention-GAE (its cuts, its
successor weights, its dense and sparse storage, top-k and the workspace), alone and through attention_gae,
against the float64 references in reference.py."""

import pytest
import torch

import reference as ref
from builders import as_lists, random_walk, segments
from torchrl_attention.functional import attention_gae


def test_attention_gae_topk_reports_dropped_mass_and_matches_when_k_covers_all():
    data = segments(60, seed=14, d=2, scale=0.3)
    dense, _ = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=30.0)
    full, _, info_full = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=30.0, topk=1000, return_info=True)
    torch.testing.assert_close(full, dense, rtol=1e-8, atol=1e-8)
    assert info_full.dropped_mass.abs().max() < 1e-12
    _, _, info = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=30.0, topk=4, chunk_size=7, return_info=True)
    w = ref.soft_transitions(*as_lists(data[0], data[1], data[5], data[6], data[3], data[4]), 30.0)[0]
    want = [0.0 if data[6][i] else 1.0 - sum(sorted(row, reverse=True)[:4]) for i, row in enumerate(w)]
    torch.testing.assert_close(info.dropped_mass, torch.tensor(want, dtype=torch.float64), rtol=1e-8, atol=1e-10)
    assert info.dropped_mass.max() > 0.1  # a top-4 cut at beta 30 leaves real mass out


@pytest.mark.parametrize("scale, sparse", [(0.05, False), (4.0, True)])
def test_attention_gae_dense_and_sparse_storage_match_reference(scale, sparse):
    data = segments(80, seed=18, d=2, scale=scale)
    adv, _, info = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=100.0, return_info=True)
    assert info.sparse is sparse
    want, _ = ref.attention_gae(*as_lists(*data), 0.99, 0.95, 100.0)
    want = torch.tensor(want, dtype=torch.float64)
    assert (adv - want).abs().max() / want.abs().max() < 1e-6
    assert info.dropped_mass.max() < 1e-12


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("kernel, jitter, beta_ret", [
    ("rbf", 0.0, 100.0), ("rbf", 0.3, 100.0), ("rbf", 0.0, 3.0), ("rbf", 2.0, 1000.0),
    ("gaussian", 0.0, 100.0), ("gaussian", 0.3, 10.0), ("gaussian", 0.0, 0.3), ("gaussian", 2.0, 1000.0),
])
def test_soft_transitions_bound_first_cut_equals_row_minimum_cut(dtype, kernel, jitter, beta_ret):
    # the exact path cuts each row from an upper bound on its nearest key (the successor's
    # distance) before any row minimum: it must give the very matrix the row-minimum cut gives
    from torchrl_attention.functional.soft_transitions import build_soft_transitions

    emb, next_emb, done, terminated = random_walk(600, 8, seed=3, dtype=dtype, jitter=jitter)
    dangling = done & ~terminated
    keys = torch.cat([emb, next_emb[dangling]])
    successor = torch.full((600,), -1, dtype=torch.long)
    successor[:-1][~done[:-1]] = torch.arange(1, 600)[~done[:-1]]
    successor[dangling] = torch.arange(600, keys.shape[0])
    args = (next_emb, keys, 600, terminated, beta_ret, 1.0, None, 1e-12, 128)
    plain = build_soft_transitions(*args, kernel=kernel)
    bounded = build_soft_transitions(*args, successor=successor, kernel=kernel)
    torch.testing.assert_close(bounded.dense_transitions(), plain.dense_transitions(), rtol=0, atol=0)
    torch.testing.assert_close(bounded.dense_dangling(), plain.dense_dangling(), rtol=0, atol=0)
    torch.testing.assert_close(bounded.dropped_mass, plain.dropped_mass, rtol=1e-12, atol=0)
    assert torch.isfinite(bounded.dropped_mass).all()


@pytest.mark.parametrize("dense_first", [True, False])
def test_attention_gae_chunks_of_mixed_density_match_reference(dense_first):
    # rows in a tight cluster (every weight matters: dense chunks) and rows spread far apart
    # (sparse chunks) in one call, in small chunks: W' must not depend on which kind came first
    near = segments(60, seed=21, d=2, scale=0.05)
    far = segments(60, seed=22, d=2, scale=4.0)
    parts = (near, far) if dense_first else (far, near)
    data = [torch.cat([a, b]) for a, b in zip(*parts)]
    for chunk_size in (16, None):
        adv, _, info = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=100.0, chunk_size=chunk_size,
                                     return_info=True)
        want, _ = ref.attention_gae(*as_lists(*data), 0.99, 0.95, 100.0)
        want = torch.tensor(want, dtype=torch.float64)
        assert (adv - want).abs().max() / want.abs().max() < 1e-6, chunk_size
        assert info.residual < 1e-9


@pytest.mark.parametrize("scale, sparse", [(0.05, False), (4.0, True)])
def test_soft_transitions_successor_weight_is_the_successor_entry(scale, sparse):
    from torchrl_attention.functional.soft_transitions import build_soft_transitions

    emb, next_emb, _, _, _, done, terminated = segments(80, seed=19, d=2, scale=scale)
    dangling = done & ~terminated
    keys = torch.cat([emb, next_emb[dangling]])
    successor = torch.full((80,), -1, dtype=torch.long)
    successor[:-1][~done[:-1]] = torch.arange(1, 80)[~done[:-1]]
    successor[dangling] = torch.arange(80, keys.shape[0])  # dangling keys: not on the diagonal
    w = build_soft_transitions(next_emb, keys, 80, terminated, 100.0, 1.0, None, 1e-15, None, successor=successor)
    assert w.sparse is sparse
    dense = w.dense_transitions()
    on = (successor >= 0) & (successor < 80)
    want = torch.where(on, dense[torch.arange(80), successor.clamp(0, 79)], 0.0)
    torch.testing.assert_close(w.successor_weight, want, rtol=0, atol=0)
    assert (w.successor_weight[on] > (0.5 if sparse else 0.0)).all()  # far apart: the successor carries the row
    assert (w.successor_weight[~on] == 0).all()


def test_attention_gae_workspace_gives_the_same_answer_and_is_not_referenced():
    data = segments(80, seed=18, d=2, scale=0.05)  # a tight cluster: W' dense
    kw = dict(gamma=0.99, lmbda=0.95, beta_ret=100.0, return_info=True)
    adv, target, info = attention_gae(*data, **kw)
    assert not info.sparse
    n_keys = 80 + int((data[5] & ~data[6]).sum())
    for size in (80 * n_keys, 80 * n_keys + 100, 10):  # exact, larger, too small (ignored)
        workspace = torch.full((size,), float("nan"), dtype=torch.float64)
        got_adv, got_target, _ = attention_gae(*data, workspace=workspace, **kw)
        assert torch.equal(got_adv, adv) and torch.equal(got_target, target)
        workspace.fill_(float("nan"))
        assert torch.isfinite(got_adv).all()

