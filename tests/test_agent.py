"""Agent assembly from the Hydra config: composition, validation, the pieces of the loop."""
import pytest
import torch
from omegaconf import OmegaConf
from torchrl.objectives.value import GAE

from configs import CONF, SMALL, compose_config
from torchrl_attention.agent import (
    evaluate,
    finished_episode_returns,
    make_agent,
    mark_segment_ends,
    validate_config,
)
from torchrl_attention.reward_norm import RewardScaler


@pytest.mark.parametrize("env", sorted(p.stem for p in (CONF / "env").glob("*.yaml")))
def test_config_env_group_composes_to_a_registered_v5_task(env):
    cfg = compose_config(f"env={env}")
    assert cfg.env.name.endswith("-v5")
    validate_config(cfg)


def test_config_env_group_holds_the_ten_tasks():
    names = {compose_config(f"env={p.stem}").env.name for p in (CONF / "env").glob("*.yaml")}
    assert names == {f"{n}-v5" for n in ("InvertedPendulum", "InvertedDoublePendulum", "Hopper",
                                         "HalfCheetah", "Walker2d", "Swimmer", "Reacher", "Pusher",
                                         "Ant", "Humanoid")}


@pytest.mark.parametrize("variant", ["ppo", "att_critic", "att_ppo"])
def test_config_variant_group_composes(variant):
    cfg = compose_config(f"variant={variant}")
    assert cfg.variant.name == variant
    OmegaConf.resolve(cfg)
    validate_config(cfg)


@pytest.mark.parametrize("logger", ["csv", "tensorboard", "wandb", "none"])
def test_config_logger_group_composes(logger):
    assert "backend" in compose_config(f"logger={logger}").logger


@pytest.mark.parametrize("launcher", ["local", "slurm"])
def test_config_launcher_group_composes(launcher):
    pytest.importorskip({"local": "hydra_plugins.hydra_joblib_launcher",
                         "slurm": "hydra_plugins.hydra_submitit_launcher"}[launcher])
    cfg = compose_config(f"hydra/launcher={launcher}", return_hydra_config=True)
    assert cfg.hydra.launcher._target_.startswith("hydra_plugins.")


def test_config_defaults_are_the_thesis_protocol():
    cfg = compose_config()
    assert (cfg.env.name, cfg.variant.name) == ("InvertedPendulum-v5", "att_ppo")
    assert (cfg.total_frames, cfg.frames_per_batch, cfg.memory_capacity) == (100_000, 2000, 6000)
    assert (cfg.beta_ret, cfg.beta_critic, cfg.gamma, cfg.lmbda) == (100.0, 10.0, 0.99, 0.95)
    assert cfg.variant.critic.beta == 10.0 and cfg.variant.estimator.beta_ret == 100.0
    assert (cfg.optim.lr, cfg.optim.epochs, cfg.optim.minibatch_size, cfg.loss.clip_epsilon) == (
        3e-4, 10, 64, 0.2)


@pytest.mark.parametrize(
    "overrides, match",
    [
        (["env.name=NoSuchEnv-v5"], "env.name='NoSuchEnv-v5' is not a registered"),
        (["variant.name=dqn"], "variant.name='dqn' is not one of"),
        (["total_frames=1000", "frames_per_batch=2000"], "frames_per_batch=2000 must not exceed total_frames=1000"),
        (["frames_per_batch=2001"], "frames_per_batch=2001 must be a multiple of num_envs=8"),
        (["variant=att_ppo", "memory_capacity=1000"], "memory_capacity=1000 must be an int >= frames_per_batch=2000"),
        (["variant=att_critic", "memory_capacity=1000"], "memory_capacity=1000 must be an int >= frames_per_batch"),
        (["beta_ret=0"], "beta_ret=0 must be positive"),
        (["beta_critic=-1"], "beta_critic=-1 must be positive"),
        (["variant.critic.beta=0"], "variant.critic.beta=0 must be positive"),
        (["gamma=1.5"], r"gamma=1.5 must be in \[0, 1\]"),
        (["device=tpu9"], "device='tpu9' is not a torch device"),
        (["eval_episodes=0"], "eval_episodes=0 must be a positive int"),
        (["checkpoint_every=-1"], "checkpoint_every=-1 must be an int >= 0"),
        (["reward_norm=maybe"], "reward_norm='maybe' must be true or false"),
    ],
)
def test_validate_config_bad_config_raises_one_clear_message(overrides, match):
    with pytest.raises(ValueError, match=match):
        validate_config(compose_config(*overrides))


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["optim.epochs=true"], "optim.epochs=True must be a positive int"),  # a bool is not an int (was: 1 epoch)
        (["optim.minibatch_size=false"], "optim.minibatch_size=False must be a positive int"),
        (["seed=abc"], "seed='abc' must be an int"),
        (["threads=0"], "threads=0 must be a positive int"),
        (["optim.lr=-1"], "optim.lr=-1 must be a positive number"),
        (["optim.max_grad_norm=0"], "optim.max_grad_norm=0 must be a positive number"),
        (["loss.critic_coeff=nan"], "loss.critic_coeff=nan must be a number >= 0"),
        (["network.num_cells=[]"], "network.num_cells=[] must be a non-empty list of positive ints"),
        (["progress=fancy"], "progress='fancy' is not one of ['auto', 'bar', 'lines', 'none']"),
        (["variant=att_ppo", "variant.encoder.embed_dim=0"], "variant.encoder.embed_dim=0 must be a positive int"),
    ],
)
def test_validate_config_keys_that_failed_inside_a_run_raise_at_start(overrides, message):
    with pytest.raises(ValueError) as info:
        validate_config(compose_config(*overrides))
    assert str(info.value) == message


def test_validate_config_ppo_ignores_memory_capacity():
    validate_config(compose_config("variant=ppo", "memory_capacity=10"))


@pytest.mark.parametrize("variant, estimator", [("ppo", "GAE"), ("att_critic", "GAE"),
                                                ("att_ppo", "AttentionGAE")])
def test_make_agent_variant_wires_critic_and_estimator(variant, estimator):
    agent = make_agent(compose_config(f"variant={variant}", *SMALL))
    try:
        assert type(agent.estimator).__name__ == estimator
        assert (agent.memory is None) == (variant == "ppo")
        assert type(agent.critic).__name__ == ("ValueOperator" if variant == "ppo" else "AttentionValueOperator")
        if variant != "ppo":
            assert agent.critic.memory is agent.memory and agent.critic.beta == 10.0
        if estimator == "GAE":
            assert isinstance(agent.estimator, GAE)
        else:
            assert agent.estimator.memory is agent.memory and agent.estimator.beta_ret == 100.0
        # the collector acts with the actor alone: the critic is not in the acting path
        assert agent.collector.policy is agent.actor or agent.actor in agent.collector.policy.modules()
        assert not any(p is q for p in agent.critic.parameters() for q in agent.actor.parameters())
    finally:
        agent.close()


def test_make_agent_same_seed_same_first_batch():
    batches = []
    for _ in range(2):
        agent = make_agent(compose_config("variant=ppo", *SMALL, "seed=3"))
        batches.append(next(iter(agent.collector)))
        agent.close()
    assert torch.equal(batches[0]["observation"], batches[1]["observation"])
    assert torch.equal(batches[0]["action"], batches[1]["action"])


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


def test_evaluate_same_seed_same_returns_and_no_global_rng_draw():
    agent = make_agent(compose_config("variant=ppo", *SMALL))
    try:
        state = torch.get_rng_state()
        first = evaluate(agent.eval_env, agent.actor, seed=5, max_steps=1000)
        assert torch.equal(torch.get_rng_state(), state)
        second = evaluate(agent.eval_env, agent.actor, seed=5, max_steps=1000)
        assert first.shape == (2,) and torch.equal(first, second) and bool((first > 0).all())
    finally:
        agent.close()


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


def test_reward_scaler_matches_per_step_running_std_of_discounted_return():
    torch.manual_seed(0)
    gamma = 0.9
    reward = torch.randn(3, 50, 1)
    done = torch.rand(3, 50, 1) < 0.1
    scaler = RewardScaler(3, gamma=gamma)
    scaled = scaler(reward[:, :20], done[:, :20])
    scaled = torch.cat([scaled, scaler(reward[:, 20:], done[:, 20:])], 1)
    # reference: the discounted returns of every step, as a loop
    returns, running = [], torch.zeros(3, dtype=torch.float64)
    for t in range(50):
        running = running * gamma + reward[:, t, 0].double()
        returns.append(running.clone())
        running = running * (~done[:, t, 0])
    returns = torch.stack(returns, 1)
    assert torch.allclose(scaler.var, returns.var(unbiased=False), rtol=1e-10)
    assert torch.allclose(scaler.mean, returns.mean(), rtol=1e-10)
    expected_last = reward[:, 20:] / (returns.var(unbiased=False) + 1e-8).sqrt().float()
    assert torch.allclose(scaled[:, 20:], expected_last, rtol=1e-5)


def test_reward_scaler_bad_shape_raises():
    with pytest.raises(ValueError, match="reward must be"):
        RewardScaler(2, gamma=0.9)(torch.zeros(3, 4), torch.zeros(3, 4, dtype=torch.bool))
    with pytest.raises(ValueError, match="gamma"):
        RewardScaler(2, gamma=1.5)
