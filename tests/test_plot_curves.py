import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fake_sweep import make_sweep, write_config, write_metrics

ROOT = Path(__file__).resolve().parents[1]
A, B = "InvertedPendulum-v5", "HalfCheetah-v5"


def _plot(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1", MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-W", "error", str(ROOT / "scripts" / "plot_curves.py"), *map(str, args)],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=300,
    )


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    make_sweep(root)
    done = _plot(root, "--num-resamples", "2000", cwd=root)
    assert done.returncode == 0, done.stderr
    return root, done


def test_plot_curves_writes_non_empty_png(outputs):
    root, _ = outputs
    png = (root / "curves.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 10_000


def test_plot_curves_results_csv_known_means_se_and_seeds(outputs):
    root, _ = outputs
    rows = {(r["reward_norm"], r["env_name"], r["variant"]): r for r in _read_csv(root / "results.csv")}
    assert len(rows) == 12
    ppo = rows[("False", A, "ppo")]  # levels 100, 101, 102; final return 0.975 c
    assert int(ppo["n_seeds"]) == 3
    assert float(ppo["final_mean"]) == pytest.approx(0.975 * 101)
    assert float(ppo["final_se"]) == pytest.approx(0.975 / math.sqrt(3))
    assert float(ppo["auc_mean"]) == pytest.approx(0.525 * 101)
    assert ppo["final_diff"] == ""
    att = rows[("False", A, "att_ppo")]  # the missing run's group
    assert int(att["n_seeds"]) == 2
    assert float(att["final_diff"]) == pytest.approx(0.975 * 5.5)
    critic = rows[("True", B, "att_critic")]  # the partial run's group
    assert int(critic["n_seeds"]) == 2 and critic["seeds"] == "0 2"
    for key, row in rows.items():  # both comparisons present in each task and reward_norm
        assert (row["final_diff"] == "") == (key[2] == "ppo")


def test_plot_curves_aggregate_csv_hand_computed_iqm(outputs):
    root, _ = outputs
    both = _read_csv(root / "aggregate.csv")
    assert len(both) == 12 and {r["score"] for r in both} == {"final", "auc"}
    aucs = {(r["reward_norm"], r["variant"]): r for r in both if r["score"] == "auc"}
    assert float(aucs[("False", "att_ppo")]["iqm"]) == pytest.approx(20 / 54)  # the fake runs' AUCs order as finals
    rows = {(r["reward_norm"], r["variant"]): r for r in both if r["score"] == "final"}
    assert len(rows) == 6
    assert float(rows[("False", "ppo")]["iqm"]) == pytest.approx(1 / 18)
    assert float(rows[("False", "att_ppo")]["iqm"]) == pytest.approx(20 / 54)
    assert float(rows[("True", "ppo")]["iqm"]) == pytest.approx(11 / 18)
    assert float(rows[("True", "att_critic")]["iqm"]) == pytest.approx(14 / 18)
    assert rows[("True", "att_ppo")]["tasks"] == f"{B} {A}"


def test_plot_curves_reports_missing_and_partial_runs(outputs):
    root, done = outputs
    assert "found 36 runs, using 34 for train/episode_return" in done.stdout
    text = (root / "results.md").read_text()
    notes = text[text.index("## Notes"):]
    assert f"excluded (missing: no metrics.csv; no final_eval.json): {A} / att_ppo / seed=2 / reward_norm=False" in notes
    assert f"{B} / att_critic / seed=1 / reward_norm=True" in notes and "5/20 rows" in notes
    statuses = sorted(r["status"] for r in _read_csv(root / "runs.csv") if r["used"] == "False")
    assert statuses == ["missing", "partial"]


def test_plot_curves_metric_option_and_out_dir(tmp_path):
    make_sweep(tmp_path / "sweep")
    extra = tmp_path / "more" / "run"  # a second sweep dir, with a run that has no data yet
    write_config(extra, env_name=A, variant="ppo", seed=9, reward_norm=False)
    done = _plot(tmp_path / "sweep", tmp_path / "more", "--metric", "eval/episode_return", "--out",
                 tmp_path / "out", "--num-resamples", "200", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    rows = {(r["reward_norm"], r["env_name"], r["variant"]): r for r in _read_csv(tmp_path / "out" / "results.csv")}
    # eval/episode_return is the level c on every 5th row: final return and AUC are c
    assert float(rows[("False", A, "ppo")]["final_mean"]) == pytest.approx(101.0)
    assert float(rows[("False", A, "ppo")]["auc_mean"]) == pytest.approx(101.0)
    assert "seed=9" in (tmp_path / "out" / "results.md").read_text()
    assert (tmp_path / "out" / "curves.png").stat().st_size > 0
    assert not (tmp_path / "sweep" / "results.md").exists()


def test_plot_curves_no_usable_run_exits_with_message(tmp_path):
    write_config(tmp_path / "run", env_name=A, variant="ppo", seed=0, reward_norm=False)
    done = _plot(tmp_path, cwd=tmp_path)
    assert done.returncode != 0
    assert "no usable run" in done.stderr


def test_plot_curves_expect_preset_counts_missing_runs_and_draws_grids(tmp_path):
    make_sweep(tmp_path / "sweep")
    done = _plot(tmp_path / "sweep", "--expect", "thesis9", "--columns", "3", "--num-resamples", "200",
                 "--out", tmp_path / "out", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    out = tmp_path / "out"
    text = (out / "results.md").read_text()
    # of thesis9's 225 runs the fake sweep holds InvertedPendulum's and HalfCheetah's in the five cells
    # (2 tasks x 5 cells x seeds 0-2 = 30), less the missing and the partial one
    assert "**28 of 225 runs of `experiment=thesis9` complete** (2 partial or unfinished, 0 failed, 195 not started)" \
        in text.splitlines()[2]
    assert "not complete: Hopper-v5 / att_ppo / reward_norm=False: seed 0 not started" in text
    assert f"found, not in `experiment=thesis9`: {A} / att_critic / reward_norm=False / seed=0" in text
    assert "## Cost per run" in text and "| all | | | 34 |" in text
    for name in ("curves_rn_off.png", "curves_rn_on.png"):
        assert (out / name).read_bytes().startswith(b"\x89PNG")
    assert not (out / "curves.png").exists()
    costs = _read_csv(out / "costs.csv")
    assert costs[-1]["env_name"] == "all" and float(costs[-1]["total_s"]) == pytest.approx(68.0)


def test_plot_curves_rejects_bad_columns(tmp_path):
    done = _plot(tmp_path, "--columns", "0", cwd=tmp_path)
    assert done.returncode == 2 and "--columns must be >= 1" in done.stderr


def test_plot_curves_expect_draws_every_expected_panel_even_without_runs(tmp_path):
    import json

    from fake_sweep import write_metrics

    run = tmp_path / "sweep" / "one"  # one complete run, reward_norm on: thesis9 also expects it off
    write_config(run, env_name="Hopper-v5", variant="ppo", seed=0, reward_norm=True)
    write_metrics(run, 100.0)
    (run / "final_eval.json").write_text(json.dumps({"eval/episode_return": 100.0}))
    done = _plot(tmp_path / "sweep", "--expect", "thesis9", "--columns", "3", "--num-resamples", "100",
                 "--out", tmp_path / "out", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    for name in ("curves_rn_off.png", "curves_rn_on.png"):  # the off figure: nine empty panels
        assert (tmp_path / "out" / name).read_bytes().startswith(b"\x89PNG")
    assert "**1 of 225 runs of `experiment=thesis9` complete**" in (tmp_path / "out" / "results.md").read_text()


def test_plot_curves_refuses_to_pool_two_ratios_and_compares_them_with_by_ratio(tmp_path):
    """A run of ppo at another frames_per_batch in the folder: not a fourth seed of ppo. Refused, naming the
    group; with --by-ratio each (variant, ratio) is a group of its own (ppo@25 against ppo@50)."""
    make_sweep(tmp_path)
    fast = tmp_path / "multirun" / "fast"
    write_config(fast, env_name=A, variant="ppo", seed=0, reward_norm=False, total_frames=500, frames_per_batch=25)
    write_metrics(fast, 500.0)
    (fast / "final_eval.json").write_text('{"eval/episode_return": 500.0}')
    refused = _plot(tmp_path, "--num-resamples", "200", cwd=tmp_path)
    assert refused.returncode != 0
    assert "groups mix frames_per_batch values (the first: (False, 'InvertedPendulum-v5', 'ppo'))" in refused.stderr
    done = _plot(tmp_path, "--by-ratio", "--baseline", "ppo@50", "--num-resamples", "200", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    rows = {(r["reward_norm"], r["env_name"], r["variant"]): r for r in _read_csv(tmp_path / "results.csv")}
    assert float(rows[("False", A, "ppo@25")]["auc_mean"]) == pytest.approx(0.525 * 500.0)
    assert float(rows[("False", A, "ppo@50")]["auc_mean"]) == pytest.approx(0.525 * 101.0)  # its 3 seeds alone
    assert {r["variant"] for r in _read_csv(tmp_path / "aggregate.csv")} >= {"ppo@50", "att_ppo@50"}


def test_plot_curves_by_cell_keeps_two_designs_of_one_variant_apart(tmp_path):
    """Two cells of ppo (the same variant.name, another option): without --by-cell one cell's runs are excluded as
    duplicates of the other's seeds; with it, two groups named by their cell, compared with --baseline's."""
    for cell, c in (("ppo_rn", 100.0), ("ppo_rn_reuse", 200.0)):
        for seed in (0, 1):
            run_dir = tmp_path / "runs" / cell / f"seed{seed}"
            write_config(run_dir, env_name=A, variant="ppo", seed=seed, reward_norm=True)
            (run_dir / ".hydra" / "overrides.yaml").write_text(f"- seed={seed}\n- cell={cell}\n")
            write_metrics(run_dir, c + seed)
            (run_dir / "final_eval.json").write_text('{"eval/episode_return": 1.0}')
    pooled = _plot(tmp_path / "runs", "--num-resamples", "200", "--out", tmp_path / "pooled", cwd=tmp_path)
    assert pooled.returncode == 0, pooled.stderr
    (row,) = _read_csv(tmp_path / "pooled" / "results.csv")
    assert row["variant"] == "ppo" and int(row["n_seeds"]) == 2 and "excluded (duplicate of" in pooled.stdout
    done = _plot(tmp_path / "runs", "--by-cell", "--baseline", "ppo_rn", "--num-resamples", "200",
                 "--out", tmp_path / "cells", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    rows = {r["variant"]: r for r in _read_csv(tmp_path / "cells" / "results.csv")}
    assert set(rows) == {"ppo_rn", "ppo_rn_reuse"} and rows["ppo_rn"]["n_seeds"] == "2"
    assert float(rows["ppo_rn_reuse"]["auc_diff"]) == pytest.approx(0.525 * 100.0)
    assert rows["ppo_rn_reuse"]["baseline"] == "ppo_rn"
