"""comparisons.reach and the reach_table tool: how soon a variant's mean curve reaches the reference's final return."""
import math
from pathlib import Path

import numpy as np
import pytest

from torchrl_attention.experiments import comparisons
from torchrl_attention.experiments.run_folders import COMPLETE, Run
from torchrl_attention.experiments.tools import reach_table

FRAMES = np.arange(1.0, 11.0) * 100.0  # 10 iterations, 1,000 frames


def _run(task, variant, seed, curve, *, reward_norm=True, status=COMPLETE, fpb=100):
    metrics = {"frames": FRAMES, "train/episode_return": np.asarray(curve, dtype=float),
               "eval/episode_return": np.asarray(curve, dtype=float)[::-1].copy()}
    return Run(Path(f"{task}/{variant}/{reward_norm}/{fpb}/{seed}"), task, variant, seed, reward_norm, 1000, fpb,
               metrics=metrics, status=status)


RAMP = np.linspace(0.0, 9.0, 10)  # ppo: 0, 1, ..., 9; final return (last tenth) 9


def test_reach_known_answer_mean_curves_share_and_runs_within():
    att = [_run("A-v5", "att_ppo", 0, np.minimum(RAMP * 3, 9.0)), _run("A-v5", "att_ppo", 1, np.minimum(RAMP * 2, 9.0))]
    att.append(_run("A-v5", "att_ppo", 2, np.full(10, 99.0), status="partial"))  # not complete: left out
    ppo = [_run("A-v5", "ppo", s, RAMP) for s in range(2)]
    (row,) = comparisons.reach(att, ppo, metric="train/episode_return")
    # att's mean curve (min(3k, 9) + min(2k, 9)) / 2 first reaches 9 at k = 5 (600 frames); ppo's own at k = 9
    assert (row["task"], row["n"], row["ref_n"]) == ("A-v5", 2, 2)
    assert row["target"] == 9.0
    assert (row["frames"], row["ref_frames"]) == (1000.0 * 0.6, 1000.0)
    assert row["share"] == pytest.approx(0.6) and not row["within"]
    assert row["runs_within"] == 1  # seed 0 reaches 9 at 400 frames; seed 1 at 600
    # must differ: a looser share counts the task, a tighter one neither the task nor seed 0
    (loose,) = comparisons.reach(att, ppo, metric="train/episode_return", share=0.6)
    (tight,) = comparisons.reach(att, ppo, metric="train/episode_return", share=0.3)
    assert loose["within"] and (tight["within"], tight["runs_within"]) == (False, 0)
    # the share is of the frames the reference's own mean curve needs, not of its run: a level both
    # reach early, at the same iteration, is no gain
    early = np.minimum(RAMP * 3, 9.0)
    (same,) = comparisons.reach([_run("A-v5", "att_ppo", 0, early)], [_run("A-v5", "ppo", 0, early)],
                                metric="train/episode_return")
    assert (same["frames"], same["ref_frames"], same["share"], same["within"]) == (400.0, 400.0, 1.0, False)


def test_reach_never_reached_is_nan_and_a_task_one_side_lacks_is_skipped():
    att = [_run("A-v5", "att_ppo", 0, np.zeros(10)), _run("B-v5", "att_ppo", 0, RAMP)]
    (row,) = comparisons.reach(att, [_run("A-v5", "ppo", 0, RAMP)], metric="train/episode_return")
    assert row["task"] == "A-v5" and math.isnan(row["frames"]) and math.isnan(row["share"])
    assert not row["within"] and row["runs_within"] == 0


def test_reach_fraction_sets_the_level():
    att, ppo = [_run("A-v5", "att_ppo", 0, RAMP)], [_run("A-v5", "ppo", 0, RAMP)]
    (tenth,) = comparisons.reach(att, ppo, metric="train/episode_return")
    (half,) = comparisons.reach(att, ppo, metric="train/episode_return", fraction=0.5)
    assert tenth["target"] == 9.0 and half["target"] == pytest.approx(np.mean([5, 6, 7, 8, 9]))
    assert half["frames"] == 800.0  # the ramp first reaches 7 at its 8th row


def test_reach_bad_share_raises():
    with pytest.raises(ValueError, match="share must lie in"):
        comparisons.reach([], [], share=0.0)


def _runs():
    runs = []
    for rn in (True, False):
        runs += [_run("A-v5", "att_ppo", s, np.minimum(RAMP * 3, 9.0), reward_norm=rn) for s in range(2)]
        runs += [_run("A-v5", "ppo", s, RAMP, reward_norm=rn) for s in range(2)]
    runs += [_run("A-v5", "ppo", 0, np.full(10, 50.0), fpb=50)]  # another ratio: apart with --by-ratio
    return runs


def test_reach_table_writes_a_section_per_reward_setting(tmp_path, monkeypatch):
    one_ratio = [r for r in _runs() if r.frames_per_batch == 100] + [Run(Path("unreadable"))]  # no config: skipped
    monkeypatch.setattr(reach_table.run_folders, "load_runs", lambda dirs: one_ratio)
    reach_table.main(["x", "--out", str(tmp_path)])
    text = (tmp_path / "reach.md").read_text()
    assert text.index("## reward_norm on") < text.index("## reward_norm off")
    assert text.count("att_ppo's mean curve reaches ppo's final return in 0.5 of ppo's frames or fewer on 1 of 1") == 2
    assert "| A-v5 | 2 vs 2 | 9 | 400 | 1,000 | 0.40 | 2 of 2 |" in text
    csv = (tmp_path / "reach.csv").read_text().splitlines()
    assert csv[0].startswith("reward_norm,task,n,ref_n,target,frames,ref_frames") and len(csv) == 3
    # must differ: --share and --metric change what is counted
    reach_table.main(["x", "--share", "0.3", "--out", str(tmp_path / "tight")])
    assert "on 0 of 1 tasks" in (tmp_path / "tight" / "reach.md").read_text()
    reach_table.main(["x", "--metric", "eval/episode_return", "--out", str(tmp_path / "eval")])
    assert "| A-v5 | 2 vs 2 | 0 | 100 | 100 | 1.00 |" in (tmp_path / "eval" / "reach.md").read_text()


def test_reach_table_by_ratio_keeps_the_ratios_apart(tmp_path, monkeypatch):
    monkeypatch.setattr(reach_table.run_folders, "load_runs", lambda dirs: _runs())
    with pytest.raises(SystemExit, match="groups mix frames_per_batch values .*pass --by-ratio"):
        reach_table.main(["x", "--out", str(tmp_path)])
    reach_table.main(["x", "--by-ratio", "--variant", "att_ppo@100", "--reference-variant", "ppo@50",
                      "--out", str(tmp_path)])
    text = (tmp_path / "reach.md").read_text()
    assert "| A-v5 | 2 vs 1 | 50 | never | 100 | – | 0 of 2 |" in text and "## reward_norm off" not in text


def test_reach_table_refuses_when_no_task_has_both_and_a_bad_share(tmp_path, monkeypatch):
    monkeypatch.setattr(reach_table.run_folders, "load_runs", lambda dirs: [_run("A-v5", "ppo", 0, RAMP)])
    with pytest.raises(SystemExit, match="no task has complete runs of both att_ppo and ppo"):
        reach_table.main(["x", "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        reach_table.main(["x", "--share", "1.5", "--out", str(tmp_path)])
