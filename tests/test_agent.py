"""Agent assembly from the Hydra config: composition, validation, the pieces of the loop."""
import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.objectives.value import GAE

from configs import CONF, SMALL, compose_config
from torchrl_attention.training.agent import make_agent
from torchrl_attention.training.config import validate_config
from torchrl_attention.training.envs import evaluate
from torchrl_attention.training.loop import (clip_gradients, estimate, explained_variance, finished_episode_returns,
                                             mark_segment_ends, spread_signal)
from torchrl_attention.training.reward_norm import RewardScaler
from torchrl.envs import ObservationNorm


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
    # the raw-reward fix (docs/results/raw_reward_ablation), the same for every variant
    assert cfg.optim.clip_grad == "per_module" and cfg.optim.max_grad_norm == 0.5
    assert (cfg.obs_norm, cfg.obs_clip, cfg.num_envs) == ("frozen", None, 8)
    assert cfg.variant.encoder.init == "default" and cfg.variant.critic.empty_memory == "constant"


@pytest.mark.parametrize(
    "overrides, match",
    [
        (["env.name=NoSuchEnv-v5"], "env.name='NoSuchEnv-v5' is not a registered"),
        (["variant.name=dqn"], "variant.name='dqn' is not one of"),
        (["total_frames=1000", "frames_per_batch=2000"], "frames_per_batch=2000 must not exceed total_frames=1000"),
        (["frames_per_batch=2001"], "frames_per_batch=2001 must be a multiple of num_envs=8"),
        (["variant=att_ppo", "memory_capacity=1000"], "memory_capacity=1000 must be an int >= frames_per_batch=2000"),
        (["variant=att_critic", "memory_capacity=1000"], "memory_capacity=1000 must be an int >= frames_per_batch"),
        (["beta_ret=0"], "beta_ret=0.0 must be positive"),
        (["beta_critic=-1"], "beta_critic=-1.0 must be positive"),
        (["variant.critic.beta=0"], "variant.critic.beta=0 must be positive"),
        (["gamma=1.5"], r"gamma=1.5 must be in \[0, 1\]"),
        (["device=tpu9"], "device='tpu9' is not a torch device"),
        (["eval_episodes=0"], "eval_episodes=0 must be a positive int"),
        (["checkpoint_every=-1"], "checkpoint_every=-1 must be an int >= 0"),
        (["optim.clip_grad=global"], "optim.clip_grad='global' is not one of"),
        (["obs_clip=0"], "obs_clip=0.0 must be a positive number or null"),
    ],
)
def test_validate_config_bad_config_raises_one_clear_message(overrides, match):
    with pytest.raises(ValueError, match=match):
        validate_config(compose_config(*overrides))


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["threads=0"], "threads=0 must be a positive int"),
        (["optim.lr=-1"], "optim.lr=-1.0 must be a positive number"),
        (["optim.max_grad_norm=0"], "optim.max_grad_norm=0.0 must be a positive number"),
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


@pytest.mark.parametrize("override, key", [
    ("optim.epochs=true", "optim.epochs"),  # a bool is not an int
    ("optim.minibatch_size=false", "optim.minibatch_size"),
    ("seed=abc", "seed"),
    ("total_frames=1e5", "total_frames"),
    ("reward_norm=maybe", "reward_norm"),
    ("obs_clip=abc", "obs_clip"),
])
def test_config_schema_refuses_a_wrong_type_naming_the_key(override, key):
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException) as info:
        compose_config(override)
    message = f"{info.value}\n{info.value.__cause__}"
    assert f"Error merging override {override}" in message and f"full_key: {key}" in message, message


def test_validate_config_range_checks_untyped_configs_too():
    # a config that did not come through the schema (OmegaConf.create) still gets the range checks
    cfg = OmegaConf.create({"env": {"name": "InvertedPendulum-v5"}, "variant": {"name": "ppo"},
                            "total_frames": 100, "frames_per_batch": 100, "num_envs": 4,
                            "optim": {"epochs": True}})
    with pytest.raises(ValueError, match=r"^optim.epochs=True must be a positive int$"):
        validate_config(cfg)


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
            # the temperature's defaults are the thesis's fixed rbf pair (docs/temperatures.md)
            assert (agent.critic.learn_beta, agent.critic.kernel, agent.critic.target_keys) == (False, "rbf", None)
            assert not any("log_beta" in name for name, _ in agent.critic.named_parameters())
        if estimator == "GAE":
            assert isinstance(agent.estimator, GAE)
        else:
            assert agent.estimator.memory is agent.memory and agent.estimator.beta_ret == 100.0
            assert agent.estimator.kernel == "rbf"
        # the collector acts with the actor alone: the critic is not in the acting path
        assert agent.collector.policy is agent.actor or agent.actor in agent.collector.policy.modules()
        assert not any(p is q for p in agent.critic.parameters() for q in agent.actor.parameters())
    finally:
        agent.close()


def test_make_agent_learn_beta_critic_puts_log_beta_in_the_critic_param_group():
    agent = make_agent(compose_config("variant=att_critic", "learn_beta_critic=true", "beta_critic=3", *SMALL))
    try:
        critic_group = next(g for g in agent.optimizer.param_groups if g["name"] == "critic")
        assert any(p is agent.critic.log_beta for p in critic_group["params"])
        assert agent.critic.beta == pytest.approx(3.0)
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


def test_make_agent_optimizer_groups_are_actor_then_critic():
    agent = make_agent(compose_config("variant=att_ppo", *SMALL))
    try:
        groups = agent.optimizer.param_groups
        assert [g["name"] for g in groups] == ["actor", "critic"]
        assert {id(p) for p in groups[0]["params"]} == {id(p) for p in agent.actor.parameters()}
        assert {id(p) for p in groups[1]["params"]} == {id(p) for p in agent.encoder.parameters()}
    finally:
        agent.close()


def test_make_agent_obs_clip_bounds_collected_observations():
    agent = make_agent(compose_config("variant=ppo", "obs_clip=0.5", *SMALL))
    try:
        obs = next(iter(agent.collector))["observation"]
        assert obs.abs().max() <= 0.5 and bool((obs.abs() == 0.5).any())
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


def test_one_adam_with_a_group_per_module_equals_two_adams():
    """docs/training.md's claim: per-module clipping with one Adam is Algorithm 1's two optimisers."""
    torch.manual_seed(0)
    a, b = torch.nn.Linear(3, 2), torch.nn.Linear(3, 1)
    a2, b2 = torch.nn.Linear(3, 2), torch.nn.Linear(3, 1)
    a2.load_state_dict(a.state_dict()), b2.load_state_dict(b.state_dict())
    one = torch.optim.Adam([{"params": list(a.parameters())}, {"params": list(b.parameters())}],
                           lr=1e-2, eps=1e-5, fused=True)
    two = [torch.optim.Adam(m.parameters(), lr=1e-2, eps=1e-5, fused=True) for m in (a2, b2)]
    for step in range(5):
        x = torch.randn(8, 3)
        for modules, opts in (((a, b), [one]), ((a2, b2), two)):
            loss = modules[0](x).square().sum() * 100.0 + modules[1](x).sum()
            for o in opts:
                o.zero_grad()
            loss.backward()
            clip_gradients([list(modules[0].parameters()), list(modules[1].parameters())], 0.5, per_module=True)
            for o in opts:
                o.step()
    for p, q in zip([*a.parameters(), *b.parameters()], [*a2.parameters(), *b2.parameters()]):
        assert torch.equal(p, q)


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


def test_make_agent_builds_a_saved_config_naming_the_former_modules():
    # run folders and checkpoints saved before the package layout name the factories' old modules
    cfg = compose_config("variant=att_critic", *SMALL)
    cfg.variant.encoder._target_ = "torchrl_attention.critic.make_encoder"
    agent = make_agent(cfg)
    agent.close()
    assert type(agent.encoder).__name__ == "TanhMLP"
    cfg = compose_config("variant=ppo", *SMALL)
    cfg.variant.critic._target_ = "torchrl_attention.agent.make_mlp_critic"
    make_agent(cfg).close()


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


def test_finished_returns_are_monte_carlo_returns_of_the_episodes_that_end_in_the_batch():
    from torchrl_attention.training.loop import explained_variance_of, finished_returns

    def flags(rows):
        return torch.tensor(rows).unsqueeze(-1)
    # two env rows of 5 steps: row 0 terminates at step 1, truncates at 3, then is cut by the batch end;
    # row 1 runs on to the batch end (no episode ends in it)
    terminated = flags([[0, 1, 0, 0, 0], [0, 0, 0, 0, 0]]).bool()
    truncated = flags([[0, 0, 0, 1, 0], [0, 0, 0, 0, 0]]).bool()
    reward = torch.arange(10.0).reshape(2, 5, 1)
    batch = TensorDict({"next": {"reward": reward, "done": terminated | truncated, "terminated": terminated,
                                 "truncated": truncated}}, [2, 5])
    returns, finished = finished_returns(batch, gamma=0.5)
    assert finished.tolist() == [True, True, True, True, False] + [False] * 5
    torch.testing.assert_close(returns[:4], torch.tensor([0 + 0.5 * 1, 1.0, 2 + 0.5 * 3, 3.0]))
    assert explained_variance_of(returns[finished], returns[finished]) == 1.0
    assert explained_variance_of(torch.ones(1), torch.zeros(1)) is None  # one target: nothing to explain
