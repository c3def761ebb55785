"""torchrl_attention.training.reuse and reuse.* end to end: the reused samples and their advantages under the
current critic (ppo: GAE over the stored segments; att_ppo: the memory rows of the same solve), the minibatches
that carry them, GePPO's learning-rate rule, the config's refusals, and a resumed run that reuses."""
import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from configs import compose_config
from torchrl_attention.training.agent import make_agent
from torchrl_attention.training.loop import estimate, optimise
from torchrl_attention.training.reuse import mark_new_samples, reused_samples, shrink_actor_lr, update_distance

ROOT = Path(__file__).resolve().parents[1]
TINY = ["total_frames=640", "frames_per_batch=64", "num_envs=4", "obs_norm_warmup=32", "memory_capacity=128",
        "eval_episodes=1", "progress=none", "logger=none"]


def _iterate(agent, iterations):
    """Run the app's phases (collect, estimate, reuse, optimise, store) ``iterations`` times; return the last
    batch and its reused samples, estimated but not yet optimised on."""
    collector = iter(agent.collector)
    for i in range(iterations):
        batch = next(collector)
        estimate(agent, batch)
        reused = reused_samples(agent)
        mark_new_samples(agent, batch)
        if i == iterations - 1:
            return batch, reused
        optimise(agent.loss, agent.optimizer, batch, epochs=1, minibatch_size=32, max_grad_norm=0.5, reused=reused)
        if agent.memory is not None:
            agent.memory.extend(batch)
        agent.recent.extend(batch)


@pytest.fixture(scope="module", params=["ppo", "att_ppo"])
def agent(request):
    agent = make_agent(compose_config(f"variant={request.param}", "reuse.batches=2", *TINY))
    yield agent
    agent.close()


def test_reused_samples_are_the_stored_batches_with_the_current_policy_and_critic(agent):
    batch, reused = _iterate(agent, 4)
    stored = agent.recent.read().reshape(-1)
    assert reused.shape[0] == 2 * 64 and reused["reused"].all()
    assert torch.equal(reused["observation"], stored["observation"]) and torch.equal(reused["action"], stored["action"])
    assert torch.equal(reused["action_log_prob"], stored["action_log_prob"])  # the behaviour policy's
    with torch.no_grad():
        current = agent.actor.get_dist(stored.select("observation")).log_prob(stored["action"])
    torch.testing.assert_close(reused["proximal_log_prob"], current)  # the policy the update starts from
    assert not torch.allclose(reused["proximal_log_prob"], reused["action_log_prob"])  # it moved since
    if agent.memory is None:  # GAE over the stored segments, under the current critic
        segments = agent.recent.read().reshape(-1, agent.recent.read().batch_size[-1])
        with torch.no_grad():
            agent.estimator(segments)
        torch.testing.assert_close(reused["advantage"], segments["advantage"].reshape(-1, 1))
    else:  # the memory's most recent rows of this iteration's attention-GAE solve
        tail = agent.estimator.last_memory_estimate[-128:]
        torch.testing.assert_close(reused["advantage"], tail["advantage"])
    # the new batch: its own policy is its starting one, not reused
    assert torch.equal(batch["proximal_log_prob"], batch["action_log_prob"]) and not batch["reused"].any()


def test_reused_advantages_follow_the_critic(agent):
    _, before = _iterate(agent, 3)
    with torch.no_grad():
        for p in agent.critic.parameters():
            p.mul_(1.5)
    # the same stored batches valued again under the changed critic (for att_ppo: its estimate phase again)
    if agent.memory is not None:
        batch = next(iter(agent.collector))
        estimate(agent, batch)
    after = reused_samples(agent)
    assert torch.equal(after["observation"], before["observation"])
    assert not torch.allclose(after["advantage"], before["advantage"])


def test_each_step_carries_the_batchs_minibatch_and_one_chunk_of_the_reused(agent, monkeypatch):
    batch, reused = _iterate(agent, 3)
    seen = []
    forward = type(agent.loss).forward
    monkeypatch.setattr(type(agent.loss), "forward", lambda self, td: seen.append(td.clone()) or forward(self, td))
    optimise(agent.loss, agent.optimizer, batch, epochs=2, minibatch_size=16, max_grad_norm=0.5, reused=reused)
    assert len(seen) == 2 * 4  # the batch's steps, as without reuse
    for epoch in (seen[:4], seen[4:]):
        new = torch.cat([td["observation"][~td["reused"].squeeze(-1)] for td in epoch])
        old = torch.cat([td["observation"][td["reused"].squeeze(-1)] for td in epoch])
        assert all(int((~td["reused"]).sum()) == 16 and int(td["reused"].sum()) == 32 for td in epoch)
        # every sample once per epoch
        assert sorted(new[:, 0].tolist()) == sorted(batch["observation"].reshape(-1, new.shape[-1])[:, 0].tolist())
        assert sorted(old[:, 0].tolist()) == sorted(reused["observation"][:, 0].tolist())


def test_update_distance_and_the_learning_rate_rule(agent):
    batch, reused = _iterate(agent, 3)
    assert update_distance(agent, batch, reused) == 0.0  # not updated yet: pi = pi_k
    optimise(agent.loss, agent.optimizer, batch, epochs=2, minibatch_size=16, max_grad_norm=0.5, reused=reused)
    distance = update_distance(agent, batch, reused)
    assert distance > 0
    lr = agent.optimizer.param_groups[0]["lr"]
    assert shrink_actor_lr(agent, distance, clip_epsilon=2 * distance + 1e-9, factor=0.5) == lr  # within the band
    assert shrink_actor_lr(agent, distance, clip_epsilon=distance, factor=0.5) == pytest.approx(lr / 1.5)
    assert agent.optimizer.param_groups[1]["lr"] == pytest.approx(3e-4)  # the critic's is not touched


def test_reused_samples_refuse_a_memory_that_does_not_hold_them():
    agent = make_agent(compose_config("variant=att_ppo", "reuse.batches=1", *TINY))
    try:
        _iterate(agent, 2)
        agent.memory.extend(next(iter(agent.collector)).set("value_target", torch.zeros(4, 16, 1)))  # the memory ran on
        batch = next(iter(agent.collector))
        estimate(agent, batch)
        with pytest.raises(RuntimeError, match="most recent rows"):
            reused_samples(agent)
    finally:
        agent.close()


@pytest.mark.parametrize("overrides, match", [
    (["variant=att_critic", "reuse.batches=1"], "reuse.batches is for ppo and att_ppo"),
    (["variant=att_ppo", "reuse.batches=3", "memory_capacity=128", "frames_per_batch=64"], "must fit in memory_capacity"),
    (["reuse.batches=-1"], "reuse.batches=-1 must be an int >= 0"),
    (["reuse.clip_epsilon=0"], "reuse.clip_epsilon=0.0 must be a positive number"),
    (["reuse.adapt_factor=-0.1"], "reuse.adapt_factor=-0.1 must be a positive number"),
])
def test_config_refusals(overrides, match):
    from torchrl_attention.training.config import validate_config

    with pytest.raises(ValueError, match=match):
        validate_config(compose_config(*TINY, *overrides))


def _train(run_dir, *overrides):
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "train.py"), *overrides, f"hydra.run.dir={run_dir}"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stderr[-3000:]
    with open(Path(run_dir) / "metrics.csv", newline="") as f:
        return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in csv.DictReader(f)]


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["ppo", "att_ppo"])
def test_a_resumed_run_reuses_the_batches_the_uninterrupted_one_did(tmp_path, variant):
    common = [f"variant={variant}", "reuse.batches=2", "checkpoint_every=1", *TINY, "total_frames=320"]
    full = _train(tmp_path / "full", *common)
    assert [r["reuse/samples"] for r in full] == ["0", "64", "128", "128", "128"]
    # the last two checkpoints are kept: the fourth iteration's, its store full
    resumed = _train(tmp_path / "resumed", f"resume={tmp_path / 'full' / 'checkpoints' / 'checkpoint-000000000004'}")
    assert resumed == full
