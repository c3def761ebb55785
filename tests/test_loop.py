"""torchrl_attention.training.loop: the pieces of one training iteration (estimate, optimise, the logged signals)."""
import pytest
import torch
from tensordict import TensorDict

from configs import SMALL, compose_config
from torchrl_attention.training.agent import make_agent
from torchrl_attention.training.loop import (clip_gradients, estimate, explained_variance, finished_episode_returns,
                                             spread_signal)
from torchrl_attention.training.reward_norm import RewardScaler


def test_finished_episode_returns_counts_only_done_steps():
    agent = make_agent(compose_config("variant=ppo", *SMALL))
    try:
        batch = next(iter(agent.collector))
        returns = finished_episode_returns(batch)
        assert returns.numel() == int(batch["next", "done"].sum())
        # InvertedPendulum: +1 per step alive, 0 on the terminating step
        lengths = batch["next", "step_count"][batch["next", "done"]]
        assert torch.allclose(returns, lengths.to(returns.dtype) - 1)
    finally:
        agent.close()


def test_estimate_reward_scaler_return_runs_across_a_batch_boundary():
    """The scaler reads the episode's done, not the batch end that the estimator needs."""
    from types import SimpleNamespace

    gamma = 0.9
    seen = []
    agent = SimpleNamespace(reward_scaler=RewardScaler(2, gamma=gamma),
                            estimator=lambda b: seen.append(b.get(("next", "done")).clone()))
    rewards = torch.arange(1.0, 13.0).reshape(2, 6, 1)
    for t in (slice(0, 3), slice(3, 6)):  # one 6-step episode per env, collected as two batches
        batch = TensorDict({"next": {"reward": rewards[:, t].clone(),
                                     "done": torch.zeros(2, 3, 1, dtype=torch.bool)}}, [2, 3])
        estimate(agent, batch)
    expected = torch.zeros(2, dtype=torch.float64)
    for t in range(6):
        expected = gamma * expected + rewards[:, t, 0].double()
    torch.testing.assert_close(agent.reward_scaler.running_return, expected)
    assert all(bool(d[:, -1].all()) for d in seen)  # the estimator still sees the segment ends


def test_clip_gradients_per_module_leaves_a_small_module_unscaled():
    actor, critic = torch.nn.Linear(3, 2), torch.nn.Linear(3, 1)
    for p in actor.parameters():
        p.grad = torch.full_like(p, 0.01)
    for p in critic.parameters():
        p.grad = torch.full_like(p, 100.0)
    groups = [list(actor.parameters()), list(critic.parameters())]
    before = [p.grad.clone() for p in groups[0]]
    norms = clip_gradients(groups, 0.5, per_module=True)
    assert all(torch.equal(p.grad, g) for p, g in zip(groups[0], before))
    critic_norm = torch.nn.utils.get_total_norm([p.grad for p in groups[1]])
    torch.testing.assert_close(critic_norm, torch.tensor(0.5))
    torch.testing.assert_close(norms[1], torch.tensor(100.0 * 4 ** 0.5))


def test_clip_gradients_joint_equals_clip_grad_norm_of_all_parameters():
    torch.manual_seed(0)
    modules = [torch.nn.Linear(3, 2), torch.nn.Linear(3, 1)]
    for m, scale in zip(modules, (0.1, 50.0)):
        for p in m.parameters():
            p.grad = torch.randn_like(p) * scale
    copies = [[p.grad.clone() for p in m.parameters()] for m in modules]
    clip_gradients([list(m.parameters()) for m in modules], 0.5, per_module=False)
    params = [torch.nn.Parameter(torch.zeros_like(g)) for c in copies for g in c]
    for p, g in zip(params, (g for c in copies for g in c)):
        p.grad = g
    torch.nn.utils.clip_grad_norm_(params, 0.5)
    clipped = [p.grad for m in modules for p in m.parameters()]
    assert all(torch.equal(a, b.grad) for a, b in zip(clipped, params))


def test_optimise_returns_its_metrics_by_column_name():
    from torchrl_attention.training.loop import optimise
    from torchrl_attention.training.metrics import COLUMNS

    agent = make_agent(compose_config("variant=ppo", *SMALL))
    try:
        batch = estimate(agent, next(iter(agent.collector)))
        out = optimise(agent.loss, agent.optimizer, batch, epochs=2, minibatch_size=64, max_grad_norm=0.5)
    finally:
        agent.close()
    assert set(out) == {"loss/objective", "loss/critic", "loss/entropy", "loss/total", "train/entropy",
                        "train/kl_approx", "train/clip_fraction", "train/grad_norm", "train/grad_norm_actor",
                        "train/grad_norm_critic"}
    assert set(out) <= set(COLUMNS)
    assert out["loss/total"] == pytest.approx(out["loss/objective"] + out["loss/critic"] + out["loss/entropy"],
                                              rel=1e-5, abs=1e-6)


def test_optimise_adds_an_extra_loss_to_the_total_and_logs_it():
    from torchrl_attention.training.loop import optimise
    from torchrl_attention.training.metrics import COLUMNS

    agent = make_agent(compose_config("variant=att_ppo", "bisim.coeff=2", *SMALL))
    try:
        assert agent.bisim is not None and agent.bisim.coeff == 2.0 and agent.bisim.encoder is agent.encoder
        batch = estimate(agent, next(iter(agent.collector)))
        out = optimise(agent.loss, agent.optimizer, batch, epochs=2, minibatch_size=64, max_grad_norm=0.5,
                       extra_loss=agent.bisim)
    finally:
        agent.close()
    assert "loss/bisim" in out and set(out) <= set(COLUMNS) and out["loss/bisim"] > 0
    assert out["loss/total"] == pytest.approx(out["loss/objective"] + out["loss/critic"] + out["loss/entropy"]
                                              + out["loss/bisim"], rel=1e-5, abs=1e-6)


def test_prepare_batch_scales_rewards_then_ends_segments_and_runs_no_estimator():
    # bench_estimator's snapshot and the estimate phase share it: what the estimator is given
    from types import SimpleNamespace

    from torchrl_attention.training.loop import prepare_batch

    scaler, reference = RewardScaler(2, gamma=0.9), RewardScaler(2, gamma=0.9)
    agent = SimpleNamespace(reward_scaler=scaler, estimator=None)
    rewards = torch.arange(1.0, 7.0).reshape(2, 3, 1)
    batch = TensorDict({"next": {"reward": rewards.clone(), "done": torch.zeros(2, 3, 1, dtype=torch.bool)}}, [2, 3])
    out = prepare_batch(agent, batch)
    assert out is batch and "advantage" not in batch.keys()
    torch.testing.assert_close(batch["next", "reward"], reference(rewards, torch.zeros(2, 3, 1, dtype=torch.bool)))
    assert batch["next", "done"][:, -1].all() and not batch["next", "done"][:, :-1].any()
    plain = TensorDict({"next": {"reward": rewards.clone(), "done": torch.zeros(2, 3, 1, dtype=torch.bool)}}, [2, 3])
    prepare_batch(SimpleNamespace(reward_scaler=None), plain)
    assert torch.equal(plain["next", "reward"], rewards)  # no reward_norm: rewards untouched


def test_spread_signal_is_the_correlation_of_advantage_and_squared_standardised_deviation():
    from tensordict import TensorDict
    g = torch.Generator().manual_seed(0)
    loc, scale = torch.randn(4, 50, 2, generator=g), torch.rand(4, 50, 2, generator=g) + 0.2
    z = torch.randn(4, 50, 2, generator=g)
    batch = TensorDict({"action": loc + scale * z, "loc": loc, "scale": scale}, [4, 50])
    u = (z.double() ** 2 - 1).mean(-1).reshape(-1)
    for advantage, sign in ((-u + 0.3 * torch.randn(200, generator=g).double(), -1),  # far actions worse: narrows
                            (u + 0.3 * torch.randn(200, generator=g).double(), 1)):
        batch.set("advantage", advantage.float().reshape(4, 50, 1))
        want = float(torch.corrcoef(torch.stack([advantage.float().double(), u]))[0, 1])
        got = spread_signal(batch)
        assert got == pytest.approx(want, abs=1e-5) and got * sign > 0.8
        batch.set("advantage", 1e-3 * batch.get("advantage") + 7.0)  # scale-free: normalisation does not change it
        assert spread_signal(batch) == pytest.approx(got, abs=1e-4)
    batch.set("advantage", torch.ones(4, 50, 1))
    assert spread_signal(batch) is None  # no spread in the advantages: nothing to correlate
    batch.set("advantage", torch.ones(4, 50, 1))
    with pytest.raises(ValueError, match="^batch: advantage has 100 entries for 200 actions"):
        spread_signal(TensorDict({"action": batch["action"], "loc": loc, "scale": scale,
                                  "advantage": torch.ones(4, 25, 1)}, [4]))


def test_explained_variance_is_one_minus_the_residuals_share_of_the_targets_variance():
    g = torch.Generator().manual_seed(0)
    y = torch.randn(2, 50, 1, generator=g)  # [num_envs, T]: over all the batch's transitions
    v = y + 0.3 * torch.randn(2, 50, 1, generator=g)
    batch = TensorDict({"value_target": y, "state_value": v}, [2, 50])
    yd, vd = y.double().flatten().numpy(), v.double().flatten().numpy()
    want = 1.0 - float(((yd - vd) - (yd - vd).mean()).var()) / float(yd.var())
    assert explained_variance(batch) == pytest.approx(want, abs=1e-12)
    worse = TensorDict({"value_target": y, "state_value": y + 2.0 * torch.randn(2, 50, 1, generator=g)}, [2, 50])
    assert explained_variance(worse) < 0 < explained_variance(batch) < 1  # must differ: the values matter
    assert explained_variance(TensorDict({"value_target": torch.ones(4, 1), "state_value": torch.zeros(4, 1)},
                                         [4])) is None  # targets that do not vary: nothing to explain
    with pytest.raises(ValueError, match="state_value has 3 entries for 4 value targets"):
        explained_variance(TensorDict({"value_target": torch.ones(4), "state_value": torch.zeros(3)}, []))


def test_finished_returns_are_monte_carlo_returns_of_the_episodes_that_terminate_in_the_batch():
    from torchrl_attention.training.loop import explained_variance_of, finished_returns

    def flags(rows):
        return torch.tensor(rows).unsqueeze(-1)
    # two env rows of 5 steps: row 0 terminates at step 1, truncates at 3, then is cut by the batch end;
    # row 1 terminates at its last step
    terminated = flags([[0, 1, 0, 0, 0], [0, 0, 0, 0, 1]]).bool()
    truncated = flags([[0, 0, 0, 1, 0], [0, 0, 0, 0, 0]]).bool()
    reward = torch.arange(10.0).reshape(2, 5, 1)
    batch = TensorDict({"next": {"reward": reward, "done": terminated | truncated, "terminated": terminated,
                                 "truncated": truncated}}, [2, 5])
    returns, finished = finished_returns(batch, gamma=0.5)
    # the episode cut by the time limit (steps 2-3) has no Monte Carlo return: its sum is short of the value
    assert finished.tolist() == [True, True, False, False, False] + [True] * 5
    torch.testing.assert_close(returns[:2], torch.tensor([0 + 0.5 * 1, 1.0]))
    torch.testing.assert_close(returns[5:], torch.tensor([5 + 0.5 * (6 + 0.5 * (7 + 0.5 * (8 + 0.5 * 9))),
                                                          6 + 0.5 * (7 + 0.5 * (8 + 0.5 * 9)),
                                                          7 + 0.5 * (8 + 0.5 * 9), 8 + 0.5 * 9, 9.0]))
    assert explained_variance_of(returns[finished], returns[finished]) == 1.0
    assert explained_variance_of(torch.ones(1), torch.zeros(1)) is None  # one target: nothing to explain
