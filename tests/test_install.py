"""The package as a user installs it: the wheel, in a fresh virtual environment, used outside the checkout.

The wheel must carry the training app and its Hydra configs (``torchrl_attention/conf/``) and the
tools; the virtual environment sees the machine's packages (torch, torchrl, ...) but gets this
package from the wheel alone.
"""

import csv
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def venv(tmp_path_factory):
    """``(python, bin_dir, wheel)``: a virtual environment with the wheel built from this checkout."""
    tmp = tmp_path_factory.mktemp("install")
    # built from a copy: setuptools' build/ folder stays out of the checkout (and no stale one gets in)
    source = tmp / "source"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        ".git", "docs", "build", "dist", "*.egg-info", "__pycache__", "multirun", "outputs", ".venv"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(tmp / "dist"), str(source)], check=True, capture_output=True, timeout=600)
    (wheel,) = (tmp / "dist").glob("torchrl_attention-*.whl")
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(tmp / "venv")], check=True, timeout=300)
    bin_dir = tmp / "venv" / "bin"
    subprocess.run([str(bin_dir / "python"), "-m", "pip", "install", "--no-deps", "-q", str(wheel)],
                   check=True, capture_output=True, timeout=600)
    return bin_dir / "python", bin_dir, wheel


def test_the_wheel_carries_the_app_its_configs_and_the_tools(venv):
    _, _, wheel = venv
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in ("torchrl_attention/app.py", "torchrl_attention/conf/config.yaml",
                 "torchrl_attention/conf/env/hopper.yaml", "torchrl_attention/conf/experiment/thesis9.yaml",
                 "torchrl_attention/conf/hydra/launcher/slurm.yaml", "torchrl_attention/experiments/tools/plot_curves.py",
                 "torchrl_attention/analysis/tools/bound_check.py"):
        assert name in names, name
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    assert "torchrl-attention-train = torchrl_attention.app:main" in zipfile.ZipFile(wheel).read(
        entry_points).decode()


@pytest.mark.slow
def test_installed_app_trains_and_a_tool_reads_its_run_outside_the_checkout(venv, tmp_path):
    python, bin_dir, _ = venv
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": ""}
    where = subprocess.run([str(python), "-c", "import torchrl_attention; print(torchrl_attention.__file__)"],
                           cwd=tmp_path, env=env, check=True, capture_output=True, text=True).stdout
    assert str(bin_dir.parent) in where  # the wheel's copy, not the checkout's
    run_dir = tmp_path / "sweep" / "run"
    train = subprocess.run(
        [str(bin_dir / "torchrl-attention-train"), "env=inverted_pendulum", "total_frames=400",
         "frames_per_batch=200", "num_envs=2", "memory_capacity=400", "eval_every=0", "checkpoint_every=0",
         f"hydra.run.dir={run_dir}"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert train.returncode == 0, train.stderr[-2000:]
    with open(run_dir / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["iteration"] for r in rows] == ["1", "2"] and rows[1]["memory/size"] == "400"
    tool = subprocess.run([str(python), "-m", "torchrl_attention.experiments", "collect_runs",
                           str(tmp_path / "sweep"), str(tmp_path / "copy")],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert tool.returncode == 0, tool.stderr[-2000:]
    assert "copied 1 finished runs" in tool.stdout
    assert (tmp_path / "copy" / "run" / "metrics.csv").read_text() == (run_dir / "metrics.csv").read_text()
