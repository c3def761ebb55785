"""scripts/train.py multiruns through Hydra's submitit launcher, the code path of a Slurm sweep
(``hydra/launcher=slurm``), run here by submitit's local executor (the plugin's own
``hydra/launcher=submitit_local``): each job a fresh process that unpickles the task function and its
config, its output folder the one the joblib launcher gives it, ``skip_complete`` on a rerun, and a
failing job reported as ``failed.json`` and in the sweep's summary. And ``torchrl_attention/conf/hydra/launcher/slurm.yaml``
through the same launcher up to the ``sbatch`` script it would submit."""
import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from configs import SMALL, compose_config
from torchrl_attention.experiments import run_folders

pytest.importorskip("hydra_plugins.hydra_submitit_launcher")  # the test and sweep extras install it

ROOT = Path(__file__).resolve().parents[1]
# the smallest training of the end-to-end tests: ppo, 2 iterations of 200 frames, one evaluation
TINY = ["variant=ppo", *SMALL, "eval_every=2", "progress=lines"]


def _sweep(sweep_dir, *overrides):
    """A two-job multirun (seeds 0 and 1) of tiny trainings through submitit's local executor (whose
    jobs outlive a killed sweep: their time limit ends them before this call's timeout)."""
    cmd = [sys.executable, str(ROOT / "scripts" / "train.py"), "-m", "hydra/launcher=submitit_local",
           "hydra.launcher.timeout_min=4", "seed=0,1", *TINY, *overrides,
           f"hydra.sweep.dir={sweep_dir}", "hydra.sweep.subdir=seed${seed}"]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})


def _job_logs(sweep_dir, suffix):
    """The text of every submitit job log (``.out`` or ``.err``) under the sweep's submitit folder."""
    return {p.name: p.read_text() for p in (sweep_dir / ".submitit").rglob(f"*_log.{suffix}")}


def _files(run_dir):
    return {name: ((run_dir / name).stat().st_mtime_ns, (run_dir / name).read_bytes())
            for name in ("metrics.csv", "final_eval.json")}


@pytest.fixture(scope="module")
def submitit_sweep(tmp_path_factory):
    """(sweep folder, CompletedProcess) of one two-job submitit_local sweep with skip_complete."""
    sweep = tmp_path_factory.mktemp("submitit") / "sweep"
    return sweep, _sweep(sweep, "skip_complete=true")


@pytest.mark.slow
def test_submitit_local_multirun_trains_each_job_in_its_own_folder(submitit_sweep):
    sweep, out = submitit_sweep
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Traceback" not in out.stderr
    logs = _job_logs(sweep, "out")
    assert len(logs) == 2  # two submitit jobs, their logs under <sweep>/.submitit/
    for seed in (0, 1):
        run = sweep / f"seed{seed}"
        with open(run / "metrics.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        assert [r["frames"] for r in rows] == ["200", "400"]
        final = json.loads((run / "final_eval.json").read_text())
        assert final["eval/episode_return"] == float(rows[-1]["eval/episode_return"]) and final["frames"] == 400
        assert yaml.safe_load((run / ".hydra" / "config.yaml").read_text())["seed"] == seed
        launcher = yaml.safe_load((run / ".hydra" / "hydra.yaml").read_text())["hydra"]["launcher"]
        assert launcher["_target_"].endswith("submitit_launcher.LocalLauncher")
        assert launcher["submitit_folder"] == "${hydra.sweep.dir}/.submitit/%j"  # the plugin's default
        assert not (run / run_folders.FAILED_FILE).exists() and (run / "train.log").is_file()
        # the job's terminal output is in its submitit log
        assert sum(f"metrics: {run / 'metrics.csv'}" in text for text in logs.values()) == 1
    runs = run_folders.load_runs([sweep])  # the submitit folder is not taken for a run
    assert sorted((r.seed, r.status) for r in runs) == [(0, run_folders.COMPLETE), (1, run_folders.COMPLETE)]


@pytest.mark.slow
def test_submitit_local_rerun_with_skip_complete_leaves_complete_runs(submitit_sweep):
    sweep, first = submitit_sweep
    assert first.returncode == 0, first.stderr[-3000:]
    before = {seed: _files(sweep / f"seed{seed}") for seed in (0, 1)}
    done = set(_job_logs(sweep, "out"))
    out = _sweep(sweep, "skip_complete=true")  # the same command again
    assert out.returncode == 0, out.stderr[-3000:]
    logs = {name: text for name, text in _job_logs(sweep, "out").items() if name not in done}
    assert len(logs) == 2
    for seed in (0, 1):
        skipped = f"train.py: skip_complete: {sweep / f'seed{seed}'} already holds a complete run"
        assert sum(skipped in text for text in logs.values()) == 1
        assert _files(sweep / f"seed{seed}") == before[seed]  # not even rewritten


@pytest.mark.slow
def test_submitit_local_failing_job_leaves_failed_json_and_the_sweep_reports_it(tmp_path):
    sweep = tmp_path / "sweep"
    (sweep / "seed1").mkdir(parents=True)
    (sweep / "seed1" / "checkpoints").write_text("not a folder")  # seed 1 fails saving its checkpoint
    out = _sweep(sweep)
    assert out.returncode == 1, out.stderr[-3000:]
    assert "Traceback" not in out.stderr
    assert "1 of 2 jobs failed (the others' results are kept):" in out.stderr
    assert f"{sweep / 'seed1'}: FileExistsError: " in out.stderr
    assert (sweep / "seed0" / "final_eval.json").is_file() and not (sweep / "seed0" / run_folders.FAILED_FILE).exists()
    failed = json.loads((sweep / "seed1" / run_folders.FAILED_FILE).read_text())
    assert failed["type"] == "FileExistsError" and "checkpoints" in failed["error"]
    assert "Traceback (most recent call last)" in failed["traceback"]
    # the job unpickled the app's function by reference: its frames name the app's own file, which exists
    # (not a script's code run as ``__main__``, nor source pickled by value: ``<dynamic-code>``)
    assert "<dynamic-code>" not in failed["traceback"]
    files = {Path(name) for name in re.findall(r'File "([^"]+)", line \d+, in ', failed["traceback"])}
    (app_file,) = {f for f in files if f.parts[-2:] == ("torchrl_attention", "app.py")}
    assert app_file.is_file(), failed["traceback"]
    assert "the run failed" in (sweep / "seed1" / "train.log").read_text()
    # the job's own report is in its submitit log, as a joblib job's is on the terminal
    errors = _job_logs(sweep, "err")
    assert sum(f"left {sweep / 'seed1' / run_folders.FAILED_FILE}; the sweep goes on" in t for t in errors.values()) == 1
    statuses = {r.seed: r.status for r in run_folders.load_runs([sweep])}
    assert statuses == {0: run_folders.COMPLETE, 1: run_folders.FAILED}


def test_slurm_launcher_submits_one_array_with_the_resources_of_its_config(tmp_path, monkeypatch):
    """``hydra/launcher=slurm`` through the plugin's own ``launch`` up to ``sbatch``: there is no Slurm
    here, so a stand-in ``srun`` on PATH (submitit looks for one) and the job script is caught instead
    of submitted."""
    from hydra.utils import instantiate
    from submitit.slurm.slurm import SlurmExecutor

    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "srun").write_text("#!/bin/sh\nexit 1\n")
    (bin_dir / "srun").chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    scripts = []

    class Submitted(Exception):
        pass

    def submit(executor, command):
        scripts.append(executor._make_submission_file_text(command, "test"))
        raise Submitted

    monkeypatch.setattr(SlurmExecutor, "_submit_command", submit)
    sweep = tmp_path / "sweep"
    cfg = compose_config("hydra/launcher=slurm", "hydra.launcher.partition=cpu", f"hydra.sweep.dir={sweep}",
                         "hydra.job.name=train", return_hydra_config=True)
    launcher = instantiate(cfg.hydra.launcher)
    launcher.config = cfg  # what Hydra's setup() gives it; no job runs
    with pytest.raises(Submitted):
        launcher.launch([["seed=0"], ["seed=1"], ["seed=2"]], initial_job_idx=0)
    (script,) = scripts  # one sbatch array for the three jobs
    header = {line for line in script.splitlines() if line.startswith("#SBATCH ")}
    assert {"#SBATCH --array=0-2%3", "#SBATCH --cpus-per-task=1", "#SBATCH --mem=4GB", "#SBATCH --time=120",
            "#SBATCH --partition=cpu", "#SBATCH --job-name=train",
            f"#SBATCH --output={sweep}/.submitit/%A_%a/%A_%a_0_log.out"} <= header
    assert len(list((sweep / ".submitit").rglob("*.pkl"))) == 3  # each job's pickled call, under the sweep
