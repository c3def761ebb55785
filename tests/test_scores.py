"""experiments/scores.py: one way to score runs and compare groups, and the one-seed rule every table follows."""

import math

import numpy as np
import pytest

from torchrl_attention.experiments import comparisons, grid_map, stats, tables
from torchrl_attention.experiments.scores import (
    SCORES,
    get_interval_estimates,
    mean_of,
    run_scores,
    score_runs,
    summarise,
    verdict,
)

METRIC = "train/episode_return"


def test_run_scores_final_return_and_auc_of_the_metric(make_run):
    run = make_run([0.0, 2.0, 4.0, 6.0])  # frames 10..40: AUC = trapezoid mean 3, final = last row
    assert run_scores(run, metric=METRIC) == (6.0, 3.0)
    assert run_scores(run, metric=METRIC, fraction=0.5) == (5.0, 3.0)


def test_score_runs_one_row_per_run_in_the_groups_order(make_run):
    runs = [make_run([1.0, 1.0], seed=1), make_run([0.0, 4.0], seed=0)]
    scores = score_runs({"a": runs, "none": []}, metric=METRIC)
    assert list(SCORES) == ["final", "auc"]
    assert scores["a"].tolist() == [[1.0, 1.0], [4.0, 2.0]]
    assert scores["none"].shape == (0, 2)


def test_summarise_mean_and_standard_error_over_runs():
    summary = summarise([[1.0, 2.0], [3.0, 6.0], [5.0, 7.0]])
    assert summary["n_seeds"] == 3 and summary["final_mean"] == 3.0 and summary["auc_mean"] == 5.0
    assert summary["final_se"] == pytest.approx(math.sqrt(4.0 / 3))
    one = summarise([[1.0, 2.0]])
    assert one["auc_mean"] == 2.0 and math.isnan(one["auc_se"]) and math.isnan(one["final_se"])


def test_get_interval_estimates_is_the_bootstrap_of_each_entry_with_its_own_generator():
    a, b, c = [1.0, 2.0, 4.0], [0.0, 0.5], [3.0, 9.0, 1.0, 2.0]
    points, intervals = get_interval_estimates({"ab": (a, b), "cb": (c, b)}, num_resamples=500, seed=4)
    for key, (x, y) in (("ab", (a, b)), ("cb", (c, b))):
        diff, low, high = stats.bootstrap_diff_ci(x, y, num_resamples=500, seed=4)
        assert (points[key], intervals[key]) == (diff, (low, high))
    alone = get_interval_estimates({"cb": (c, b)}, num_resamples=500, seed=4)
    assert alone == ({"cb": points["cb"]}, {"cb": intervals["cb"]})  # the other entry changes nothing


def test_get_interval_estimates_one_group_is_its_mean_or_the_paired_differences():
    a, b = np.array([100.0, 300.0, 500.0]), np.array([95.0, 295.0, 495.0])
    points, intervals = get_interval_estimates({"paired": (a - b,), "mean": (b,)}, mean_of)
    assert points["paired"] == 5.0 and intervals["paired"] == (5.0, 5.0)
    assert points["mean"] == pytest.approx(295.0) and intervals["mean"][0] < 295.0 < intervals["mean"][1]


@pytest.mark.parametrize("groups", [([3.0], [1.0, 2.0]), ([3.0, 4.0], [1.0]), ([3.0], [1.0])])
def test_get_interval_estimates_one_seed_on_either_side_gives_the_difference_and_no_interval(groups):
    points, intervals = get_interval_estimates({"d": groups})
    assert points["d"] == pytest.approx(np.mean(groups[0]) - np.mean(groups[1]))
    assert all(math.isnan(x) for x in intervals["d"])
    assert verdict(*intervals["d"]) == "no interval"


def test_get_interval_estimates_a_value_that_is_not_finite_gives_no_interval():
    points, intervals = get_interval_estimates({"d": ([1.0, float("nan")], [0.0, 1.0])})
    assert math.isnan(points["d"]) and all(math.isnan(x) for x in intervals["d"])


def test_get_interval_estimates_min_scores_one_keeps_a_stratum_with_one_run():
    strata = ([0.2, 0.6, 0.4], [0.9], [0.1, 0.3])
    points, intervals = get_interval_estimates({"iqm": strata}, stats.pooled_iqm, num_resamples=400, seed=2,
                                               min_scores=1)
    value, low, high = stats.stratified_bootstrap_iqm_ci(strata, num_resamples=400, seed=2)
    assert (points["iqm"], intervals["iqm"]) == (value, (low, high)) and low < high
    _, ruled = get_interval_estimates({"iqm": strata}, stats.pooled_iqm, num_resamples=400, seed=2)
    assert all(math.isnan(x) for x in ruled["iqm"])  # by default the one-seed rule holds
    with pytest.raises(ValueError, match="min_scores"):
        get_interval_estimates({"iqm": strata}, stats.pooled_iqm, min_scores=0)


def test_get_interval_estimates_bad_resampling_raises_even_without_an_interval():
    with pytest.raises(ValueError, match="confidence"):
        get_interval_estimates({"d": ([1.0], [2.0])}, confidence=1.5)
    with pytest.raises(ValueError, match="num_resamples"):
        get_interval_estimates({}, num_resamples=0)


def test_verdict_reads_the_interval():
    assert [verdict(1.0, 2.0), verdict(-2.0, -1.0), verdict(-1.0, 1.0), verdict(math.nan, 1.0)] == [
        "helps", "hurts", "cannot be told apart", "no interval"]


def test_one_seed_rule_is_the_same_in_every_table(make_run):
    """A variant with two seeds against a baseline with one: no interval, in each table that compares."""
    new = [make_run([0.0, 10.0 + s], variant="att_ppo", seed=s, train__entropy=[1.0, 1.0 + s]) for s in (0, 1)]
    base = [make_run([0.0, 5.0], seed=0, train__entropy=[1.0, 1.0])]
    (row,) = [r for r in tables.summarise_groups(new + base, metric=METRIC) if r["variant"] == "att_ppo"]
    assert math.isnan(row["auc_diff_ci_low"]) and row["verdict"] == "no interval"
    (row,) = comparisons.column_differences(new, base, columns=["train/entropy"])
    assert math.isnan(row["auc_low"]) and math.isnan(row["train/entropy_low"])
    (row,) = comparisons.compare_tasks(new, base, metric=METRIC)  # the one shared seed
    assert row["seeds"] == "0" and row["verdict"] == "no interval"
    grid = grid_map.TemperatureGrid(rows=[], scores={(10.0, 3.0, s): run_scores(r, metric=METRIC)
                                                     for s, r in enumerate(new)}, missing=[], notes=[],
                                    complete=2, expected=2, beta_ret=(10.0,), beta_critic=(3.0,), seeds=(0, 1),
                                    env_name="A-v5", variant="att_ppo", reward_norm=True)
    (cell,) = grid_map.cell_differences(grid, {"aucs": (run_scores(base[0], metric=METRIC)[1],)})
    assert cell["verdict"] == "no interval" and math.isnan(cell["auc_diff_ci_high"])
    assert cell["auc_diff"] == pytest.approx((5.0 + 5.5) / 2 - 2.5)
