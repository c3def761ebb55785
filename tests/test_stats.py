import math

import numpy as np
import pytest

from torchrl_attention.experiments import stats

NAN = float("nan")


def test_mean_se_known_values():
    mean, se, n = stats.mean_se([1.0, 2.0, 3.0, 4.0])
    assert mean == 2.5
    assert se == pytest.approx(math.sqrt(5.0 / 3.0) / 2.0)  # var = 5/3 with ddof=1, n = 4
    assert n == 4


def test_mean_se_ignores_nan_and_counts_per_column():
    mean, se, n = stats.mean_se([[1.0, NAN, NAN], [3.0, 5.0, NAN]], axis=0)
    assert mean[0] == 2.0 and mean[1] == 5.0 and math.isnan(mean[2])
    assert se[0] == pytest.approx(1.0) and math.isnan(se[1]) and math.isnan(se[2])
    assert n.tolist() == [2, 1, 0]


def test_final_return_last_tenth_of_frames():
    frames = np.arange(1, 51) * 2000.0  # 50 rows to 100k frames: the last 5 rows exceed 90k
    assert stats.final_return(frames, np.arange(50.0)) == pytest.approx(np.mean([45, 46, 47, 48, 49]))


def test_final_return_skips_empty_rows_in_window():
    frames = np.arange(1, 11) * 100.0
    values = np.array([0, 1, 2, 3, 4, 5, 6, 7, 8, NAN])
    assert stats.final_return(frames, values, fraction=0.2) == 8.0  # window 900, 1000: only 900 valued


def test_final_return_falls_back_to_last_valued_row():
    frames = np.arange(1, 11) * 100.0
    values = np.array([0, 1, 2, 3, 4, 5, 6, NAN, NAN, NAN])
    assert stats.final_return(frames, values) == 6.0
    assert math.isnan(stats.final_return(frames, np.full(10, NAN)))


def test_final_return_bad_input_raises():
    with pytest.raises(ValueError, match="fraction"):
        stats.final_return([1.0, 2.0], [1.0, 2.0], fraction=0.0)
    with pytest.raises(ValueError, match="same shape"):
        stats.final_return([1.0, 2.0], [1.0])


def _slow_frames_to_reach(frames, values, target):
    for f, v in zip(frames, values):
        if not math.isnan(v) and v >= target:
            return float(f)
    return NAN


def test_frames_to_reach_is_the_first_row_at_or_above_the_level_as_a_loop_finds_it():
    rng = np.random.default_rng(0)
    frames = np.arange(1.0, 41.0) * 500
    for _ in range(50):
        values = rng.normal(size=40).cumsum()
        values[rng.random(40) < 0.2] = NAN
        target = float(rng.normal(scale=3.0))
        got, want = stats.frames_to_reach(frames, values, target), _slow_frames_to_reach(frames, values, target)
        assert got == want or (math.isnan(got) and math.isnan(want))
    # reached exactly on a row counts; a later dip does not undo it; never reached, or a NaN level: NaN
    assert stats.frames_to_reach([1.0, 2.0, 3.0], [0.0, 2.0, 1.0], 2.0) == 2.0
    assert math.isnan(stats.frames_to_reach([1.0, 2.0], [0.0, 1.0], 1.5))
    assert math.isnan(stats.frames_to_reach([1.0, 2.0], [0.0, 1.0], NAN))


def test_frames_to_reach_bad_input_raises():
    with pytest.raises(ValueError, match="same shape"):
        stats.frames_to_reach([1.0, 2.0], [1.0], 0.0)
    with pytest.raises(ValueError, match="frames must not contain NaN"):
        stats.frames_to_reach([1.0, NAN], [1.0, 2.0], 0.0)


def test_auc_uneven_frames_by_trapezoid():
    # area 0.5 * 1 * (0 + 1) + 2 * 1 = 2.5 over a span of 3
    assert stats.auc([0.0, 1.0, 3.0], [0.0, 1.0, 1.0]) == pytest.approx(2.5 / 3.0)


def test_auc_skips_empty_rows_and_single_row():
    assert stats.auc([0.0, 1.0, 2.0, 4.0], [0.0, NAN, 2.0, 2.0]) == pytest.approx((2.0 + 4.0) / 4.0)
    assert stats.auc([5.0, 6.0], [NAN, 3.0]) == 3.0


def test_auc_non_increasing_frames_raise():
    with pytest.raises(ValueError, match="frames"):
        stats.auc([0.0, 2.0, 1.0], [1.0, 1.0, 1.0])


def test_bootstrap_diff_ci_degenerate_collapses_to_point():
    assert stats.bootstrap_diff_ci([2.0, 2.0, 2.0], [0.5, 0.5]) == (1.5, 1.5, 1.5)


def test_bootstrap_diff_ci_two_point_enumeration():
    # resampled means of [0, 1] are 0, 0.5, 1 with probabilities 1/4, 1/2, 1/4:
    # the 2.5th percentile is 0, the 97.5th is 1
    diff, low, high = stats.bootstrap_diff_ci([0.0, 1.0], [0.0], num_resamples=4000, seed=3)
    assert (diff, low, high) == (0.5, 0.0, 1.0)


def test_bootstrap_diff_ci_width_matches_normal_theory():
    rng = np.random.default_rng(0)
    a, b = rng.normal(1.0, 1.0, 400), rng.normal(0.0, 2.0, 400)
    diff, low, high = stats.bootstrap_diff_ci(a, b)
    half_width = 1.96 * math.sqrt(a.var() / a.size + b.var() / b.size)
    assert (high - low) / 2 == pytest.approx(half_width, rel=0.05)
    assert low < diff < high


def test_bootstrap_diff_ci_reproducible_by_seed():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=20), rng.normal(size=20)
    assert stats.bootstrap_diff_ci(a, b, num_resamples=500, seed=7) == stats.bootstrap_diff_ci(
        a, b, num_resamples=500, seed=7
    )
    assert stats.bootstrap_diff_ci(a, b, num_resamples=500, seed=7) != stats.bootstrap_diff_ci(
        a, b, num_resamples=500, seed=8
    )


def test_bootstrap_diff_ci_bad_input_raises():
    with pytest.raises(ValueError, match="b must not be empty"):
        stats.bootstrap_diff_ci([1.0], [])
    with pytest.raises(ValueError, match="confidence"):
        stats.bootstrap_diff_ci([1.0], [2.0], confidence=1.0)
    with pytest.raises(ValueError, match="num_resamples"):
        stats.bootstrap_diff_ci([1.0], [2.0], num_resamples=0)


@pytest.mark.parametrize(
    "scores, expected",
    [
        ([7.0], 7.0),  # int(0.25) = 0: plain mean
        ([1.0, 5.0, 9.0], 5.0),  # int(0.75) = 0
        ([4.0, 1.0, 3.0, 2.0], 2.5),  # drop 1 and 4
        ([1.0, 2.0, 3.0, 4.0, 100.0], 3.0),  # int(1.25) = 1: mean of 2, 3, 4
        ([10.0, 1.0, 2.0, 3.0, 4.0, 100.0, 5.0, 6.0], 4.5),  # drop 1, 2 and 10, 100
        ([[0.0, 10.0], [1.0, 2.0]], 1.5),  # pooled: drop 0 and 10
    ],
)
def test_iqm_hand_computed(scores, expected):
    assert stats.iqm(scores) == pytest.approx(expected)


def test_iqm_matches_scipy_trim_mean():
    scipy_stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(0)
    for n in range(1, 25):
        x = rng.normal(size=n)
        assert stats.iqm(x) == pytest.approx(scipy_stats.trim_mean(x, 0.25))


def test_iqm_bad_input_raises():
    with pytest.raises(ValueError, match="scores"):
        stats.iqm([])
    with pytest.raises(ValueError, match="scores"):
        stats.iqm([1.0, NAN])


def test_stratified_bootstrap_iqm_ci_collapses_when_tasks_are_constant():
    # resampling within each task always pools {0, 0, 1, 1}: IQM 0.5, a point interval;
    # resampling the pool as a whole would not
    assert stats.stratified_bootstrap_iqm_ci([[0.0, 0.0], [1.0, 1.0]]) == (0.5, 0.5, 0.5)


def test_stratified_bootstrap_iqm_ci_hand_enumerated():
    # task 1 resamples to {0,0}, {0,1}, {1,1} (1/4, 1/2, 1/4); pooled with task 2's {5,5,5} the IQM
    # (middle three of five) is 10/3, 11/3, 11/3 (a plain mean would give 3, 3.2, 3.4):
    # the interval is [10/3, 11/3]; the IQM of the data (0, 1, 5, 5, 5) is 11/3
    value, low, high = stats.stratified_bootstrap_iqm_ci([[0.0, 1.0], [5.0, 5.0, 5.0]], seed=1)
    assert (value, low, high) == (pytest.approx(11 / 3), pytest.approx(10 / 3), pytest.approx(11 / 3))


def test_stratified_bootstrap_iqm_ci_ragged_tasks():
    value, low, high = stats.stratified_bootstrap_iqm_ci([[0.2, 0.4, 0.9], [0.5]], num_resamples=2000)
    assert value == pytest.approx(np.mean([0.4, 0.5]))  # pooled 0.2, 0.4, 0.5, 0.9: middle two
    assert 0.2 <= low <= value <= high <= 0.9


def test_stratified_bootstrap_iqm_ci_bad_input_raises():
    with pytest.raises(ValueError, match=r"scores_per_task\[1\]"):
        stats.stratified_bootstrap_iqm_ci([[1.0], []])
    with pytest.raises(ValueError, match="scores_per_task"):
        stats.stratified_bootstrap_iqm_ci([])


def test_normalise_min_max_maps_range_to_unit_interval():
    np.testing.assert_allclose(stats.normalise_min_max([[-1.0, 3.0], [1.0, 0.0]], low=-1.0, high=3.0),
                               [[0.0, 1.0], [0.5, 0.25]])
    with pytest.raises(ValueError, match="high must exceed low"):
        stats.normalise_min_max([1.0], low=1.0, high=1.0)


def test_align_curves_common_frames_unchanged():
    frames = [10.0, 20.0, 30.0]
    grid, curves = stats.align_curves([frames, frames], [[1.0, 2.0, 3.0], [3.0, 2.0, 1.0]])
    assert grid.tolist() == frames
    assert curves.tolist() == [[1.0, 2.0, 3.0], [3.0, 2.0, 1.0]]


def test_align_curves_union_grid_interpolates_inside_only():
    grid, curves = stats.align_curves([[0.0, 2.0, 4.0], [1.0, 3.0]], [[0.0, 2.0, NAN], [10.0, 30.0]])
    assert grid.tolist() == [0.0, 1.0, 2.0, 3.0]  # frames 4 has no value in any run
    np.testing.assert_array_equal(curves, [[0.0, 1.0, 2.0, NAN], [NAN, 10.0, 20.0, 30.0]])


def test_bootstrap_interval_of_the_mean_difference_is_bootstrap_diff_ci():
    a, b = [1.0, 2.0, 4.0], [0.5, 0.0]
    assert stats.bootstrap_interval((a, b), num_resamples=300, seed=2) == stats.bootstrap_diff_ci(
        a, b, num_resamples=300, seed=2)
    assert stats.mean_difference(np.array([1.0, 3.0]), np.array([1.0])) == 1.0


def test_bootstrap_interval_other_aggregate_and_bad_input():
    point, low, high = stats.bootstrap_interval(([1.0, 5.0, 3.0],), lambda x: x.max(axis=-1), num_resamples=200)
    assert point == 5.0 and 1.0 <= low <= high == 5.0
    with pytest.raises(ValueError, match="must not be empty"):
        stats.bootstrap_interval(([1.0], []))
    with pytest.raises(ValueError, match="must not contain NaN"):
        stats.bootstrap_interval(([1.0, float("nan")],), lambda x: x.mean(axis=-1))


def test_pooled_iqm_pools_the_groups_over_the_last_axis():
    assert stats.pooled_iqm(np.array([0.0, 1.0]), np.array([5.0, 5.0, 5.0])) == pytest.approx(11 / 3)
    resamples = stats.pooled_iqm(np.array([[4.0, 1.0], [0.0, 0.0]]), np.array([[3.0, 2.0], [9.0, 1.0]]))
    assert resamples.tolist() == [2.5, 0.5]  # row by row: drop 1 and 4; drop 0 and 9
    rng = np.random.default_rng(0)
    for n in range(1, 12):
        x = rng.normal(size=n)
        assert stats.pooled_iqm(x[:n // 2], x[n // 2:]) == stats.iqm(x)


def test_stratified_bootstrap_iqm_ci_draws_task_by_task_from_one_generator():
    """The stratified IQM is bootstrap_interval over the tasks: the draws of a generator seeded once, task
    after task, the resamples pooled, sorted and trimmed; the same numbers, bit for bit, as doing so by hand."""
    tasks = [np.array([0.1, 0.7, 0.2]), np.array([0.9]), np.array([0.4, 0.3, 0.8, 0.6, 0.5])]
    rng = np.random.default_rng(5)
    pooled = np.concatenate([t[rng.integers(0, t.size, size=(300, t.size))] for t in tasks], axis=1)
    pooled.sort(axis=1)
    cut = int(0.25 * pooled.shape[1])
    low, high = np.percentile(pooled[:, cut:pooled.shape[1] - cut].mean(axis=1), [2.5, 97.5])
    want = (stats.iqm(np.concatenate(tasks)), float(low), float(high))
    assert stats.stratified_bootstrap_iqm_ci(tasks, num_resamples=300, seed=5) == want
    assert stats.bootstrap_interval(tasks, stats.pooled_iqm, num_resamples=300, seed=5) == want
