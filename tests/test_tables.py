import math

import numpy as np
import pytest

from fake_sweep import FRAMES_PER_BATCH, TOTAL_FRAMES, level, make_sweep
from torchrl_attention.experiments import render, run_folders, scores, stats, tables

METRIC = "train/episode_return"
A, B = "InvertedPendulum-v5", "HalfCheetah-v5"


@pytest.fixture
def used(tmp_path):
    make_sweep(tmp_path)
    used, _ = run_folders.select_runs(run_folders.load_runs([tmp_path]), metric=METRIC)
    return used


def _row(rows, reward_norm, env_name, variant):
    (row,) = [r for r in rows if (r["reward_norm"], r["env_name"], r["variant"]) == (reward_norm, env_name, variant)]
    return row


def test_run_scores_known_final_and_auc(used):
    run = next(r for r in used if (r.env_name, r.variant, r.seed, r.reward_norm) == (B, "att_critic", 2, False))
    c = level(B, "att_critic", 2, False)
    final, auc = scores.run_scores(run, metric=METRIC)
    assert final == pytest.approx(0.975 * c)  # rows at 950 and 1000 frames: 0.95 c and c
    assert auc == pytest.approx(0.525 * c)  # a line from 0.05 c to c
    final, auc = scores.run_scores(run, metric="eval/episode_return")
    assert (final, auc) == (pytest.approx(c), pytest.approx(c))


def test_summarise_groups_known_means_se_and_seed_counts(used):
    rows = tables.summarise_groups(used, metric=METRIC, num_resamples=2000)
    assert len(rows) == 12  # 2 reward_norm x 2 tasks x 3 variants
    ppo = _row(rows, False, A, "ppo")  # levels 100, 101, 102
    assert ppo["n_seeds"] == 3 and ppo["seeds"] == "0 1 2"
    assert ppo["final_mean"] == pytest.approx(0.975 * 101)
    assert ppo["final_se"] == pytest.approx(0.975 / math.sqrt(3))
    assert ppo["auc_mean"] == pytest.approx(0.525 * 101)
    assert ppo["auc_se"] == pytest.approx(0.525 / math.sqrt(3))
    assert ppo["final_diff"] is None
    att = _row(rows, False, A, "att_ppo")  # seed 2 missing: levels 106, 107
    assert att["n_seeds"] == 2 and att["seeds"] == "0 1"
    assert att["final_mean"] == pytest.approx(0.975 * 106.5)
    assert att["final_se"] == pytest.approx(0.975 * 0.5)
    assert att["final_diff"] == pytest.approx(0.975 * (106.5 - 101))
    # resampled differences lie between 0.975 (106 - 102) and 0.975 (107 - 100)
    assert 0.975 * 4 <= att["final_diff_ci_low"] < att["final_diff"] < att["final_diff_ci_high"] <= 0.975 * 7
    assert att["auc_diff"] == pytest.approx(0.525 * (106.5 - 101))  # the AUC's difference, its own interval
    assert 0.525 * 4 <= att["auc_diff_ci_low"] < att["auc_diff"] < att["auc_diff_ci_high"] <= 0.525 * 7
    assert ppo["auc_diff"] is None and ppo["auc_diff_ci_low"] is None and ppo["verdict"] is None
    assert att["verdict"] == "helps"  # its AUC interval lies above 0
    assert (att["baseline"], att["n_baseline"]) == ("ppo", 3)
    critic = _row(rows, True, B, "att_critic")  # partial seed 1 excluded: levels 1013, 1015
    assert critic["n_seeds"] == 2 and critic["final_mean"] == pytest.approx(0.975 * 1014)
    assert critic["final_diff"] == pytest.approx(0.975 * (1014 - 1011))


def test_summarise_groups_compares_within_reward_norm_only(used):
    rows = tables.summarise_groups(
        [r for r in used if not (r.variant == "ppo" and r.reward_norm)], metric=METRIC, num_resamples=100
    )
    assert _row(rows, True, A, "att_ppo")["final_diff"] is None  # no ppo with reward_norm on
    assert _row(rows, False, A, "att_ppo")["final_diff"] is not None


def test_aggregate_scores_hand_computed_iqm(used):
    rows, notes = tables.aggregate_scores(used, metric=METRIC, num_resamples=2000)
    assert notes == []
    iqm = {(r["reward_norm"], r["variant"]): r for r in rows}
    # normalised score of a run = (3 v + s + 10 n) / 18 in both tasks (min level 0, max 18 above base)
    assert iqm[(False, "ppo")]["iqm"] == pytest.approx(1 / 18)  # pooled 0 0 1 1 2 2 -> 0 1 1 2
    assert iqm[(False, "att_ppo")]["iqm"] == pytest.approx(20 / 3 / 18)  # 6 6 7 7 8 -> 6 7 7
    assert iqm[(True, "ppo")]["iqm"] == pytest.approx(11 / 18)  # 10 10 11 11 12 12 -> 10 11 11 12
    assert iqm[(True, "att_critic")]["iqm"] == pytest.approx(14 / 18)  # 13 13 14 15 15 -> 13 14 15
    assert iqm[(False, "att_ppo")]["n_runs"] == 5 and iqm[(False, "att_ppo")]["n_tasks"] == 2
    for r in rows:
        assert 0.0 <= r["iqm_ci_low"] <= r["iqm"] <= r["iqm_ci_high"] <= 1.0


def test_aggregate_scores_is_the_stratified_bootstrap_of_each_variants_tasks(used):
    rows, _ = tables.aggregate_scores(used, metric=METRIC, num_resamples=300, seed=3)
    for row in rows:
        runs = [r for r in used if (r.reward_norm, r.variant) == (row["reward_norm"], row["variant"])]
        tasks = row["tasks"].split()
        assert tasks == sorted({r.env_name for r in runs}) and row["n_runs"] == len(runs)
        per_task = []
        for task in tasks:
            values = np.array([scores.run_scores(r, metric=METRIC)[0] for r in used if r.env_name == task])
            low, high = values.min(), values.max()
            per_task.append([(scores.run_scores(r, metric=METRIC)[0] - low) / (high - low)
                             for r in sorted(runs, key=lambda r: str(r.path)) if r.env_name == task])
        assert (row["iqm"], row["iqm_ci_low"], row["iqm_ci_high"]) == stats.stratified_bootstrap_iqm_ci(
            per_task, num_resamples=300, seed=3)


def test_aggregate_scores_of_auc_hand_computed_iqm(used):
    """Every fake run is a line from 0.05 c to c, so its AUC is 0.525 c: min-max normalised, the same scores as
    the final returns (0.975 c), and the same IQMs."""
    rows, notes = tables.aggregate_scores(used, metric=METRIC, score="auc", num_resamples=2000)
    finals, _ = tables.aggregate_scores(used, metric=METRIC, num_resamples=2000)
    assert notes == [] and {r["score"] for r in rows} == {"auc"} and {r["score"] for r in finals} == {"final"}
    iqm = {(r["reward_norm"], r["variant"]): r for r in rows}
    assert iqm[(False, "att_ppo")]["iqm"] == pytest.approx(20 / 3 / 18)
    assert iqm[(True, "att_critic")]["iqm"] == pytest.approx(14 / 18)
    assert iqm[(True, "ppo")]["normalisation"] == "min-max of AUC over all used runs of the task"
    for r, f in zip(rows, finals):
        assert (r["reward_norm"], r["variant"], r["n_runs"]) == (f["reward_norm"], f["variant"], f["n_runs"])
        assert r["iqm"] == pytest.approx(f["iqm"])


def test_aggregate_scores_auc_differs_from_final_where_the_curves_do(used):
    """Doubling one ppo run's early returns changes its AUC but not its final return (the last 10%)."""
    run = next(r for r in used if (r.env_name, r.variant, r.seed, r.reward_norm) == (A, "ppo", 0, False))
    early = run.metrics["frames"] < 500
    run.metrics[METRIC] = np.where(early, 2 * run.metrics[METRIC], run.metrics[METRIC])
    finals, _ = tables.aggregate_scores([run, *[r for r in used if r is not run]], metric=METRIC, num_resamples=100)
    aucs, _ = tables.aggregate_scores([run, *[r for r in used if r is not run]], metric=METRIC, score="auc",
                                      num_resamples=100)
    key = lambda rows: {(r["reward_norm"], r["variant"]): r["iqm"] for r in rows}  # noqa: E731
    assert key(finals)[(False, "ppo")] == pytest.approx(1 / 18)  # unchanged
    assert key(aucs)[(False, "ppo")] != pytest.approx(1 / 18)


def test_aggregate_scores_rejects_unknown_score(used):
    with pytest.raises(ValueError, match="score must be 'final' or 'auc', got 'return'"):
        tables.aggregate_scores(used, metric=METRIC, score="return")


def test_aggregate_scores_leaves_out_constant_task(used):
    run = used[0]
    rows, notes = tables.aggregate_scores([run], metric=METRIC, num_resamples=10)
    assert rows == [] and notes == [f"aggregate (final return): {run.env_name} left out, all its runs have final "
                                    f"return {scores.run_scores(run, metric=METRIC)[0]}"]
    rows, notes = tables.aggregate_scores([run], metric=METRIC, score="auc", num_resamples=10)
    assert rows == [] and notes == [f"aggregate (AUC): {run.env_name} left out, all its runs have AUC "
                                    f"{scores.run_scores(run, metric=METRIC)[1]}"]


def test_aggregate_scores_uses_only_tasks_every_variant_has(used):
    """A sweep part done: att_ppo has no run on task B with reward_norm on, so that setting's aggregate is over A
    for every variant (the same scores as from A's runs alone), with a note; reward_norm off keeps both tasks."""
    part = [r for r in used if not (r.reward_norm and r.env_name == B and r.variant == "att_ppo")]
    rows, notes = tables.aggregate_scores(part, metric=METRIC, num_resamples=200)
    on = {r["variant"]: r for r in rows if r["reward_norm"]}
    assert sorted(on) == ["att_critic", "att_ppo", "ppo"] and {r["tasks"] for r in on.values()} == {A}
    assert notes == [f"aggregate (final return, reward_norm on): {B} left out, only ppo, att_critic of ppo, att_critic, att_ppo "
                     "have runs there"]
    alone, _ = tables.aggregate_scores([r for r in part if r.env_name == A], metric=METRIC, num_resamples=200)
    for r in alone:
        if r["reward_norm"]:
            assert on[r["variant"]]["iqm"] == pytest.approx(r["iqm"])
            assert on[r["variant"]]["n_runs"] == r["n_runs"]
    off = [r for r in rows if not r["reward_norm"]]
    assert off and all(r["n_tasks"] == 2 for r in off)


def test_group_curves_mean_and_se_per_frame(used):
    curves = tables.group_curves(used, metric=METRIC)
    frames, mean, se, n = curves[(False, A, "ppo")]
    valued = [k for k in range(TOTAL_FRAMES // FRAMES_PER_BATCH) if k not in (3, 8)]
    np.testing.assert_allclose(frames, [FRAMES_PER_BATCH * (k + 1) for k in valued])
    np.testing.assert_allclose(mean, 101 * frames / TOTAL_FRAMES)
    np.testing.assert_allclose(se, frames / TOTAL_FRAMES / math.sqrt(3))
    assert (n == 3).all()


def test_results_markdown_splits_by_reward_norm_and_lists_notes(used):
    rows = tables.summarise_groups(used, metric=METRIC, num_resamples=100)
    aggregate, _ = tables.aggregate_scores(used, metric=METRIC, num_resamples=100)
    aucs, _ = tables.aggregate_scores(used, metric=METRIC, score="auc", num_resamples=100)
    text = render.results_markdown(rows, aggregate + aucs, ["excluded (missing: no metrics.csv): X"], metric=METRIC,
                                   fraction=0.1, confidence=0.95, num_resamples=100)
    off, on = text.index("## reward_norm = off"), text.index("## reward_norm = on")
    assert off < on < text.index("## Notes")
    # per reward_norm: one row per task (2) and one row in each of the two aggregate tables
    assert text.count("| att_ppo |") == 8 and text.count("| att_critic |") == 8
    assert text.count("| variant | tasks | runs | IQM of final return [CI] |") == 2
    assert text.count("| variant | tasks | runs | IQM of AUC [CI] |") == 2
    assert text.index("IQM of AUC [CI]", off) < on  # each setting's own
    assert "- excluded (missing: no metrics.csv): X" in text
    assert f"| {A} | ppo | 3 | 98.48 ± 0.5629 |" in text


def test_summarise_groups_single_seed_has_no_interval(used):
    one = [r for r in used if r.env_name == A and not r.reward_norm and (r.variant == "ppo" or r.seed == 0)]
    rows = tables.summarise_groups(one, metric=METRIC, num_resamples=100)
    att = _row(rows, False, A, "att_ppo")
    assert att["n_seeds"] == 1 and att["final_diff"] == pytest.approx(0.975 * (106 - 101))
    assert math.isnan(att["final_diff_ci_low"]) and math.isnan(att["final_diff_ci_high"])
    assert att["auc_diff"] == pytest.approx(0.525 * (106 - 101)) and math.isnan(att["auc_diff_ci_low"])
    assert att["verdict"] == "no interval"
    assert math.isnan(att["final_se"])


def test_verdict_reads_the_interval_against_zero():
    assert scores.verdict(1.0, 2.0) == "helps"
    assert scores.verdict(-2.0, -1.0) == "hurts"
    assert scores.verdict(-1.0, 2.0) == scores.verdict(0.0, 1.0) == "cannot be told apart"
    assert scores.verdict(float("nan"), 1.0) == "no interval"
