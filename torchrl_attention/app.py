"""The training app: PPO / Attention-Augmented PPO on a MuJoCo task, a Hydra app over the package's configs.

Installed as the ``torchrl-attention-train`` command (``python scripts/train.py`` in a checkout
is the same app)::

    torchrl-attention-train                                   # att_ppo, InvertedPendulum-v5, 100k frames
    torchrl-attention-train env=hopper variant=ppo seed=3
    torchrl-attention-train -m env=hopper,swimmer variant=ppo,att_critic,att_ppo seed='range(5)'
    torchrl-attention-train resume=outputs/.../checkpoints     # continue a stopped run
    torchrl-attention-train -m experiment=thesis9             # skip_complete: a rerun skips finished runs
                                                              # and continues interrupted ones

Its configs are ``torchrl_attention/conf/`` (``config.yaml`` and its groups), inside the package.
One iteration is the flat loop of thesis Algorithm 1: collect a batch, estimate
advantages and value targets, optimise the PPO loss, store the batch in the
attention memory (after the update), log. Everything is built by
``torchrl_attention.training.agent.make_agent``; this module holds the loop only.

TorchRL's log lines go to the run's ``train.log``, not the terminal (warnings
still show). A failing run leaves ``failed.json`` in its folder; in a multirun
the other jobs go on and the sweep ends listing the failed ones (exit status 1).
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import json
import sys
import time
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from torchrl_attention.experiments.failures import record_failure
from torchrl_attention.training.agent import make_agent
from torchrl_attention.training.checkpointing import TrainingCheckpoint
from torchrl_attention.conf import CONFIG_DIR
from torchrl_attention.training.config import EVAL_SEED_OFFSET, validate_config
from torchrl_attention.training.envs import evaluate, max_episode_steps
from torchrl_attention.training.loop import (adam_step_ratio, estimate, explained_variance_of, finished_episode_returns,
                                             finished_returns, optimise, spread_signal)
from torchrl_attention.training.machine import record_machine
from torchrl_attention.training.malloc import keep_freed_memory
from torchrl_attention.training.metrics import COLUMNS, MetricsTable, make_backend_logger
from torchrl_attention.training.progress import Progress, log_to_file
from torchrl_attention.training.removed_keys import removed_key, removed_key_in_error
from torchrl_attention.training.resume import completed_run_conflict, continued_config, previous_attempt, resumed_config
from torchrl_attention.training.reuse import (actor_lr, mark_new_samples, reused_samples, shrink_actor_lr,
                                              update_distance)


def main() -> None:
    """The app, from the command line (see the module's docstring): a removed key, on the command line or in a
    config file the command composes, is refused first, in one line naming what replaced it (Hydra would only
    say that it cannot override it, or that the schema has no such key, in a few lines)."""
    args = sys.argv[1:]
    refusal = next(filter(None, map(removed_key, args)), None) or _removed_key_in_files(args)
    if refusal is not None:
        sys.exit(f"train.py: bad configuration: {refusal}")
    _main()


def _removed_key_in_files(args: list[str]) -> str | None:
    """The refusal of a removed key that a config file of this command sets at the top level (an experiment
    file, or one of a ``--config-dir``), or ``None``.

    The config is composed as Hydra is about to compose it: the command line read by Hydra's own parser, the
    app's configs, ``--config-dir`` and ``--config-name``, the overrides but the sweeps', its warnings
    silenced (Hydra's composition shows them). Whatever else fails here (``--config-path``, a missing
    ``--config-dir``, a bad override, a missing group option) is left for Hydra to report as it does; a
    file's nested removed key composes, and :func:`validate_config` refuses it.
    """
    import warnings

    from hydra import compose, initialize_config_dir
    from hydra._internal.utils import get_args_parser  # what hydra.main reads the command line with
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = get_args_parser().parse_args(args)
    if parsed.config_path is not None or (parsed.config_dir is not None and not os.path.isdir(parsed.config_dir)):
        return None
    overrides = parsed.overrides
    if parsed.config_dir is not None:  # as --config-dir adds it: searched after the app's configs
        overrides = [*overrides, f"hydra.searchpath=['file://{os.path.abspath(parsed.config_dir)}']"]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            overrides = [o.input_line for o in OverridesParser.create().parse_overrides(overrides)
                         if not o.is_sweep_override()]
            with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
                compose(parsed.config_name or "config", overrides=overrides)
    except Exception as err:
        return removed_key_in_error(err)
    return None


def _job(cfg: DictConfig) -> None:
    """The app: ``cfg`` composed by Hydra from the command line. Hydra's task function, undecorated under its
    own name, so that a launcher pickles it by reference and a job's traceback names this file."""
    hydra_cfg = HydraConfig.get()
    run_dir = Path(hydra_cfg.runtime.output_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    # library logs to <run_dir>/train.log; a failure leaves failed.json (a multirun job goes on)
    with log_to_file(run_dir / "train.log"), record_failure(run_dir, keep_going=hydra_cfg.mode == RunMode.MULTIRUN):
        train(cfg, run_dir)


_main = hydra.main(config_path="conf", config_name="config", version_base="1.3")(_job)


def train(cfg: DictConfig, run_dir: Path) -> None:
    try:
        if cfg.resume:
            cfg = resumed_config(cfg, cfg.resume, run_dir)
    except (OSError, ValueError, KeyError) as err:
        sys.exit(f"train.py: cannot resume from {cfg.resume}: {err}")
    try:
        validate_config(cfg)
    except ValueError as err:
        sys.exit(f"train.py: bad configuration: {err}")
    if cfg.get("skip_complete"):
        # a rerun of the same sweep: a finished run stays as it is, an interrupted one continues
        complete, checkpoints = previous_attempt(run_dir, cfg.total_frames // cfg.frames_per_batch)
        if complete:
            try:
                conflict = completed_run_conflict(cfg, run_dir, checkpoints)
            except (OSError, ValueError, KeyError) as err:
                sys.exit(f"train.py: skip_complete: cannot read the complete run in {run_dir}: {err}")
            if conflict is not None:
                sys.exit(f"train.py: skip_complete: {run_dir} holds a complete run of other settings ({conflict}); "
                         "its .hydra/config.yaml is put back to that run's. Give these settings another folder, "
                         "or remove this one to train them here")
            print(f"train.py: skip_complete: {run_dir} already holds a complete run (final_eval.json, "
                  "metrics.csv); nothing to do")
            return
        if checkpoints is not None and not cfg.resume:
            try:
                cfg = continued_config(cfg, checkpoints)
            except (OSError, ValueError, KeyError) as err:
                sys.exit(f"train.py: skip_complete: cannot continue {run_dir}: {err}")
            print(f"train.py: skip_complete: continuing the interrupted run in {run_dir} from {cfg.resume}")
    record_machine(run_dir)  # machine.json: runs reproduce byte for byte only on the machine that made them
    torch.set_num_threads(cfg.threads)
    # distribution argument checks cost more than the math at minibatch 64
    torch.distributions.Distribution.set_default_validate_args(False)
    keep_freed_memory()  # freed tensors stay in the heap: no page faults on the next same-size one

    agent = make_agent(cfg)
    iterations = cfg.total_frames // cfg.frames_per_batch
    checkpoint = TrainingCheckpoint(agent, cfg, run_dir)
    start, rows = checkpoint.restore() if cfg.resume else (0, [])
    table = MetricsTable(run_dir / "metrics.csv", COLUMNS, rows=rows)
    backend = make_backend_logger(cfg, run_dir)
    progress = Progress(cfg.progress, total=cfg.total_frames, initial=start * cfg.frames_per_batch)
    # a config saved before these keys existed (resuming an old run) keeps what that run did
    per_module = cfg.optim.get("clip_grad", "joint") == "per_module"
    running_obs_norm = cfg.get("obs_norm", "frozen") == "running"
    eval_steps = max_episode_steps(cfg.env.name)
    wall_start = time.perf_counter() - (float(rows[-1]["time/wall_s"]) if rows else 0.0)
    collector = iter(agent.collector)
    last_eval = (None, None)

    for iteration in range(start + 1, iterations + 1):
        t0 = time.perf_counter()
        # collect: a [num_envs, T] batch with the current policy (actor only)
        batch = next(collector)
        returns = finished_episode_returns(batch)
        t1 = time.perf_counter()

        # estimate: (optionally scaled) rewards, then advantage and value target once per batch;
        # each env's segment ends at the batch end (docs/method.md#objects: done = termination, truncation or batch end)
        estimate(agent, batch)
        solve = getattr(agent.estimator, "last_solve", None)  # AttentionGAE's linear solve
        # reuse: the stored batches' samples, their advantages under the current critic (docs/reuse.md)
        reused = reused_samples(agent) if agent.recent is not None else None
        if agent.recent is not None:
            mark_new_samples(agent, batch)
        t2 = time.perf_counter()

        # held out: the critic's values before the update and the store, against the value targets and against
        # the Monte Carlo returns of the episodes that terminate in the batch (targets no critic made)
        target, value = batch.get("value_target").reshape(-1), batch.get("state_value").reshape(-1)
        mc, finished = finished_returns(batch, gamma=cfg.gamma)
        held_out = {"critic/explained_variance": explained_variance_of(target, value),
                    "critic/explained_variance_mc": explained_variance_of(mc[finished], value[finished])}
        if agent.shadow is not None:  # the other kind of critic, on the same batch, held out too
            shadow = agent.shadow.values(batch).to(target.dtype)
            held_out.update({"shadow/explained_variance": explained_variance_of(target, shadow),
                             "shadow/explained_variance_mc": explained_variance_of(mc[finished], shadow[finished])})

        # optimise: epochs of shuffled minibatches of the flat batch (critic keys = memory before store)
        t_optimise = time.perf_counter()
        losses = optimise(agent.loss, agent.optimizer, batch, epochs=cfg.optim.epochs,
                          minibatch_size=cfg.optim.minibatch_size, max_grad_norm=cfg.optim.max_grad_norm,
                          per_module=per_module, after_step=agent.shadow.step if agent.shadow else None,
                          reused=reused, extra_loss=agent.bisim)
        reuse_metrics = {}
        if agent.recent is not None:  # how far the update moved the policy; GePPO's learning-rate rule
            distance = update_distance(agent, batch, reused)
            if cfg.reuse.adapt_lr:
                shrink_actor_lr(agent, distance, clip_epsilon=float(agent.loss.clip_epsilon),
                                factor=cfg.reuse.adapt_factor)
            reuse_metrics = {"reuse/total_variation": distance, "reuse/actor_lr": actor_lr(agent),
                             "reuse/samples": 0 if reused is None else reused.shape[0]}
        t3 = time.perf_counter()

        # normalise: the batch joins the running observation statistics (obs_norm=running)
        if running_obs_norm:
            agent.obs_norm.update(batch.get("observation"))

        # store: the batch with its value targets joins the attention memory
        if agent.memory is not None:
            agent.memory.extend(batch)
        if agent.shadow is not None:
            agent.shadow.store(batch)
        if agent.recent is not None:  # and the batches the next updates reuse
            agent.recent.extend(batch)

        # log
        frames = iteration * cfg.frames_per_batch
        adam_steps = adam_step_ratio(agent.optimizer).tolist()  # actor, critic
        metrics = {
            "iteration": iteration, "frames": frames,
            "train/episode_return": returns.mean().item() if returns.numel() else None,
            "train/episodes": returns.numel(),
            **losses,
            "train/adam_step_actor": adam_steps[0], "train/adam_step_critic": adam_steps[1],
            "train/advantage_std": batch.get("advantage").std().item(),
            "train/spread_signal": spread_signal(batch),
            "train/value_target_mean": batch.get("value_target").mean().item(),
            "train/reward_scale": (agent.reward_scaler.scale.item()
                                   if agent.reward_scaler is not None else None),
            "memory/size": len(agent.memory) if agent.memory is not None else None,
            "estimate/solver_iterations": solve.iterations if solve is not None else None,
            "estimate/solver_residual": solve.residual if solve is not None else None,
            # attention-GAE's beta_ret this iteration (fixed, or calibrated: ret_temperature=calibrated)
            "estimate/beta_ret": getattr(agent.estimator, "last_beta_ret", None),
            # the attention critic's temperature after this iteration's update (fixed, or learned)
            "critic/beta": agent.critic.beta if agent.memory is not None else None,
            # how well the critic predicted this batch's value targets, before the update on it
            **held_out,
            "shadow/loss": agent.shadow.mean_loss() if agent.shadow is not None else None,
            **reuse_metrics,
        }
        if cfg.eval_every and iteration % cfg.eval_every == 0:
            last_eval = (iteration, evaluate(agent.eval_env, agent.actor, max_steps=eval_steps,
                                             seed=cfg.seed + EVAL_SEED_OFFSET + iteration))
            metrics["eval/episode_return"] = last_eval[1].mean().item()
        t4 = time.perf_counter()
        metrics.update({
            "time/collect_s": t1 - t0, "time/estimate_s": t2 - t1, "time/optimise_s": t3 - t_optimise,
            "time/fps": cfg.frames_per_batch / (t4 - t0),
            "time/wall_s": time.perf_counter() - wall_start,
        })
        table.log_metrics(metrics, step=frames)
        if backend is not None:
            backend.log_metrics({k: v for k, v in metrics.items() if v is not None}, step=frames)
        progress.update(cfg.frames_per_batch, iteration=iteration, fps=metrics["time/fps"],
                        ret=metrics["train/episode_return"])
        checkpoint.save(iteration, table.rows, force=iteration == iterations)

    progress.close()
    table.close()
    # final deterministic evaluation (the last row's, when that iteration was evaluated)
    final = last_eval[1] if last_eval[0] == iterations else evaluate(
        agent.eval_env, agent.actor, seed=cfg.seed + EVAL_SEED_OFFSET + iterations, max_steps=eval_steps)
    if backend is not None:
        backend.close()
    final_eval = {
        "eval/episode_return": final.mean().item(),
        "eval/episode_return_std": final.std().item() if final.numel() > 1 else 0.0,
        "eval/episodes": final.numel(),
        "frames": iterations * cfg.frames_per_batch,
    }
    (run_dir / "final_eval.json").write_text(json.dumps(final_eval, indent=2) + "\n")
    agent.close()
    print(f"metrics: {run_dir / 'metrics.csv'}")
    print(f"final deterministic eval return: {final_eval['eval/episode_return']:.2f}")


if __name__ == "__main__":
    main()
