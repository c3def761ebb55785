"""torchrl_attention.training.obs_norm: frozen and running observation statistics, stored states embedding alike."""
import pytest
import torch

from configs import SMALL, compose_config
from torchrl_attention.training.agent import make_agent
from torchrl_attention.training.loop import (estimate, mark_segment_ends)
from torchrl.envs import ObservationNorm


def test_observation_norm_frozen_stored_state_embeds_alike_later():
    agent = make_agent(compose_config("variant=att_ppo", *SMALL))
    try:
        loc, scale = agent.obs_norm.loc.clone(), agent.obs_norm.scale.clone()
        collector = iter(agent.collector)
        batch = mark_segment_ends(next(collector))
        with torch.no_grad():
            agent.estimator(batch)
        agent.memory.extend(batch)
        stored = agent.memory.read()["observation"]
        with torch.no_grad():
            embedded_then = agent.encoder(stored)
        raw = torch.randn(stored.shape[-1])
        normalised_then = agent.obs_norm._apply_transform(raw.clone())
        for _ in range(3):  # more collection: a running normaliser would move here
            next(collector)
        assert torch.equal(agent.obs_norm.loc, loc) and torch.equal(agent.obs_norm.scale, scale)
        assert torch.equal(agent.obs_norm._apply_transform(raw.clone()), normalised_then)
        # the stored state, queried now, embeds exactly as when it was stored
        with torch.no_grad():
            assert torch.equal(agent.encoder(agent.memory.read()["observation"]), embedded_then)
        # and the eval env normalises with the same statistics
        assert torch.equal(agent.eval_env.transform[-1].loc, loc)
    finally:
        agent.close()


def test_observation_norm_running_stores_raw_and_embeds_with_current_statistics():
    """docs/method.md#what-is-stored, obs_norm=running: raw observations stored, normalised at read time."""
    agent = make_agent(compose_config("variant=att_ppo", "obs_norm=running", "obs_clip=5", *SMALL))
    try:
        collector = iter(agent.collector)
        batch = next(collector)
        raw = agent.env.base_env.rollout(1)["observation"]  # the env hands out raw observations
        assert not any(isinstance(t, ObservationNorm) for t in agent.env.transform)
        estimate(agent, batch)
        agent.memory.extend(batch)
        assert torch.equal(agent.memory.read()["observation"], batch.reshape(-1)["observation"])
        mean = agent.obs_norm.mean.clone()
        agent.obs_norm.update(batch["observation"] * 3.0 + 1.0)  # the statistics move
        assert not torch.equal(agent.obs_norm.mean, mean)
        stored = agent.memory.read()["observation"]
        with torch.no_grad():  # a stored state and the same state queried now embed alike
            keys, _ = agent.critic.memory_keys()
            torch.testing.assert_close(keys, agent.encoder(stored.clone()), rtol=0, atol=0)
            expected = ((stored.double() - agent.obs_norm.mean) /
                        agent.obs_norm.var.sqrt().clamp_min(1e-2)).clamp(-5, 5).float()
            torch.testing.assert_close(agent.encoder[0](stored), expected)
        # actor, encoder and eval share the one normaliser
        assert agent.actor.module[0].module[0] is agent.obs_norm is agent.encoder[0]
        assert agent.eval_obs_norm is agent.obs_norm and raw.shape[-1] == stored.shape[-1]
    finally:
        agent.close()


def test_running_observation_norm_matches_moments_of_all_observations():
    from torchrl_attention.training.obs_norm import RunningObservationNorm

    g = torch.Generator().manual_seed(0)
    first, rest = torch.randn(50, 3, generator=g), [torch.randn(30, 3, generator=g) * 4 + 2 for _ in range(3)]
    norm = RunningObservationNorm(first.mean(0), first.std(0, unbiased=False), count=50)
    for x in rest:
        norm.update(x)
    every = torch.cat([first, *rest]).double()
    torch.testing.assert_close(norm.mean, every.mean(0))
    torch.testing.assert_close(norm.var, every.var(0, unbiased=False))
    assert norm.count.item() == 140


def test_running_observation_norm_bad_arguments_raise():
    from torchrl_attention.training.obs_norm import RunningObservationNorm

    with pytest.raises(ValueError, match="loc and scale must be"):
        RunningObservationNorm(torch.zeros(3), torch.ones(2), count=1)
    with pytest.raises(ValueError, match="count must be positive"):
        RunningObservationNorm(torch.zeros(3), torch.ones(3), count=0)
