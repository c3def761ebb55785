"""Synthetic sweep directories with known returns, for the analysis tests.

Every run follows the run conventions of ``scripts/train.py``: a Hydra run
dir with ``.hydra/config.yaml`` (nested ``env.name`` and ``variant.name``,
plus an unresolvable ``${hydra:...}`` interpolation as Hydra leaves them),
``metrics.csv`` and ``final_eval.json``. Directory names are job numbers in
shuffled order, so nothing can be read from them.

A run of task ``t``, variant index ``v`` (ppo 0, att_critic 1, att_ppo 2),
seed ``s`` and reward_norm ``n`` has level ``c = BASE[t] + 3 v + s + 10 n``.
Its ``train/episode_return`` rises linearly, ``c * frames / TOTAL_FRAMES``,
over 20 rows of 50 frames, with empty cells at rows 3 and 8; so its final
return (rows with frames > 900: 950 and 1000) is ``0.975 c`` and its AUC
(frames 50 to 1000) is ``0.525 c``. Its ``eval/episode_return`` is ``c`` on
every 5th row, empty elsewhere.

Left out on purpose:
- MISSING: config but no metrics.csv and no final_eval.json;
- PARTIAL: 5 of 20 rows and no final_eval.json.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

BASE = {"InvertedPendulum-v5": 100.0, "HalfCheetah-v5": 1000.0}
VARIANTS = ("ppo", "att_critic", "att_ppo")
SEEDS = (0, 1, 2)
TOTAL_FRAMES = 1000
FRAMES_PER_BATCH = 50
BLANK_ROWS = (3, 8)
MISSING = ("InvertedPendulum-v5", "att_ppo", False, 2)
PARTIAL = ("HalfCheetah-v5", "att_critic", True, 1)
COLUMNS = (
    "iteration",
    "frames",
    "train/episode_return",
    "eval/episode_return",
    "loss/objective",
    "loss/critic",
    "loss/entropy",
    "time/fps",
    "time/wall_s",
)


def level(env_name: str, variant: str, seed: int, reward_norm: bool) -> float:
    """The level ``c`` of a run (see the module docstring)."""
    return BASE[env_name] + 3 * VARIANTS.index(variant) + seed + 10 * int(reward_norm)


def write_config(run_dir: Path, *, env_name, variant, seed, reward_norm, total_frames=TOTAL_FRAMES,
                 frames_per_batch=FRAMES_PER_BATCH, extra: str = "") -> None:
    """Write ``run_dir/.hydra/config.yaml`` in Hydra's layout."""
    (run_dir / ".hydra").mkdir(parents=True, exist_ok=True)
    (run_dir / ".hydra" / "config.yaml").write_text(
        f"env:\n  name: {env_name}\n  max_episode_steps: 1000\n"
        f"variant:\n  name: {variant}\n  beta: 10.0\n"
        f"seed: {seed}\nreward_norm: {str(reward_norm).lower()}\n"
        f"total_frames: {total_frames}\nframes_per_batch: {frames_per_batch}\n"
        "logger:\n  dir: ${hydra:runtime.output_dir}\n" + extra
    )


def config_only_run(root: Path, name: str = "run", **config) -> Path:
    """A run folder ``root/name`` holding only ``.hydra/config.yaml`` (InvertedPendulum-v5, ppo,
    seed 0, reward_norm off unless ``config`` says otherwise)."""
    run_dir = root / name
    fields = dict(env_name="InvertedPendulum-v5", variant="ppo", seed=0, reward_norm=False)
    fields.update(config)
    write_config(run_dir, **fields)
    return run_dir


def write_metrics(run_dir: Path, c: float, *, num_rows: int = TOTAL_FRAMES // FRAMES_PER_BATCH) -> None:
    """Write ``run_dir/metrics.csv`` with the known curve of level ``c``."""
    lines = [",".join(COLUMNS)]
    for k in range(num_rows):
        frames = FRAMES_PER_BATCH * (k + 1)
        train = "" if k in BLANK_ROWS else repr(c * frames / TOTAL_FRAMES)
        evaluation = repr(c) if k % 5 == 4 else ""
        lines.append(f"{k},{frames},{train},{evaluation},-0.1,0.5,1.2,1000.0,{0.1 * (k + 1)!r}")
    (run_dir / "metrics.csv").write_text("\n".join(lines) + "\n")


def make_sweep(root: Path) -> list[tuple]:
    """Write 2 tasks x 3 variants x 3 seeds x reward_norm off/on under ``root``.

    Returns:
        list of ``(env_name, variant, reward_norm, seed)`` of every run dir written.
    """
    combos = [(e, v, n, s) for e in BASE for v in VARIANTS for n in (False, True) for s in SEEDS]
    names = list(range(len(combos)))
    random.Random(0).shuffle(names)
    for (env_name, variant, reward_norm, seed), name in zip(combos, names):
        run_dir = root / "multirun" / str(name)
        write_config(run_dir, env_name=env_name, variant=variant, seed=seed, reward_norm=reward_norm)
        key = (env_name, variant, reward_norm, seed)
        if key == MISSING:
            continue
        c = level(env_name, variant, seed, reward_norm)
        if key == PARTIAL:
            write_metrics(run_dir, c, num_rows=5)
            continue
        write_metrics(run_dir, c)
        (run_dir / "final_eval.json").write_text(json.dumps({"eval/episode_return": c}))
    return combos
