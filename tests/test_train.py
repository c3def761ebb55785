"""scripts/train.py end to end: outputs, resume equality, determinism, bad-config messages."""
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

ROOT = Path(__file__).resolve().parents[1]
TINY = ["frames_per_batch=200", "num_envs=2", "obs_norm_warmup=100", "eval_every=2",
        "eval_episodes=2", "memory_capacity=400", "progress=lines"]
REQUIRED = ["iteration", "frames", "train/episode_return", "eval/episode_return", "loss/objective",
            "loss/critic", "loss/entropy", "time/fps", "time/wall_s"]


def _train(run_dir, *overrides, check=True):
    cmd = [sys.executable, str(ROOT / "scripts" / "train.py"), *overrides, f"hydra.run.dir={run_dir}"]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    if check:
        assert out.returncode == 0, out.stderr[-3000:]
    return out


def _rows(run_dir):
    with open(Path(run_dir) / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def _learning(rows):
    """Every column but the timings."""
    return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in rows]


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["ppo", "att_critic", "att_ppo"])
def test_train_variant_writes_metrics_config_and_final_eval(tmp_path, variant):
    out = _train(tmp_path, f"variant={variant}", "total_frames=400", *TINY)
    assert f"metrics: {tmp_path / 'metrics.csv'}" in out.stdout
    rows = _rows(tmp_path)
    assert [r["iteration"] for r in rows] == ["1", "2"] and [r["frames"] for r in rows] == ["200", "400"]
    assert set(REQUIRED) <= set(rows[0])
    assert rows[0]["eval/episode_return"] == "" and float(rows[1]["eval/episode_return"]) > 0
    for r in rows:
        for key in ("loss/objective", "loss/critic", "loss/entropy", "time/fps", "time/wall_s"):
            float(r[key])
    assert (rows[0]["memory/size"] == "") == (variant == "ppo")
    for r in rows:  # attention-GAE's solve, reported per iteration
        assert (r["estimate/solver_iterations"] == "") == (variant != "att_ppo")
        if variant == "att_ppo":
            assert int(r["estimate/solver_iterations"]) >= 0 and float(r["estimate/solver_residual"]) <= 1e-5
    final = json.loads((tmp_path / "final_eval.json").read_text())
    assert final["eval/episode_return"] == float(rows[-1]["eval/episode_return"])
    config = yaml.safe_load((tmp_path / ".hydra" / "config.yaml").read_text())
    assert config["env"]["name"] == "InvertedPendulum-v5" and config["variant"]["name"] == variant
    assert (config["seed"], config["reward_norm"], config["total_frames"], config["frames_per_batch"]) == (
        0, False, 400, 200)
    assert list((tmp_path / "checkpoints").iterdir())
    assert list((tmp_path / "torchrl_logs").rglob("*.csv"))  # the TorchRL CSV backend


@pytest.fixture(scope="module")
def att_ppo_runs(tmp_path_factory):
    """att_ppo with reward normalisation: twice uninterrupted, once stopped after 2 of 4 and resumed."""
    base = tmp_path_factory.mktemp("runs")
    common = ["variant=att_ppo", "reward_norm=true", "checkpoint_every=1", *TINY]
    _train(base / "full", *common, "total_frames=800")
    _train(base / "again", *common, "total_frames=800")
    _train(base / "first", *common, "total_frames=400")
    # resume from the run folder's checkpoints (the latest) and extend the budget
    resumed = _train(base / "resumed", "total_frames=800", f"resume={base / 'first' / 'checkpoints'}")
    return base, resumed


@pytest.mark.slow
def test_train_resume_equals_uninterrupted_run(att_ppo_runs):
    base, resumed = att_ppo_runs
    full, rows = _rows(base / "full"), _rows(base / "resumed")
    assert len(rows) == len(full) == 4
    assert _learning(rows) == _learning(full)
    assert "frames 800/800" in resumed.stdout
    # the resumed run's folder says what was run: the checkpoint's config
    config = yaml.safe_load((base / "resumed" / ".hydra" / "config.yaml").read_text())
    assert config["variant"]["name"] == "att_ppo" and config["reward_norm"] is True
    assert config["total_frames"] == 800


@pytest.mark.slow
def test_train_resume_from_a_mid_run_checkpoint_as_after_a_kill(tmp_path, att_ppo_runs):
    base, _ = att_ppo_runs
    checkpoint = base / "full" / "checkpoints" / "checkpoint-000000000003"
    assert checkpoint.is_dir()  # the run went on after it, as a killed run's last checkpoint
    _train(tmp_path, f"resume={checkpoint}")
    assert _learning(_rows(tmp_path)) == _learning(_rows(base / "full"))


@pytest.mark.slow
def test_train_same_seed_same_learning_columns(att_ppo_runs):
    base, _ = att_ppo_runs
    assert _learning(_rows(base / "full")) == _learning(_rows(base / "again"))


@pytest.mark.slow
def test_train_other_seed_other_learning_columns(tmp_path, att_ppo_runs):
    base, _ = att_ppo_runs
    _train(tmp_path, "variant=att_ppo", "reward_norm=true", *TINY, "total_frames=400", "seed=1")
    assert _learning(_rows(tmp_path)) != _learning(_rows(base / "full"))[:2]


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["total_frames=1000", "frames_per_batch=2000"],
         "bad configuration: frames_per_batch=2000 must not exceed total_frames=1000"),
        (["env.name=Nope-v5"], "bad configuration: env.name='Nope-v5' is not a registered gymnasium environment"),
        (["variant=att_ppo", "memory_capacity=100"],
         "bad configuration: memory_capacity=100 must be an int >= frames_per_batch=2000"),
        (["beta_ret=-1"], "bad configuration: beta_ret=-1 must be positive"),
        (["env=nope"], "Could not find 'env/nope'"),
        (["variant=nope"], "Could not find 'variant/nope'"),
    ],
)
def test_train_bad_config_fails_at_start_with_one_message(tmp_path, overrides, message):
    out = _train(tmp_path, *overrides, check=False)
    assert out.returncode != 0
    assert message in out.stderr
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "metrics.csv").exists()


@pytest.mark.slow
def test_train_critic_update_attends_over_the_memory_before_the_batch(tmp_path, monkeypatch):
    """Algorithm 1's order (SPEC rule 1): optimise over the old memory, then store the batch."""
    import runpy

    import torch

    from torchrl_attention.critic import AttentionValueOperator
    from torchrl_attention.memory import AttentionMemory

    events = []
    extend, forward = AttentionMemory.extend, AttentionValueOperator.forward

    def spy_extend(self, data):
        out = extend(self, data)
        events.append(("stored", len(self)))
        return out

    def spy_forward(self, tensordict):
        if torch.is_grad_enabled():  # the loss's critic term (the estimator runs under no_grad)
            events.append(("critic", len(self.memory)))
        return forward(self, tensordict)

    monkeypatch.setattr(AttentionMemory, "extend", spy_extend)
    monkeypatch.setattr(AttentionValueOperator, "forward", spy_forward)
    monkeypatch.setattr(sys, "argv", ["train.py", "variant=att_ppo", "total_frames=600", *TINY,
                                      "checkpoint_every=0", "progress=none", f"hydra.run.dir={tmp_path}"])
    runpy.run_path(str(ROOT / "scripts" / "train.py"), run_name="__main__")

    size, seen = 0, []
    for kind, n in events:
        if kind == "stored":
            assert seen and set(seen) == {size}, f"critic saw memory sizes {set(seen)}, expected {size}"
            size, seen = n, []
        else:
            seen.append(n)
    assert [n for kind, n in events if kind == "stored"] == [200, 400, 400]


@pytest.mark.slow
def test_checkpoint_adam_script_reads_each_module_of_a_run(att_ppo_runs):
    base, _ = att_ppo_runs
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "checkpoint_adam.py"), str(base / "full")],
                         cwd=ROOT, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [line.split(" | ") for line in out.stdout.splitlines() if line.startswith(str(base))]
    assert [r[1] for r in rows] == ["actor", "critic"]
    for r in rows:
        assert float(r[2]) > 0 and r[3] == "1e-05" and 0 < float(r[4]) <= 1.0


@pytest.mark.slow
def test_bench_estimator_late_snapshot_round_trip(att_ppo_runs, tmp_path):
    """A trained run's memory, encoder and next batch, written and benchmarked by bench_estimator."""
    base, _ = att_ppo_runs
    script = str(ROOT / "scripts" / "bench_estimator.py")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    snap = tmp_path / "late.npz"
    made = subprocess.run([sys.executable, script, "--snapshot", str(base / "full"), str(snap)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
    assert made.returncode == 0, made.stderr[-2000:]
    import importlib.util

    spec = importlib.util.spec_from_file_location("_bench_estimator", script)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    estimator, batch = bench.load_snapshot(snap)
    assert len(estimator.memory) == 400 and batch.batch_size == torch.Size([2, 100])
    assert bool(batch["next", "done"][:, -1].all())  # segment ends marked, as in training
    r = bench.run_late(snap, 1)
    assert r["seconds"] > 0 and r["floor"] > 0 and r["n"] == 600 and r["n_keys"] >= 600 and r["residual"] < 1e-5
