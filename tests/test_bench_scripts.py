"""The benchmarks (``torchrl_attention.benchmarks``): their pieces, and ``scripts/bench_*.py`` end to end (tiny sizes)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from torchrl_attention.benchmarks import critic as bench_critic
from torchrl_attention.benchmarks import estimator as bench_estimator
from torchrl_attention.benchmarks import training as bench_training

ROOT = Path(__file__).resolve().parents[1]


def _row(frames, size, collect, estimate, optimise):
    return {"frames": str(frames), "memory/size": size, "time/collect_s": str(collect),
            "time/estimate_s": str(estimate), "time/optimise_s": str(optimise)}


def test_bench_training_summarise_uses_iterations_on_the_full_memory():
    rows = [_row(2000, "2000", 1.0, 0.0, 1.0), _row(4000, "4000", 1.0, 1.0, 2.0),
            _row(6000, "4000", 1.0, 3.0, 4.0), _row(8000, "4000", 1.0, 5.0, 6.0)]
    fps, phases = bench_training.summarise(rows)
    assert fps == pytest.approx(8000 / 26.0)  # frames over all phase seconds
    # the third and fourth iterations ran on the 4000-transition memory the second one left
    assert phases == pytest.approx({"collect": 1.0, "estimate": 4.0, "optimise": 5.0})
    # ppo (no memory): every iteration; a memory still growing at the end: the last iteration
    assert bench_training.summarise([_row(2000, "", 1.0, 0.0, 1.0), _row(4000, "", 3.0, 0.0, 3.0)])[1]["collect"] == 2.0
    assert bench_training.summarise(rows[:2])[1]["optimise"] == 2.0


@pytest.mark.slow
def test_bench_training_runs_and_prints_the_table():
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_training.py"), "--frames", "4000", "--num-envs", "4",
         "--no-sb3", "--variants", "ppo", "att_ppo"],
        check=True, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"},
    ).stdout
    lines = {line.split("|")[1].strip(): line for line in out.splitlines() if line.startswith("| ")}
    assert "| ppo |" in lines["ppo"] and "1.00x" in lines["ppo"]
    cells = [c.strip() for c in lines["att_ppo"].split("|")[1:-1]]
    assert float(cells[1]) > 0 and cells[2].endswith("x") and all(float(c) >= 0 for c in cells[4:7])


def test_bench_estimator_case_reports_time_memory_and_solve():
    exact = bench_estimator.run_case({"n": 1000, "d": 8, "mode": "exact", "repeats": 1})
    assert exact["seconds"] > 0 and exact["solver"] == "gmres" and exact["residual"] < 1e-5
    sparse = bench_estimator.run_case({"n": 1000, "d": 8, "mode": "exact", "topk": 16, "repeats": 1})
    assert 0.0 <= sparse["dropped_mass_max"] < 1.0
    for mode in ("floor_dense", "floor_sparse"):
        assert bench_estimator.run_case({"n": 1000, "d": 8, "mode": mode, "topk": 16, "repeats": 1})["seconds"] > 0


def test_bench_estimator_case_in_a_fresh_process_runs_the_module_itself():
    """The random-walk table's cases each run in a process of their own (``python -m`` of the module)."""
    assert bench_estimator.CASE_COMMAND[:2] == ("-m", "torchrl_attention.benchmarks.estimator")
    r = bench_estimator.in_subprocess({"n": 1000, "d": 8, "mode": "floor_dense", "repeats": 1})
    assert r["seconds"] > 0 and r["peak_mb"] >= 0


def test_bench_training_stage_phases_averages_each_stage():
    rows = [dict(_row(2000 * i, "", 1.0, float(i), 2.0), iteration=str(i)) for i in range(1, 13)]
    stages = bench_training.stage_phases(rows, stages=((1, 2), (11, 20), (40, 50)))
    assert stages[(1, 2)] == pytest.approx({"collect": 1.0, "estimate": 1.5, "optimise": 2.0})
    assert stages[(11, 20)]["estimate"] == pytest.approx(11.5)  # the iterations the run has
    assert (40, 50) not in stages


@pytest.mark.slow
def test_bench_training_whole_run_prints_stages_and_the_ratio():
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_training.py"), "--whole-run", "--frames", "2000",
         "--frames-per-batch", "200", "--num-envs", "2", "--override", "optim.epochs=2"],  # epochs: test time
        check=True, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"},
    ).stdout
    assert "InvertedDoublePendulum-v5, reward_norm=true, 2000 frames" in out
    assert "## alone: one run alone" in out and "## busy: one run per core, the other core busy" in out
    assert "| ppo | 1-10 |" in out and "| att_ppo memory_sample=null | 1-10 |" in out
    assert "| att_ppo memory_sample=1500 | 1-10 |" in out
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")]
            for line in out.splitlines() if line.startswith("| ") and line.count("%") == 3}
    assert set(rows) == {"ppo", "att_ppo memory_sample=null", "att_ppo memory_sample=1500"}
    assert rows["ppo"][2] == "1.00x" and float(rows["att_ppo memory_sample=null"][2].rstrip("x")) > 0
    assert rows["ppo"][3] == "1.00x [1.00, 1.00]"  # each round's ratio to that round's ppo
    for cells in rows.values():  # the three phases' shares of the run add up to 100%
        assert abs(sum(float(c.rstrip("%")) for c in cells[4:]) - 100) <= 2


def test_bench_training_whole_run_takes_any_env_even_the_default_one(monkeypatch):
    """--env InvertedPendulum-v5 (the frames/s benchmark's default task) must not become IDP."""
    seen = []
    monkeypatch.setattr(bench_training, "whole_run", lambda args: seen.append((args.env, args.frames)))
    for argv, want in ((["--whole-run"], ("InvertedDoublePendulum-v5", 100_000)),
                       (["--whole-run", "--env", "InvertedPendulum-v5"], ("InvertedPendulum-v5", 100_000)),
                       (["--whole-run", "--env", "Pusher-v5", "--frames", "4000"], ("Pusher-v5", 4000))):
        bench_training.main(argv)
        assert seen[-1] == want


def test_bench_training_compile_adds_a_compiled_twin_of_each_attention_run(monkeypatch, capsys):
    calls = []

    def fake_rows(variant, args, *extra):
        calls.append((variant, *extra))
        slow = 3.0 if "compile=true" in extra else 1.0  # iteration 2 pays for compiling
        return [_row(2000, "2000", 1.0, 0.0, 1.0), _row(4000, "4000", 1.0, 1.0, slow), _row(6000, "4000", 1.0, 1.0, 0.5)]

    monkeypatch.setattr(bench_training, "run_rows", fake_rows)
    bench_training.main(["--variants", "ppo", "att_ppo", "--compile", "--no-sb3"])
    assert calls == [("ppo",), ("att_ppo",), ("att_ppo", "compile=true")]
    out = capsys.readouterr().out
    assert "| iteration 2 optimise s |" in out
    row = next(line for line in out.splitlines() if line.startswith("| att_ppo compile=true |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[6] == "0.500" and cells[7] == "3.000"  # optimise on the full memory; iteration 2
    assert bench_training.with_compiled({"ppo": ("ppo",), "att_ppo memory_sample=null": ("att_ppo", "memory_sample=null")}) == {
        "ppo": ("ppo",), "att_ppo memory_sample=null": ("att_ppo", "memory_sample=null"),
        "att_ppo memory_sample=null compile=true": ("att_ppo", "memory_sample=null", "compile=true")}


@pytest.mark.slow
def test_bench_training_compile_runs_both_and_prints_them():
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_training.py"), "--frames", "2000", "--frames-per-batch", "1000",
         "--num-envs", "2", "--no-sb3", "--variants", "att_critic", "--compile"],
        check=True, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"},
    ).stdout
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")]
            for line in out.splitlines() if line.startswith("| att_critic")}
    assert set(rows) == {"att_critic", "att_critic compile=true"}
    for cells in rows.values():
        assert float(cells[1]) > 0 and float(cells[7]) > 0


def test_bench_training_whole_run_refuses_variants():
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_training.py"), "--whole-run", "--variants", "ppo"],
        capture_output=True, text=True, cwd=ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert out.returncode == 2 and "--variants does not apply" in out.stderr


def test_bench_critic_flops_count_every_product():
    from torch import nn

    layers = [nn.Linear(3, 5), nn.Linear(5, 2)]
    # encoder: forward 2*R*(15 + 10), weight grads the same, input grads of layer 2 only: 2*R*10
    # attention (M queries, N keys, d = 2): distances 2*M*N*(d+2), weighting 2*M*N, two gradients 2*(2*M*N*d)
    want = 2 * (2 * 7 * 25) + 2 * 7 * 10 + 2 * 4 * 6 * 4 + 2 * 4 * 6 + 2 * (2 * 4 * 6 * 2)
    assert bench_critic.step_flops(layers, rows=7, queries=4, keys=6, d=2) == want


def test_bench_critic_runs_on_the_committed_snapshot_and_prints_both_floors():
    snapshot = ROOT / "docs" / "benchmarks" / "late_idp_att_ppo_rn_seed0.npz"
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_critic.py"), "--steps", "3", str(snapshot), "--samples"],
        check=True, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"},
    ).stdout
    row = next(line for line in out.splitlines() if line.startswith("| late_idp_att_ppo_rn_seed0.npz"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "6000" and cells[2] == "16"
    # Timings only, no order between them: on busy cores a floor can exceed a step it bounds.
    step, compute, floor = float(cells[3]), float(cells[4]), float(cells[8])
    assert step > 0 and compute > 0 and floor > 0
    assert "| GEMM floor ms | GEMM floor / FLOP floor |" in out  # the products alone, at their shapes
    gemm = float(cells[10])
    assert gemm > 0 and float(cells[11].rstrip("x")) == pytest.approx(gemm / floor, rel=0.01, abs=0.02)


SNAPSHOTS = {name: ROOT / "docs" / "benchmarks" / f"late_{name}_att_ppo_rn_seed0.npz" for name in ("ip", "idp", "pusher")}


@pytest.mark.parametrize("name", sorted(SNAPSHOTS))
def test_memory_sample_gradient_is_nearly_unbiased_on_the_committed_snapshots(name):
    """A quarter of the memory per step: each step's encoder gradient is noisy, their mean is the
    exact one's direction (measured: mean cosine 0.99-1.00 over 32 draws on these snapshots)."""
    r = bench_critic.compare_sampled(SNAPSHOTS[name], 1500, draws=16)
    assert r["memory"] == 6000
    assert r["mean_cosine"] > 0.95 and 0.3 < r["cosine"] < 1.0
    assert 0 < r["value_error"] < 0.4
    exact = bench_critic.compare_sampled(SNAPSHOTS[name], 6000, draws=1)  # the whole memory: the exact step
    assert exact["value_error"] == 0 and exact["cosine"] == pytest.approx(1.0)


def test_bench_critic_prints_the_options_table_and_subnormal_counts():
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_critic.py"), "--no-floors", "--steps", "3", "--draws", "2",
         "--samples", "1500", "--subnormals", str(SNAPSHOTS["ip"])],
        check=True, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"},
    ).stdout
    assert "| step / FLOP floor |" not in out
    rows = [line for line in out.splitlines() if line.startswith("| late_ip_att_ppo_rn_seed0.npz")]
    assert len(rows) == 2 and "| exact |" in rows[0]
    cells = [c.strip() for c in rows[1].strip("|").split("|")]
    assert cells[2] == "1500" and float(cells[3]) > 0 and float(cells[4].rstrip("x")) > 0
    assert "late_ip_att_ppo_rn_seed0.npz estimator: 0 (none)" in out


def test_bench_critic_compile_prints_eager_and_compiled_steps():
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_critic.py"), "--compile", "--no-floors", "--samples",
         "--steps", "3", "--minibatch", "16", str(SNAPSHOTS["ip"])],
        check=True, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"},
    ).stdout
    assert "minibatch 16" in out and "| eager validate=False ms | compiled ms |" in out
    (row,) = [line for line in out.splitlines() if line.startswith("| late_ip_att_ppo_rn_seed0.npz")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "6000" and all(float(c) > 0 for c in cells[2:5])
    assert float(cells[5].rstrip("x")) > 0 and float(cells[6]) > 0


def test_bench_estimator_late_reports_the_ratio_and_the_float64_error():
    snapshot = ROOT / "docs" / "benchmarks" / "late_idp_att_ppo_rn_seed0.npz"
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_estimator.py"), "--late", str(snapshot), "--repeats", "1"],
        check=True, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"},
    ).stdout
    row = next(line for line in out.splitlines() if line.startswith("| late training"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[3].rstrip("x")) > 0
    assert int(cells[4]) > 1  # the clustered late memory needs many GMRES products
    advantage_error, target_error = float(cells[7]), float(cells[8])
    assert 0 < advantage_error < 1e-3 and 0 < target_error < 1e-3  # float32 against float64


def test_bench_estimator_coarse_correction_solves_the_same_system_in_fewer_products():
    """--coarse: P1 with a correction on k-means aggregates reaches P1's answer (same residual) in
    fewer GMRES products on the clustered late InvertedPendulum memory (34 with P1 alone)."""
    snapshot = ROOT / "docs" / "benchmarks" / "late_ip_att_ppo_rn_seed0.npz"
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_estimator.py"), "--coarse", str(snapshot), "--k", "16",
         "--repeats", "1"],
        check=True, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"},
    ).stdout
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in out.splitlines()
            if line.startswith("| late_ip")]
    assert [r[1] for r in rows] == ["P1 (the library's)", "P1 + coarse, k = 16"]
    (fine, coarse) = rows
    assert int(coarse[2]) < int(fine[2])
    assert float(coarse[5]) <= 1e-6 and float(fine[5]) <= 1e-6
    assert 0 < float(coarse[6]) < 1e-4  # another rounding of the same answer


def test_bench_estimator_snapshot_of_a_tiny_run_reads_back_for_late(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    run_dir = tmp_path / "run"
    subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "train.py"), "variant=att_ppo", "total_frames=2000",
         "frames_per_batch=1000", "num_envs=2", "memory_capacity=1000", "eval_every=0", "logger=none",
         "progress=none", f"hydra.run.dir={run_dir}"],
        check=True, capture_output=True, text=True, cwd=ROOT, env=env)
    snapshot = tmp_path / "snap.npz"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_estimator.py"), "--snapshot", str(run_dir),
                    str(snapshot)], check=True, capture_output=True, text=True, cwd=ROOT, env=env)
    import numpy as np

    data = np.load(snapshot)
    assert data["memory/observation"].shape == (1000, 4)  # the memory as its last checkpoint stored it
    assert data["batch/next/done"][:, -1].all()  # the next batch as the estimator sees it: segments ended
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_estimator.py"), "--late", str(snapshot),
                          "--repeats", "1"], check=True, capture_output=True, text=True, cwd=ROOT, env=env).stdout
    assert "| late training |" in out


def test_bench_training_busy_protocol_runs_a_companion_of_the_same_kind_on_the_other_core(monkeypatch, tmp_path):
    """--protocols busy: the timed run (seed 0) and, while it runs, one of the same variant and options
    (seed 1) on the other core; the companion is stopped when the timed run ends."""
    import argparse

    seen = []

    class Companion:
        def __init__(self, cmd, **kwargs):
            seen.append(("companion", cmd, kwargs.get("preexec_fn") is not None))
        def kill(self):
            seen.append(("killed",))
        def wait(self):
            pass

    def timed(cmd, **kwargs):
        seen.append(("timed", cmd, kwargs.get("preexec_fn") is not None))
        run_dir = Path(next(c for c in cmd if c.startswith("hydra.run.dir=")).split("=", 1)[1])
        (run_dir / "metrics.csv").write_text("iteration,frames\n1,200\n")

    monkeypatch.setattr(bench_training.subprocess, "Popen", Companion)
    monkeypatch.setattr(bench_training.subprocess, "run", timed)
    monkeypatch.setattr(bench_training.os, "cpu_count", lambda: 2)
    args = argparse.Namespace(env="Hopper-v5", frames=200, frames_per_batch=200, num_envs=2, device="cpu")
    rows = bench_training.run_rows("att_ppo", args, "reward_norm=true", busy=True)
    assert rows == [{"iteration": "1", "frames": "200"}]
    (kind_a, companion, pinned_a), (kind_b, run, pinned_b), killed = seen
    assert (kind_a, kind_b, killed) == ("companion", "timed", ("killed",)) and pinned_a and pinned_b
    strip = lambda cmd: [c for c in cmd if not c.startswith(("seed=", "hydra.run.dir="))]
    assert strip(companion) == strip(run) and "seed=1" in companion and "seed=0" in run
    assert run[:3] == [sys.executable, "-c", "from torchrl_attention.app import main; main()"]  # the app, not a script
    seen.clear()
    bench_training.run_rows("att_ppo", args, busy=False)
    assert [k[0] for k in seen] == ["timed"]  # alone: no companion


def test_bench_training_whole_run_no_exact_leaves_out_the_exact_critic_only(monkeypatch, capsys):
    ran = []

    def fake_rows(variant, args, *extra, busy=False):
        ran.append((variant, extra, busy))
        return [{"iteration": str(i), "time/collect_s": "1", "time/estimate_s": "1", "time/optimise_s": "1",
                 "memory/size": ""} for i in range(1, 3)]

    monkeypatch.setattr(bench_training, "run_rows", fake_rows)
    for argv, exact in ((["--whole-run", "--no-exact"], False), (["--whole-run"], True)):
        ran.clear()
        bench_training.main([*argv, "--protocols", "alone"])
        out = capsys.readouterr().out
        assert ("| att_ppo memory_sample=null |" in out) == exact
        assert "| att_ppo memory_sample=1500 |" in out and "| ppo |" in out
        assert (("att_ppo", ("reward_norm=true", "memory_sample=null"), False) in ran) == exact


def test_bench_warm_start_solves_each_full_memory_system_to_the_cold_answer():
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_warm_start.py"), "--batch", "200", "--",
         "env.name=InvertedPendulum-v5", "total_frames=1400", "num_envs=2", "memory_capacity=400"],
        check=True, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert "iteration 1: cold" in out.stderr
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")]
            for line in out.stdout.splitlines() if line.startswith("| ") and not line.startswith("| solves")}
    # iterations 3-7 run on the full 400-transition memory with a previous solve of the same size
    cells = rows["all, 4"]
    cold, warm = int(cells[1]), [int(cells[2]), int(cells[5])]
    assert cold > 0 and all(w > 0 for w in warm)
    assert float(cells[4]) < 1e-4 and float(cells[7]) < 1e-4  # the same advantages, to the solver's tolerance
    assert 0 < float(cells[3]) and 0 < float(cells[6])


def test_bench_warm_start_puts_the_solve_and_the_command_line_back(monkeypatch):
    """The training runs in the caller's process: the estimator's own solve, ``sys.argv`` and the root logger are restored
    after it, even when the benchmark ends without a row (two iterations: no previous solve of the same size)."""
    import torchrl_attention.functional.gae as gae
    from torchrl_attention.benchmarks import warm_start

    import logging

    solve, argv = gae._solve, ["caller", "--its-own"]
    handlers, level = logging.getLogger().handlers[:], logging.getLogger().level
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit, match="no iteration had a full memory"):
        warm_start.main(["--batch", "200", "env.name=InvertedPendulum-v5", "total_frames=400", "num_envs=2",
                         "memory_capacity=400"])
    assert gae._solve is solve and sys.argv is argv
    # and the root logger: Hydra's job logging left a file handler in the deleted run folder, which failed
    # the next test that logged
    assert logging.getLogger().handlers == handlers and logging.getLogger().level == level


def test_bench_training_whole_run_reports_each_rounds_ratio_to_its_own_ppo(monkeypatch, capsys):
    times = {"ppo": iter([10.0, 20.0, 30.0]), "att_ppo": iter([20.0, 30.0, 90.0])}

    def fake_rows(variant, args, *extra, busy=False):
        t = next(times[variant]) / 3  # three phases of one iteration
        return [{"iteration": "1", "time/collect_s": str(t), "time/estimate_s": str(t), "time/optimise_s": str(t),
                 "memory/size": ""}]

    monkeypatch.setattr(bench_training, "run_rows", fake_rows)
    bench_training.main(["--whole-run", "--no-exact", "--protocols", "alone", "--repeats", "3"])
    (row,) = [line for line in capsys.readouterr().out.splitlines()
              if line.startswith("| att_ppo memory_sample=1500 |") and line.count("%") == 3]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "30 [20, 90]" and cells[2] == "1.50x"  # the medians' ratio
    assert cells[3] == "2.00x [1.50, 3.00]"  # rounds' ratios 2.0, 1.5, 3.0


def test_bench_training_whole_run_times_a_design_given_with_also_and_overrides_for_all(monkeypatch, capsys):
    ran = []

    def fake_rows(variant, args, *extra, busy=False):
        ran.append((variant, extra))
        return [{"iteration": str(i), "time/collect_s": "1", "time/estimate_s": "1", "time/optimise_s": "1",
                 "memory/size": ""} for i in range(1, 3)]

    monkeypatch.setattr(bench_training, "run_rows", fake_rows)
    bench_training.main(["--whole-run", "--no-exact", "--protocols", "alone", "--also", "ppo reuse.batches=2",
                         "--also", "att_ppo residual_critic=true", "--override", "optim.epochs=40"])
    out = capsys.readouterr().out
    assert "| ppo reuse.batches=2 |" in out and "| att_ppo residual_critic=true |" in out
    assert ("ppo", ("reward_norm=true", "optim.epochs=40", "reuse.batches=2")) in ran
    assert ("ppo", ("reward_norm=true", "optim.epochs=40")) in ran  # the override reaches the baseline too
