"""Test-wide settings: one torch thread (two made PPO 3-14x slower on 2-core machines)."""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

torch.set_num_threads(1)


import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture
def make_run():
    """A builder of in-memory runs (:class:`~torchrl_attention.experiments.run_folders.Run`, no folder):
    ``make_run(values, env_name=, variant=, seed=, reward_norm=, status=, **columns)``.

    ``values`` is the ``train/episode_return`` column over rows 10, 20, ... frames (its AUC is the
    trapezoid mean, its final return with ``fraction=0.1`` the last value); ``columns`` adds other
    metrics.csv columns (name with ``/`` written as ``__``: ``train__entropy=[...]``)."""
    from pathlib import Path

    from torchrl_attention.experiments.run_folders import COMPLETE, Run

    def make(values, *, env_name="A-v5", variant="ppo", seed=0, reward_norm=True, status=COMPLETE, **columns):
        values = np.asarray(values, dtype=np.float64)
        metrics = {"iteration": np.arange(1.0, values.size + 1), "frames": 10.0 * np.arange(1, values.size + 1),
                   "train/episode_return": values,
                   **{k.replace("__", "/"): np.asarray(v, dtype=np.float64) for k, v in columns.items()}}
        return Run(Path(f"runs/{env_name}/{variant}/{seed}"), env_name, variant, seed, reward_norm,
                   10 * values.size, 10, metrics=metrics, final_eval={}, status=status)

    return make
