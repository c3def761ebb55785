"""torchrl_attention.training.envs: the deterministic evaluation."""
import torch

from configs import SMALL, compose_config
from torchrl_attention.training.agent import make_agent
from torchrl_attention.training.envs import evaluate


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
