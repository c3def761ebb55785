"""experiments/groups.py: runs in groups by a key function, the ratios kept apart, expected against found."""

from pathlib import Path

from fake_sweep import config_only_run
from torchrl_attention.experiments import groups, run_folders
from torchrl_attention.experiments.run_folders import Run


def _run(variant, seed, *, env="A-v5", reward_norm=True, frames_per_batch=10):
    return Run(Path(f"{env}/{variant}/{seed}"), env, variant, seed, reward_norm, 100, frames_per_batch)


def test_group_by_keeps_the_order_first_seen_and_the_runs_order_by_default():
    runs = [_run("ppo", 1), _run("att_ppo", 0), _run("ppo", 0), _run("att_ppo", 2)]
    grouped = groups.group_by(runs, key=lambda run: run.variant)
    assert list(grouped) == ["ppo", "att_ppo"]
    assert [[r.seed for r in members] for members in grouped.values()] == [[1, 0], [0, 2]]
    assert all(member is run for member, run in zip(grouped["ppo"], (runs[0], runs[2])))


def test_group_by_sorts_groups_and_runs_by_their_keys():
    runs = [_run("ppo", 1), _run("att_ppo", 2), _run("ppo", 0), _run("att_ppo", 0)]
    grouped = groups.group_by(runs, key=lambda run: run.variant, sort_groups=lambda g: g,
                              sort_runs=lambda run: run.seed)
    assert [(g, [r.seed for r in members]) for g, members in grouped.items()] == [("att_ppo", [0, 2]), ("ppo", [0, 1])]
    assert groups.group_by([], key=lambda run: run.variant) == {}


def test_group_by_calls_the_key_once_per_run():
    calls = []
    groups.group_by([_run("ppo", 0), _run("ppo", 1)], key=lambda run: calls.append(run.seed) or run.variant)
    assert calls == [0, 1]


def test_mixed_ratios_names_groups_pooling_two_ratios_until_by_ratio_splits_them():
    runs = [_run("ppo", 0, frames_per_batch=500), _run("ppo", 1, frames_per_batch=2000),
            _run("att_ppo", 0, frames_per_batch=500), _run("att_ppo", 1, frames_per_batch=500)]
    assert groups.mixed_ratios(runs) == [(True, "A-v5", "ppo")]
    split = groups.by_ratio(runs)
    assert [r.variant for r in split] == ["ppo@500", "ppo@2000", "att_ppo@500", "att_ppo@500"]
    assert groups.mixed_ratios(split) == [] and [r.variant for r in runs][0] == "ppo"  # copies, not changed


def test_by_cell_names_runs_by_their_cell_and_keeps_the_variant_where_none_was_given(tmp_path):
    started = config_only_run(tmp_path, "reuse", seed=0)
    (started / ".hydra" / "overrides.yaml").write_text("- seed=0\n- cell=ppo_rn_reuse\n")
    plain = config_only_run(tmp_path, "plain", seed=1)
    runs = run_folders.load_runs([started, plain])
    named = {r.seed: r.variant for r in groups.by_cell(runs)}
    assert named == {0: "ppo_rn_reuse", 1: "ppo"} and {r.variant for r in runs} == {"ppo"}  # copies


def test_missing_combinations_lists_combos_withoutconfig_only_run(tmp_path):
    for seed in (0, 1):
        config_only_run(tmp_path, f"ppo{seed}", seed=seed)
    config_only_run(tmp_path, "att", variant="att_ppo", seed=0)
    assert groups.missing_combinations(run_folders.load_runs([tmp_path])) == [("InvertedPendulum-v5", "att_ppo", False, 1)]


def test_missing_combinations_crosses_only_the_variant_reward_norm_cells_seen(tmp_path):
    # experiment=thesis9's shape: att_critic with reward_norm on only, ppo both ways
    for variant, reward_norm in (("ppo", False), ("ppo", True), ("att_critic", True)):
        for seed in (0, 1):
            if (variant, reward_norm, seed) != ("ppo", True, 1):
                config_only_run(tmp_path, f"{variant}{reward_norm}{seed}", variant=variant, reward_norm=reward_norm,
                                seed=seed)
    missing = groups.missing_combinations(run_folders.load_runs([tmp_path]))
    assert missing == [("InvertedPendulum-v5", "ppo", True, 1)]  # not att_critic without reward_norm


def test_expected_against_found_pairs_in_order_and_extra_sorted():
    pairs, extra = groups.expected_against_found([("b", 1), ("a", 0), ("b", 1)],
                                                 {("a", 0): "complete", ("z", 9): "partial", ("c", 2): 1})
    assert pairs == [(("b", 1), None), (("a", 0), "complete")]
    assert extra == [("c", 2), ("z", 9)]
    assert groups.expected_against_found([], {}) == ([], [])
