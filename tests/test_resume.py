"""What a continued run may change (torchrl_attention.training.resume): skip_complete's previous attempt and
continued config, resume='s config rule, the bookkeeping keys and the keys a checkpoint predates."""
import pytest
from omegaconf import OmegaConf
from torchrl.checkpoint import Checkpoint

from configs import SMALL, compose_config
from torchrl_attention.training.agent import make_agent
from torchrl_attention.training.checkpointing import TrainingCheckpoint, save_checkpoint
from torchrl_attention.training.resume import (ADDED_KEYS, completed_run_conflict, continued_config, previous_attempt,
                                               resumed_config)


def test_previous_attempt_sees_complete_checkpoints_only(tmp_path):
    assert previous_attempt(tmp_path, 2) == (False, None)
    (tmp_path / "checkpoints" / ".checkpoint-000000000001.partial-0").mkdir(parents=True)  # a save killed midway
    assert previous_attempt(tmp_path, 2) == (False, None)
    (tmp_path / "checkpoints" / "checkpoint-000000000001").mkdir()
    assert previous_attempt(tmp_path, 2) == (False, tmp_path / "checkpoints")
    (tmp_path / "metrics.csv").write_text("iteration,frames\n1,200\n2,400")  # the last line still being written
    (tmp_path / "final_eval.json").write_text("{}")
    assert previous_attempt(tmp_path, 2)[0] is False
    (tmp_path / "metrics.csv").write_text("iteration,frames\n1,200\n2,400\n")
    assert previous_attempt(tmp_path, 2) == (True, tmp_path / "checkpoints")


def test_continued_config_resumes_its_own_run_and_refuses_another(tmp_path):
    cfg = compose_config("variant=ppo", *SMALL)
    agent = make_agent(cfg)
    try:
        saver = TrainingCheckpoint(agent, cfg, tmp_path)
        saver.save(1, [], force=True)
        latest = saver.save(2, [], force=True)
    finally:
        agent.close()
    out = continued_config(cfg, tmp_path / "checkpoints")
    assert out.resume == str(latest) and cfg.resume is None
    extended = continued_config(compose_config("variant=ppo", *SMALL, "total_frames=800", "skip_complete=true",
                                               "progress=none"), tmp_path / "checkpoints")
    assert extended.total_frames == 800 and extended.resume == str(latest)
    with pytest.raises(ValueError, match=r"is of another run \(seed=0 there, 1 here\); remove the folder"):
        continued_config(compose_config("variant=ppo", *SMALL, "seed=1"), tmp_path / "checkpoints")
    with pytest.raises(ValueError, match=r"another run \(variant\.name='ppo' there, 'att_critic' here\)"):
        continued_config(compose_config("variant=att_critic", *SMALL), tmp_path / "checkpoints")
    with pytest.raises(ValueError, match=r"another run \(total_frames=400 there, 200 here\)"):  # the rule of resume=
        continued_config(compose_config("variant=ppo", *[o for o in SMALL if "total" not in o], "total_frames=200"),
                         tmp_path / "checkpoints")


def test_completed_run_conflict_puts_back_the_config_of_a_run_trained_otherwise(tmp_path):
    cfg = compose_config("variant=ppo", *SMALL)
    save_checkpoint(Checkpoint(config=OmegaConf.to_container(cfg, resolve=False)), tmp_path / "checkpoints", 2)
    hydra_file = tmp_path / ".hydra" / "config.yaml"
    hydra_file.parent.mkdir()
    OmegaConf.save(cfg, hydra_file)
    written = hydra_file.read_bytes()
    assert completed_run_conflict(cfg, tmp_path, tmp_path / "checkpoints") is None
    assert completed_run_conflict(compose_config("variant=ppo", *SMALL, "progress=none"), tmp_path,
                                  tmp_path / "checkpoints") is None  # bookkeeping: the same run
    assert hydra_file.read_bytes() == written
    other = compose_config("variant=ppo", *SMALL, "optim.lr=0.001")
    OmegaConf.save(other, hydra_file)  # as Hydra writes it for the job it launches
    assert completed_run_conflict(other, tmp_path, tmp_path / "checkpoints") == "optim.lr=0.0003 there, 0.001 here"
    assert hydra_file.read_bytes() == written  # the run's own config, put back as Hydra wrote it
    assert completed_run_conflict(other, tmp_path, None) is None  # no checkpoint: nothing to tell
    older = {**OmegaConf.to_container(cfg, resolve=False), "beta_critic": 10.0}  # a version's removed key
    save_checkpoint(Checkpoint(config=older), tmp_path / "checkpoints", 3)
    OmegaConf.save(other, hydra_file)
    assert completed_run_conflict(other, tmp_path, tmp_path / "checkpoints") is None  # no rule across versions


# ------------------------------------------------------------------- resume=: what it may change

_SAVED = ["variant=att_ppo", *SMALL, "reward_norm=true", "checkpoint_every=1"]


@pytest.fixture
def saved_run(tmp_path):
    """A run's ``checkpoints/`` folder whose latest checkpoint holds its config (``_SAVED``)."""
    config = OmegaConf.to_container(compose_config(*_SAVED), resolve=False)
    save_checkpoint(Checkpoint(config=config), tmp_path / "checkpoints", 2)
    return tmp_path / "checkpoints"


def _resume(saved_run, *overrides):
    """What ``python scripts/train.py resume=<saved_run> <overrides>`` runs (``resumed_config``)."""
    given = [f"resume={saved_run}", *overrides]
    return resumed_config(compose_config(*given), saved_run, saved_run.parent / "new", overrides=given)


@pytest.mark.parametrize("overrides, conflict", [
    (["env=hopper"], "env.name='InvertedPendulum-v5' there, 'Hopper-v5' here"),
    (["variant=ppo"], "variant.name='att_ppo' there, 'ppo' here"),
    (["seed=3"], "seed=0 there, 3 here"),
    (["reward_norm=false"], "reward_norm=True there, False here"),
    (["frames_per_batch=400"], "frames_per_batch=200 there, 400 here"),
    (["critic_temperature.beta=3"], "critic_temperature.beta=10.0 there, 3 here"),
    (["optim.clip_grad=joint"], "optim.clip_grad='per_module' there, 'joint' here"),
    (["eval_episodes=5"], "eval_episodes=2 there, 5 here"),  # what the run measures
    (["device=cpu", "obs_norm=running"], "obs_norm='frozen' there, 'running' here"),  # the same device: no conflict
])
def test_resumed_config_refuses_a_conflicting_key_naming_both_values(saved_run, overrides, conflict):
    latest = saved_run / "checkpoint-000000000002"
    with pytest.raises(ValueError) as info:
        _resume(saved_run, *overrides)
    assert str(info.value) == (f"checkpoint {latest} is of another run ({conflict}); on resume only resume, "
                               "skip_complete, progress, logger, checkpoint_every, eval_every, threads and a larger "
                               "total_frames may change")


def test_resumed_config_refuses_a_smaller_total_frames(saved_run):
    with pytest.raises(ValueError, match=r"is of another run \(total_frames=400 there, 200 here\); on resume only"):
        _resume(saved_run, "total_frames=200")
    assert _resume(saved_run, "total_frames=400").total_frames == 400  # the same budget: nothing to extend


def test_resumed_config_applies_the_keys_that_may_change(saved_run):
    allowed = ["total_frames=1200", "progress=none", "logger=none", "checkpoint_every=0", "eval_every=1",
               "threads=2", "skip_complete=true"]
    # keys given with the checkpoint's own values (as written or once resolved) are no conflict
    same = ["variant=att_ppo", "env=inverted_pendulum", "seed=0", "reward_norm=true", "memory_capacity=400",
            "critic_temperature.beta=10"]
    out = _resume(saved_run, *allowed, *same)
    assert (out.total_frames, out.progress, out.logger.backend, out.checkpoint_every, out.eval_every, out.threads,
            out.skip_complete) == (1200, "none", None, 0, 1, 2, True)
    saved = compose_config(*_SAVED)
    for key in ("frames_per_batch", "num_envs", "obs_norm_warmup", "eval_episodes", "reward_norm", "memory_capacity"):
        assert out[key] == saved[key], key  # the rest is the checkpoint's, not this command's defaults
    assert out.critic_temperature.beta == 10.0 and out.resume == str(saved_run / "checkpoint-000000000002")


@pytest.mark.parametrize("override", ["experiment=quick", "cell=ppo_rn", "ratio=fpb500"])
def test_resumed_config_refuses_a_global_group_override(saved_run, override):
    with pytest.raises(ValueError, match=f"the group override '{override}' sets keys across the config"):
        _resume(saved_run, override)


def test_resumable_keys_are_listed_in_docs_training():
    from pathlib import Path

    from torchrl_attention.training.resume import RESUMABLE_KEYS

    doc = (Path(__file__).resolve().parents[1] / "docs" / "training.md").read_text()
    section = doc.split("## Checkpoint and resume", 1)[1]
    listed = section.split("**May change on resume**", 1)[1].split("\n\n", 1)[0]
    for key in RESUMABLE_KEYS:
        assert f"`{key}`" in listed, key


def test_continued_config_takes_a_checkpoint_that_predates_added_keys_at_their_old_value(tmp_path):
    """ADDED_KEYS: a checkpoint written before a key existed continues where the key has the value that computes
    what the run did then (here an att_ppo run without memory_terminal_capacity), and is refused where it has
    another."""
    temperatures = ("critic_temperature=learned", "ret_temperature=calibrated")
    cfg = compose_config("variant=att_ppo", *SMALL, *temperatures)
    config = OmegaConf.to_container(cfg, resolve=False)
    del config["memory_terminal_capacity"], config["variant"]["memory_terminal_capacity"]
    save_checkpoint(Checkpoint(config=config), tmp_path / "checkpoints", 2)
    out = continued_config(cfg, tmp_path / "checkpoints")
    assert out.resume == str(tmp_path / "checkpoints" / "checkpoint-000000000002")
    with pytest.raises(ValueError, match=r"another run \(memory_terminal_capacity='<absent>' there, 2000 here\)"):
        continued_config(compose_config("variant=att_ppo", *SMALL, *temperatures, "memory_terminal_capacity=2000"),
                         tmp_path / "checkpoints")
    # every added key is a key of the schema (of att_ppo's config), at a value it can take
    keys = OmegaConf.to_container(compose_config("variant=att_ppo", *SMALL), resolve=True)
    for key, value in ADDED_KEYS.items():
        node = keys
        for part in key.split("."):
            node = node[part]
        assert node == value or key in ("memory_sample", "variant.critic.memory_sample"), key


@pytest.mark.parametrize("removed, new", [("beta_critic", "critic_temperature.beta"),
                                          ("learn_beta_critic", "critic_temperature=learned"),
                                          ("ret_target_keys", "ret_temperature=calibrated")])
def test_a_checkpoint_with_a_removed_key_is_refused_in_one_line_naming_the_new_key(tmp_path, removed, new):
    """A run checkpointed when the temperatures were top-level keys (beta_critic, learn_beta_critic, ...)
    continues only with the version that wrote it: resume= and skip_complete say which key replaced it."""
    cfg = compose_config("variant=att_ppo", *SMALL)
    config = OmegaConf.to_container(cfg, resolve=False)
    config[removed] = {"beta_critic": 10.0, "learn_beta_critic": False, "ret_target_keys": None}[removed]
    save_checkpoint(Checkpoint(config=config), tmp_path / "checkpoints", 2)
    want = rf"was written by an older version \({removed} was removed: set {new}"
    with pytest.raises(ValueError, match=want):
        continued_config(cfg, tmp_path / "checkpoints")
    with pytest.raises(ValueError, match=want):
        resumed_config(cfg, tmp_path / "checkpoints", tmp_path / "run", overrides=[])
    # and the same config without it continues
    del config[removed]
    save_checkpoint(Checkpoint(config=config), tmp_path / "now" / "checkpoints", 2)
    assert continued_config(cfg, tmp_path / "now" / "checkpoints").resume.endswith("checkpoint-000000000002")


def test_a_checkpoint_from_before_the_kernel_objects_is_refused_naming_the_kernel_group(tmp_path):
    """A run checkpointed when the kernel was a string and its beta_ker a key of the critic and of attention-GAE
    holds ``variant.critic.beta_ker``: refused, in one line naming the group's key that replaced it."""
    cfg = compose_config("variant=att_ppo", *SMALL)
    config = OmegaConf.to_container(cfg, resolve=False)
    for key in ("critic_kernel", "ret_kernel"):
        config[key] = "rbf"
    config["variant"]["critic"].update(kernel="${critic_kernel}", beta_ker="${beta_ker}")
    config["variant"]["estimator"].update(kernel="${ret_kernel}", beta_ker="${beta_ker}")
    save_checkpoint(Checkpoint(config=config), tmp_path / "checkpoints", 2)
    want = r"was written by an older version \(variant.critic.beta_ker was removed: set critic_kernel.beta_ker"
    with pytest.raises(ValueError, match=want):
        continued_config(cfg, tmp_path / "checkpoints")
