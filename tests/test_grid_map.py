"""The temperature map: runs placed by beta_ret x beta_critic, scored per cell, gaps reported; the script."""

import csv
import math
import re
from pathlib import Path

import numpy as np
import pytest

from fake_sweep import write_config, write_metrics
from torchrl_attention.conf import CONFIG_DIR
from torchrl_attention.experiments import run_folders, stats
from torchrl_attention.experiments.grid_map import (
    BETA_CRITIC, BETA_RET, SEEDS, TemperatureGrid, baseline_scores, cell_differences, read_temperatures,
    summarise_grid, temperature_grid)
from torchrl_attention.experiments.tools import plot_temperatures

ROOT = Path(__file__).resolve().parents[1]
IDP = "InvertedDoublePendulum-v5"
NO_FOLDER = (30.0, 10.0, 1)  # never started
PARTIAL = (1000.0, 3.0, 2)  # 5 of 20 rows, no final_eval.json
EMPTY_CELL = (300.0, 30.0)  # no run of any seed
# fake_sweep's curve of level c over 20 rows of 50 frames: AUC 0.525 c, final return 0.975 c
AUC, FINAL = 0.525, 0.975


def _level(beta_ret, beta_critic, seed):
    return beta_ret + beta_critic / 10 + seed ** 2


def _se(values):
    """Standard error with ddof=1, by hand."""
    mean = sum(values) / len(values)
    return math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1) / len(values))


def _write_run(run_dir, *, variant="att_ppo", seed=0, reward_norm=True, beta_ret=None, beta_critic=None,
               level=1.0, rows=20, final=True, env_name=IDP):
    extra = "".join(f"{k}: {v}\n" for k, v in (("beta_ret", beta_ret), ("beta_critic", beta_critic))
                    if v is not None)
    write_config(run_dir, env_name=env_name, variant=variant, seed=seed, reward_norm=reward_norm, extra=extra)
    write_metrics(run_dir, level, num_rows=rows)
    if final:
        (run_dir / "final_eval.json").write_text("{}")


def _make_grid(root):
    """The preset's 45 runs under ``root`` but for NO_FOLDER, PARTIAL and EMPTY_CELL; folders are job numbers."""
    job = 0
    for r in BETA_RET:
        for c in BETA_CRITIC:
            for s in SEEDS:
                job += 1
                if (r, c, s) == NO_FOLDER or (r, c) == EMPTY_CELL:
                    continue
                partial = (r, c, s) == PARTIAL
                _write_run(root / str(job), seed=s, beta_ret=r, beta_critic=c, level=_level(r, c, s),
                           rows=5 if partial else 20, final=not partial)
    return root


def _make_baseline(root):
    """ppo with reward_norm on, seeds 0-4 at level 500 + s^2; and runs the baseline must not use."""
    for s in range(5):
        _write_run(root / f"ppo{s}", variant="ppo", seed=s, level=500 + s ** 2)
    _write_run(root / "ppo5", variant="ppo", seed=5, level=9999, rows=5, final=False)  # partial
    _write_run(root / "raw", variant="ppo", seed=0, reward_norm=False, level=9999)
    _write_run(root / "hopper", variant="ppo", seed=0, env_name="Hopper-v5", level=9999)
    _write_run(root / "att", variant="att_ppo", seed=0, beta_ret=100.0, beta_critic=10.0, level=9999)
    return root


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    return _make_grid(tmp_path_factory.mktemp("temperatures"))


@pytest.fixture(scope="module")
def grid(sweep):
    return temperature_grid(run_folders.load_runs([sweep]))


def _row(grid, beta_ret, beta_critic):
    (row,) = [r for r in grid.rows if (r["beta_ret"], r["beta_critic"]) == (beta_ret, beta_critic)]
    return row


# ------------------------------------------------------------------ the pure grid


def test_summarise_grid_known_means_and_standard_errors():
    scores = {(10, 3, 0): (1.0, 2.0), (10, 3, 1): (3.0, 6.0), (10, 3, 2): (5.0, 7.0), (30, 3, 1): (4.0, 8.0)}
    rows, _ = summarise_grid(scores, beta_ret=(10, 30), beta_critic=(3,), seeds=(0, 1, 2))
    full, single = rows
    assert (full["beta_ret"], full["beta_critic"], full["n_seeds"], full["seeds"]) == (10.0, 3.0, 3, "0 1 2")
    assert full["auc_mean"] == pytest.approx(5.0) and full["auc_se"] == pytest.approx(_se([2.0, 6.0, 7.0]))
    assert full["final_mean"] == pytest.approx(3.0) and full["final_se"] == pytest.approx(_se([1.0, 3.0, 5.0]))
    assert single["n_seeds"] == 1 and single["auc_mean"] == 8.0 and math.isnan(single["auc_se"])
    assert single["missing_seeds"] == "0 2"


def test_summarise_grid_rows_by_beta_critic_and_missing_pairs_in_that_order():
    rows, missing = summarise_grid({(30, 10, 0): (1.0, 1.0)}, beta_ret=(10, 30), beta_critic=(3, 10), seeds=(0, 1))
    assert [(r["beta_critic"], r["beta_ret"]) for r in rows] == [(3, 10), (3, 30), (10, 10), (10, 30)]
    assert [r["n_seeds"] for r in rows] == [0, 0, 0, 1]
    assert all(math.isnan(r["auc_mean"]) for r in rows[:3])
    assert missing == [(10, 3, 0), (10, 3, 1), (30, 3, 0), (30, 3, 1), (10, 10, 0), (10, 10, 1), (30, 10, 1)]


def test_summarise_grid_default_is_the_presets_45_runs():
    rows, missing = summarise_grid({})
    assert len(rows) == 15 and len(missing) == 45
    assert (BETA_RET, BETA_CRITIC, SEEDS) == ((10, 30, 100, 300, 1000), (3, 10, 30), (0, 1, 2))


def test_grid_constants_are_the_ones_the_preset_sweeps():
    """The module's default grid repeats torchrl_attention/conf/experiment/temperatures.yaml's sweep: they must not drift."""
    from omegaconf import OmegaConf

    params = OmegaConf.load(CONFIG_DIR / "experiment" / "temperatures.yaml").hydra.sweeper.params
    assert tuple(float(v) for v in params["ret_temperature.beta"].split(",")) == BETA_RET
    assert tuple(float(v) for v in params["critic_temperature.beta"].split(",")) == BETA_CRITIC
    assert params.seed == f"range({len(SEEDS)})" and SEEDS == tuple(range(len(SEEDS)))


@pytest.mark.parametrize("argument, value", [("beta_ret", ()), ("beta_ret", (10, 0)), ("beta_critic", (3, 3)),
                                             ("beta_critic", (True,)), ("seeds", (0, -1)), ("seeds", (0.5,))])
def test_summarise_grid_bad_axis_raises_naming_it(argument, value):
    with pytest.raises(ValueError, match=f"^{argument} must"):
        summarise_grid({}, **{argument: value})


def test_summarise_grid_score_outside_the_grid_raises():
    with pytest.raises(ValueError, match="scores: .* is not a .* of the grid"):
        summarise_grid({(50, 3, 0): (1.0, 1.0)})


# ------------------------------------------------------------------ runs into the grid


def test_read_temperatures_top_level_keys_of_the_config(tmp_path):
    _write_run(tmp_path / "a", beta_ret=300.0, beta_critic=3)
    _write_run(tmp_path / "b", beta_ret="abc")
    assert read_temperatures(tmp_path / "a") == (300.0, 3.0)
    assert read_temperatures(tmp_path / "b") == (None, None)
    assert read_temperatures(tmp_path / "nowhere") == (None, None)


def test_temperature_grid_hand_computed_cells(grid):
    assert (grid.complete, grid.expected) == (40, 45)
    full = _row(grid, 10.0, 3.0)  # levels 10.3 + s^2
    levels = [_level(10.0, 3.0, s) for s in SEEDS]
    assert full["n_seeds"] == 3 and full["seeds"] == "0 1 2"
    assert full["auc_mean"] == pytest.approx(AUC * sum(levels) / 3)
    assert full["auc_se"] == pytest.approx(AUC * _se(levels))
    assert full["final_mean"] == pytest.approx(FINAL * sum(levels) / 3)
    gap = _row(grid, *NO_FOLDER[:2])  # seeds 0 and 2: levels 31 and 35
    assert (gap["n_seeds"], gap["seeds"], gap["missing_seeds"]) == (2, "0 2", "1")
    assert gap["auc_mean"] == pytest.approx(AUC * 33) and gap["auc_se"] == pytest.approx(AUC * 2)
    assert _row(grid, *EMPTY_CELL)["n_seeds"] == 0 and math.isnan(_row(grid, *EMPTY_CELL)["auc_mean"])
    mean = grid.matrix()
    assert mean.shape == (3, 5) and mean[0, 0] == pytest.approx(full["auc_mean"])
    assert np.isnan(mean[2, 3]) and np.isfinite(mean).sum() == 14


def test_temperature_grid_partial_run_excluded_and_every_missing_pair_reported(grid):
    partial = _row(grid, *PARTIAL[:2])
    assert (partial["n_seeds"], partial["seeds"]) == (2, "0 1")
    assert grid.missing == [(1000.0, 3.0, 2), (30.0, 10.0, 1), (300.0, 30.0, 0), (300.0, 30.0, 1), (300.0, 30.0, 2)]
    notes = "\n".join(grid.notes)
    assert "missing: beta_ret=30, beta_critic=10, seed=1: no run folder" in notes
    assert "missing: beta_ret=1000, beta_critic=3, seed=2: partial: no final_eval.json; 5/20 rows (" in notes
    assert "missing: beta_ret=300, beta_critic=30, seed=0: no run folder" in notes
    assert len(grid.notes) == 5


def test_temperature_grid_leaves_out_other_runs_with_a_note(tmp_path):
    _write_run(tmp_path / "a", seed=0, beta_ret=10.0, beta_critic=3.0, level=1.0)
    _write_run(tmp_path / "b", seed=0, beta_ret=10.0, beta_critic=3.0, level=100.0)  # duplicate
    _write_run(tmp_path / "c", seed=0, beta_ret=50.0, beta_critic=3.0)  # off the grid
    _write_run(tmp_path / "d", seed=7, beta_ret=10.0, beta_critic=3.0)  # a seed the grid has not
    _write_run(tmp_path / "e", variant="ppo", seed=0)  # another variant
    _write_run(tmp_path / "f", seed=1)  # no temperatures in its config
    grid = temperature_grid(run_folders.load_runs([tmp_path]))
    assert grid.complete == 1 and _row(grid, 10.0, 3.0)["auc_mean"] == pytest.approx(AUC * 1.0)
    notes = [n for n in grid.notes if not n.startswith("missing:")]
    assert len(notes) == 5
    assert any(n.startswith("excluded (duplicate of ") and "/b)" in n for n in notes)
    assert any(n.startswith("outside the grid (beta_ret=50, beta_critic=3, seed=0)") for n in notes)
    assert any(n.startswith("outside the grid (beta_ret=10, beta_critic=3, seed=7)") for n in notes)
    assert any(n.startswith("not part of the grid (not att_ppo on") and "/ ppo /" in n for n in notes)
    assert any(n.startswith("excluded (config keys beta_ret and beta_critic not both numbers)") for n in notes)


@pytest.mark.parametrize("argument, value", [("metric", ""), ("fraction", 0.0), ("fraction", 1.5),
                                             ("beta_critic", (-3,))])
def test_temperature_grid_bad_argument_raises_naming_it(argument, value):
    with pytest.raises(ValueError, match=f"^{argument} must"):
        temperature_grid([], **{argument: value})


def test_baseline_scores_complete_ppo_runs_of_the_task_with_reward_norm(tmp_path):
    baseline, notes = baseline_scores(run_folders.load_runs([_make_baseline(tmp_path)]))
    levels = [500 + s ** 2 for s in range(5)]
    assert (baseline["variant"], baseline["n_seeds"], baseline["seeds"]) == ("ppo", 5, "0 1 2 3 4")
    assert baseline["auc_mean"] == pytest.approx(AUC * 506) and baseline["auc_se"] == pytest.approx(AUC * _se(levels))
    assert baseline["final_mean"] == pytest.approx(FINAL * 506)
    assert len(notes) == 1 and notes[0].startswith("baseline excluded (partial:") and "seed=5" in notes[0]


def test_cell_differences_against_the_bootstrap_of_each_cells_seeds(grid, tmp_path):
    baseline, _ = baseline_scores(run_folders.load_runs([_make_baseline(tmp_path)]))
    assert baseline["aucs"] == pytest.approx([AUC * (500 + s ** 2) for s in range(5)])
    differences = cell_differences(grid, baseline, num_resamples=2000, seed=3)
    assert len(differences) == len(grid.rows) == 15
    by_cell = {(row["beta_ret"], row["beta_critic"]): d for row, d in zip(grid.rows, differences)}
    for (r, c), want_seeds, want in (((10.0, 3.0), SEEDS, "hurts"), ((1000.0, 3.0), (0, 1), "helps"),
                                     ((30.0, 10.0), (0, 2), "hurts")):
        aucs = [AUC * _level(r, c, s) for s in want_seeds]
        diff, low, high = stats.bootstrap_diff_ci(aucs, baseline["aucs"], num_resamples=2000, seed=3)
        d = by_cell[(r, c)]
        assert d["auc_diff"] == pytest.approx(sum(aucs) / len(aucs) - AUC * 506)
        assert (d["auc_diff"], d["auc_diff_ci_low"], d["auc_diff_ci_high"]) == pytest.approx((diff, low, high))
        assert d["verdict"] == want
    assert by_cell[EMPTY_CELL] == dict.fromkeys(("auc_diff", "auc_diff_ci_low", "auc_diff_ci_high", "verdict"))
    assert all(d["verdict"] is None for d in cell_differences(grid, None))


def test_cell_differences_overlap_one_seed_and_bad_bootstrap_arguments():
    scores = {(10.0, 3.0, 0): (0.0, 1.0), (10.0, 3.0, 1): (0.0, 9.0), (30.0, 3.0, 2): (0.0, 100.0)}
    grid = TemperatureGrid(rows=[], scores=scores, missing=[], notes=[], complete=3, expected=6,
                           beta_ret=(10.0, 30.0), beta_critic=(3.0,), seeds=(0, 1, 2), env_name=IDP,
                           variant="att_ppo", reward_norm=True)
    overlap, one_seed = cell_differences(grid, {"aucs": (4.0, 6.0)})
    assert overlap["auc_diff"] == 0.0 and overlap["verdict"] == "cannot be told apart"
    assert overlap["auc_diff_ci_low"] < 0 < overlap["auc_diff_ci_high"]
    assert one_seed["auc_diff"] == 95.0 and one_seed["verdict"] == "no interval"
    assert math.isnan(one_seed["auc_diff_ci_low"]) and math.isnan(one_seed["auc_diff_ci_high"])
    with pytest.raises(ValueError, match="confidence"):
        cell_differences(grid, {"aucs": (4.0, 6.0)}, confidence=1.5)


def test_baseline_scores_none_found(tmp_path):
    _write_run(tmp_path / "raw", variant="ppo", reward_norm=False)
    assert baseline_scores(run_folders.load_runs([tmp_path])) == (None, [])
    with pytest.raises(ValueError, match="^fraction must"):
        baseline_scores([], fraction=2)


# ------------------------------------------------------------------ the script




def _main(*argv):
    """The script's ``main(argv)`` in this process."""
    return plot_temperatures.main([str(a) for a in argv])


def test_colour_scale_diverges_at_the_baseline_only_where_the_cells_straddle_it():
    colour_scale = plot_temperatures.colour_scale
    mean = np.array([[100.0, 400.0], [np.nan, 2500.0]])
    cmap, norm, diverging = colour_scale(mean, 1589.0)
    assert diverging and cmap.name.startswith("RdBu")
    assert float(norm(1589.0)) == pytest.approx(0.5)
    assert float(norm(100.0)) == pytest.approx(0.0) and float(norm(2500.0)) == pytest.approx(1.0)
    for baseline in (None, 50.0, 2500.0, 9000.0):  # absent, or not strictly inside the cells' range
        cmap, norm, diverging = colour_scale(mean, baseline)
        assert not diverging and cmap.name.startswith("viridis")
        assert (norm.vmin, norm.vmax) == (100.0, 2500.0)
    _, norm, diverging = colour_scale(np.full((2, 2), np.nan), 1589.0)  # no cell yet
    assert not diverging and (norm.vmin, norm.vmax) == (0.0, 1.0)


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_plot_temperatures_writes_the_map_the_table_and_the_csv(sweep, tmp_path, capsys):
    baseline = _make_baseline(tmp_path / "baseline")
    _main(sweep, "--baseline-runs", baseline, "--out", tmp_path / "out")
    assert "40 of 45 runs of the grid complete" in capsys.readouterr().out
    png = (tmp_path / "out" / "temperatures.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 10_000
    text = (tmp_path / "out" / "temperatures.md").read_text()
    assert text.splitlines()[2].startswith("**40 of 45 runs complete**: the grid is partial, 5 (cell, seed) pairs")
    levels = [_level(10.0, 3.0, s) for s in SEEDS]
    first_row = next(line for line in text.splitlines() if line.startswith("| 3 | "))  # the AUC grid's first row
    mean, se = re.match(r"\| 3 \| ([0-9.]+) ± ([0-9.]+) \(n=3\) \|", first_row).groups()
    assert float(mean) == pytest.approx(AUC * sum(levels) / 3, rel=1e-3)
    assert float(se) == pytest.approx(AUC * _se(levels), rel=1e-3)
    assert "| 30 | " in text and text.count("missing |") == 3  # the empty cell, in both grids and the differences
    differences = text[text.index("## AUC − ppo [95% CI], verdict"):text.index("## Notes")]
    first_diff = next(line for line in differences.splitlines() if line.startswith("| 3 | "))
    diff, low, high, word = re.match(r"\| 3 \| −([0-9.]+) \[−([0-9.]+), −([0-9.]+)\] (\w+) \|", first_diff).groups()
    assert float(diff) == pytest.approx(AUC * (506 - sum(levels) / 3), rel=1e-3) and word == "hurts"
    assert float(high) < float(diff) < float(low)
    assert "Cells by verdict: 3 helps, 11 hurts." in differences  # beta_ret 1000 helps at every beta_critic
    base = re.search(r"ppo baseline AUC ([0-9.]+) ± [0-9.]+ \(n=5 seeds: 0 1 2 3 4; complete runs under (.*?)\)", text)
    assert float(base.group(1)) == pytest.approx(AUC * 506, rel=1e-3) and base.group(2) == str(baseline)
    notes = text[text.index("## Notes"):]
    assert "missing: beta_ret=1000, beta_critic=3, seed=2: partial" in notes
    assert "baseline excluded (partial:" in notes
    rows = _read_csv(tmp_path / "out" / "temperatures.csv")
    assert len(rows) == 16 and rows[-1]["variant"] == "ppo" and rows[-1]["beta_ret"] == ""
    first = rows[0]
    assert (first["variant"], float(first["beta_ret"]), float(first["beta_critic"]), first["n_seeds"]) == \
        ("att_ppo", 10.0, 3.0, "3")
    assert float(first["auc_mean"]) == pytest.approx(AUC * sum(levels) / 3)
    assert float(first["auc_diff"]) == pytest.approx(AUC * (sum(levels) / 3 - 506)) and first["verdict"] == "hurts"
    assert "aucs" not in rows[-1] and rows[-1]["auc_diff"] == "" and rows[-1]["n_seeds"] == "5"
    assert not (sweep / "temperatures.md").exists()


def test_plot_temperatures_refuses_a_baseline_at_another_ratio(sweep, tmp_path):
    baseline = _make_baseline(tmp_path / "baseline")
    write_config(baseline / "ppo_at25", env_name=IDP, variant="ppo", seed=7, reward_norm=True, frames_per_batch=25)
    write_metrics(baseline / "ppo_at25", 1.0)
    with pytest.raises(SystemExit, match=r"plot_temperatures: the runs mix frames_per_batch values \[25, 50\]"):
        _main(sweep, "--baseline-runs", baseline, "--out", tmp_path / "out")


def test_plot_temperatures_without_baseline_runs_says_so(tmp_path, capsys):
    _write_run(tmp_path / "sweep" / "1", seed=0, beta_ret=10.0, beta_critic=3.0, level=2.0)
    (tmp_path / "empty").mkdir()
    _main(tmp_path / "sweep", "--baseline-runs", tmp_path / "empty", "--metric", "eval/episode_return")
    assert "no ppo baseline runs found" in capsys.readouterr().out
    text = (tmp_path / "sweep" / "temperatures.md").read_text()
    assert "**1 of 45 runs complete**: the grid is partial, 44 (cell, seed) pairs" in text
    assert f"no ppo baseline runs found (under {tmp_path / 'empty'})" in text
    assert "| 2 (n=1) |" in text  # eval/episode_return is the level c on every 5th row: AUC c
    assert len(_read_csv(tmp_path / "sweep" / "temperatures.csv")) == 15
    assert (tmp_path / "sweep" / "temperatures.png").stat().st_size > 0


# ------------------------------------------------------------------ a map of another task


def test_temperature_grid_task_is_an_argument(tmp_path):
    _write_run(tmp_path / "h0", env_name="Hopper-v5", seed=0, beta_ret=10.0, beta_critic=3.0, level=2.0)
    _write_run(tmp_path / "i0", seed=0, beta_ret=10.0, beta_critic=3.0, level=9.0)  # the preset's task
    grid = temperature_grid(run_folders.load_runs([tmp_path]), env_name="Hopper-v5", beta_ret=(10.0,),
                            beta_critic=(3.0,), seeds=(0,))
    assert (grid.env_name, grid.complete, grid.expected) == ("Hopper-v5", 1, 1)
    assert grid.rows[0]["auc_mean"] == pytest.approx(AUC * 2.0)
    assert any(n.startswith("not part of the grid (not att_ppo on Hopper-v5") for n in grid.notes)


def test_baseline_scores_task_is_an_argument(tmp_path):
    baseline, _ = baseline_scores(run_folders.load_runs([_make_baseline(tmp_path)]), env_name="Hopper-v5")
    assert baseline["n_seeds"] == 1 and baseline["aucs"] == pytest.approx([AUC * 9999])


def test_cell_differences_one_seed_baseline_gives_no_interval():
    scores = {(10.0, 3.0, 0): (0.0, 1.0), (10.0, 3.0, 1): (0.0, 9.0)}
    grid = TemperatureGrid(rows=[], scores=scores, missing=[], notes=[], complete=2, expected=2, beta_ret=(10.0,),
                           beta_critic=(3.0,), seeds=(0, 1), env_name=IDP, variant="att_ppo", reward_norm=True)
    (cell,) = cell_differences(grid, {"aucs": (4.0,)})
    assert cell["auc_diff"] == 1.0 and cell["verdict"] == "no interval" and math.isnan(cell["auc_diff_ci_low"])


def test_plot_temperatures_map_of_another_task_from_its_options(tmp_path):
    for s in range(2):
        _write_run(tmp_path / "sweep" / f"h{s}", env_name="Hopper-v5", variant="att_critic", reward_norm=False,
                   seed=s, beta_ret=5.0, beta_critic=2.0, level=10.0 + s)
        _write_run(tmp_path / "base" / f"p{s}", env_name="Hopper-v5", variant="ppo", reward_norm=False, seed=s,
                   level=1.0)
    _main(tmp_path / "sweep", "--baseline-runs", tmp_path / "base", "--out", tmp_path / "out", "--env-name",
          "Hopper-v5", "--variant", "att_critic", "--reward-norm", "false", "--beta-ret", "5", "--beta-critic", "2",
          "--seeds", "0", "1")
    text = (tmp_path / "out" / "temperatures.md").read_text()
    assert text.startswith("# Temperature map: att_critic on Hopper-v5, reward_norm off\n\n**2 of 2 runs complete**.")
    assert "ppo baseline AUC 0.525 ± 0 (n=2 seeds: 0 1;" in text and "helps" in text
