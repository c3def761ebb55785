"""training.metrics: metrics.csv, written by MetricsTable and read back by read_metrics_csv."""

import math

import numpy as np

from torchrl_attention.experiments import run_folders
from torchrl_attention.training.metrics import MetricsTable, read_metrics_csv


def test_read_metrics_csv_empty_cells_are_nan(tmp_path):
    path = tmp_path / "metrics.csv"
    path.write_text("iteration,frames,train/episode_return,eval/episode_return\n0,10,1.5,\n1,20,,2.5\n")
    columns, problems = read_metrics_csv(path)
    assert problems == []
    assert columns["frames"].tolist() == [10.0, 20.0]
    np.testing.assert_array_equal(columns["train/episode_return"], [1.5, math.nan])
    np.testing.assert_array_equal(columns["eval/episode_return"], [math.nan, 2.5])


def test_read_metrics_csv_drops_line_being_written(tmp_path):
    path = tmp_path / "metrics.csv"
    path.write_text("iteration,frames,train/episode_return\n0,10,1.5\n1,20,3")
    columns, problems = read_metrics_csv(path)
    assert columns["train/episode_return"].tolist() == [1.5]
    assert problems == ["dropped a last line still being written"]


def test_read_metrics_csv_reads_back_what_metrics_table_wrote(tmp_path):
    table = MetricsTable(tmp_path / "metrics.csv", ["iteration", "frames", "eval/episode_return"])
    table.log_metrics({"iteration": 1, "frames": 200, "eval/episode_return": float("nan")}, step=200)
    table.log_metrics({"iteration": 2, "frames": 400, "eval/episode_return": 7.25}, step=400)
    table.close()
    columns, problems = read_metrics_csv(tmp_path / "metrics.csv")
    assert problems == [] and list(columns) == ["iteration", "frames", "eval/episode_return"]
    assert columns["frames"].tolist() == [200.0, 400.0]
    np.testing.assert_array_equal(columns["eval/episode_return"], [math.nan, 7.25])


def test_read_metrics_csv_still_importable_from_run_folders():
    assert run_folders.read_metrics_csv is read_metrics_csv
