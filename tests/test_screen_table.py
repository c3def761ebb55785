"""scripts/screen_table.py: the temperature designs against ppo, the thesis's pair and their corner's run."""
from pathlib import Path

import pytest

from fake_sweep import write_config, write_metrics
from torchrl_attention.experiments.run_folders import load_runs
from torchrl_attention.experiments.tools import screen_table

ROOT = Path(__file__).resolve().parents[1]
AUC = 0.525  # fake_sweep's curve of level c over 20 rows: AUC 0.525 c




def _run(run_dir, *, seed, level, variant="att_ppo", env_name="A-v5", overrides=(), **config):
    write_config(run_dir, env_name=env_name, variant=variant, seed=seed, reward_norm=True, **config)
    write_metrics(run_dir, level, num_rows=20)
    (run_dir / "final_eval.json").write_text("{}")
    (run_dir / ".hydra" / "overrides.yaml").write_text("[" + ", ".join([f"seed={seed}", *overrides]) + "]")


def test_screen_table_compares_each_design_and_corner_on_shared_seeds(tmp_path):
    sweep, ref, corners, out = (tmp_path / d for d in ("sweep", "ref", "corners", "out"))
    for s in range(3):
        _run(ref / f"ppo{s}", seed=s, level=100, variant="ppo", overrides=["cell=ppo_rn"])
        _run(ref / f"pair{s}", seed=s, level=200 + s, overrides=["cell=att_ppo_rn"])
        _run(sweep / f"learned{s}", seed=s, level=300, overrides=["cell=att_ppo_rn_learned"])
        _run(sweep / f"gauss{s}", seed=s, level=50 + s, overrides=["cell=att_ppo_rn_gaussian"])
        _run(sweep / f"corner{s}", seed=s, level=150,
             overrides=["cell=att_ppo_rn_learned", "beta_ret=10", "beta_critic=3"])
        _run(corners / f"fixed{s}", seed=s, level=20, overrides=["cell=att_ppo_rn", "beta_ret=10", "beta_critic=3"])
        _run(corners / f"other{s}", seed=s, level=9999, overrides=["cell=att_ppo_rn", "beta_ret=30", "beta_critic=30"])
    _run(sweep / "learned3", seed=3, level=9999, overrides=["cell=att_ppo_rn_learned"])  # no reference seed 3
    module = screen_table
    rows = {(r["design"], r["task"]): r for r in module.screen(load_runs([sweep]), load_runs([ref]),
                                                                 corners=load_runs([corners]),
                                                                 metric="train/episode_return")}
    assert set(rows) == {("learned", "A-v5"), ("gaussian", "A-v5"), ("learned at beta_ret 10, beta_critic 3", "A-v5")}
    learned, gauss, corner = (rows[(d, "A-v5")] for d in ("learned", "gaussian", "learned at beta_ret 10, beta_critic 3"))
    assert learned["seeds"] == "0 1 2" and learned["auc"] == pytest.approx(300 * AUC)
    assert learned["vs_baseline_diff"] == pytest.approx(200 * AUC) and learned["vs_baseline_verdict"] == "helps"
    assert learned["vs_pair_diff"] == pytest.approx(99 * AUC) and learned["vs_corner_diff"] is None
    assert gauss["vs_baseline_verdict"] == "hurts" and gauss["vs_pair_verdict"] == "hurts"
    # a corner design meets the fixed-temperature run of its own corner, not another corner's
    assert corner["vs_corner_diff"] == pytest.approx(130 * AUC) and corner["vs_corner_verdict"] == "helps"
    assert module.tally(rows.values())["gaussian"]["hurts"] == 1
    module.main([str(sweep), "--reference", str(ref), "--corners", str(corners), "--out", str(out)])
    text = (out / "screen.md").read_text()
    assert "| learned | A-v5 | 0 1 2 |" in text and "| gaussian | 1 | 0 | 1 | 0 | 0 | 1 |" in text
    assert (out / "screen.csv").read_text().startswith("design,task,seeds,auc,")
    assert (out / "screen.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_screen_table_without_shared_seeds_stops_with_a_message(tmp_path):
    _run(tmp_path / "s" / "0", seed=0, level=10.0, overrides=["cell=att_ppo_rn_learned"])
    _run(tmp_path / "r" / "0", seed=1, level=20.0, variant="ppo")
    with pytest.raises(SystemExit, match="no design has complete runs on seeds the references have"):
        screen_table.main([str(tmp_path / "s"), "--reference", str(tmp_path / "r"), "--out", str(tmp_path / "o")])


def test_screen_table_refuses_runs_at_two_ratios(tmp_path):
    _run(tmp_path / "s" / "0", seed=0, level=10.0, overrides=["cell=att_ppo_rn_learned"], frames_per_batch=25)
    _run(tmp_path / "r" / "0", seed=0, level=20.0, variant="ppo")
    _run(tmp_path / "r" / "1", seed=0, level=20.0)
    args = [str(tmp_path / "s"), "--reference", str(tmp_path / "r"), "--out", str(tmp_path / "o")]
    with pytest.raises(SystemExit, match=r"screen_table: the runs mix frames_per_batch values \[25, 50\]"):
        screen_table.main(args)
    _run(tmp_path / "s" / "0", seed=0, level=10.0, overrides=["cell=att_ppo_rn_learned"])  # now at 50, as they are
    screen_table.main(args)
    assert (tmp_path / "o" / "screen.md").exists()


def test_screen_table_design_counts_two_cells_as_one_design(tmp_path):
    sweep, ref, out = (tmp_path / d for d in ("sweep", "ref", "out"))
    for s in range(3):
        _run(ref / f"ppo{s}", seed=s, level=100, variant="ppo", overrides=["cell=ppo_rn"])
        _run(ref / f"pair{s}", seed=s, level=200, overrides=["cell=att_ppo_rn"])
        _run(sweep / f"x{s}", seed=s, level=300, overrides=["cell=att_ppo_rn_x"])
        _run(sweep / f"y{s}", seed=s, level=400, env_name="B-v5", overrides=["cell=att_ppo_rn_x_plus"])
        _run(ref / f"ppoB{s}", seed=s, level=100, variant="ppo", env_name="B-v5", overrides=["cell=ppo_rn"])
        _run(ref / f"pairB{s}", seed=s, level=200, env_name="B-v5", overrides=["cell=att_ppo_rn"])
    module = screen_table
    assert {r["design"] for r in module.screen(load_runs([sweep]), load_runs([ref]), metric="train/episode_return")} \
        == {"x", "x_plus"}
    rows = module.screen(load_runs([sweep]), load_runs([ref]), metric="train/episode_return", design="x_plus")
    assert {(r["design"], r["task"]) for r in rows} == {("x_plus", "A-v5"), ("x_plus", "B-v5")}
    assert module.tally(rows) == {"x_plus": {"helps": 2, "hurts": 0, "cannot be told apart": 0, "no interval": 0}}
    module.main([str(sweep), "--reference", str(ref), "--design", "x_plus", "--out", str(out)])
    assert "| x_plus | 2 | 2 | 0 | 0 | 2 | 0 |" in (out / "screen.md").read_text()
    _run(sweep / "corner", seed=0, level=1, overrides=["cell=att_ppo_rn_x", "beta_ret=10"])
    with pytest.raises(ValueError, match="design='x_plus' names every run one design, but some runs start from a corner"):
        module.screen(load_runs([sweep]), load_runs([ref]), metric="train/episode_return", design="x_plus")
