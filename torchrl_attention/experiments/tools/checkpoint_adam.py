"""Per-module Adam state of runs' last checkpoints: how large a step Adam took at the end.

Usage:
    python -m torchrl_attention.experiments checkpoint_adam RUN_DIR [RUN_DIR ...]

For each run (a folder with ``.hydra/config.yaml`` and ``checkpoints/``), rebuilds the agent of
its config, restores the latest checkpoint and prints, per parameter group (actor, critic): the
median over elements of ``sqrt(v_hat)`` (the RMS gradient Adam has seen, after clipping), Adam's
``eps``, and :func:`~torchrl_attention.training.loop.adam_step_ratio` (the last step relative to ``lr``).
"""
from __future__ import annotations

import os
import sys
import tempfile

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402
from torchrl.checkpoint import resolve_checkpoint_path  # noqa: E402

from torchrl_attention.training.agent import make_agent  # noqa: E402
from torchrl_attention.training.loop import adam_step_ratio  # noqa: E402
from torchrl_attention.training.checkpointing import TrainingCheckpoint  # noqa: E402


def adam_rms(optimizer: torch.optim.Adam) -> list[float]:
    """Per group, the median over elements of Adam's bias-corrected ``sqrt(v_hat)``."""
    out = []
    for group in optimizer.param_groups:
        beta2 = group["betas"][1]
        parts = [(optimizer.state[p]["exp_avg_sq"] / (1 - beta2 ** float(optimizer.state[p]["step"]))).sqrt().reshape(-1)
                 for p in group["params"] if p in optimizer.state]
        out.append(float(torch.cat(parts).median()) if parts else float("nan"))
    return out


def main(argv: list[str] | None = None) -> None:
    run_dirs = sys.argv[1:] if argv is None else list(argv)
    torch.set_num_threads(1)
    print("run | group | median sqrt(v_hat) | eps | Adam step / lr")
    for run in run_dirs:
        cfg = OmegaConf.load(os.path.join(run, ".hydra", "config.yaml"))
        cfg.resume = str(resolve_checkpoint_path(os.path.join(run, "checkpoints")))
        agent = make_agent(cfg)
        with tempfile.TemporaryDirectory() as scratch:
            TrainingCheckpoint(agent, cfg, scratch).restore()
        steps = adam_step_ratio(agent.optimizer).tolist()
        for group, rms, step in zip(agent.optimizer.param_groups, adam_rms(agent.optimizer), steps):
            print(f"{run} | {group['name']} | {rms:.3g} | {group['eps']:.0e} | {step:.3f}")
        agent.close()


if __name__ == "__main__":
    main()
