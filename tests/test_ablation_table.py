"""scripts/ablation_table.py and the cell grouping behind it (ablations.ablation_cells / summarise_cells)."""
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fake_sweep import level, write_config, write_metrics
from torchrl_attention.experiments import ablations, run_folders

ROOT = Path(__file__).resolve().parents[1]
ENV = "InvertedPendulum-v5"


def _ablation(root):
    """Two cells (clip joint / per_module) x two variants x two seeds, one partial run."""
    for clip in ("joint", "per_module"):
        for variant in ("ppo", "att_ppo"):
            for seed in (0, 1, 2):
                run = root / clip / variant / str(seed)
                write_config(run, env_name=ENV, variant=variant, seed=seed, reward_norm=False)
                (run / ".hydra" / "overrides.yaml").write_text(
                    f"- env=inverted_pendulum\n- variant={variant}\n- seed={seed}\n- optim.clip_grad={clip}\n")
                c = level(ENV, variant, seed, False) + (100 if clip == "per_module" else 0)
                if seed == 2:  # still running
                    write_metrics(run, c, num_rows=5)
                    continue
                write_metrics(run, c)
                (run / "final_eval.json").write_text(json.dumps({"eval/episode_return": c}))


def test_ablation_cells_groups_by_the_overrides_that_differ(tmp_path):
    _ablation(tmp_path)
    runs = [r for r in run_folders.load_runs([tmp_path]) if r.status == run_folders.COMPLETE]
    cells = ablations.ablation_cells(runs, [run_folders.run_overrides(r.path) for r in runs])
    assert sorted(cells) == sorted((f"optim.clip_grad={c}", v) for c in ("joint", "per_module")
                                   for v in ("ppo", "att_ppo"))
    assert all(len(m) == 2 for m in cells.values())  # the partial seed is not among them
    rows = {(r["cell"], r["variant"]): r for r in ablations.summarise_cells(cells, metric="train/episode_return")}
    row = rows[("optim.clip_grad=per_module", "att_ppo")]
    c = [level(ENV, "att_ppo", s, False) + 100 for s in (0, 1)]
    assert row["n_seeds"] == 2 and row["seeds"] == "0 1"
    assert row["final_mean"] == pytest.approx(0.975 * sum(c) / 2)
    assert row["auc_mean"] == pytest.approx(0.525 * sum(c) / 2)
    assert row["auc_se"] == pytest.approx(0.525 * 0.5)


def test_ablation_table_script_writes_table_figure_and_lists_unfinished_runs(tmp_path):
    _ablation(tmp_path / "runs")
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1", MPLBACKEND="Agg")
    out = subprocess.run([sys.executable, "-W", "error", str(ROOT / "scripts" / "ablation_table.py"),
                          str(tmp_path / "runs"), "--out", str(tmp_path / "out")],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    table = (tmp_path / "out" / "ablation.md").read_text()
    assert "| optim.clip_grad=per_module | att_ppo | 2 (0 1) |" in table
    assert "Not scored" in table and "runs/joint/ppo/2" in table
    assert (tmp_path / "out" / "ablation.png").read_bytes()[:4] == b"\x89PNG"
    with open(tmp_path / "out" / "ablation.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 4


def test_ablation_table_refuses_cells_at_two_ratios(tmp_path):
    from torchrl_attention.experiments.tools import ablation_table

    _ablation(tmp_path / "runs")
    run = tmp_path / "runs" / "joint" / "ppo" / "9"  # one run at another frames_per_batch
    write_config(run, env_name=ENV, variant="ppo", seed=9, reward_norm=False, frames_per_batch=25)
    write_metrics(run, 1.0)
    with pytest.raises(SystemExit, match=r"ablation_table: the runs mix frames_per_batch values \[25, 50\]"):
        ablation_table.main([str(tmp_path / "runs"), "--out", str(tmp_path / "out")])
