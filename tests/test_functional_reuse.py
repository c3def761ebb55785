"""torchrl_attention.functional.reuse: GePPO's band and distance, against the float64 references of reference.py."""
import math

import pytest
import torch

import reference as ref
from torchrl_attention.functional import reuse_clip_bounds, reuse_clip_epsilon, reuse_total_variation


def _log_probs(n, seed):
    g = torch.Generator().manual_seed(seed)
    behaviour = torch.randn(n, generator=g, dtype=torch.float64)
    proximal = behaviour + 0.8 * torch.randn(n, generator=g, dtype=torch.float64)  # r_k from ~0.1 to ~10
    current = proximal + 0.3 * torch.randn(n, generator=g, dtype=torch.float64)
    return current, behaviour, proximal


@pytest.mark.parametrize("eps", [0.05, 0.2, 0.9])
def test_clip_bounds_give_geppos_clipped_gain(eps):
    current, behaviour, proximal = _log_probs(400, seed=int(eps * 100))
    advantage = torch.randn(400, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    log_rk = proximal - behaviour
    low, high = reuse_clip_bounds(log_rk, clip_epsilon=eps)
    # the loss's form: the ratio to pi_k clamped in the log space, times r_k
    clipped = torch.exp((current - proximal).clamp(low, high) + log_rk)
    gain = torch.minimum(torch.exp(current - behaviour) * advantage, clipped * advantage)
    want = ref.geppo_gain(current.tolist(), behaviour.tolist(), proximal.tolist(), advantage.tolist(), eps)
    torch.testing.assert_close(gain, torch.tensor(want, dtype=torch.float64), rtol=1e-12, atol=1e-12)
    assert eps < 0.9 or bool((torch.exp(log_rk) <= eps).any())  # the open lower end is exercised
    assert torch.isinf(low[torch.exp(log_rk) <= eps]).all() and torch.isfinite(low[torch.exp(log_rk) > eps]).all()


def test_clip_bounds_at_the_behaviour_policy_are_ppos():
    low, high = reuse_clip_bounds(torch.zeros(3), clip_epsilon=0.2)
    torch.testing.assert_close(low, torch.full((3,), math.log(0.8)))
    torch.testing.assert_close(high, torch.full((3,), math.log(1.2)))


def test_clip_bounds_keep_dtype_shape_and_differ_with_epsilon():
    log_rk = torch.randn(4, 1, dtype=torch.float64)
    low, high = reuse_clip_bounds(log_rk, clip_epsilon=0.1)
    assert low.shape == high.shape == (4, 1) and low.dtype == torch.float64
    assert not torch.equal(high, reuse_clip_bounds(log_rk, clip_epsilon=0.2)[1])


def test_total_variation_matches_reference():
    current, behaviour, proximal = _log_probs(300, seed=5)
    want = ref.total_variation(current.tolist(), proximal.tolist(), behaviour.tolist())
    assert float(reuse_total_variation(current, proximal, behaviour)) == pytest.approx(want, rel=1e-12)
    assert float(reuse_total_variation(proximal, proximal, behaviour)) == 0.0  # not moved


def test_clip_epsilon_for_several_policies():
    assert reuse_clip_epsilon(0.2, policies=1) == 0.2
    assert reuse_clip_epsilon(0.2, policies=4) == pytest.approx(0.08)


@pytest.mark.parametrize("call, match", [
    (lambda: reuse_clip_epsilon(0.0, policies=2), "clip_epsilon"),
    (lambda: reuse_clip_epsilon(True, policies=2), "clip_epsilon"),
    (lambda: reuse_clip_epsilon(0.2, policies=0), "policies"),
    (lambda: reuse_clip_bounds(torch.zeros(2), clip_epsilon=-1.0), "clip_epsilon"),
    (lambda: reuse_clip_bounds(torch.zeros(2, dtype=torch.long), clip_epsilon=0.2), "proximal_log_ratio"),
    (lambda: reuse_total_variation(torch.zeros(2), torch.zeros(3), torch.zeros(2)), "proximal_log_prob"),
])
def test_bad_inputs_name_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()
