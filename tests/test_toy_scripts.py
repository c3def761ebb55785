"""The three analysis scripts run end to end (fast mode) and write their figures and numbers."""

import importlib
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _run(script, tmp_path, *args):
    """Run the analysis tool ``script`` (``toy_stitching.py``: ``python -m torchrl_attention.analysis
    toy_stitching``)'s ``main(argv)`` in this process."""
    module = importlib.import_module(f"torchrl_attention.analysis.tools.{Path(script).stem}")
    return module.main(["--out", str(tmp_path), *args])


def _assert_png(path):
    data = path.read_bytes()
    assert len(data) > 10_000 and data[:8] == PNG_MAGIC


@pytest.mark.slow
def test_toy_stitching_script(tmp_path, capsys):
    _run("toy_stitching.py", tmp_path)
    stdout = capsys.readouterr().out
    _assert_png(tmp_path / "toy_trajectories.png")
    _assert_png(tmp_path / "toy_stitching_trees.png")
    summary = json.loads((tmp_path / "toy_stitching.json").read_text())
    assert summary["trees"]["1000.0"]["stay_probability"] > 0.99
    assert summary["trees"]["10.0"]["unseen"]["ENEN"] > 1e-4
    assert "ENEN" in stdout and "NOT IN THE DATA" in stdout


@pytest.mark.slow
def test_toy_bias_variance_script_fast(tmp_path):
    _run("toy_bias_variance.py", tmp_path, "--fast", "--seed", "0")
    _assert_png(tmp_path / "toy_bias_variance.png")
    summary = json.loads((tmp_path / "toy_bias_variance.json").read_text())
    assert summary["n"] == 60
    for beta in ("10.0", "30.0"):
        att = summary["attention"][beta]
        assert att["std"] < summary["return"]["std"]
        assert set(att) >= {"mean", "std", "bias", "std_interval_inside_return"}


@pytest.mark.slow
def test_bound_check_script_fast(tmp_path):
    _run("bound_check.py", tmp_path, "--fast")
    _assert_png(tmp_path / "bound_check.png")
    summary = json.loads((tmp_path / "bound_check.json").read_text())
    assert summary["violations_corrected"] == 0
    assert max(summary["max_ratio_corrected"]) <= 1.0
    assert all(row["max_ratio_corrected"] <= 1.0 for row in summary["instances_detail"])
    assert len(summary["instances_detail"]) == 40
    assert summary["mean_bias"][-1] < summary["mean_bias"][0]
