"""experiments/comparisons.py: two sets of runs task by task, and the screening's designs against three references."""

import math

import pytest

from torchrl_attention.experiments import stats
from torchrl_attention.experiments.comparisons import column_differences, compare_tasks, final_beta, screen

METRIC = "train/episode_return"


def test_compare_tasks_scores_each_task_on_the_seeds_both_sides_have(make_run):
    sweep = [make_run([0.0, 10.0 + s], variant="att_ppo", seed=s) for s in range(3)]
    sweep.append(make_run([0.0, 99.0], variant="att_ppo", seed=3, status="partial"))  # not complete: left out
    reference = [make_run([0.0, 4.0 * s], variant="att_ppo", seed=s) for s in (1, 2, 3)]
    (row,) = compare_tasks(sweep, reference, metric=METRIC)
    assert row["seeds"] == "1 2" and row["final"] == 11.5 and row["ref_final"] == 6.0
    diff, low, high = stats.bootstrap_diff_ci([5.5, 6.0], [2.0, 4.0])
    assert (row["auc_diff"], row["auc_diff_low"], row["auc_diff_high"]) == (diff, low, high)
    _, ref_low, ref_high = stats.bootstrap_diff_ci([2.0, 4.0], [0.0])
    assert (row["ref_auc_low"], row["ref_auc_high"]) == (ref_low, ref_high)
    assert row["inside"] is (ref_low <= 5.75 <= ref_high)


def test_compare_tasks_paired_is_the_mean_of_the_per_seed_differences(make_run):
    sweep = [make_run([0.0, 100.0 * s + 2.0], seed=s) for s in range(3)]
    reference = [make_run([0.0, 100.0 * s], seed=s) for s in range(3)]
    (row,) = compare_tasks(sweep, reference, metric=METRIC, paired=True)
    assert row["auc_diff"] == pytest.approx(1.0) and row["auc_diff_low"] == row["auc_diff_high"] == pytest.approx(1.0)
    assert row["verdict"] == "helps" and row["auc_diff_share"] == pytest.approx(1.0 / 50.0)


def test_column_differences_a_column_one_side_never_logged_has_no_interval(make_run):
    runs = [make_run([0.0, 2.0 + s], variant="att_ppo", seed=s, train__entropy=[1.0, 2.0 + s]) for s in range(2)]
    reference = [make_run([0.0, 2.0], seed=s) for s in range(2)]
    (row,) = column_differences(runs, reference, columns=["train/entropy"])
    assert row["train/entropy"] == 1.75 and math.isnan(row["ref_train/entropy"])
    assert math.isnan(row["train/entropy_diff"]) and math.isnan(row["train/entropy_low"])
    assert row["auc_diff"] == pytest.approx(0.25) and not math.isnan(row["auc_low"])


def test_screen_compares_every_side_on_the_seeds_the_design_shares_with_all_of_them(make_run):
    sweep = [make_run([0.0, 10.0 + s], variant="att_ppo", seed=s) for s in range(3)]
    reference = ([make_run([0.0, 2.0 + s], seed=s) for s in range(3)]
                 + [make_run([0.0, 6.0 + s], variant="att_ppo", seed=s) for s in (1, 2)])
    (row,) = screen(sweep, reference, metric=METRIC, design="mine")
    assert (row["design"], row["task"], row["seeds"]) == ("mine", "A-v5", "1 2")
    assert row["auc"] == pytest.approx(5.75) and row["vs_baseline_auc"] == pytest.approx(1.75)
    assert row["vs_pair_diff"] == pytest.approx(2.0) and row["vs_corner_diff"] is None
    assert math.isnan(row["final_beta"])


def test_screen_without_the_pair_on_a_task_gives_no_row(make_run):
    sweep = [make_run([0.0, 10.0 + s], variant="att_ppo", seed=s) for s in range(2)]
    assert screen(sweep, [make_run([0.0, 2.0], seed=s) for s in range(2)], metric=METRIC, design="mine") == []


def test_final_beta_mean_of_each_runs_last_logged_value(make_run):
    runs = [make_run([0.0, 1.0], seed=s, critic__beta=[1.0, b]) for s, b in ((0, 4.0), (1, float("nan")), (2, 8.0))]
    assert final_beta(runs, "A-v5", [0, 1, 2]) == pytest.approx((4.0 + 1.0 + 8.0) / 3)
    assert math.isnan(final_beta(runs, "B-v5", [0]))
