"""verdict_tables: a verdict table (plot_curves' results.csv) read back, and the ratio its runs were made at."""
import pytest

from torchrl_attention.experiments import verdict_tables

FIELDS = ",".join(verdict_tables.VERDICT_COLUMNS)


def test_read_verdict_rows_keeps_the_pair_asked_for_by_reward_setting_and_task(tmp_path):
    path = tmp_path / "results.csv"
    path.write_text(f"{FIELDS}\nTrue,Hopper-v5,ppo,,,,,\nTrue,Hopper-v5,att_ppo,ppo,-12.5,-40,3,cannot be told apart\n"
                    "False,Hopper-v5,att_ppo,ppo,99,1,200,helps\nTrue,Hopper-v5,att_critic,ppo,5,1,9,helps\n")
    rows = verdict_tables.read_verdict_rows(path)
    assert set(rows) == {(True, "Hopper-v5"), (False, "Hopper-v5")}
    assert rows[(False, "Hopper-v5")]["auc_diff"] == "99" and rows[(True, "Hopper-v5")]["variant"] == "att_ppo"
    other = verdict_tables.read_verdict_rows(path, variant="att_critic")
    assert set(other) == {(True, "Hopper-v5")} and other[(True, "Hopper-v5")]["verdict"] == "helps"


@pytest.mark.parametrize("text, message", [
    ("reward_norm,env_name\nTrue,Hopper-v5\n", r"is no verdict table .*lacks the column\(s\) \['variant'"),
    (f"{FIELDS}\nTrue,Hopper-v5,att_ppo@100,ppo@100,1,0,2,helps\n", "has no row of att_ppo against ppo"),
    (f"{FIELDS}\ntrue,Hopper-v5,att_ppo,ppo,1,0,2,helps\n", "reward_norm must be True or False, got 'true'"),
])
def test_read_verdict_rows_refuses_what_is_no_verdict_table(tmp_path, text, message):
    path = tmp_path / "results.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        verdict_tables.read_verdict_rows(path)


def test_verdict_ratios_reads_the_used_runs_configs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results.csv").write_text(FIELDS + "\n")
    assert verdict_tables.verdict_ratios(tmp_path / "results.csv") is None  # no runs.csv
    listing = ["path,used"]
    for name, fpb, used in (("a", 50, True), ("b", 500, True), ("c", 100, False)):
        (tmp_path / name / ".hydra").mkdir(parents=True)
        (tmp_path / name / ".hydra" / "config.yaml").write_text(
            f"env:\n  name: Hopper-v5\nvariant:\n  name: ppo\nseed: 0\nreward_norm: true\ntotal_frames: 100\n"
            f"frames_per_batch: {fpb}\n")
        listing.append(f"{name},{used}")
    listing.append("gone,True")  # a run folder not here: left out
    (tmp_path / "runs.csv").write_text("\n".join(listing) + "\n")
    assert verdict_tables.verdict_ratios(tmp_path / "results.csv") == {50, 500}


def test_check_ratio_notes_what_it_cannot_check_and_refuses_another_ratio(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results.csv").write_text(FIELDS + "\n")
    assert "cannot check that" in verdict_tables.check_ratio(tmp_path / "results.csv", 500)
    (tmp_path / "a" / ".hydra").mkdir(parents=True)
    (tmp_path / "a" / ".hydra" / "config.yaml").write_text(
        "env:\n  name: Hopper-v5\nvariant:\n  name: ppo\nseed: 0\nreward_norm: true\ntotal_frames: 100\n"
        "frames_per_batch: 500\n")
    (tmp_path / "runs.csv").write_text("path,used\na,True\n")
    assert verdict_tables.check_ratio(tmp_path / "results.csv", 500) is None
    with pytest.raises(ValueError, match=r"were made at frames_per_batch \[500\], not 2000"):
        verdict_tables.check_ratio(tmp_path / "results.csv", 2000)
