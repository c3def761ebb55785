"""experiments/render.py: the tables' Markdown, apart from their data."""

import math

from torchrl_attention.experiments import render
from torchrl_attention.experiments.grid_map import TemperatureGrid
from torchrl_attention.experiments.run_folders import PARTIAL

NAN = float("nan")


def _screen_row(design, task, verdict, diff=-12.5):
    row = {"design": design, "task": task, "seeds": "0 1", "auc": 812.0, "auc_se": 3.25, "final_beta": 7.5,
           "vs_corner_diff": None}
    for side in ("vs_baseline", "vs_pair"):
        row.update({f"{side}_diff": diff, f"{side}_low": diff - 5, f"{side}_high": diff + 5,
                    f"{side}_verdict": verdict})
    return row


def test_compare_markdown_one_row_per_task_with_its_labels():
    row = {"task": "A-v5", "seeds": "0 1", "auc": 1234.5, "auc_se": 12.345, "ref_auc": 1000.0, "ref_auc_se": 1.0,
           "ref_auc_low": 990.0, "ref_auc_high": 1010.0, "inside": False, "auc_diff": 234.5, "auc_diff_low": 100.0,
           "auc_diff_high": 300.0, "verdict": "helps", "final": 1.0, "ref_final": 2.0, "final_diff": -1.0,
           "final_diff_low": -2.0, "final_diff_high": 0.5}
    lines = render.compare_markdown([row], "new", "old").splitlines()
    assert lines[0].startswith("| task | seeds | new AUC | old AUC [95% CI of its mean] |")
    assert lines[2] == ("| A-v5 | 0 1 | 1234 ± 12.3 | 1000 ± 1 [990, 1010] | no | 234 [100, 300] | helps | 1 | 2 "
                        "| -1 [-2, 0.5] |")


def test_screen_markdown_bolds_verdicts_and_counts_them_per_design():
    rows = [_screen_row("learned", "A-v5", "hurts"), _screen_row("learned", "B-v5", "cannot be told apart", 2.0)]
    text = render.screen_markdown(rows, baseline="ppo")
    assert "| **−12.5** [−17.5, −7.5] |" in text and "| +2 [−3, 7] |" in text
    assert "| learned | 2 | 0 | 1 | 1 | 0 | 1 |" in text
    assert render.tally(rows, "vs_pair")["learned"]["hurts"] == 1


def test_signals_markdown_bold_where_the_interval_excludes_zero_dash_for_nan():
    row = {"task": "A-v5", "n": 3, "ref_n": 3, "auc": 5.0, "ref_auc": 4.0, "auc_diff": 1.0, "auc_low": 0.5,
           "auc_high": 1.5, "c": NAN, "ref_c": 1.0, "c_diff": NAN, "c_low": NAN, "c_high": NAN}
    line = render.signals_markdown([row], ["c"], "att_ppo", "ppo").splitlines()[2]
    assert line == "| A-v5 | 3 vs 3 | **1 [0.5, 1.5]** | – vs 1: – (no interval) |"


def test_ablation_markdown_lists_runs_not_complete(make_run):
    row = {"cell": "obs_clip=10", "variant": "ppo", "n_seeds": 2, "seeds": "0 1", "auc_mean": 812.4, "auc_se": 3.6,
           "final_mean": 900.0, "final_se": NAN, "g": 0.01234, "s": NAN}
    text = render.ablation_markdown([row], [make_run([1.0], status=PARTIAL)], metric="m", fraction=0.1,
                                    extra=("g", "g", "s", "s"))
    assert "| obs_clip=10 | ppo | 2 (0 1) | 812 ± 4 | 900 | 0.0123 / 0.0123 |  |" in text
    assert "Not scored (not complete): `runs/A-v5/ppo/0` (partial)" in text


def test_grid_labels_and_the_one_seed_rule_in_a_cell_with_two_seeds():
    assert render.cell_label(8123.4, 56.78, 3) == "8123 ± 56.78 (n=3)"
    assert render.cell_label(12.5, NAN, 1) == "12.5 (n=1)" and render.cell_label(NAN, NAN, 0) == "missing"
    no_interval = {"auc_diff": -12.5, "auc_diff_ci_low": NAN, "auc_diff_ci_high": NAN, "verdict": "no interval"}
    assert render.difference_label(no_interval, 2) == "−12.5 (n=2, no interval)"  # a one-seed baseline
    assert render.difference_label({"auc_diff": None}, 2) == "no baseline"


def test_grid_markdown_partial_map_lists_its_missing_pairs():
    rows = [{"n_seeds": n, "auc_mean": m, "auc_se": NAN, "final_mean": m, "final_se": NAN} for n, m in ((1, 5.0), (0, NAN))]
    grid = TemperatureGrid(rows=rows, scores={}, missing=[(30.0, 3.0, 0)], notes=["missing: a pair"], complete=1,
                           expected=2, beta_ret=(10.0, 30.0), beta_critic=(3.0,), seeds=(0,), env_name="Hopper-v5",
                           variant="att_ppo", reward_norm=False)
    differences = [{"auc_diff": 1.0, "auc_diff_ci_low": NAN, "auc_diff_ci_high": NAN, "verdict": "no interval"},
                   dict.fromkeys(("auc_diff", "auc_diff_ci_low", "auc_diff_ci_high", "verdict"))]
    baseline = {"variant": "ppo", "n_seeds": 2, "seeds": "0 1", "auc_mean": 4.0, "auc_se": 1.0, "final_mean": 4.0,
                "final_se": 1.0}
    text = render.grid_markdown(grid, baseline, [], metric="m", fraction=0.1, source="runs", differences=differences)
    assert text.startswith("# Temperature map: att_ppo on Hopper-v5, reward_norm off\n\n**1 of 2 runs complete**: "
                           "the grid is partial, 1 (cell, seed) pairs are missing")
    assert "| 3 | +1 (n=1, no interval) | missing |" in text and "Cells by verdict: 1 no interval." in text
    assert "- missing: a pair" in text and not math.isnan(baseline["auc_mean"])
