"""torchrl_attention.training.snapshots: a run's estimator state written and read back."""

from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from torchrl_attention import AttentionGAE, AttentionValueOperator
from torchrl_attention.training.snapshots import load_snapshot, make_snapshot

ROOT = Path(__file__).resolve().parents[1]
SNAPSHOT = ROOT / "docs" / "benchmarks" / "late_pusher_att_ppo_rn_seed0.npz"


def test_a_committed_snapshot_reads_back_as_an_estimator_over_its_memory():
    estimator, batch = load_snapshot(SNAPSHOT)
    assert isinstance(estimator, AttentionGAE) and isinstance(estimator.value_network, AttentionValueOperator)
    assert len(estimator.memory) == 6000 and batch["observation"].shape[-1] == 23
    assert bool(batch["next", "done"][:, -1].all())  # each row's segment ends at the batch end
    with torch.no_grad():
        out = estimator(batch.clone())
    assert torch.isfinite(out["advantage"]).all() and estimator.last_solve.residual < 1e-5


def test_dtype_is_the_data_and_the_encoders():
    estimator, batch = load_snapshot(SNAPSHOT, torch.float64)
    assert batch["observation"].dtype == torch.float64 and batch["next", "done"].dtype == torch.bool
    assert all(p.dtype == torch.float64 for p in estimator.encoder.parameters())


def test_make_snapshot_refuses_a_run_without_a_memory(tmp_path):
    (tmp_path / ".hydra").mkdir()
    OmegaConf.save(OmegaConf.create({"variant": {"name": "ppo"}}), tmp_path / ".hydra" / "config.yaml")
    with pytest.raises(ValueError, match="is a ppo run, not att_ppo"):
        make_snapshot(tmp_path, tmp_path / "out.npz")
