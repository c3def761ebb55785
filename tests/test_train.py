"""scripts/train.py end to end: outputs, resume equality and determinism for every variant, a run killed
mid-save, a damaged checkpoint, a sweep with failing jobs, quiet output. (Bad-config messages:
tests/test_bad_inputs.py, over docs/bad_inputs.md.)"""
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

from torchrl_attention.training.checkpointing import verify_checkpoint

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


@pytest.mark.slow
@pytest.mark.parametrize("option", [["critic_temperature=learned"],
                                    ["critic_temperature=calibrated", "critic_temperature.effective_keys=16"]])
def test_train_logs_the_critic_temperature_it_learns_or_calibrates(tmp_path, option):
    """critic/beta (docs/temperatures.md): the learned beta starts at its beta and moves once the memory
    holds keys (the first iteration's critic loss is constant); the calibrated one is empty before any key."""
    learned = len(option) == 1
    _train(tmp_path, "variant=att_ppo", "total_frames=600", *option, *(["critic_temperature.beta=3"] if learned else []),
           *TINY)
    betas = [r["critic/beta"] for r in _rows(tmp_path)]
    if learned:
        assert float(betas[0]) == pytest.approx(3.0) and len(set(betas[1:])) == 2 and 3.0 not in map(float, betas[1:])
    else:
        assert betas[0] == "" and all(float(b) > 0 for b in betas[1:]) and betas[1] != betas[2]


@pytest.mark.slow
def test_train_logs_the_calibrated_beta_ret(tmp_path):
    """estimate/beta_ret (docs/temperatures.md, design 4): with ret_temperature=calibrated, attention-GAE's beta_ret
    is calibrated at every estimate (the first included: the batch's own keys), so it moves as the memory
    fills and the encoder learns; never the fixed beta_ret."""
    _train(tmp_path, "variant=att_ppo", "total_frames=600", "ret_temperature=calibrated", *TINY)
    betas = [float(r["estimate/beta_ret"]) for r in _rows(tmp_path)]
    assert len(betas) == 3 and all(b > 0 for b in betas) and len(set(betas)) == 3 and 100.0 not in betas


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
    assert [r["critic/beta"] for r in rows] == (["", ""] if variant == "ppo" else ["10.0", "10.0"])
    assert [r["estimate/beta_ret"] for r in rows] == (["100.0", "100.0"] if variant == "att_ppo" else ["", ""])
    # held out: the first batch is valued before the update; an attention critic's empty memory gives
    # every state the same value (0), which explains none of the targets' variance
    ev = [float(r["critic/explained_variance"]) for r in rows]
    assert (ev[0] == 0.0) == (variant != "ppo") and all(e <= 1.0 for e in ev)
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


_RUNS = {}


def _variant_runs(variant, tmp_path_factory, *, stopped_and_resumed=False):
    """One variant with reward normalisation and a checkpoint per iteration: twice the same
    uninterrupted 4 iterations; with ``stopped_and_resumed`` also one stopped after 2 and resumed.

    Returns (folder, {run name: its CompletedProcess})."""
    common = [f"variant={variant}", "reward_norm=true", "checkpoint_every=1", *TINY]
    if variant not in _RUNS:
        base = tmp_path_factory.mktemp(f"runs_{variant}")
        _RUNS[variant] = (base, {name: _train(base / name, *common, "total_frames=800") for name in ("full", "again")})
    base, outputs = _RUNS[variant]
    if stopped_and_resumed and "resumed" not in outputs:
        outputs["first"] = _train(base / "first", *common, "total_frames=400")
        # resume from the run folder's checkpoints (the latest) and extend the budget
        outputs["resumed"] = _train(base / "resumed", "total_frames=800", f"resume={base / 'first' / 'checkpoints'}")
    return base, outputs


@pytest.fixture(scope="module", params=["ppo", "att_critic", "att_ppo"])
def variant_runs(request, tmp_path_factory):
    """(folder, variant) of each variant's two uninterrupted runs."""
    return _variant_runs(request.param, tmp_path_factory)[0], request.param


@pytest.fixture(scope="module")
def att_ppo_runs(tmp_path_factory):
    """(folder, the resumed run's CompletedProcess) of att_ppo's four runs."""
    base, outputs = _variant_runs("att_ppo", tmp_path_factory, stopped_and_resumed=True)
    return base, outputs["resumed"]


@pytest.fixture(scope="module")
def att_ppo_outputs(att_ppo_runs, tmp_path_factory):
    """{run name: CompletedProcess} of att_ppo's four runs."""
    return _variant_runs("att_ppo", tmp_path_factory, stopped_and_resumed=True)[1]


@pytest.mark.slow
def test_train_resume_equals_uninterrupted_run(att_ppo_runs):
    base, resumed = att_ppo_runs
    full, rows = _rows(base / "full"), _rows(base / "resumed")
    assert len(rows) == len(full) == 4
    assert _learning(rows) == _learning(full)
    assert "frames 800/800" in resumed.stdout
    # the resumed run's folder says what was run: the checkpoint's config
    config = yaml.safe_load((base / "resumed" / ".hydra" / "config.yaml").read_text())
    assert config["variant"]["name"] == "att_ppo"
    assert config["reward_norm"] is True and config["total_frames"] == 800


@pytest.mark.slow
def test_train_resume_from_a_mid_run_checkpoint_as_after_a_kill(tmp_path, variant_runs):
    base, _ = variant_runs
    checkpoint = base / "full" / "checkpoints" / "checkpoint-000000000003"
    assert checkpoint.is_dir()  # the run went on after it, as a killed run's last checkpoint
    _train(tmp_path, f"resume={checkpoint}")
    assert _learning(_rows(tmp_path)) == _learning(_rows(base / "full"))


@pytest.mark.slow
def test_train_resume_with_a_terminal_reserve_equals_uninterrupted_run(tmp_path):
    """The memory's terminal reserve (memory_terminal_capacity) is checkpointed with the memory: a run
    resumed from its third of four checkpoints computes what the uninterrupted run did, and the
    reserve holds evicted falls by then (the memory grows past its capacity)."""
    common = ["variant=att_ppo", "checkpoint_every=1", *TINY, "memory_capacity=200",
              "memory_terminal_capacity=300", "total_frames=800"]
    _train(tmp_path / "full", *common)
    full = _rows(tmp_path / "full")
    assert [int(r["memory/size"]) for r in full][0] == 200 and int(full[-1]["memory/size"]) > 200
    _train(tmp_path / "resumed", f"resume={tmp_path / 'full' / 'checkpoints' / 'checkpoint-000000000003'}")
    assert _learning(_rows(tmp_path / "resumed")) == _learning(full)


@pytest.mark.slow
def test_train_resume_with_the_encoder_objective_equals_uninterrupted_run(tmp_path):
    """The encoder objective draws its pairs from the global generator, which the checkpoint holds: a run
    resumed from its second of three checkpoints computes what the uninterrupted run did, and logs the term."""
    common = ["variant=att_ppo", "checkpoint_every=1", *TINY, "total_frames=600", "bisim.coeff=1"]
    _train(tmp_path / "full", *common)
    full = _rows(tmp_path / "full")
    assert all(float(r["loss/bisim"]) > 0 for r in full)
    _train(tmp_path / "resumed", f"resume={tmp_path / 'full' / 'checkpoints' / 'checkpoint-000000000002'}")
    assert _learning(_rows(tmp_path / "resumed")) == _learning(full)


@pytest.mark.slow
def test_train_same_seed_same_learning_columns(variant_runs):
    base, _ = variant_runs
    assert _learning(_rows(base / "full")) == _learning(_rows(base / "again"))


@pytest.mark.slow
def test_train_other_seed_other_learning_columns(tmp_path, att_ppo_runs):
    base, _ = att_ppo_runs
    _train(tmp_path, "variant=att_ppo", "reward_norm=true", *TINY, "total_frames=400", "seed=1")
    assert _learning(_rows(tmp_path)) != _learning(_rows(base / "full"))[:2]


@pytest.mark.slow
def test_train_library_logs_go_to_train_log_not_the_terminal(att_ppo_runs, att_ppo_outputs):
    base, outputs = att_ppo_runs[0], att_ppo_outputs
    for name in ("first", "resumed"):  # 2 checkpoint saves each, with checkpoint_every=1
        terminal = outputs[name].stdout + outputs[name].stderr
        assert "[torchrl]" not in terminal and "checkpoint" not in terminal, name
        assert "/800 (100%) | iteration 4 |" in terminal or "/400 (100%) | iteration 2 |" in terminal  # progress stays
        log = (base / name / "train.log").read_text()
        assert log.count("[torchrl_attention.training.checkpointing][INFO] - saved checkpoint") == 2, name
    assert "[torchrl][INFO] - Initialized LazyTensorStorage" in (base / "first" / "train.log").read_text()
    assert "[torchrl][INFO] - Resumed from" in (base / "resumed" / "train.log").read_text()


# A run killed by a real signal in the middle of a checkpoint save. The child is the real
# training app (what train.py runs); the driver only stops it (SIGSTOP) at a chosen point of the
# second save, and the test kills it there with SIGKILL, as a scheduler's time limit or the OOM killer would.
_KILL_DRIVER = """
import os, signal, sys
import torchrl.checkpoint._checkpoint as torchrl_checkpoint
import torchrl_attention.training.checkpointing as checkpointing
from torchrl_attention.app import main

where, args = sys.argv[1], sys.argv[2:]
count = {"saved": 0, "components": 0}
publish, save_component = checkpointing._publish, torchrl_checkpoint.StateDictCheckpointAdapter.save

def stop_here():
    os.kill(os.getpid(), signal.SIGSTOP)

def counted_publish(partial, final):
    if where == "before_rename" and count["saved"] == 1:
        stop_here()  # every file written and flushed, the manifest complete, not yet renamed
    publish(partial, final)
    count["saved"] += 1
    count["components"] = 0

def counted_component(self, *args, **kwargs):
    out = save_component(self, *args, **kwargs)
    count["components"] += 1
    if where == "writing_components" and count["saved"] == 1 and count["components"] == 3:
        stop_here()  # three tensor components of the second save written, the rest not
    return out

checkpointing._publish = counted_publish
torchrl_checkpoint.StateDictCheckpointAdapter.save = counted_component
sys.argv = ["train.py", *args]
main()
"""


def _run_until_stopped_then_kill(cmd, timeout=300):
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    deadline = time.monotonic() + timeout
    try:
        while True:
            pid, status = os.waitpid(proc.pid, os.WUNTRACED | os.WNOHANG)
            if pid:
                break
            assert time.monotonic() < deadline, "the run never reached the kill point"
            time.sleep(0.05)
        assert os.WIFSTOPPED(status), f"the run ended before the kill point: {proc.stderr.read()[-2000:]}"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL


@pytest.mark.slow
@pytest.mark.parametrize("where", ["writing_components", "before_rename"])
def test_train_killed_during_a_save_resumes_from_the_last_complete_checkpoint(tmp_path, att_ppo_runs, where):
    base, _ = att_ppo_runs
    driver = tmp_path / "kill_driver.py"
    driver.write_text(_KILL_DRIVER)
    killed = tmp_path / "killed"
    common = ["variant=att_ppo", "reward_norm=true", "checkpoint_every=1", *TINY]
    _run_until_stopped_then_kill([sys.executable, str(driver), where, *common, "total_frames=800",
                                  f"hydra.run.dir={killed}"])
    folder = killed / "checkpoints"
    names = sorted(p.name for p in folder.iterdir())
    assert [n for n in names if not n.startswith(".")] == ["checkpoint-000000000001"]
    assert any(".checkpoint-000000000002.partial-" in n for n in names)  # the kill was mid-save
    verify_checkpoint(folder / "checkpoint-000000000001")
    # resume=<run>/checkpoints picks the last complete checkpoint and the run ends as if never killed
    _train(tmp_path / "resumed", "total_frames=800", f"resume={folder}")
    assert _learning(_rows(tmp_path / "resumed")) == _learning(_rows(base / "full"))


@pytest.mark.slow
def test_train_resume_from_a_damaged_checkpoint_fails_naming_the_file(tmp_path, att_ppo_runs):
    base, _ = att_ppo_runs
    source = tmp_path / "source"
    shutil.copytree(base / "first" / "checkpoints", source)
    latest = source / "checkpoint-000000000002"
    weight = max((latest / "components").glob("*-actor/state/*.memmap"), key=lambda p: p.stat().st_size)
    weight.write_bytes(weight.read_bytes()[:100])
    out = _train(tmp_path / "resumed", f"resume={source}", check=False)
    assert out.returncode != 0 and "Traceback" not in out.stderr
    line = out.stderr.strip().splitlines()[-1]
    assert line.startswith(f"train.py: cannot resume from {source}: checkpoint {latest} is damaged: ")
    assert f"{weight.relative_to(latest)} has 100 bytes" in line
    assert line.endswith(f"the previous checkpoint is {source / 'checkpoint-000000000001'}")
    assert not (tmp_path / "resumed" / "metrics.csv").exists()


@pytest.mark.slow
def test_train_multirun_one_failing_job_keeps_the_others(tmp_path):
    """Three jobs: one bad config, one that fails at runtime (its checkpoints/ is a file), one good."""
    sweep = tmp_path / "sweep"
    (sweep / "m401").mkdir(parents=True)
    (sweep / "m401" / "checkpoints").write_text("not a folder")
    out = _train(sweep, "-m", "hydra/launcher=local", "hydra.launcher.n_jobs=2", "variant=att_critic",
                 "memory_capacity=100,400,401", "total_frames=400", *[o for o in TINY if "memory" not in o],
                 f"hydra.sweep.dir={sweep}", "hydra.sweep.subdir=m${memory_capacity}", check=False)
    assert out.returncode == 1, out.stderr[-3000:]
    assert "Traceback" not in out.stderr
    assert "2 of 3 jobs failed (the others' results are kept):" in out.stderr
    assert f"{sweep / 'm100'}: train.py: bad configuration: memory_capacity=100 must be an int >= " in out.stderr
    assert f"{sweep / 'm401'}: FileExistsError: " in out.stderr
    assert len(_rows(sweep / "m400")) == 2 and (sweep / "m400" / "final_eval.json").is_file()
    assert not (sweep / "m400" / "failed.json").exists()
    failed = json.loads((sweep / "m401" / "failed.json").read_text())
    assert failed["type"] == "FileExistsError" and "checkpoints" in failed["error"]
    assert "Traceback (most recent call last)" in failed["traceback"]
    assert "the run failed" in (sweep / "m401" / "train.log").read_text()
    # plot_curves lists the failed runs with their errors and uses the good one
    plot = subprocess.run([sys.executable, str(ROOT / "scripts" / "plot_curves.py"), str(sweep), "--num-resamples",
                           "100"], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"})
    assert plot.returncode == 0, plot.stderr[-3000:]
    assert "found 3 runs, using 1 for train/episode_return; 2 failed (failed.json), listed below" in plot.stdout
    assert "excluded (failed: FileExistsError: " in plot.stdout and "(sweep/m401)" in plot.stdout
    assert "excluded (failed: train.py: bad configuration: memory_capacity=100" in plot.stdout
    assert "excluded (failed: FileExistsError: " in (sweep / "results.md").read_text()


def test_train_bad_config_exits_1_with_one_line(tmp_path):
    # one case in a real process (exit status as a shell sees it); every case: tests/test_bad_inputs.py
    out = _train(tmp_path, "optim.minibatch_size=5000", check=False)
    assert out.returncode == 1
    assert out.stderr == "train.py: bad configuration: optim.minibatch_size=5000 must not exceed frames_per_batch=2000\n"
    assert not (tmp_path / "metrics.csv").exists()


def test_train_resume_refuses_a_key_the_checkpoint_fixes_with_one_line(tmp_path):
    """``resume=`` with ``env=``, ``variant=`` or a smaller ``total_frames``: one line naming the key and both
    values, exit status 1; a larger ``total_frames`` and the bookkeeping keys are applied (every kind of key:
    tests/test_checkpointing.py). Through scripts/train.py (Hydra's overrides), without training."""
    from omegaconf import OmegaConf
    from torchrl.checkpoint import Checkpoint

    from configs import SMALL, compose_config
    from torchrl_attention.training.checkpointing import save_checkpoint

    folder = tmp_path / "checkpoints"  # an att_ppo run of 400 frames on InvertedPendulum, stopped at iteration 2
    config = OmegaConf.to_container(compose_config("variant=att_ppo", *SMALL), resolve=False)
    save_checkpoint(Checkpoint(config=config), folder, 2)
    cases = {"env=hopper": "env.name='InvertedPendulum-v5' there, 'Hopper-v5' here",
             "variant=ppo": "variant.name='att_ppo' there, 'ppo' here",
             "total_frames=200": "total_frames=400 there, 200 here"}
    runs = [[f"resume={folder}", case] for case in cases] + [[f"resume={folder}", "total_frames=800", "logger=none"]]
    out = subprocess.run([sys.executable, str(ROOT / "tests" / "train_cases.py"), str(tmp_path / "runs"),
                          json.dumps(runs)], cwd=ROOT, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stderr[-3000:]
    *refused, extended = json.loads(out.stdout)
    for result, conflict in zip(refused, cases.values()):
        assert result["code"] == 1
        latest = folder / "checkpoint-000000000002"
        assert result["stderr"] == (
            f"train.py: cannot resume from {folder}: checkpoint {latest} is of another run "
            f"({conflict}); on resume only resume, skip_complete, progress, logger, checkpoint_every, eval_every, "
            "threads and a larger total_frames may change\n")
    assert "this configuration passed validation: a run would start" in extended["stderr"]  # the run would start
    config = yaml.safe_load((Path(extended["run_dir"]) / ".hydra" / "config.yaml").read_text())
    assert (config["total_frames"], config["logger"]["backend"], config["env"]["name"], config["variant"]["name"],
            config["frames_per_batch"]) == (800, None, "InvertedPendulum-v5", "att_ppo", 200)


@pytest.mark.slow
def test_train_critic_update_attends_over_the_memory_before_the_batch(tmp_path, monkeypatch):
    """Algorithm 1's order (docs/method.md#no-self-leakage): optimise over the old memory, then store the batch."""
    import torch

    from torchrl_attention.app import main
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
    main()  # the app, in this process, from its command line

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
    from torchrl_attention.training.snapshots import load_snapshot

    estimator, batch = load_snapshot(snap)
    assert len(estimator.memory) == 400 and batch.batch_size == torch.Size([2, 100])
    assert bool(batch["next", "done"][:, -1].all())  # segment ends marked, as in training
    late = subprocess.run([sys.executable, script, "--late", str(snap), "--repeats", "1"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
    assert late.returncode == 0, late.stderr[-2000:]
    assert " N=600 keys=" in late.stdout
    cells = [c.strip() for c in next(line for line in late.stdout.splitlines()
                                     if line.startswith("| late training |")).strip("|").split("|")]
    assert float(cells[1]) > 0 and float(cells[2]) >= 0 and float(cells[5]) < 1e-5  # seconds, floor (3 decimals), residual


# skip_complete=true (experiment=thesis9): rerunning a sweep skips finished runs and continues interrupted ones
_SKIP = ["reward_norm=true", "checkpoint_every=1", *TINY, "total_frames=800", "skip_complete=true"]


def _interrupted_copy(source, folder, after):
    """``source`` (a 4-iteration run with a checkpoint per iteration) as if killed during iteration ``after + 1``:
    its checkpoints up to ``after``, its first ``after`` metrics rows, no final_eval.json."""
    shutil.copytree(source, folder)
    (folder / "final_eval.json").unlink()
    for checkpoint in (folder / "checkpoints").iterdir():
        if int(checkpoint.name.split("-")[-1]) > after:
            shutil.rmtree(checkpoint)
    lines = (folder / "metrics.csv").read_text().splitlines(keepends=True)
    (folder / "metrics.csv").write_text("".join(lines[:after + 1]))


def _files(folder):
    return {p.relative_to(folder): (p.stat().st_mtime_ns, p.read_bytes())
            for p in [folder / "metrics.csv", folder / "final_eval.json", *(folder / "checkpoints").rglob("*")]
            if p.is_file()}


@pytest.mark.slow
def test_train_skip_complete_leaves_a_complete_run_as_it_is(tmp_path, tmp_path_factory):
    base, _ = _variant_runs("ppo", tmp_path_factory)
    folder = tmp_path / "run"
    shutil.copytree(base / "full", folder)
    before = _files(folder)
    start = time.monotonic()
    out = _train(folder, "variant=ppo", *_SKIP)
    assert time.monotonic() - start < 60
    assert out.stdout.strip() == (f"train.py: skip_complete: {folder} already holds a complete run "
                                  "(final_eval.json, metrics.csv); nothing to do")
    assert _files(folder) == before  # the same bytes, not even rewritten


@pytest.mark.slow
def test_train_skip_complete_refuses_a_complete_run_of_other_settings_and_keeps_its_config(tmp_path,
                                                                                         tmp_path_factory):
    base, _ = _variant_runs("ppo", tmp_path_factory)
    folder = tmp_path / "run"
    shutil.copytree(base / "full", folder)
    before, config = _files(folder), (folder / ".hydra" / "config.yaml").read_bytes()
    out = _train(folder, "variant=ppo", *_SKIP, "optim.lr=0.001", check=False)
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines()[-1] == (
        f"train.py: skip_complete: {folder} holds a complete run of other settings (optim.lr=0.0003 there, 0.001 "
        "here); its .hydra/config.yaml is put back to that run's. Give these settings another folder, or remove "
        "this one to train them here")
    assert (folder / ".hydra" / "config.yaml").read_bytes() == config  # Hydra rewrote it; put back, byte for byte
    assert _files(folder) == before and (folder / "failed.json").is_file()
    # the command that made it: skipped, and the refusal's failed.json gone
    assert "already holds a complete run" in _train(folder, "variant=ppo", *_SKIP).stdout
    assert not (folder / "failed.json").exists() and _files(folder) == before


@pytest.mark.slow
def test_train_skip_complete_continues_an_interrupted_run_from_its_last_checkpoint(tmp_path, att_ppo_runs):
    base, _ = att_ppo_runs
    folder = tmp_path / "run"
    _interrupted_copy(base / "full", folder, after=3)
    done = _rows(folder)
    out = _train(folder, "variant=att_ppo", *_SKIP)
    assert f"continuing the interrupted run in {folder} from {folder / 'checkpoints' / 'checkpoint-000000000003'}" \
        in out.stdout
    rows = _rows(folder)
    assert rows[:3] == done  # iterations 1-3 not redone: their timings are those of the first attempt
    assert _learning(rows) == _learning(_rows(base / "full"))  # and it ends as the uninterrupted run
    assert (folder / "final_eval.json").read_text() == (base / "full" / "final_eval.json").read_text()
    # rerun once more: now complete, skipped
    assert "already holds a complete run" in _train(folder, "variant=att_ppo", *_SKIP).stdout


@pytest.mark.slow
def test_train_skip_complete_refuses_a_folder_of_another_run(tmp_path, att_ppo_runs):
    base, _ = att_ppo_runs
    folder = tmp_path / "run"
    _interrupted_copy(base / "full", folder, after=3)
    out = _train(folder, "variant=att_ppo", *_SKIP, "seed=1", check=False)
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines()[-1] == (
        f"train.py: skip_complete: cannot continue {folder}: its checkpoint "
        f"{folder / 'checkpoints' / 'checkpoint-000000000003'} is of another run (seed=0 there, 1 here); "
        "remove the folder to start over, or set skip_complete=false")
    assert len(_rows(folder)) == 3


@pytest.mark.slow
def test_train_without_skip_complete_a_rerun_starts_over(tmp_path, tmp_path_factory):
    base, _ = _variant_runs("ppo", tmp_path_factory)
    folder = tmp_path / "run"
    shutil.copytree(base / "full", folder)
    _interrupted_copy(base / "full", tmp_path / "partial", after=3)
    for run in (folder, tmp_path / "partial"):  # complete or interrupted: trained again from iteration 1
        first = _rows(run)
        out = _train(run, "variant=ppo", *[o for o in _SKIP if o != "skip_complete=true"])
        assert "skip_complete" not in out.stdout and "final deterministic eval return" in out.stdout
        rows = _rows(run)
        assert _learning(rows) == _learning(_rows(base / "full"))
        assert [r["time/wall_s"] for r in rows[:3]] != [r["time/wall_s"] for r in first[:3]]


@pytest.mark.slow
def test_train_thesis9_multirun_rerun_finishes_the_sweep_without_repeating_work(tmp_path):
    sweep = tmp_path / "thesis9"
    command = ["-m", "experiment=thesis9", "env=inverted_pendulum", "cell=ppo_rn,ppo_raw", "seed=0",
               *[o for o in _SKIP if "reward_norm" not in o and "total_frames" not in o], "total_frames=400",
               f"hydra.sweep.dir={sweep}"]
    _train(sweep, *command)
    finished, interrupted = (sweep / "InvertedPendulum-v5" / f"rn{rn}" / "ppo" / "seed0" for rn in (True, False))
    uninterrupted = _rows(interrupted)
    before = _files(finished)
    shutil.move(interrupted, tmp_path / "whole")
    _interrupted_copy(tmp_path / "whole", interrupted, after=1)
    out = _train(sweep, *command)  # the same command again
    assert f"train.py: skip_complete: {finished} already holds a complete run" in out.stdout
    assert f"train.py: skip_complete: continuing the interrupted run in {interrupted}" in out.stdout
    assert _files(finished) == before
    rows = _rows(interrupted)
    assert rows[0] == uninterrupted[0] and _learning(rows) == _learning(uninterrupted)
    assert (interrupted / "final_eval.json").is_file()


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["ppo", "att_ppo"])
def test_train_shadow_critic_changes_nothing_the_run_computes_and_resumes(tmp_path, variant):
    """shadow_critic=true: the run's own columns are those of the run without it, the shadow's columns are
    logged (an attention shadow's first batch meets an empty memory: one value for every state, explained
    variance 0), and a run resumed from its third checkpoint computes the shadow's columns too."""
    common = [f"variant={variant}", "checkpoint_every=1", *TINY, "total_frames=800"]
    _train(tmp_path / "off", *common)
    _train(tmp_path / "on", *common, "shadow_critic=true")
    off, on = _rows(tmp_path / "off"), _rows(tmp_path / "on")
    shadow_columns = ("shadow/explained_variance", "shadow/explained_variance_mc", "shadow/loss")
    def own(rows):
        return [{k: v for k, v in r.items() if k not in shadow_columns} for r in _learning(rows)]
    assert own(on) == own(off)
    assert all(r[c] == "" for r in off for c in shadow_columns)
    ev = [float(r["shadow/explained_variance"]) for r in on]
    assert (ev[0] == 0.0) == (variant == "ppo") and all(float(r["shadow/loss"]) > 0 for r in on)
    assert ev != [float(r["critic/explained_variance"]) for r in on]  # another critic's values
    _train(tmp_path / "resumed", f"resume={tmp_path / 'on' / 'checkpoints' / 'checkpoint-000000000003'}")
    assert _learning(_rows(tmp_path / "resumed")) == _learning(on)
