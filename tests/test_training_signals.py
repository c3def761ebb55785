"""comparisons.column_differences / run_mean and the training_signals tool: what else differs between two variants."""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from torchrl_attention.experiments import comparisons, scores
from torchrl_attention.experiments.run_folders import COMPLETE, Run
from torchrl_attention.experiments.tools import training_signals

FRAMES = np.array([100.0, 200.0, 300.0, 400.0])


def _run(task, variant, seed, *, level, entropy, status=COMPLETE, kl=None):
    metrics = {"frames": FRAMES, "train/episode_return": level * FRAMES / 400.0,
               "train/entropy": np.array([entropy, entropy, np.nan, entropy])}
    if kl is not None:
        metrics["train/kl_approx"] = np.full(4, kl)
    return Run(Path(f"{task}/{variant}/{seed}"), task, variant, seed, True, 400, 100, metrics=metrics, status=status)


def test_column_differences_take_each_runs_mean_and_the_difference_of_the_groups():
    att = [_run("A-v5", "att_ppo", s, level=10 + s, entropy=1.0 + 0.01 * s, kl=0.02) for s in range(3)]
    ppo = [_run("A-v5", "ppo", s, level=5 + s, entropy=2.0 + 0.01 * s) for s in range(3)]
    ppo.append(_run("A-v5", "ppo", 3, level=999, entropy=999, status="partial"))  # not complete: left out
    (row,) = comparisons.column_differences(att, ppo, columns=["train/entropy", "train/kl_approx"])
    assert (row["task"], row["n"], row["ref_n"]) == ("A-v5", 3, 3)
    assert row["train/entropy"] == pytest.approx(1.01) and row["ref_train/entropy"] == pytest.approx(2.01)
    assert row["train/entropy_diff"] == pytest.approx(-1.0) and row["train/entropy_high"] < 0
    assert row["auc"] == pytest.approx(scores.run_scores(att[1], metric="train/episode_return")[1])
    assert row["auc_diff"] == pytest.approx(row["auc"] - row["ref_auc"]) and row["auc_low"] > 0
    # a column one side never logged: its mean is NaN there, and no interval
    assert math.isnan(row["ref_train/kl_approx"]) and math.isnan(row["train/kl_approx_low"])


def test_column_differences_skip_tasks_one_side_lacks_and_give_one_run_no_interval():
    att = [_run("A-v5", "att_ppo", 0, level=1, entropy=1.0), _run("B-v5", "att_ppo", 0, level=1, entropy=1.0)]
    ppo = [_run("A-v5", "ppo", 0, level=1, entropy=3.0)]
    (row,) = comparisons.column_differences(att, ppo, columns=["train/entropy"])
    assert row["task"] == "A-v5" and row["train/entropy_diff"] == pytest.approx(-2.0)
    assert math.isnan(row["train/entropy_low"])


def test_training_signals_writes_the_table_and_bolds_an_interval_without_zero(tmp_path, monkeypatch):
    runs = [_run("A-v5", "att_ppo", s, level=10 + s, entropy=1.0 + 0.01 * s) for s in range(3)]
    runs += [_run("A-v5", "ppo", s, level=10 + s, entropy=2.0 + 0.01 * s) for s in range(3)]
    monkeypatch.setattr(training_signals.run_folders, "load_runs", lambda dirs: runs)
    training_signals.main(["x", "--columns", "train/entropy", "--out", str(tmp_path)])
    (line,) = [l for l in (tmp_path / "signals.md").read_text().splitlines() if l.startswith("| A-v5")]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[1] == "3 vs 3" and "**" not in cells[2]  # same returns: the AUC interval holds 0
    assert cells[3].startswith("1.01 vs 2.01: **-1 [")
    assert (tmp_path / "signals.csv").read_text().startswith("task,n,ref_n,auc,")


def test_training_signals_figure_colours_each_task_by_its_auc_verdict(tmp_path, monkeypatch):
    runs = [_run(task, "att_ppo", s, level=level + s, entropy=1.0) for task, level in (("A-v5", 20), ("B-v5", 0))
            for s in range(3)]
    runs += [_run(task, "ppo", s, level=10 + s, entropy=2.0) for task in ("A-v5", "B-v5") for s in range(3)]
    monkeypatch.setattr(training_signals.run_folders, "load_runs", lambda dirs: runs)
    drawn = {}
    real_plot = training_signals.plot
    monkeypatch.setattr(training_signals, "plot", lambda rows, *a, **k: (drawn.update(rows=rows),
                                                                         real_plot(rows, *a, **k)))
    training_signals.main(["x", "--columns", "train/entropy", "--out", str(tmp_path)])
    assert not (tmp_path / "signals.png").exists() and not drawn  # only with --figure
    training_signals.main(["x", "--columns", "train/entropy", "--figure", "--out", str(tmp_path)])
    assert (tmp_path / "signals.png").stat().st_size > 5_000
    assert {r["task"]: training_signals.verdict(r) for r in drawn["rows"]} == {"A-v5": "helps", "B-v5": "hurts"}


def test_training_signals_says_when_no_task_has_both(tmp_path, monkeypatch):
    monkeypatch.setattr(training_signals.run_folders, "load_runs",
                        lambda dirs: [_run("A-v5", "ppo", 0, level=1, entropy=1.0)])
    with pytest.raises(SystemExit, match="no task has complete runs of both att_ppo and ppo"):
        training_signals.main(["x", "--out", str(tmp_path)])


def test_training_signals_by_cell_compares_two_designs_of_one_variant(tmp_path, monkeypatch):
    def with_cell(run, cell):
        (tmp_path / cell / str(run.seed) / ".hydra").mkdir(parents=True)
        (tmp_path / cell / str(run.seed) / ".hydra" / "overrides.yaml").write_text(f"[seed={run.seed}, cell={cell}]")
        return dataclasses.replace(run, path=tmp_path / cell / str(run.seed))
    runs = [with_cell(_run("A-v5", "att_ppo", s, level=10, entropy=1.0), "att_ppo_rn_residual") for s in range(2)]
    runs += [with_cell(_run("A-v5", "att_ppo", s, level=10, entropy=3.0), "att_ppo_rn") for s in range(2)]
    monkeypatch.setattr(training_signals.run_folders, "load_runs", lambda dirs: runs)
    out = tmp_path / "out"
    with pytest.raises(SystemExit, match="no task has complete runs of both att_ppo and ppo"):
        training_signals.main(["x", "--columns", "train/entropy", "--out", str(out)])  # one variant: no pair
    training_signals.main(["x", "--by-cell", "--variant", "att_ppo_rn_residual", "--reference-variant", "att_ppo_rn",
                           "--columns", "train/entropy", "--out", str(out)])
    (line,) = [l for l in (out / "signals.md").read_text().splitlines() if l.startswith("| A-v5")]
    assert "1 vs 3" in line  # the residual design's entropy against the default's


def test_training_signals_refuses_runs_of_two_ratios_in_one_group(tmp_path, monkeypatch):
    runs = [_run("A-v5", v, s, level=10, entropy=1.0) for v in ("att_ppo", "ppo") for s in range(2)]
    runs.append(dataclasses.replace(_run("A-v5", "ppo", 2, level=10, entropy=1.0), frames_per_batch=50))
    monkeypatch.setattr(training_signals.run_folders, "load_runs", lambda dirs: runs)
    with pytest.raises(SystemExit, match="training_signals: 1 groups mix frames_per_batch values"):
        training_signals.main(["x", "--columns", "train/entropy", "--out", str(tmp_path)])
    runs.pop()  # one ratio: the same call tabulates
    training_signals.main(["x", "--columns", "train/entropy", "--out", str(tmp_path)])
    assert (tmp_path / "signals.md").exists()


FIELDS = "reward_norm,env_name,variant,n_seeds,baseline,n_baseline,auc_diff,auc_diff_ci_low,auc_diff_ci_high,verdict"


def test_training_signals_verdicts_replace_the_auc_column_and_the_colours(tmp_path, monkeypatch, capsys):
    runs = [_run(task, v, s, level=10 + s, entropy=1.0) for task in ("A-v5", "B-v5") for v in ("att_ppo", "ppo")
            for s in range(3)]  # the same returns: the runs' own verdict is "cannot be told apart"
    monkeypatch.setattr(training_signals.run_folders, "load_runs", lambda dirs: runs)
    drawn = {}
    real_plot = training_signals.plot
    monkeypatch.setattr(training_signals, "plot", lambda rows, *a, **k: (drawn.update(rows=rows),
                                                                         real_plot(rows, *a, **k)))
    table = tmp_path / "results.csv"
    table.write_text(f"{FIELDS}\nTrue,A-v5,att_ppo,5,ppo,5,12.5,3,20,helps\n"
                     "False,A-v5,att_ppo,5,ppo,5,-9,-15,-2,hurts\nTrue,C-v5,att_ppo,5,ppo,5,1,-1,2,cannot be told apart\n")
    out = tmp_path / "out"
    training_signals.main(["x", "--columns", "train/entropy", "--figure", "--verdicts", str(table), "--out", str(out)])
    assert "cannot check that" in capsys.readouterr().err  # no runs.csv beside the table
    lines = {l.split(" | ")[0][2:]: l for l in (out / "signals.md").read_text().splitlines() if l.startswith("| ")}
    assert "| 3 vs 3 | **+12.5 [+3, +20]** helps (5 vs 5 runs) |" in lines["A-v5"]  # reward normalisation on's row
    assert "| – (not in the verdict table) |" in lines["B-v5"]
    assert f"The AUC column is {table}'s" in (out / "signals.md").read_text()
    assert {r["task"]: training_signals.verdict(r) for r in drawn["rows"]} == {"A-v5": "helps", "B-v5": "no interval"}
    assert "verdict_auc_diff" in (out / "signals.csv").read_text().splitlines()[0]
    training_signals.main(["x", "--columns", "train/entropy", "--out", str(out)])  # without: the runs' own
    assert "helps" not in (out / "signals.md").read_text()


def test_training_signals_verdicts_refuse_a_table_of_other_variants_or_another_ratio(tmp_path, monkeypatch):
    runs = [_run("A-v5", v, s, level=10, entropy=1.0) for v in ("att_ppo", "ppo") for s in range(2)]
    monkeypatch.setattr(training_signals.run_folders, "load_runs", lambda dirs: runs)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "v").mkdir()
    (tmp_path / "v" / "results.csv").write_text(f"{FIELDS}\nTrue,A-v5,att_ppo@100,ppo@100,5,5,1,0,2,helps\n")
    with pytest.raises(SystemExit, match="training_signals: v/results.csv has no row of att_ppo against ppo"):
        training_signals.main(["x", "--verdicts", "v/results.csv", "--out", "out"])
    (tmp_path / "v" / "results.csv").write_text(f"{FIELDS}\nTrue,A-v5,att_ppo,5,ppo,5,1,0.5,2,helps\n")
    (tmp_path / "r" / ".hydra").mkdir(parents=True)
    (tmp_path / "r" / ".hydra" / "config.yaml").write_text(
        "env:\n  name: A-v5\nvariant:\n  name: ppo\nseed: 0\nreward_norm: true\ntotal_frames: 400\nframes_per_batch: 50\n")
    (tmp_path / "v" / "runs.csv").write_text("path,used\nr,True\n")
    with pytest.raises(SystemExit, match=r"made at frames_per_batch \[50\], not 100 \(the runs here\)"):
        training_signals.main(["x", "--verdicts", "v/results.csv", "--out", "out"])
    (tmp_path / "r" / ".hydra" / "config.yaml").write_text(
        (tmp_path / "r" / ".hydra" / "config.yaml").read_text().replace("frames_per_batch: 50", "frames_per_batch: 100"))
    training_signals.main(["x", "--columns", "train/entropy", "--verdicts", "v/results.csv", "--out", "out"])
    assert "**+1 [+0.5, +2]** helps (5 vs 5 runs)" in (tmp_path / "out" / "signals.md").read_text()
