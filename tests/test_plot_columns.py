"""scripts/plot_columns.py: chosen metrics.csv columns of individual runs, a panel each."""
from pathlib import Path

import numpy as np
import pytest

from fake_sweep import write_config, write_metrics
from torchrl_attention.experiments.run_folders import load_runs
from torchrl_attention.experiments.tools import plot_columns

ROOT = Path(__file__).resolve().parents[1]




def _run(run_dir, *, variant, seed, level, **config):
    write_config(run_dir, env_name="A-v5", variant=variant, seed=seed, reward_norm=True, **config)
    write_metrics(run_dir, level, num_rows=20)
    (run_dir / "final_eval.json").write_text("{}")


def test_plot_columns_draws_each_column_and_prints_means_after_a_frame(tmp_path, capsys):
    _run(tmp_path / "runs" / "a", variant="ppo", seed=0, level=100.0)
    _run(tmp_path / "runs" / "b", variant="att_ppo", seed=1, level=200.0)
    module = plot_columns
    runs = load_runs([tmp_path / "runs"])
    # fake_sweep's train/episode_return is level * frames / 1000 over frames 50..1000 (rows 3 and 8 empty)
    (row,) = [r for r in module.column_means(runs, ["train/episode_return", "absent"], after=900) if r["seed"] == 1]
    assert row["train/episode_return"] == pytest.approx(200 * (950 + 1000) / 2 / 1000) and np.isnan(row["absent"])
    module.main([str(tmp_path / "runs"), "--columns", "train/episode_return", "eval/episode_return",
                 "--smooth", "3", "--after", "900", "--out", str(tmp_path / "fig.png")])
    assert (tmp_path / "fig.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = capsys.readouterr().out
    assert "| ppo | 0 | 97.5 | 100 |" in out and "| att_ppo | 1 | 195 | 200 |" in out
    with pytest.raises(SystemExit, match=r"no run has the column\(s\) \['nope'\]"):
        module.main([str(tmp_path / "runs"), "--columns", "nope", "--out", str(tmp_path / "x.png")])


def test_smooth_is_a_running_mean_over_finite_rows():
    smooth = plot_columns.smooth
    np.testing.assert_allclose(smooth(np.array([2.0, 4.0, np.nan, 6.0, 8.0]), 2), [2.0, 3.0, np.nan, 5.0, 7.0])
    np.testing.assert_allclose(smooth(np.array([2.0, 4.0]), 1), [2.0, 4.0])
    with pytest.raises(ValueError, match="^k must be >= 1, got 0"):
        smooth(np.array([1.0]), 0)


def test_plot_columns_by_cell_tells_designs_of_one_variant_apart(tmp_path, capsys):
    for name, cell, level in (("a", "att_ppo_rn_x", 100.0), ("b", "att_ppo_rn_y", 200.0), ("c", None, 300.0)):
        _run(tmp_path / "runs" / name, variant="att_ppo", seed=0, level=level)
        if cell:
            (tmp_path / "runs" / name / ".hydra" / "overrides.yaml").write_text(f"[seed=0, cell={cell}]")
    module = plot_columns
    runs = load_runs([tmp_path / "runs"])
    assert sorted(module.group_of(r, "cell") for r in runs) == ["att_ppo", "att_ppo_rn_x", "att_ppo_rn_y"]
    assert {module.group_of(r) for r in runs} == {"att_ppo"}
    module.main([str(tmp_path / "runs"), "--columns", "train/episode_return", "--by", "cell",
                 "--out", str(tmp_path / "fig.png")])
    out = capsys.readouterr().out
    assert out.startswith("| cell | seed |")
    assert "| att_ppo_rn_x | 0 |" in out and "| att_ppo_rn_y | 0 |" in out and "| att_ppo | 0 |" in out
    module.main([str(tmp_path / "runs"), "--columns", "train/episode_return", "--out", str(tmp_path / "fig2.png")])
    assert capsys.readouterr().out.count("| att_ppo | 0 |") == 3


def test_plot_columns_tells_runs_of_two_ratios_apart(tmp_path, capsys):
    """Same variant and seed at two update-to-data ratios: two groups, each named with its frames per batch."""
    _run(tmp_path / "runs" / "a", variant="ppo", seed=0, level=100.0)
    _run(tmp_path / "runs" / "b", variant="ppo", seed=0, level=200.0, frames_per_batch=25, total_frames=500)
    plot_columns.main([str(tmp_path / "runs"), "--columns", "train/episode_return", "--out", str(tmp_path / "f.png")])
    out = capsys.readouterr().out
    assert "| ppo@25 | 0 |" in out and "| ppo@50 | 0 |" in out
    _run(tmp_path / "one" / "a", variant="ppo", seed=0, level=100.0)
    plot_columns.main([str(tmp_path / "one"), "--columns", "train/episode_return", "--out", str(tmp_path / "g.png")])
    assert "| ppo | 0 |" in capsys.readouterr().out  # one ratio: names as before
