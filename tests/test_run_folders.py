import json

import pytest

from fake_sweep import FRAMES_PER_BATCH, MISSING, PARTIAL, config_only_run, level, make_sweep, write_metrics
from torchrl_attention.experiments import run_folders


def test_find_run_dirs_walks_nested_dirs_for_hydra_config(tmp_path):
    config_only_run(tmp_path, "a/0")
    config_only_run(tmp_path, "b/deep/1")
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "metrics.csv").write_text("frames\n1\n")  # no config: not a run
    found = run_folders.find_run_dirs([tmp_path, tmp_path / "a"])
    assert [p.relative_to(tmp_path.resolve()).as_posix() for p in found] == ["a/0", "b/deep/1"]


def test_find_run_dirs_bad_input_raises(tmp_path):
    with pytest.raises(ValueError, match="sweep_dirs"):
        run_folders.find_run_dirs([tmp_path / "nope"])
    with pytest.raises(ValueError, match="sweep_dirs"):
        run_folders.find_run_dirs(tmp_path)


def test_read_run_complete_reads_config_fields(tmp_path):
    run_dir = config_only_run(tmp_path, env_name="HalfCheetah-v5", variant="att_ppo", seed=4, reward_norm=True)
    write_metrics(run_dir, 10.0)
    (run_dir / "final_eval.json").write_text(json.dumps({"eval/episode_return": 3.0}))
    run = run_folders.read_run(run_dir)
    assert run.status == run_folders.COMPLETE and run.problems == ()
    assert (run.env_name, run.variant, run.seed, run.reward_norm) == ("HalfCheetah-v5", "att_ppo", 4, True)
    assert run.num_rows == run.expected_rows == 20
    assert run.final_eval == {"eval/episode_return": 3.0}
    assert run.metrics["frames"][-1] == 20 * FRAMES_PER_BATCH


def test_read_run_statuses_of_unfinished_runs(tmp_path):
    missing = config_only_run(tmp_path, "missing")
    partial = config_only_run(tmp_path, "partial")
    write_metrics(partial, 10.0, num_rows=7)
    no_final = config_only_run(tmp_path, "no_final")
    write_metrics(no_final, 10.0)
    header_only = config_only_run(tmp_path, "header_only")
    (header_only / "metrics.csv").write_text("iteration,frames\n")
    assert run_folders.read_run(missing).status == run_folders.MISSING
    assert "no metrics.csv" in run_folders.read_run(missing).problems
    assert run_folders.read_run(partial).status == run_folders.PARTIAL
    assert "7/20 rows" in run_folders.read_run(partial).problems
    assert run_folders.read_run(no_final).status == run_folders.NO_FINAL_EVAL
    assert run_folders.read_run(header_only).status == run_folders.MISSING


def test_read_run_invalid_config_does_not_raise(tmp_path):
    run_dir = tmp_path / "bad"
    (run_dir / ".hydra").mkdir(parents=True)
    (run_dir / ".hydra" / "config.yaml").write_text("env:\n  name: X\nvariant:\n  name: ppo\nseed: 0\n"
                                                     "reward_norm: maybe\ntotal_frames: 10\n")
    run = run_folders.read_run(run_dir)
    assert run.status == run_folders.INVALID
    assert "config key frames_per_batch missing" in run.problems
    assert any("reward_norm is not a bool" in p for p in run.problems)
    (run_dir / ".hydra" / "config.yaml").write_text("env: [unclosed\n")
    assert run_folders.read_run(run_dir).status == run_folders.INVALID


def test_load_runs_identifies_runs_by_config_not_dir_names(tmp_path):
    combos = make_sweep(tmp_path)
    runs = run_folders.load_runs([tmp_path])
    assert len(runs) == len(combos) == 36
    by_key = {(r.env_name, r.variant, r.reward_norm, r.seed): r for r in runs}
    assert set(by_key) == set(combos)
    run = by_key[("HalfCheetah-v5", "att_ppo", True, 2)]
    assert run.final_eval == {"eval/episode_return": level("HalfCheetah-v5", "att_ppo", 2, True)}
    assert by_key[MISSING].status == run_folders.MISSING
    assert by_key[PARTIAL].status == run_folders.PARTIAL


def test_select_runs_excludes_and_reports_missing_and_partial(tmp_path):
    make_sweep(tmp_path)
    runs = run_folders.load_runs([tmp_path])
    used, notes = run_folders.select_runs(runs, metric="train/episode_return")
    assert len(used) == 34
    assert len(notes) == 2
    assert any(n.startswith("excluded (missing") and "att_ppo / seed=2 / reward_norm=False" in n for n in notes)
    assert any(n.startswith("excluded (partial") and "5/20 rows" in n for n in notes)
    used, notes = run_folders.select_runs(runs, metric="train/episode_return", include_partial=True)
    assert len(used) == 35
    assert any(n.startswith("used (partial") for n in notes)


def test_select_runs_reports_duplicates_and_absent_metric(tmp_path):
    for name in ("first", "second"):
        write_metrics(config_only_run(tmp_path, name), 1.0)
    no_values = config_only_run(tmp_path, "no_values", seed=1)
    (no_values / "metrics.csv").write_text("iteration,frames,train/episode_return\n" +
                                           "".join(f"{k},{50 * (k + 1)},\n" for k in range(20)))
    used, notes = run_folders.select_runs(run_folders.load_runs([tmp_path]), metric="train/episode_return")
    assert [r.path.name for r in used] == ["first"]
    assert any("duplicate of" in n and "second" in n for n in notes)
    assert any("no value of train/episode_return" in n for n in notes)


def test_run_paths_are_shown_relative_to_the_working_directory(tmp_path, monkeypatch):
    make_sweep(tmp_path)
    monkeypatch.chdir(tmp_path)
    runs = run_folders.load_runs([tmp_path])
    assert runs and all(not run.display_path.startswith("/") for run in runs)
    assert all(f"({run.display_path})" in run.describe() for run in runs)
    monkeypatch.chdir(tmp_path.parent.parent)  # above the sweep: still relative
    assert not run_folders.load_runs([tmp_path])[0].display_path.startswith("/")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # not below the working directory: absolute
    assert run_folders.load_runs([tmp_path])[0].display_path.startswith("/")


def test_read_run_failed_json_is_failed_with_its_error(tmp_path):
    run_dir = config_only_run(tmp_path)
    write_metrics(run_dir, 10.0, num_rows=20)  # every row logged, then it failed
    (run_dir / run_folders.FAILED_FILE).write_text(json.dumps({"error": "RuntimeError: simulator exploded"}))
    run = run_folders.read_run(run_dir)
    assert run.status == run_folders.FAILED
    assert run.problems[0] == "RuntimeError: simulator exploded"
    (run_dir / run_folders.FAILED_FILE).write_text("{not json")
    assert run_folders.read_run(run_dir).problems[0] == "failed.json unreadable"


def test_select_runs_lists_failed_runs_and_never_uses_them(tmp_path):
    good, bad = config_only_run(tmp_path, "good"), config_only_run(tmp_path, "bad", seed=1)
    write_metrics(good, 1.0)
    (good / "final_eval.json").write_text(json.dumps({"eval/episode_return": 1.0}))
    write_metrics(bad, 1.0, num_rows=4)
    (bad / run_folders.FAILED_FILE).write_text(json.dumps({"error": "ValueError: boom"}))
    for include_partial in (False, True):
        used, notes = run_folders.select_runs(run_folders.load_runs([tmp_path]), metric="train/episode_return",
                                        include_partial=include_partial)
        assert [r.path.name for r in used] == ["good"]
        assert notes == [f"excluded (failed: ValueError: boom; no final_eval.json; 4/20 rows): "
                         f"InvertedPendulum-v5 / ppo / seed=1 / reward_norm=False ({bad.resolve()})"]


def test_cell_of_is_the_cell_override_or_the_variant(tmp_path):
    run_dir = config_only_run(tmp_path, "a", variant="att_ppo")
    assert run_folders.cell_of(run_folders.read_run(run_dir)) == "att_ppo"
    (run_dir / ".hydra" / "overrides.yaml").write_text("[seed=0, cell=att_ppo_rn_learned, env=hopper]")
    assert run_folders.cell_of(run_folders.read_run(run_dir)) == "att_ppo_rn_learned"
