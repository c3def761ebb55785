"""experiments.sweeps: a preset's runs, the copy of finished runs' small files, per-run costs."""

import json

import pytest

from configs import CONF
from fake_sweep import MISSING, PARTIAL, make_sweep, write_config, write_metrics
from torchrl_attention.experiments import run_folders
from torchrl_attention.experiments.render import costs_markdown
from torchrl_attention.experiments.sweeps import (
    SMALL_FILES,
    collect_runs,
    expected_status,
    preset_runs,
    run_costs,
)
from torchrl_attention.training.machine import read_machines, record_machine


def test_preset_runs_thesis9_is_the_225_runs_of_its_five_cells():
    runs = preset_runs("thesis9", config_dir=CONF)
    assert len(runs) == 225 and len(set(runs)) == 225
    cells = {(v, n) for _, v, n, _ in runs}
    assert cells == {("ppo", True), ("att_critic", True), ("att_ppo", True), ("ppo", False), ("att_ppo", False)}
    assert {s for *_, s in runs} == set(range(5))
    assert len({e for e, *_ in runs}) == 9 and ("Humanoid-v5", "att_ppo", False, 4) in runs


def test_preset_runs_quick_crosses_variant_and_reward_norm():
    runs = preset_runs("quick", config_dir=CONF)
    assert len(runs) == 36
    assert ("InvertedPendulum-v5", "att_critic", False, 2) in runs  # quick has att_critic without reward_norm


def test_preset_runs_rejects_an_unknown_preset():
    with pytest.raises(ValueError, match="experiment 'nope'"):
        preset_runs("nope", config_dir=CONF)
    with pytest.raises(ValueError, match="experiment must be"):
        preset_runs("", config_dir=CONF)


def test_collect_runs_copies_finished_runs_small_files_only(tmp_path):
    make_sweep(tmp_path)
    sweep = tmp_path / "multirun"
    failed = sweep / "failed_run"
    write_config(failed, env_name="HalfCheetah-v5", variant="ppo", seed=7, reward_norm=False)
    write_metrics(failed, 1.0, num_rows=3)
    (failed / run_folders.FAILED_FILE).write_text(json.dumps({"error": "RuntimeError: boom"}))
    for run_dir in run_folders.find_run_dirs([sweep]):  # what must stay behind, and the overrides that go
        (run_dir / ".hydra" / "overrides.yaml").write_text("- seed=0\n")
        (run_dir / "checkpoints" / "checkpoint-1").mkdir(parents=True)
        (run_dir / "checkpoints" / "checkpoint-1" / "manifest.json").write_text("{}")
        (run_dir / "train.log").write_text("log\n")
        record_machine(run_dir, {"cpu_model": "A"})  # machine.json goes with the results
    copy = tmp_path / "docs" / "runs"
    written = collect_runs(sweep, copy)
    statuses = {r.path.name: r.status for r in run_folders.load_runs([sweep])}
    finished = sorted(n for n, s in statuses.items() if s in (run_folders.COMPLETE, run_folders.FAILED))
    assert sorted(p.name for p in written) == finished and len(finished) == 36 - 2 + 1  # less missing, partial
    copied = run_folders.load_runs([copy])
    assert {(r.env_name, r.variant, r.reward_norm, r.seed) for r in copied}.isdisjoint({MISSING, PARTIAL})
    assert sum(r.status == run_folders.FAILED for r in copied) == 1
    files = {p.relative_to(copy).as_posix().split("/", 1)[1] for p in copy.rglob("*") if p.is_file()}
    assert files == set(SMALL_FILES)  # no checkpoint, no log
    assert (copy / "failed_run" / run_folders.FAILED_FILE).is_file()
    assert all(read_machines(p) == [{"cpu_model": "A"}] for p in written)
    for run in copied:  # the copies read as their originals did
        assert run.status == statuses[run.path.name]
    assert collect_runs(sweep, copy) == [copy / "failed_run"]  # again: only the failed copy is replaced


def test_collect_runs_keeps_a_complete_copy_as_it_is(tmp_path):
    # a resumed sweep rewrites a skipped run's overrides; the committed copy keeps where it was made
    make_sweep(tmp_path)
    sweep, copy = tmp_path / "multirun", tmp_path / "copy"
    collect_runs(sweep, copy)
    run = next(r for r in run_folders.load_runs([sweep]) if r.status == run_folders.COMPLETE)
    overrides = run.path / ".hydra" / "overrides.yaml"
    overrides.parent.mkdir(parents=True, exist_ok=True)
    overrides.write_text("- experiment=resumed\n")
    target = copy / run.path.relative_to(sweep.resolve())
    assert collect_runs(sweep, copy) == []
    assert not (target / ".hydra" / "overrides.yaml").exists()
    (target / "final_eval.json").unlink()  # no longer complete: copied again
    assert collect_runs(sweep, copy) == [target]
    assert (target / ".hydra" / "overrides.yaml").read_text() == "- experiment=resumed\n"


def test_collect_runs_rejects_a_destination_inside_the_source(tmp_path):
    (tmp_path / "sweep").mkdir()
    with pytest.raises(ValueError, match="destination"):
        collect_runs(tmp_path / "sweep", tmp_path / "sweep" / "copy")
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="source must be a folder"):
        collect_runs(tmp_path / "file", tmp_path / "copy")


def test_run_costs_sums_the_complete_runs_wall_time(tmp_path):
    make_sweep(tmp_path)  # every complete fake run ends at time/wall_s = 2.0
    rows = run_costs(run_folders.load_runs([tmp_path / "multirun"]))
    *groups, total = rows
    assert len(groups) == 12
    assert total["env_name"] == "all" and total["runs"] == 34 and total["total_s"] == pytest.approx(68.0)
    by_key = {(r["env_name"], r["variant"], r["reward_norm"]): r for r in groups}
    missing_group = by_key[MISSING[:3]]
    assert missing_group["runs"] == 2 and missing_group["mean_s"] == pytest.approx(2.0)
    assert by_key[PARTIAL[:3]]["runs"] == 2  # the partial run is not counted
    assert all(r["min_s"] == pytest.approx(2.0) == r["max_s"] for r in groups)


def test_expected_status_counts_and_lists_every_run_not_complete(tmp_path):
    combos = make_sweep(tmp_path)
    runs = run_folders.load_runs([tmp_path / "multirun"])
    later = ("Hopper-v5", "ppo", True, 0)  # expected, never started
    header, notes = expected_status(runs, [*combos, later], preset="demo")
    assert header[0].startswith("**34 of 37 runs of `experiment=demo` complete** (2 partial or unfinished, "
                                "0 failed, 1 not started)")
    e, v, n, s = MISSING  # a folder with a config and nothing else: started, nothing logged
    assert f"not complete: {e} / {v} / reward_norm={n}: seed {s} started, nothing logged" in notes
    e, v, n, s = PARTIAL
    assert f"not complete: {e} / {v} / reward_norm={n}: seed {s} partial" in notes
    assert "not complete: Hopper-v5 / ppo / reward_norm=True: seed 0 not started" in notes
    assert len(notes) == 3
    header, notes = expected_status(runs, combos[:6], preset="demo")  # the rest: found, not expected
    assert header[0].startswith("**6 of 6 runs")
    assert len(notes) == 30 and all(n.startswith("found, not in `experiment=demo`") for n in notes)
    with pytest.raises(ValueError, match="expected"):
        expected_status(runs, [], preset="demo")


def test_costs_markdown_minutes_per_run_and_total():
    rows = [{"env_name": "Hopper-v5", "variant": "ppo", "reward_norm": True, "runs": 2, "mean_s": 600.0,
             "min_s": 540.0, "max_s": 660.0, "total_s": 1200.0},
            {"env_name": "all", "variant": None, "reward_norm": None, "runs": 2, "mean_s": None, "min_s": None,
             "max_s": None, "total_s": 7200.0}]
    lines = costs_markdown(rows)
    assert "| Hopper-v5 | ppo | on | 2 | 10.0 | 9.0–11.0 |" in lines
    assert "| all | | | 2 | | total 2.0 h |" in lines


def test_collect_runs_script_copies_and_counts(tmp_path, capsys):
    from torchrl_attention.experiments.tools import collect_runs as script
    make_sweep(tmp_path)
    script.main([str(tmp_path / "multirun"), str(tmp_path / "copy")])
    assert "copied 34 finished runs" in capsys.readouterr().out
    assert len(run_folders.find_run_dirs([tmp_path / "copy"])) == 34
