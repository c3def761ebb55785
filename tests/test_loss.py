"""torchrl_attention.loss.ReuseClipPPOLoss: GePPO's objective over new and reused samples, ClipPPOLoss's where
nothing is reused, its gradient, and a critic loss over the new samples alone."""
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.modules import ValueOperator
from torchrl.objectives import ClipPPOLoss

import reference as ref
from torchrl_attention import ReuseClipPPOLoss
from torchrl_attention.training.networks import make_actor

N = 64


def _setup(seed=0, shift=0.6):
    torch.manual_seed(seed)
    actor = make_actor(3, Bounded(-1, 1, shape=(2,)), num_cells=(16,))
    critic = ValueOperator(torch.nn.Linear(3, 1), in_keys=["observation"])
    with torch.no_grad():
        data = actor(TensorDict({"observation": torch.randn(N, 3)}, [N]))
    g = torch.Generator().manual_seed(seed + 1)
    reused = torch.rand(N, 1, generator=g) < 0.5
    # reused samples: a behaviour policy other than the current one (their starting log-prob is the current's)
    data["proximal_log_prob"] = data["action_log_prob"].clone()
    data["action_log_prob"] = data["action_log_prob"] - shift * torch.randn(N, generator=g) * reused.squeeze(-1)
    data["reused"] = reused
    data["advantage"] = torch.randn(N, 1, generator=g)
    data["value_target"] = torch.randn(N, 1, generator=g)
    with torch.no_grad():  # the actor moves a little from the starting policy
        for p in actor.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=g))
    return actor, critic, data


def _kwargs(**kw):
    return {"entropy_bonus": False, "functional": False, "normalize_advantage": False, **kw}


def _reference_objective(actor, data, eps):
    log_prob = actor.get_dist(data.select("observation")).log_prob(data["action"])
    gain = ref.geppo_gain(log_prob.tolist(), data["action_log_prob"].tolist(), data["proximal_log_prob"].tolist(),
                          data["advantage"].reshape(-1).tolist(), eps)
    return -sum(gain) / len(gain)


@pytest.mark.parametrize("eps", [0.05, 0.2])
def test_objective_is_geppos(eps):
    actor, _, data = _setup()
    loss = ReuseClipPPOLoss(actor, clip_epsilon=eps, **_kwargs())
    assert loss(data)["loss_objective"].item() == pytest.approx(_reference_objective(actor, data, eps), rel=1e-5)


def test_without_reused_samples_it_is_clip_ppo_loss():
    actor, critic, data = _setup()
    data["action_log_prob"] = data["proximal_log_prob"].clone()
    data["reused"] = torch.zeros(N, 1, dtype=torch.bool)
    kw = _kwargs(entropy_bonus=True, entropy_coeff=0.01, normalize_advantage=True)
    ours, theirs = ReuseClipPPOLoss(actor, critic, clip_epsilon=0.2, **kw), ClipPPOLoss(actor, critic, clip_epsilon=0.2, **kw)
    a, b = ours(data.clone()), theirs(data.clone())
    for key in ("loss_objective", "loss_critic", "loss_entropy", "clip_fraction"):
        torch.testing.assert_close(a[key], b[key], msg=key)


def test_gradient_is_the_reference_objectives():
    actor, _, data = _setup(seed=3)
    loss = ReuseClipPPOLoss(actor, clip_epsilon=0.1, **_kwargs())
    params = list(actor.parameters())
    got = torch.autograd.grad(loss(data)["loss_objective"], params)
    # the same objective written out in autograd: min(r A, clip(r, r_k - eps, r_k + eps) A)
    lp = actor.get_dist(data.select("observation")).log_prob(data["action"])
    r, rk, adv = torch.exp(lp - data["action_log_prob"]), torch.exp(data["proximal_log_prob"] - data["action_log_prob"]), \
        data["advantage"].reshape(-1)
    clipped = torch.minimum(torch.maximum(r, rk - 0.1), rk + 0.1)
    want = torch.autograd.grad(-torch.minimum(r * adv, clipped * adv).mean(), params)
    for g, w in zip(got, want):
        torch.testing.assert_close(g, w, rtol=1e-4, atol=1e-6)


def test_a_reused_sample_is_clipped_around_its_starting_ratio_not_one():
    actor, _, data = _setup(seed=4, shift=2.0)
    eps = 0.1
    ours = ReuseClipPPOLoss(actor, clip_epsilon=eps, **_kwargs())(data)["loss_objective"]
    plain = ClipPPOLoss(actor, clip_epsilon=eps, **_kwargs())(data.exclude("proximal_log_prob", "reused"))
    assert ours.item() != pytest.approx(plain["loss_objective"].item(), rel=1e-3)


def test_critic_loss_reads_the_new_samples_only():
    actor, critic, data = _setup(seed=5)
    loss = ReuseClipPPOLoss(actor, critic, clip_epsilon=0.2, **_kwargs())
    new = ~data["reused"].squeeze(-1)
    base = loss(data.clone())["loss_critic"]
    changed_reused = data.clone()
    changed_reused["value_target"][~new] += 100.0
    torch.testing.assert_close(loss(changed_reused)["loss_critic"], base)
    changed_new = data.clone()
    changed_new["value_target"][new] += 1.0
    assert loss(changed_new)["loss_critic"].item() != pytest.approx(base.item())
    want = ClipPPOLoss(actor, critic, clip_epsilon=0.2, **_kwargs()).loss_critic(data[new])[0].mean()  # unreduced
    torch.testing.assert_close(base, want)


def test_refusals():
    actor, critic, data = _setup()
    with pytest.raises(ValueError, match="delay_actor"):
        ReuseClipPPOLoss(actor, critic, delay_actor=True, functional=True)
    loss = ReuseClipPPOLoss(actor, critic, clip_epsilon=0.2, **_kwargs())
    data["reused"] = torch.ones(N, 1, dtype=torch.bool)
    with pytest.raises(ValueError, match="every sample is reused"):
        loss(data)
