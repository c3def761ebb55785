"""experiments.critics and the critic_table tool: the attention critic against the MLP, held out."""
import csv
import math
from pathlib import Path

import numpy as np
import pytest

from torchrl_attention.experiments import critics, verdict_tables
from torchrl_attention.experiments.groups import by_ratio
from torchrl_attention.experiments.run_folders import Run
from torchrl_attention.experiments.tools import critic_table


def _run(variant, seed, own, shadow, *, env="Hopper-v5", fpb=100, suffix="_mc", own_vt=None, shadow_vt=None):
    frames = fpb * np.arange(1.0, len(own) + 1)
    metrics = {"frames": frames, f"critic/explained_variance{suffix}": np.array(own, dtype=float),
               f"shadow/explained_variance{suffix}": np.array(shadow, dtype=float)}
    if suffix:  # the value targets' columns: given, or the same as the Monte Carlo ones
        metrics |= {"critic/explained_variance": np.array(own if own_vt is None else own_vt, dtype=float),
                    "shadow/explained_variance": np.array(shadow if shadow_vt is None else shadow_vt, dtype=float)}
    return Run(Path(f"{env}/{variant}/{fpb}/{seed}"), env, variant, seed, True, fpb * len(own), fpb,
               metrics=metrics, status="complete")


def test_the_gap_is_attention_minus_mlp_whichever_critic_is_the_shadow():
    runs = [_run("ppo", 0, [0.5, 0.5, 0.5], [0.9, 0.1, 0.8]),      # MLP own, attention shadow: +0.4, -0.4, +0.3
            _run("ppo", 1, [0.2, 0.2, np.nan], [0.3, 0.3, 0.9]),   # +0.1, +0.1, left out
            _run("att_ppo", 0, [0.6, 0.6, 0.6], [0.5, 0.7, 0.6])]  # attention own: +0.1, -0.1, 0
    rows = {r["variant"]: r for r in critics.critic_gaps(runs, frames=(100, 300))}
    ppo, att = rows["ppo"], rows["att_ppo"]
    assert (ppo["iterations"], ppo["attention_ahead"], ppo["seeds"], ppo["critic"]) == (5, 4, "0 1", "mlp")
    assert ppo["median_gap"] == pytest.approx(0.1)
    assert ppo["mlp"] == pytest.approx(0.5) and ppo["attention"] == pytest.approx(0.3)  # medians over 5 iterations
    assert (att["attention_ahead"], att["critic"]) == (1, "attention") and att["median_gap"] == pytest.approx(0.0)
    # per seed: medians 0.3 (seed 0) and 0.1 (seed 1); their mean, and an interval only with two seeds or more
    assert ppo["seed_gap"] == pytest.approx(0.2) and ppo["seed_gap_low"] <= 0.2 <= ppo["seed_gap_high"]
    assert att["seed_gap"] == pytest.approx(0.0) and math.isnan(att["seed_gap_low"])


def test_the_window_is_in_frames_so_two_ratios_compare_the_same_stretch_of_training():
    gaps = [0.1, 0.1, -0.5, -0.5]
    slow = _run("att_ppo", 0, [0.5 + g for g in gaps], [0.5] * 4, fpb=200)          # frames 200..800
    fast = _run("att_ppo", 0, [0.5 + g for g in gaps * 2], [0.5] * 8, fpb=100)      # frames 100..800
    rows = {r["variant"]: r for r in critics.critic_gaps(by_ratio([slow, fast]), frames=(100, 400))}
    assert rows["att_ppo@200"]["iterations"] == 2 and rows["att_ppo@200"]["median_gap"] == pytest.approx(0.1)
    assert rows["att_ppo@100"]["iterations"] == 4 and rows["att_ppo@100"]["median_gap"] == pytest.approx(-0.2)
    # by_ratio's names keep the run's kind: ppo@100's own critic is the MLP
    (row,) = critics.critic_gaps(by_ratio([_run("ppo", 0, [0.5], [0.9])]), frames=(0, 100))
    assert row["critic"] == "mlp" and row["median_gap"] == pytest.approx(0.4)


def test_the_targets_are_chosen_by_the_suffix():
    run = _run("ppo", 0, [0.5, 0.5], [0.6, 0.6], own_vt=[0.9, 0.9], shadow_vt=[0.1, 0.1])
    (mc,) = critics.critic_gaps([run], frames=(0, 200), suffix="_mc")
    (vt,) = critics.critic_gaps([run], frames=(0, 200), suffix="")
    assert mc["median_gap"] == pytest.approx(0.1) and mc["targets"] == "Monte Carlo returns"
    assert vt["median_gap"] == pytest.approx(-0.8) and vt["targets"] == "value targets"


def test_gap_curves_average_the_seeds_on_one_grid():
    runs = [_run("att_ppo", 0, [0.5, 0.7], [0.5, 0.5]), _run("att_ppo", 1, [0.9, np.nan], [0.5, 0.5])]
    frames, gap, n = critics.gap_curves(runs)[(True, "Hopper-v5", "att_ppo")]
    assert frames.tolist() == [100.0, 200.0] and n.tolist() == [2, 1]
    assert gap.round(6).tolist() == [0.2, 0.2]


@pytest.mark.parametrize("frames, match", [((5,), "two finite numbers"), ((9, 1), "low <= high"),
                                           ((0, float("nan")), "finite"), (3, "two numbers"),
                                           ((True, 5), "two")])
def test_bad_windows_are_refused_by_name(frames, match):
    with pytest.raises(ValueError, match=f"frames must be .*{match}"):
        critics.critic_gap(_run("ppo", 0, [0.5], [0.5]), frames=frames)


def test_a_run_without_a_shadow_and_an_unknown_suffix_are_refused():
    plain = Run(Path("plain"), "Hopper-v5", "ppo", 0, True, 100, 100,
                metrics={"frames": np.array([100.0]), "critic/explained_variance": np.array([0.5])})
    with pytest.raises(ValueError, match="plain has no values in shadow/explained_variance: .*shadow_critic=true"):
        critics.critic_gap(plain)
    empty = _run("ppo", 0, [0.5], [np.nan])  # the columns are in every metrics.csv, empty without a shadow
    with pytest.raises(ValueError, match="has no values in shadow/explained_variance:"):
        critics.critic_gaps([empty])
    with pytest.raises(ValueError, match="suffix must be one of"):
        critics.critic_gap(_run("ppo", 0, [0.5], [0.5]), suffix="_td")


def test_a_task_where_no_episode_terminates_has_value_target_gaps_and_no_monte_carlo_ones(tmp_path, monkeypatch):
    # HalfCheetah ends only by its time limit: the Monte Carlo columns stay empty, the value targets' do not
    runs = [_run("ppo", s, [np.nan] * 2, [np.nan] * 2, env="HalfCheetah-v5", own_vt=[0.9, 0.9], shadow_vt=[0.7, 0.7])
            for s in range(2)]
    (mc,) = critics.critic_gaps(runs, frames=(0, 200), suffix="_mc")
    (vt,) = critics.critic_gaps(runs, frames=(0, 200), suffix="")
    assert mc["iterations"] == 0 and math.isnan(mc["seed_gap"])
    assert vt["iterations"] == 4 and vt["seed_gap"] == pytest.approx(-0.2)
    monkeypatch.setattr(critic_table.run_folders, "load_runs", lambda dirs: runs)
    critic_table.main(["sweep", "--frames", "0", "200", "--out", str(tmp_path)])
    assert ("| HalfCheetah-v5 | ppo@100 (mlp) | 0 1 | – | – | no episode terminates | – | **-0.2 [-0.2, -0.2]** | 0 of 4 |"
            in (tmp_path / "critic_gaps.md").read_text())


def test_critic_table_writes_the_table_the_csv_and_the_figure(tmp_path, monkeypatch):
    runs = [_run("ppo", s, [0.5, 0.5], [0.7 + 0.01 * s, 0.8], own_vt=[0.9, 0.9], shadow_vt=[0.8, 0.8], fpb=f)
            for s in range(3) for f in (100, 50)]
    runs += [_run("att_ppo", s, [0.4, 0.4], [0.6, 0.6], own_vt=[0.4, 0.4], shadow_vt=[0.6, 0.6]) for s in range(3)]
    monkeypatch.setattr(critic_table.run_folders, "load_runs", lambda dirs: runs)
    critic_table.main(["sweep", "--frames", "0", "200", "--out", str(tmp_path)])
    text = (tmp_path / "critic_gaps.md").read_text()
    assert "| Hopper-v5 | ppo@100 (mlp) | 0 1 2 | 0.5 | 0.76 |" in text and "| Hopper-v5 | ppo@50 (mlp) |" in text
    assert "| Hopper-v5 | att_ppo@100 (attention) | 0 1 2 | 0.6 | 0.4 | **-0.2 [-0.2, -0.2]** | 0 of 6 |" in text
    assert "at frames 0-200." in text
    order = [line.split(" | ")[1] for line in text.splitlines() if line.startswith("| Hopper-v5")]
    assert order == ["ppo@100 (mlp)", "att_ppo@100 (attention)", "ppo@50 (mlp)"]  # protocols in turn, ppo first
    with open(tmp_path / "critic_gaps.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 3 and {r["targets"] for r in rows} == set(critics.TARGETS.values())
    assert (tmp_path / "critic_gaps.png").stat().st_size > 10_000


def test_critic_table_puts_the_verdict_of_each_ratio_beside_its_rows(tmp_path, monkeypatch):
    runs = [_run(v, s, [0.5, 0.5], [0.6, 0.6], fpb=f) for v in ("ppo", "att_ppo") for s in range(2) for f in (100, 50)]
    monkeypatch.setattr(critic_table.run_folders, "load_runs", lambda dirs: runs)
    results = tmp_path / "results.csv"
    fields = "reward_norm,env_name,variant,baseline,auc_diff,auc_diff_ci_low,auc_diff_ci_high,verdict"
    results.write_text(f"{fields}\nTrue,Hopper-v5,ppo,,,,,\n"
                       "True,Hopper-v5,att_ppo,ppo,-12.5,-40,3,cannot be told apart\n"
                       "False,Hopper-v5,att_ppo,ppo,99,1,200,helps\n")
    critic_table.main(["sweep", "--frames", "0", "200", "--verdicts", f"100={results}", "--out", str(tmp_path)])
    rows = {line.split(" | ")[1]: line for line in (tmp_path / "critic_gaps.md").read_text().splitlines()
            if line.startswith("| Hopper-v5")}
    for variant in ("ppo@100 (mlp)", "att_ppo@100 (attention)"):  # reward normalisation on: its own row
        assert rows[variant].endswith("| −12.5 [−40, +3] cannot be told apart |")
    assert rows["att_ppo@50 (attention)"].endswith("| – |")  # no verdict runs at that ratio
    with pytest.raises(SystemExit, match="--verdicts takes FRAMES_PER_BATCH=RESULTS_CSV, got 'results.csv'"):
        critic_table.main(["sweep", "--verdicts", "results.csv", "--out", str(tmp_path)])
    # a file that is no verdict table, one without att_ppo against ppo, a reward setting that is no bool: refused
    for text, message in (("reward_norm,env_name\nTrue,Hopper-v5\n", "is no verdict table .*lacks the column"),
                          (f"{fields}\nTrue,Hopper-v5,att_ppo@100,ppo@100,1,0,2,helps\n", "has no row of att_ppo"),
                          (f"{fields}\ntrue,Hopper-v5,att_ppo,ppo,1,0,2,helps\n", "reward_norm must be True or False")):
        results.write_text(text)
        with pytest.raises(SystemExit, match=message):
            critic_table.main(["sweep", "--verdicts", f"100={results}", "--out", str(tmp_path)])


def test_critic_table_checks_the_ratio_a_verdict_table_was_made_at(tmp_path, monkeypatch, capsys):
    runs = [_run(v, s, [0.5, 0.5], [0.6, 0.6], fpb=100) for v in ("ppo", "att_ppo") for s in range(2)]
    monkeypatch.setattr(critic_table.run_folders, "load_runs", lambda dirs: runs)
    monkeypatch.chdir(tmp_path)
    verdict = tmp_path / "verdict"
    verdict.mkdir()
    fields = "reward_norm,env_name,variant,baseline,auc_diff,auc_diff_ci_low,auc_diff_ci_high,verdict"
    (verdict / "results.csv").write_text(f"{fields}\nTrue,Hopper-v5,att_ppo,ppo,-12.5,-40,3,cannot be told apart\n")
    critic_table.main(["sweep", "--frames", "0", "200", "--verdicts", "100=verdict/results.csv", "--out", "out"])
    assert "cannot check that verdict/results.csv was made at frames_per_batch=100" in capsys.readouterr().err
    listing = ["path,used"]
    for name, fpb in (("runs/a", 50), ("runs/b", 50), ("runs/unused", 100)):
        (tmp_path / name / ".hydra").mkdir(parents=True)
        (tmp_path / name / ".hydra" / "config.yaml").write_text(
            f"env:\n  name: Hopper-v5\nvariant:\n  name: ppo\nseed: 0\nreward_norm: true\ntotal_frames: 100\n"
            f"frames_per_batch: {fpb}\n")
        listing.append(f"{name},{name != 'runs/unused'}")
    (verdict / "runs.csv").write_text("\n".join(listing) + "\n")
    assert verdict_tables.verdict_ratios(verdict / "results.csv") == {50}
    with pytest.raises(SystemExit, match=r"--verdicts 100=verdict/results.csv: its runs .* were made at "
                                         r"frames_per_batch \[50\], not 100"):
        critic_table.main(["sweep", "--frames", "0", "200", "--verdicts", "100=verdict/results.csv", "--out", "out"])
    critic_table.main(["sweep", "--frames", "0", "200", "--verdicts", "50=verdict/results.csv", "--out", "out"])
    assert "cannot check" not in capsys.readouterr().err


def test_critic_table_refuses_runs_without_a_shadow(tmp_path, monkeypatch):
    plain = Run(Path("sweep/plain"), "Hopper-v5", "ppo", 0, True, 100, 100, status="complete",
                metrics={"frames": np.array([100.0])})
    monkeypatch.setattr(critic_table.run_folders, "load_runs", lambda dirs: [plain])
    with pytest.raises(SystemExit, match="critic_table: run sweep/plain has no values in .*shadow_critic=true"):
        critic_table.main(["sweep", "--out", str(tmp_path)])


def _gap_row(variant, targets, gap, *, spread=0.01, iterations=4, env="A-v5"):
    """A critic_gaps row with a gap and an interval of +-spread around it (NaN: no interval)."""
    return {"reward_norm": True, "env_name": env, "variant": variant, "targets": targets, "iterations": iterations,
            "seed_gap": gap, "seed_gap_low": gap - spread, "seed_gap_high": gap + spread}


MC, VT = critics.TARGETS["_mc"], critics.TARGETS[""]


def test_attention_worse_reads_the_monte_carlo_returns_in_both_kinds_of_run():
    rows = [_gap_row("ppo@500", MC, -0.05), _gap_row("att_ppo@500", MC, -0.03),
            _gap_row("ppo@500", VT, +0.5), _gap_row("att_ppo@500", VT, +0.5)]  # value targets: not read here
    (found,) = critics.attention_worse(rows)
    assert (found["ratio"], found["basis"], found["worse"]) == ("500", MC, True)
    assert found["gaps"] == {"ppo@500": -0.05, "att_ppo@500": -0.03}
    # must differ: worse in one kind of run only, inside the margin, or with an interval that holds 0
    for changed in (_gap_row("att_ppo@500", MC, +0.03), _gap_row("att_ppo@500", MC, -0.005, spread=0.001),
                    _gap_row("att_ppo@500", MC, -0.03, spread=0.05)):
        assert not critics.attention_worse([rows[0], changed, *rows[2:]])[0]["worse"]
    assert not critics.attention_worse(rows, margin=0.04)[0]["worse"]  # the margin is read
    one_seed = _gap_row("att_ppo@500", MC, -0.5, spread=math.nan)
    assert not critics.attention_worse([rows[0], one_seed])[0]["worse"]  # no interval: not worse


def test_attention_worse_falls_back_to_the_attention_runs_own_targets_only_where_no_episode_terminates():
    none_terminate = [_gap_row("ppo", MC, math.nan, iterations=0), _gap_row("att_ppo", MC, math.nan, iterations=0),
                      _gap_row("ppo", VT, -0.3), _gap_row("att_ppo", VT, -0.03)]
    (found,) = critics.attention_worse(none_terminate)
    assert (found["ratio"], found["basis"], found["worse"]) == ("", "value targets of the attention run", True)
    assert found["gaps"] == {"att_ppo": -0.03}  # the MLP run's own targets favour the MLP: not read
    ahead_on_its_own = [*none_terminate[:3], _gap_row("att_ppo", VT, +0.1)]
    assert not critics.attention_worse(ahead_on_its_own)[0]["worse"]
    # Monte Carlo returns in one kind of run only: cannot count, whatever the value targets say
    one_kind = [_gap_row("ppo", MC, -0.5), *none_terminate[1:]]
    (found,) = critics.attention_worse(one_kind)
    assert (found["basis"], found["worse"], found["gaps"]) == ("none", False, {})


def test_attention_worse_keeps_tasks_ratios_and_reward_settings_apart_and_refuses_a_negative_margin():
    rows = [_gap_row(v, MC, -0.05, env=e) for v in ("ppo@500", "att_ppo@500", "ppo@2000", "att_ppo@2000")
            for e in ("A-v5", "B-v5")]
    rows.append({**_gap_row("ppo@500", MC, -0.05), "reward_norm": False})
    found = critics.attention_worse(rows)
    assert len(found) == 5 and sum(f["worse"] for f in found) == 4
    assert {(f["env_name"], f["ratio"]) for f in found if f["worse"]} == {(e, r) for e in ("A-v5", "B-v5")
                                                                           for r in ("500", "2000")}
    with pytest.raises(ValueError, match="margin must be >= 0"):
        critics.attention_worse(rows, margin=-0.1)


def test_critic_table_ends_with_where_the_attention_critic_predicts_worse(tmp_path, monkeypatch):
    # MC gaps: ppo runs -0.2, att_ppo runs -0.2 (3 seeds each, one value: a zero-width interval)
    runs = [_run("ppo", s, [0.5, 0.5], [0.3, 0.3], own_vt=[0.5, 0.5], shadow_vt=[0.5, 0.5]) for s in range(3)]
    runs += [_run("att_ppo", s, [0.3, 0.3], [0.5, 0.5], own_vt=[0.5, 0.5], shadow_vt=[0.5, 0.5]) for s in range(3)]
    monkeypatch.setattr(critic_table.run_folders, "load_runs", lambda dirs: runs)
    critic_table.main(["sweep", "--frames", "0", "200", "--out", str(tmp_path)])
    text = (tmp_path / "critic_gaps.md").read_text()
    assert "**Worse on 1 of 1.**" in text
    assert text.rstrip().endswith(
        "| on | Hopper-v5 | 100 | Monte Carlo returns | ppo@100 -0.2, att_ppo@100 -0.2 | **worse** |")
    with open(tmp_path / "attention_worse.csv") as f:
        (row,) = list(csv.DictReader(f))
    assert row["worse"] == "True" and row["gaps"].startswith("ppo@100=-0.2")
    critic_table.main(["sweep", "--frames", "0", "200", "--worse-by", "0.5", "--out", str(tmp_path)])  # must differ
    assert "**Worse on 0 of 1.**" in (tmp_path / "critic_gaps.md").read_text()
    with pytest.raises(SystemExit):
        critic_table.main(["sweep", "--worse-by", "-1", "--out", str(tmp_path)])
