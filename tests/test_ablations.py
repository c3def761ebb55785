"""experiments/ablations.py: an ablation's cells (the overrides in which runs differ) and their scores."""

import math
from types import SimpleNamespace

import pytest

from torchrl_attention.experiments.ablations import ablation_cells, summarise_cells

METRIC = "train/episode_return"


def test_ablation_cells_overrides_every_run_shares_name_no_cell():
    runs = [SimpleNamespace(variant=v) for v in ("ppo", "ppo", "att_ppo", "att_ppo")]
    overrides = [{"env": "hopper", "seed": "0", "optim.clip_grad": "joint"},
                 {"env": "hopper", "seed": "1", "optim.clip_grad": "per_module"},
                 {"env": "hopper", "seed": "0", "optim.clip_grad": "joint", "variant": "att_ppo"},
                 {"env": "hopper", "seed": "0", "optim.clip_grad": "joint", "hydra.run.dir": "x"}]
    cells = ablation_cells(runs, overrides)
    assert list(cells) == [("optim.clip_grad=joint", "ppo"), ("optim.clip_grad=per_module", "ppo"),
                           ("optim.clip_grad=joint", "att_ppo")]
    assert len(cells["optim.clip_grad=joint", "att_ppo"]) == 2


def test_summarise_cells_scores_and_extra_columns(make_run):
    cells = {("-", "ppo"): [make_run([0.0, 4.0], seed=1, train__entropy=[1.0, float("nan")]),
                            make_run([0.0, 2.0], seed=0, train__entropy=[3.0, 3.0])],
             ("x=1", "ppo"): [make_run([0.0, 6.0], seed=0)]}
    first, single = summarise_cells(cells, metric=METRIC, extra=("train/entropy",))
    assert (first["cell"], first["n_seeds"], first["seeds"]) == ("-", 2, "0 1")
    assert first["final_mean"] == 3.0 and first["auc_mean"] == 1.5 and first["auc_se"] == pytest.approx(0.5)
    assert first["train/entropy"] == 2.0  # each run's mean over its logged rows, then over runs
    assert math.isnan(single["final_se"]) and math.isnan(single["train/entropy"])
