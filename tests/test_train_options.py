"""No training option is silently ignored: each one that changes what a run computes changes the run.

A run is ``scripts/train.py``'s own ``train()`` (the loop the app runs, in this process: the config goes
where the script sends it), two iterations of 64 frames. Each case changes one option of a baseline;
what the run computed (``metrics.csv`` but its timings and the columns that only report a setting,
and ``final_eval.json``) must differ from the baseline's. A twin of each baseline must not: the
difference is the option's, not noise. Every key of the schema (of each variant's config) has a case
here, is an interpolation of a key that has one, or is listed with the reason it has none
(``test_train_options_every_key_has_a_case``). Two options are also checked where they act: the clip
mode (the raw-reward fix) on the gradients that reach Adam, ``obs_norm=running`` on its updates.
"""
import csv
import json
import math
import tempfile
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from torch.optim.optimizer import register_optimizer_step_pre_hook

from configs import compose_config
from torchrl_attention.training import checkpointing
from torchrl_attention.training.machine import read_machines
from torchrl_attention.training.resume import RESUMABLE_KEYS

ROOT = Path(__file__).resolve().parents[1]
BASE = ["total_frames=128", "frames_per_batch=64", "num_envs=4", "obs_norm_warmup=32", "memory_capacity=128",
        "eval_every=0", "eval_episodes=1", "checkpoint_every=0", "logger=none", "progress=none",
        "optim.epochs=2", "optim.minibatch_size=32"]
BASELINES = {"att_ppo": ["variant=att_ppo"], "ppo": ["variant=ppo"],
             # a third iteration: the critic attends over a memory that has overflowed (or not)
             "att_ppo_3": ["variant=att_ppo", "total_frames=192"],
             # three iterations over a one-batch memory: the second store evicts the first batch's falls
             "att_ppo_3_small": ["variant=att_ppo", "total_frames=192", "memory_capacity=64"],
             "att_ppo_calibrated": ["variant=att_ppo", "critic_temperature=calibrated", "ret_temperature=calibrated"],
             # three iterations reusing the last batch, a band narrow enough that the learning-rate rule acts
             "att_ppo_reuse": ["variant=att_ppo", "total_frames=192", "reuse.batches=1", "reuse.clip_epsilon=0.002"],
             "ppo_reuse": ["variant=ppo", "total_frames=192", "reuse.batches=1", "reuse.clip_epsilon=0.002"],
             # the encoder objective on: its own numbers
             "att_ppo_bisim": ["variant=att_ppo", "bisim.coeff=1"]}
#: Columns that report a setting rather than what was computed with it (a run that ignored
#: ``reward_norm`` or ``memory_capacity`` would still report it)
REPORTS = ("train/reward_scale", "memory/size", "eval/episodes", "critic/beta", "estimate/beta_ret",
           "reuse/samples", "reuse/actor_lr")

#: (baseline, one option changed); the attention keys on att_ppo, the MLP critic's and TorchRL GAE's on ppo
CASES = [("att_ppo", case) for case in [
    "env=hopper", "variant=ppo", "variant=att_critic", "seed=1",
    "total_frames=192", "frames_per_batch=32", "num_envs=2",
    "gamma=0.9", "lmbda=0.5", "reward_norm=true",
    "critic_temperature.beta=3", "ret_temperature.beta=10", "beta_ker=0.3",
    "critic_kernel.beta_ker=0.3", "ret_kernel.beta_ker=0.3",  # each kernel's beta_ker on its own
    "variant.critic.empty_memory=batch_returns", "variant.estimator.recursion=trajectory",
    "variant.encoder.embed_dim=8", "variant.encoder.num_cells=[32]", "variant.encoder.init=orthogonal",
    "obs_norm_warmup=64", "obs_norm=running", "obs_clip=0.5", "network.num_cells=[32]",
    "optim.lr=1e-3", "optim.eps=1e-2", "optim.max_grad_norm=0.05", "optim.clip_grad=joint",
    "optim.epochs=1", "optim.minibatch_size=16",
    "loss.clip_epsilon=0.01", "loss.entropy_coeff=0.01", "loss.critic_coeff=1.0", "loss.loss_critic_type=l1",
    "loss.normalize_advantage=false",
    "eval_every=1", "eval_episodes=2", "memory_sample=16",
    # the temperatures and kernels (docs/temperatures.md)
    "critic_temperature=learned", "critic_temperature=calibrated", "critic_kernel=gaussian", "ret_kernel=gaussian",
    "ret_temperature=calibrated",  # attention-GAE's beta_ret calibrated (docs/temperatures.md, design 4)
]] + [("att_ppo_calibrated", case) for case in [  # the calibrated temperatures' own numbers
    "critic_temperature.effective_keys=8", "ret_temperature.effective_keys=4", "ret_temperature.max_rows=16",
]] + [("ppo", case) for case in ["gamma=0.9", "lmbda=0.5", "variant.critic.num_cells=[32]", "optim.clip_grad=joint"]
      ] + [("att_ppo_3", "memory_capacity=64"), ("att_ppo_3_small", "memory_terminal_capacity=64"),
           ("att_ppo_3", "reuse.batches=1"), ("ppo", "reuse.batches=1"),  # the last batches in the policy update
           ("att_ppo_3", "residual_critic=true"),  # an MLP corrected by attention over its residuals
           ("att_ppo", "bisim.coeff=1"),  # the encoder objective (docs/method.md#the-encoder-objective)
           ("att_ppo_bisim", "bisim.coeff=3"), ("att_ppo_bisim", "bisim.gamma=0.5"),
           ("att_ppo_bisim", "bisim.reward_scale=3"),
      ] + [(name, case) for name in ("att_ppo_reuse", "ppo_reuse") for case in [
          "reuse.batches=2", "reuse.clip_epsilon=0.05", "reuse.adapt_lr=false", "reuse.adapt_factor=0.5"]]

#: Keys with no must-differ case, and why.
NO_CASE = {
    **{key: "bookkeeping: may change on resume (RESUMABLE_KEYS)" for key in RESUMABLE_KEYS if key != "eval_every"},
    "device": "where, not what: one device here (CUDA against CPU: tests/test_gpu.py)",
    "compile": "how, not what: the same step compiled (tests/test_compile.py: taken, its values and gradients "
               "the eager step's, and a run with it)",
    "variant.critic.compile": "${compile} (see compile)",
    "variant.encoder": "null for ppo (no encoder); the attention variants' encoder keys have cases",
    "variant.memory_capacity": "null for ppo (no memory); ${memory_capacity}, which has a case, for the others",
    "variant.memory_terminal_capacity": "null for ppo (no memory); ${memory_terminal_capacity}, which has a case",
    "variant.critic.memory_sample": "${memory_sample}, which has a case (att_critic's and att_ppo's critic)",
    "variant.critic.temperature": "${critic_temperature}, whose choice and beta have cases",
    "variant.estimator.ret_temperature": "${ret_temperature}, whose choice and beta have cases",
    "variant.critic.kernel": "${critic_kernel}, whose choice and beta_ker have cases",
    "variant.estimator.kernel": "${ret_kernel}, whose choice and beta_ker have cases",
    "variant.encoder._target_": "the one encoder factory (variant= cases change the critic and the estimator)",
    "variant.critic._target_": "the variant=ppo case (MLP critic) changes it",
    "variant.estimator._target_": "the variant=att_critic case (TorchRL GAE) changes it",
    "shadow_critic": "adds the shadow's columns and changes none of the run's own (tested in test_train.py: "
                     "test_train_shadow_critic_changes_nothing_the_run_computes_and_resumes)",
    **{f"variant.{part}._partial_": "Hydra plumbing (a factory, not an option)"
       for part in ("encoder", "critic", "estimator")},
}


def _key(case):
    key = case.partition("=")[0]
    return {"env": "env.name", "variant": "variant.name", "critic_temperature": "critic_temperature._target_",
            "ret_temperature": "ret_temperature._target_", "critic_kernel": "critic_kernel._target_",
            "ret_kernel": "ret_kernel._target_"}.get(key, key)  # a group: the object it selects


@pytest.fixture(scope="module")
def train():
    """The training app's ``train(cfg, run_dir)`` (``torchrl_attention.app``) over ``BASE`` and overrides, each run once (memoised; but
    ``again=True``). Checkpoint saves are skipped (they change nothing computed); spied on: the gradients
    each Adam step is given (per parameter group) and the updates of the running observation statistics."""
    from torchrl_attention.training.obs_norm import RunningObservationNorm

    from torchrl_attention import app as script
    spied = {"grads": [], "obs_norm_updates": 0}

    def record(optimizer, args, kwargs):
        spied["grads"].append([math.hypot(*(float(p.grad.norm()) for p in group["params"] if p.grad is not None))
                               for group in optimizer.param_groups])

    update = RunningObservationNorm.update

    def counted_update(self, obs):
        spied["obs_norm_updates"] += 1
        return update(self, obs)

    validate_args = torch.distributions.Distribution._validate_args  # train() turns the checks off
    hook = register_optimizer_step_pre_hook(record)
    runs = {}
    with pytest.MonkeyPatch.context() as patch, tempfile.TemporaryDirectory() as tmp:
        patch.setattr(checkpointing, "save_checkpoint", lambda checkpoint, directory, step, **kw: Path(directory))
        patch.setattr(RunningObservationNorm, "update", counted_update)

        def run(*overrides, again=False):
            if again or overrides not in runs:
                run_dir = Path(tempfile.mkdtemp(dir=tmp))
                spied.update(grads=[], obs_norm_updates=0)
                script.train(compose_config(*BASE, *overrides), run_dir)
                with open(run_dir / "metrics.csv", newline="") as f:
                    rows = [{k: v for k, v in r.items() if not k.startswith("time/") and k not in REPORTS}
                            for r in csv.DictReader(f)]
                final = json.loads((run_dir / "final_eval.json").read_text())
                result = {"computed": (rows, {k: v for k, v in final.items() if k not in REPORTS}),
                          "machines": read_machines(run_dir), **spied}
                if again:
                    return result
                runs[overrides] = result
            return runs[overrides]

        yield run
    hook.remove()
    torch.distributions.Distribution.set_default_validate_args(validate_args)


@pytest.mark.slow
@pytest.mark.parametrize("name", BASELINES)
def test_train_options_baseline_twice_is_the_same_run(train, name):
    assert train(*BASELINES[name], again=True)["computed"] == train(*BASELINES[name])["computed"]


@pytest.mark.slow
@pytest.mark.parametrize("name, case", CASES, ids=[f"{name}-{case}" for name, case in CASES])
def test_train_option_changes_the_run(train, name, case):
    assert train(*BASELINES[name], case)["computed"] != train(*BASELINES[name])["computed"], \
        f"{case} did not reach the run"


@pytest.mark.slow
def test_train_records_the_machine_of_its_start(train):
    machines = train(*BASELINES[next(iter(BASELINES))])["machines"]
    assert len(machines) == 1 and machines[0]["torch"] == torch.__version__ and machines[0]["cpu_capability"]


def test_train_options_every_key_has_a_case():
    """A new option of the schema gets a case above (or a reason in NO_CASE)."""
    cased = {_key(case) for _, case in CASES}
    missing = set()
    for variant in ("ppo", "att_critic", "att_ppo"):
        config = OmegaConf.to_container(compose_config(f"variant={variant}"), resolve=False)
        stack = [("", config)]
        while stack:
            key, value = stack.pop()
            if isinstance(value, dict) and value:
                stack += [(f"{key}.{k}" if key else k, v) for k, v in value.items()]
            elif not (key in cased or key in NO_CASE or key.split(".")[0] in NO_CASE
                      or isinstance(value, str) and value.startswith("${") and value[2:-1] in cased):
                missing.add(key)
    assert not missing, f"options with no must-differ case: {sorted(missing)}"


@pytest.mark.slow
def test_train_clip_grad_mode_reaches_the_gradients(train):
    """``optim.clip_grad`` as Adam sees it (ppo on raw rewards, where the critic's gradient dwarfs the actor's):
    per_module clips the actor and the critic each to max_grad_norm, joint clips them together, so the
    critic's gradient shrinks the actor's step (docs/results/raw_reward_ablation/)."""
    max_norm = compose_config().optim.max_grad_norm
    per_module = train(*BASELINES["ppo"])["grads"]
    joint = train(*BASELINES["ppo"], "optim.clip_grad=joint")["grads"]
    assert len(per_module) == len(joint) == 2 * 2 * 2  # iterations x epochs x minibatches
    assert all(norm <= max_norm * (1 + 1e-5) for step in per_module for norm in step)
    assert all(math.hypot(*step) <= max_norm * (1 + 1e-5) for step in joint)
    # the first step: the same parameters, minibatch and raw gradients in both runs; only the clip differs
    (actor, critic), (actor_joint, critic_joint) = per_module[0], joint[0]
    assert critic == pytest.approx(max_norm) and math.hypot(actor_joint, critic_joint) == pytest.approx(max_norm)
    assert actor_joint < 0.5 * actor, (per_module[0], joint[0])


@pytest.mark.slow
def test_train_obs_norm_running_updates_the_statistics_every_iteration(train):
    """``obs_norm=running`` moves the normalisation into the networks *and* updates it after each iteration
    (the first alone would differ from the baseline too)."""
    assert train(*BASELINES["att_ppo"], "obs_norm=running")["obs_norm_updates"] == 2
    assert train(*BASELINES["att_ppo"])["obs_norm_updates"] == 0


@pytest.mark.slow
def test_train_a_calibrated_temperature_ignores_no_number_of_its_own_and_leaves_the_other_in_use(train):
    """Both temperatures calibrated: their effective numbers of keys reach the run (the cases above); with one
    calibrated, the other's fixed beta is still used."""
    both = ["variant=att_ppo", "critic_kernel=gaussian", "critic_temperature=calibrated",
            "critic_temperature.effective_keys=8", "ret_temperature=calibrated", "ret_temperature.effective_keys=4"]
    assert train(*both)["computed"] != train(*BASELINES["att_ppo"])["computed"]
    critic_only = both[:4]
    assert train(*critic_only, "ret_temperature.beta=10")["computed"] != train(*critic_only)["computed"]