"""scripts/compare_runs.py: a sweep against reference runs of the same variant, task by task."""
import shutil
from pathlib import Path

import pytest

from fake_sweep import write_config, write_metrics
from torchrl_attention.experiments.run_folders import load_runs
from torchrl_attention.experiments.tools import compare_runs

ROOT = Path(__file__).resolve().parents[1]
AUC = 0.525  # fake_sweep's curve of level c over 20 rows: AUC 0.525 c (final return 0.975 c)




def _run(run_dir, *, env_name, seed, level, variant="att_ppo", reward_norm=True, final=True, **config):
    write_config(run_dir, env_name=env_name, variant=variant, seed=seed, reward_norm=reward_norm, **config)
    write_metrics(run_dir, level, num_rows=20)
    if final:
        (run_dir / "final_eval.json").write_text("{}")


def test_compare_runs_scores_each_task_on_shared_seeds_and_writes_md_and_csv(tmp_path):
    sweep, ref, out = tmp_path / "sweep", tmp_path / "ref", tmp_path / "out"
    for s in range(3):
        _run(sweep / f"a{s}", env_name="A-v5", seed=s, level=100 + s)  # level ~ the reference's
        _run(ref / f"a{s}", env_name="A-v5", seed=s, level=100 + 2 * s)
        _run(sweep / f"b{s}", env_name="B-v5", seed=s, level=10.0)  # far below the reference
        _run(ref / f"b{s}", env_name="B-v5", seed=s, level=50.0 + s)
    _run(ref / "a3", env_name="A-v5", seed=3, level=9999)  # a seed the sweep lacks: left out
    _run(ref / "other", env_name="A-v5", seed=0, level=9999, variant="ppo")  # another variant
    _run(ref / "raw", env_name="A-v5", seed=1, level=9999, reward_norm=False)  # another setting
    _run(sweep / "partial", env_name="A-v5", seed=4, level=9999, final=False)  # not complete
    compare_runs.main([str(sweep), "--reference", str(ref), "--out", str(out), "--label", "new"])
    sides = [[r for r in load_runs([d]) if r.variant == "att_ppo" and r.reward_norm] for d in (sweep, ref)]
    rows = {r["task"]: r for r in compare_runs.compare(*sides, metric="train/episode_return")}
    a, b = rows["A-v5"], rows["B-v5"]
    assert a["seeds"] == "0 1 2"
    assert a["auc"] == pytest.approx(AUC * 101) and a["ref_auc"] == pytest.approx(AUC * 102)
    assert a["auc_diff"] == pytest.approx(-AUC) and a["verdict"] == "cannot be told apart" and a["inside"]
    assert b["verdict"] == "hurts" and not b["inside"] and b["auc_diff"] == pytest.approx(AUC * (10 - 51))
    text = (out / "compare.md").read_text()
    assert "| new AUC |" in text and "| A-v5 | 0 1 2 |" in text and "| hurts |" in text
    assert (out / "compare.csv").read_text().startswith("task,seeds,")
    assert (out / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_runs_one_seed_gives_no_interval(tmp_path):
    _run(tmp_path / "s" / "0", env_name="A-v5", seed=0, level=10.0)
    _run(tmp_path / "r" / "0", env_name="A-v5", seed=0, level=20.0)
    (row,) = compare_runs.compare(load_runs([tmp_path / "s"]), load_runs([tmp_path / "r"]), metric="train/episode_return")
    assert row["verdict"] == "no interval" and row["inside"] is None
    assert row["auc_diff"] == pytest.approx(-10 * AUC)


def test_compare_runs_without_common_seeds_stops_with_a_message(tmp_path):
    _run(tmp_path / "s" / "0", env_name="A-v5", seed=0, level=10.0)
    _run(tmp_path / "r" / "1", env_name="A-v5", seed=1, level=20.0)
    with pytest.raises(SystemExit, match="no task has complete runs on both sides"):
        compare_runs.main([str(tmp_path / "s"), "--reference", str(tmp_path / "r"), "--out", str(tmp_path / "o")])


def test_compare_runs_paired_resamples_the_per_seed_differences(tmp_path):
    """Seeds that move both sides alike (levels 100, 300, 500 and each +5): the unpaired interval spans the
    seeds' spread and cannot tell the sides apart; the paired one is the constant difference itself."""
    for s in range(3):
        _run(tmp_path / "s" / f"{s}", env_name="A-v5", seed=s, level=100.0 + 200 * s + 5)
        _run(tmp_path / "r" / f"{s}", env_name="A-v5", seed=s, level=100.0 + 200 * s)
    sides = load_runs([tmp_path / "s"]), load_runs([tmp_path / "r"])
    (unpaired,) = compare_runs.compare(*sides, metric="train/episode_return")
    (paired,) = compare_runs.compare(*sides, metric="train/episode_return", paired=True)
    assert unpaired["auc_diff"] == pytest.approx(paired["auc_diff"]) == pytest.approx(5 * AUC)
    assert unpaired["verdict"] == "cannot be told apart"
    assert paired["auc_diff_low"] == pytest.approx(5 * AUC) and paired["auc_diff_high"] == pytest.approx(5 * AUC)
    assert paired["verdict"] != "cannot be told apart"
    assert paired["auc_diff_share"] == pytest.approx(5 / 300) and "auc_diff_share" not in unpaired
    out = tmp_path / "out"
    compare_runs.main([str(tmp_path / "s"), "--reference", str(tmp_path / "r"), "--out", str(out), "--paired"])
    assert "auc_diff_share" in (out / "compare.csv").read_text().splitlines()[0]


def test_compare_runs_refuses_a_side_that_mixes_two_ratios(tmp_path):
    # seed 0 at two ratios: scored by seed, one would silently stand for the other
    _run(tmp_path / "s" / "0", env_name="A-v5", seed=0, level=10.0)
    _run(tmp_path / "s" / "0b", env_name="A-v5", seed=0, level=99.0, frames_per_batch=25)
    _run(tmp_path / "r" / "0", env_name="A-v5", seed=0, level=20.0)
    args = [str(tmp_path / "s"), "--reference", str(tmp_path / "r"), "--out", str(tmp_path / "o")]
    with pytest.raises(SystemExit, match="compare_runs: 1 groups mix frames_per_batch values"):
        compare_runs.main(args)
    shutil.rmtree(tmp_path / "s" / "0b")
    compare_runs.main(args)  # one ratio a side: compared
    assert (tmp_path / "o" / "compare.md").exists()
