"""Checkpoints: exact environment round trip, every component restored, no pickle on load."""
import json

import pytest
import torch
from torchrl.checkpoint import Checkpoint, GlobalRNGState

from configs import SMALL, compose_config
from torchrl_attention.agent import make_agent, mark_segment_ends
from torchrl_attention.checkpointing import EnvironmentState, TrainingCheckpoint


@pytest.mark.parametrize("env", ["inverted_pendulum", "hopper", "ant"])
def test_environment_state_roundtrip_continues_the_same_trajectories(tmp_path, env):
    agent = make_agent(compose_config("variant=ppo", f"env={env}", *SMALL))
    try:
        collector = iter(agent.collector)
        next(collector)
        Checkpoint(envs=EnvironmentState(agent.env, agent.collector), rng=GlobalRNGState()).save(tmp_path / "c")
        expected = next(collector)
        next(collector)  # move on, then go back
        Checkpoint(envs=EnvironmentState(agent.env, agent.collector), rng=GlobalRNGState()).load(tmp_path / "c")
        again = next(collector)
        for key in ("observation", "action", ("next", "observation"), ("next", "reward"),
                    ("next", "done"), ("next", "episode_reward"), ("next", "step_count")):
            assert torch.equal(expected[key], again[key]), key
    finally:
        agent.close()


def test_environment_state_wrong_number_of_copies_raises():
    small = make_agent(compose_config("variant=ppo", *SMALL))
    other = make_agent(compose_config("variant=ppo", *SMALL[:2], "num_envs=4", "obs_norm_warmup=100", "eval_episodes=2"))
    try:
        state = EnvironmentState(small.env, small.collector).state_dict()
        with pytest.raises(ValueError, match="2 environment copies, this run has 4"):
            EnvironmentState(other.env, other.collector).load_state_dict(state)
    finally:
        small.close()
        other.close()


def test_training_checkpoint_restores_every_component(tmp_path):
    cfg = compose_config("variant=att_ppo", *SMALL, "reward_norm=true")
    agent = make_agent(cfg)
    batch = mark_segment_ends(next(iter(agent.collector)))
    agent.reward_scaler(batch["next", "reward"], batch["next", "done"])
    with torch.no_grad():
        agent.estimator(batch)
    agent.memory.extend(batch)
    for p in agent.actor.parameters():
        p.data.add_(1.0)
    path = TrainingCheckpoint(agent, cfg, tmp_path).save(3, [{"iteration": "3"}], force=True)
    saved_actor = {k: v.clone() for k, v in agent.actor.state_dict().items()}
    saved_memory = agent.memory.read()
    saved_var = agent.reward_scaler.var.clone()
    agent.close()

    cfg.resume = str(path)
    fresh = make_agent(cfg)
    try:
        iteration, rows = TrainingCheckpoint(fresh, cfg, tmp_path).restore()
        assert iteration == 3 and rows == [{"iteration": "3"}]
        for k, v in fresh.actor.state_dict().items():
            assert torch.equal(v, saved_actor[k]), k
        assert len(fresh.memory) == 200
        assert torch.equal(fresh.memory.read()["value_target"], saved_memory["value_target"])
        assert torch.equal(fresh.reward_scaler.var, saved_var)
    finally:
        fresh.close()


def test_training_checkpoint_loads_without_unpickling(tmp_path):
    cfg = compose_config("variant=att_ppo", *SMALL)
    agent = make_agent(cfg)
    try:
        path = TrainingCheckpoint(agent, cfg, tmp_path).save(1, [], force=True)
    finally:
        agent.close()
    manifest = json.loads((path / "manifest.json").read_text())
    adapters = {record["adapter"] for record in manifest["components"].values()}
    assert adapters <= {"torchrl.state_dict", "torchrl.json"}
    files = [p.name for p in path.rglob("*") if p.is_file()]
    assert not [f for f in files if f.endswith((".pt", ".pth", ".pkl", ".pickle"))]
    assert set(manifest["components"]) >= {"actor", "critic", "optimizer", "memory", "obs_norm",
                                           "environments", "rng", "run_state", "metrics", "config"}
