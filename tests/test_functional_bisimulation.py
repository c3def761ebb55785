"""torchrl_attention.functional.bisimulation: the sampled metric's loss, against the float64 reference of reference.py."""
import math

import pytest
import torch

import reference as ref
from torchrl_attention.functional.bisimulation import bisimulation_loss, bisimulation_targets


def _transitions(n, d, seed, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    z = torch.randn(n, d, generator=g, dtype=dtype)
    nxt = z + 0.3 * torch.randn(n, d, generator=g, dtype=dtype)
    reward = torch.randn(n, generator=g, dtype=dtype)
    terminated = torch.rand(n, generator=g) < 0.2
    pair = torch.randperm(n, generator=g)
    return z, nxt, reward, terminated, pair


@pytest.mark.parametrize("gamma, reward_scale", [(0.99, 1.0), (0.5, 0.1), (0.0, 3.0)])
def test_loss_matches_reference(gamma, reward_scale):
    z, nxt, reward, terminated, pair = _transitions(60, 5, seed=int(gamma * 100))
    assert terminated.any() and not terminated.all()
    got = bisimulation_loss(z, nxt, reward, terminated, pair, gamma=gamma, reward_scale=reward_scale)
    want = ref.bisimulation_loss(z.tolist(), nxt.tolist(), reward.tolist(), terminated.tolist(), pair.tolist(),
                                 gamma, reward_scale)
    assert float(got) == pytest.approx(want, rel=1e-12)


def test_float32_loss_is_near_float64():
    z, nxt, reward, terminated, pair = _transitions(200, 16, seed=3)
    want = bisimulation_loss(z, nxt, reward, terminated, pair, gamma=0.99)
    got = bisimulation_loss(z.float(), nxt.float(), reward.float(), terminated, pair, gamma=0.99)
    assert got.dtype == torch.float32 and float(got) == pytest.approx(float(want), rel=1e-5)


def test_gradient_flows_through_the_states_embeddings_alone():
    z, nxt, reward, terminated, pair = _transitions(12, 3, seed=4)
    z.requires_grad_(True)
    nxt.requires_grad_(True)
    torch.autograd.gradcheck(lambda e: bisimulation_loss(e, nxt.detach(), reward, terminated, pair, gamma=0.9),
                             (z,))
    bisimulation_loss(z, nxt, reward, terminated, pair, gamma=0.9).backward()
    assert nxt.grad is None and z.grad.abs().sum() > 0


def test_a_row_paired_with_itself_has_zero_loss_and_gradient():
    z, nxt, reward, terminated, _ = _transitions(5, 3, seed=5)
    z.requires_grad_(True)
    loss = bisimulation_loss(z, nxt, reward, terminated, torch.arange(5), gamma=0.9)
    loss.backward()
    assert loss.item() == 0.0 and torch.equal(z.grad, torch.zeros_like(z))


def test_each_term_of_the_target_counts():
    """Must differ: the discount, the reward scale and the terminated flags each change the targets."""
    z, nxt, reward, terminated, pair = _transitions(40, 4, seed=6)
    base = bisimulation_targets(nxt, reward, terminated, pair, gamma=0.9, reward_scale=1.0)
    for changed in (bisimulation_targets(nxt, reward, terminated, pair, gamma=0.5, reward_scale=1.0),
                    bisimulation_targets(nxt, reward, terminated, pair, gamma=0.9, reward_scale=2.0),
                    bisimulation_targets(nxt, reward, torch.zeros_like(terminated), pair, gamma=0.9)):
        assert not torch.allclose(base, changed)
    # a pair with a terminated transition keeps the reward difference alone
    dead = terminated | terminated[pair]
    torch.testing.assert_close(base[dead], (reward - reward[pair]).abs()[dead])


def test_the_fixed_point_bounds_value_differences():
    """On a deterministic chain, embeddings at the metric's fixed point are zero loss, and c |V_i - V_j| <= d_ij."""
    gamma = 0.9
    # a ring of 6 states, each moving to the next, rewards fixed per state: V solves V = r + gamma V_next
    r = torch.tensor([1.0, 0.0, 0.5, 2.0, -1.0, 0.3], dtype=torch.float64)
    n = r.shape[0]
    nxt = (torch.arange(n) + 1) % n
    V = torch.linalg.solve(torch.eye(n, dtype=torch.float64) - gamma * torch.eye(n, dtype=torch.float64)[nxt], r)
    d = torch.zeros(n, n, dtype=torch.float64)
    for _ in range(400):  # the metric's fixed point by iteration
        d = (r[:, None] - r[None, :]).abs() + gamma * d[nxt][:, nxt]
    assert bool(((V[:, None] - V[None, :]).abs() <= d + 1e-9).all())
    # embed the metric exactly on two states and their successors: the loss of that pair is 0
    z = torch.tensor([[0.0], [float(d[0, 3])]], dtype=torch.float64)
    z_next = torch.tensor([[0.0], [float(d[1, 4])]], dtype=torch.float64)
    loss = bisimulation_loss(z, z_next, r[[0, 3]], torch.tensor([False, False]), torch.tensor([1, 0]), gamma=gamma)
    assert loss.item() == pytest.approx(0.0, abs=1e-18)


@pytest.mark.parametrize("change, message", [
    (dict(gamma=1.5), "gamma must be a number in [0, 1], got 1.5"),
    (dict(reward_scale=0.0), "reward_scale must be a positive finite number, got 0.0"),
    (dict(reward=torch.zeros(3)), "reward must be a floating-point [B] tensor with B = 4, got shape (3,) of torch.float32"),
    (dict(terminated=torch.zeros(4)), "terminated must be a bool [B] tensor with B = 4, got shape (4,) of torch.float32"),
    (dict(pair=torch.tensor([0, 1, 2, 4])), "pair holds row indices outside [0, 3]"),
    (dict(embedding=torch.zeros(4, 2)), "embedding has shape (4, 2), next_embedding (4, 3)"),
    (dict(pair=torch.zeros(4)), "pair must be an integer [B] tensor with B = 4, got shape (4,) of torch.float32"),
    (dict(embedding=torch.zeros(0, 3), next_embedding=torch.zeros(0, 3), reward=torch.zeros(0),
          terminated=torch.zeros(0, dtype=torch.bool), pair=torch.arange(0)),
     "next_embedding has no rows: the metric needs at least one transition"),
    (dict(reward=torch.tensor([0.0, float("nan"), 0.0, 0.0])), "reward holds NaN or inf"),
])
def test_bad_inputs_are_refused_by_name(change, message):
    args = dict(embedding=torch.zeros(4, 3), next_embedding=torch.zeros(4, 3), reward=torch.zeros(4),
                terminated=torch.zeros(4, dtype=torch.bool), pair=torch.arange(4), gamma=0.9, reward_scale=1.0)
    args.update(change)
    with pytest.raises(ValueError) as err:
        bisimulation_loss(**args)
    assert str(err.value) == message


def test_validate_false_skips_the_checks_that_read_values_only():
    args = dict(embedding=torch.zeros(4, 3), next_embedding=torch.zeros(4, 3),
                reward=torch.tensor([0.0, float("nan"), 0.0, 0.0]), terminated=torch.zeros(4, dtype=torch.bool),
                pair=torch.arange(4), gamma=0.9)
    with pytest.raises(ValueError, match="reward holds NaN or inf"):
        bisimulation_loss(**args)
    assert math.isnan(bisimulation_loss(**args, validate=False).item())  # unchecked: the NaN goes through
    assert math.isnan(bisimulation_targets(args["next_embedding"], args["reward"], args["terminated"], args["pair"],
                                           gamma=0.9, validate=False)[1].item())
    with pytest.raises(ValueError, match="pair holds row indices outside"):
        bisimulation_targets(args["next_embedding"], torch.zeros(4), args["terminated"], torch.tensor([0, 1, 2, 4]),
                             gamma=0.9)
    with pytest.raises(ValueError, match=r"terminated must be a bool \[B\] tensor"):  # shapes and dtypes: still
        bisimulation_loss(**{**args, "terminated": torch.zeros(4)}, validate=False)
    with pytest.raises(ValueError, match="validate must be a bool, got 'no'"):
        bisimulation_loss(**args, validate="no")
