"""Checkpoints: exact environment round trip, every component restored, no pickle on load,
integrity (sizes and checksums verified on restore), saves that are complete or absent."""
import json
import pickle
import random

import numpy as np
import pytest
import torch
from torchrl.checkpoint import Checkpoint, GlobalRNGState, StateDictCheckpointAdapter

from configs import SMALL, compose_config
from torchrl_attention.training.agent import make_agent
from torchrl_attention.training.loop import estimate
from torchrl_attention.training.checkpointing import (
    EnvironmentState,
    TrainingCheckpoint,
    save_checkpoint,
    verify_checkpoint,
)
from torchrl_attention.training.resume import resumed_config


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


def _trained_agent(variant):
    """An agent after one collect, estimate, optimiser step and store: every component has state."""
    cfg = compose_config(f"variant={variant}", *SMALL, "reward_norm=true")
    agent = make_agent(cfg)
    batch = estimate(agent, next(iter(agent.collector)))
    data = batch.select("observation", "action", agent.loss.tensor_keys.sample_log_prob, "advantage",
                        "value_target").reshape(-1)
    out = agent.loss(data[:64])
    agent.optimizer.zero_grad()
    (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
    agent.optimizer.step()
    if agent.memory is not None:
        agent.memory.extend(batch)
    return cfg, agent, batch


def _state(agent):
    """Every restorable piece of an agent's state, cloned."""
    optim = agent.optimizer.state_dict()
    state = {
        "actor": {k: v.clone() for k, v in agent.actor.state_dict().items()},
        "critic": {k: v.clone() for k, v in agent.critic.state_dict().items()},
        "adam": {(i, k): v.clone() for i, s in optim["state"].items() for k, v in s.items()},
        "lr": [g["lr"] for g in optim["param_groups"]],
        "obs_norm": (agent.obs_norm.loc.clone(), agent.obs_norm.scale.clone()),
        "eval_obs_norm": agent.eval_env.transform[-1].loc.clone(),
        "reward_scaler": {k: v.clone() for k, v in agent.reward_scaler.state_dict().items()},
        "rng": (torch.get_rng_state(), np.random.get_state()[1].copy(), random.getstate()),
    }
    if agent.memory is not None:
        state["memory"] = agent.memory.read().clone()
    return state


def _assert_same_state(got, want):
    assert got.keys() == want.keys()
    for part in ("actor", "critic", "adam", "reward_scaler"):
        assert got[part].keys() == want[part].keys(), part
        for k in want[part]:
            assert torch.equal(got[part][k], want[part][k]), (part, k)
    assert got["lr"] == want["lr"]
    assert all(torch.equal(a, b) for a, b in zip(got["obs_norm"], want["obs_norm"]))
    assert torch.equal(got["eval_obs_norm"], want["eval_obs_norm"])
    assert torch.equal(got["rng"][0], want["rng"][0]) and np.array_equal(got["rng"][1], want["rng"][1])
    assert got["rng"][2] == want["rng"][2]
    if "memory" in want:
        assert got["memory"].batch_size == want["memory"].batch_size
        assert (got["memory"] == want["memory"]).all()


@pytest.mark.parametrize("variant", ["ppo", "att_ppo"])  # MLP critic; attention critic (the encoder)
def test_training_checkpoint_restores_every_component_after_perturbation(tmp_path, variant):
    cfg, agent, batch = _trained_agent(variant)
    try:
        path = TrainingCheckpoint(agent, cfg, tmp_path / "run").save(3, [{"iteration": "3"}], force=True)
        saved = _state(agent)
        assert saved["adam"] and saved["lr"] == [3e-4, 3e-4]
        # perturb every component in place: a restore that skips one leaves it perturbed
        with torch.no_grad():
            for module in (agent.actor, agent.critic):
                for p in module.parameters():
                    p.add_(0.5)
        for group in agent.optimizer.param_groups:
            group["lr"] = 1.0
        for s in agent.optimizer.state.values():
            for v in s.values():
                v.add_(1.0)
        agent.obs_norm.loc.add_(1.0)
        agent.obs_norm.scale.mul_(2.0)
        agent.eval_env.transform[-1].loc.add_(1.0)
        for v in agent.reward_scaler.state_dict().values():
            v.add_(1.0)
        if agent.memory is not None:
            more = batch.clone()
            more["value_target"] = more["value_target"] + 7.0
            agent.memory.extend(more[:, :50])
        torch.manual_seed(123), np.random.seed(123), random.seed(123)
        perturbed = _state(agent)
        for part in saved:
            with pytest.raises(AssertionError):
                _assert_same_state({**saved, part: perturbed[part]}, saved)

        cfg.resume = str(path)
        iteration, rows = TrainingCheckpoint(agent, cfg, tmp_path / "resumed").restore()
        assert iteration == 3 and rows == [{"iteration": "3"}]
        _assert_same_state(_state(agent), saved)
    finally:
        agent.close()


def _refuse(*args, **kwargs):
    raise AssertionError("unpickling was attempted")


def _forbid_unpickling(monkeypatch):
    for name in ("load", "loads", "Unpickler"):
        monkeypatch.setattr(pickle, name, _refuse)
    monkeypatch.setattr(torch, "load", _refuse)


def test_training_checkpoint_restores_with_unpickling_made_to_fail(tmp_path, monkeypatch):
    cfg, agent, _ = _trained_agent("att_ppo")
    try:
        path = TrainingCheckpoint(agent, cfg, tmp_path).save(1, [], force=True)
        saved = _state(agent)
        # the patch bites: a checkpoint component saved in torch's (pickle) format cannot be loaded
        other = Checkpoint(net=torch.nn.Linear(2, 1)).register_adapter(
            torch.nn.Module, StateDictCheckpointAdapter(payload_format="torch"))
        other.save(tmp_path / "pickled")
        _forbid_unpickling(monkeypatch)
        with pytest.raises(Exception, match="unpickling was attempted"):
            other.load(tmp_path / "pickled")
        cfg.resume = str(path)
        TrainingCheckpoint(agent, cfg, tmp_path / "resumed").restore()
        _assert_same_state(_state(agent), saved)
    finally:
        agent.close()
    manifest = json.loads((path / "manifest.json").read_text())
    assert set(manifest["components"]) >= {"actor", "critic", "optimizer", "memory", "obs_norm", "reward_scaler",
                                           "environments", "rng", "run_state", "metrics", "config"}


# ------------------------------------------------------------------- integrity


def _small_checkpoint(directory, step=1):
    torch.manual_seed(0)
    return save_checkpoint(Checkpoint(net=torch.nn.Linear(64, 64), run_state={"step": step}), directory, step)


def _weight_file(path):
    """The 64 x 64 weight's memmap (16,384 bytes)."""
    (weight,) = [p for p in (path / "components").rglob("*.memmap") if p.stat().st_size == 64 * 64 * 4]
    return weight


def test_save_checkpoint_records_size_and_checksum_of_every_file(tmp_path):
    path = _small_checkpoint(tmp_path)
    record = json.loads((path / "manifest.json").read_text())["metadata"]["integrity"]
    files = sorted(p.relative_to(path).as_posix() for p in path.rglob("*") if p.is_file())
    assert record["algorithm"] == "sha256"
    assert sorted(record["files"]) == [f for f in files if f != "manifest.json"]
    weight = _weight_file(path).relative_to(path).as_posix()
    assert record["files"][weight]["size"] == 16_384 and len(record["files"][weight]["sha256"]) == 64
    verify_checkpoint(path)


def test_verify_checkpoint_truncated_file_raises_naming_it(tmp_path):
    path = _small_checkpoint(tmp_path)
    weight = _weight_file(path)
    weight.write_bytes(weight.read_bytes()[:100])  # a full disk or a killed copy
    name = weight.relative_to(path).as_posix()
    with pytest.raises(ValueError, match=f"is damaged: {name} has 100 bytes, its manifest says 16384$"):
        verify_checkpoint(path)


def test_verify_checkpoint_flipped_byte_raises_naming_it(tmp_path):
    path = _small_checkpoint(tmp_path)
    weight = _weight_file(path)
    data = bytearray(weight.read_bytes())
    data[5000] ^= 0x01
    weight.write_bytes(bytes(data))
    name = weight.relative_to(path).as_posix()
    with pytest.raises(ValueError, match=f"is damaged: {name} does not match the SHA-256 in its manifest"):
        verify_checkpoint(path)


@pytest.mark.parametrize("damage", ["missing", "extra", "manifest"])
def test_verify_checkpoint_missing_extra_file_or_bad_manifest_raises(tmp_path, damage):
    path = _small_checkpoint(tmp_path)
    if damage == "missing":
        _weight_file(path).unlink()
        match = "is missing"
    elif damage == "extra":
        (path / "components" / "stray.bin").write_bytes(b"x")
        match = "components/stray.bin is not in its manifest's integrity record"
    else:
        (path / "manifest.json").write_text('{"format": ')
        match = "manifest.json cannot be read"
    with pytest.raises(ValueError, match=match):
        verify_checkpoint(path)


def test_verify_checkpoint_without_record_warns(tmp_path):
    Checkpoint(net=torch.nn.Linear(2, 1)).save(tmp_path / "old")  # torchrl alone: no integrity record
    with pytest.warns(UserWarning, match="no integrity record"):
        verify_checkpoint(tmp_path / "old")


def test_save_checkpoint_keeps_last_two_and_clears_a_killed_saves_leftovers(tmp_path):
    for step in (1, 2):
        _small_checkpoint(tmp_path, step)
    # what a killed save leaves: our partial folder, torchrl's stage folder inside the same parent
    for leftover in (".checkpoint-000000000003.partial-dead", "..checkpoint-000000000003.partial-dead.stage-0"):
        (tmp_path / leftover).mkdir()
        (tmp_path / leftover / "half.memmap").write_bytes(b"\0" * 10)
    (tmp_path / "notes.txt").write_text("not ours")
    assert Checkpoint.is_checkpoint(tmp_path / "checkpoint-000000000002")
    _small_checkpoint(tmp_path, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint-000000000002", "checkpoint-000000000003",
                                                          "notes.txt"]


def test_save_checkpoint_failing_save_leaves_the_previous_one(tmp_path):
    _small_checkpoint(tmp_path, 1)

    class Broken:
        def state_dict(self):
            raise OSError("No space left on device")

        def load_state_dict(self, state):
            pass

    with pytest.raises(OSError, match="No space left"):
        save_checkpoint(Checkpoint(net=torch.nn.Linear(2, 1), broken=Broken()), tmp_path, 2)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint-000000000001"]
    verify_checkpoint(tmp_path / "checkpoint-000000000001")


def test_restore_damaged_latest_checkpoint_refused_naming_file_and_previous(tmp_path):
    cfg = compose_config("variant=ppo", *SMALL)
    agent = make_agent(cfg)
    try:
        saver = TrainingCheckpoint(agent, cfg, tmp_path)
        first = saver.save(1, [], force=True)
        latest = saver.save(2, [], force=True)
        weight = sorted(p for p in (latest / "components").glob("*-actor/state/*.memmap")
                        if p.stat().st_size == 64 * 64 * 4)[0]
        weight.write_bytes(weight.read_bytes()[:100])  # the case: read back as 99.4% zeros
        message = rf"{weight.relative_to(latest)} has 100 bytes, its manifest says 16384; the previous checkpoint is {first}$"
        with pytest.raises(ValueError, match=message):
            resumed_config(cfg, tmp_path / "checkpoints", tmp_path / "new")
        before = {k: v.clone() for k, v in agent.actor.state_dict().items()}
        cfg.resume = str(tmp_path / "checkpoints")
        with pytest.raises(ValueError, match=message):
            TrainingCheckpoint(agent, cfg, tmp_path / "new").restore()
        assert all(torch.equal(v, before[k]) for k, v in agent.actor.state_dict().items())  # nothing loaded
    finally:
        agent.close()
