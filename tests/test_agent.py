"""torchrl_attention.training.agent: make_agent wires the variant's critic, estimator, memory and optimiser."""
import pytest
import torch
from torchrl.objectives.value import GAE

from configs import SMALL, compose_config
from torchrl_attention.training.agent import make_agent
from torchrl_attention.training.loop import clip_gradients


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
            assert (agent.critic.learn_beta, agent.critic.kernel.name, agent.critic.effective_keys) == (False, "rbf", None)
            assert agent.critic.beta_ker == 1.0
            assert not any("log_beta" in name for name, _ in agent.critic.named_parameters())
        if estimator == "GAE":
            assert isinstance(agent.estimator, GAE)
        else:
            assert agent.estimator.memory is agent.memory and agent.estimator.beta_ret == 100.0
            assert (agent.estimator.kernel.name, agent.estimator.beta_ker) == ("rbf", 1.0)
        # the collector acts with the actor alone: the critic is not in the acting path
        assert agent.collector.policy is agent.actor or agent.actor in agent.collector.policy.modules()
        assert not any(p is q for p in agent.critic.parameters() for q in agent.actor.parameters())
    finally:
        agent.close()


def test_make_agent_learn_beta_critic_puts_log_beta_in_the_critic_param_group():
    agent = make_agent(compose_config("variant=att_critic", "critic_temperature=learned", "critic_temperature.beta=3", *SMALL))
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
