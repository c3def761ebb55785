"""conf/experiment presets: they compose, and quick sweeps exactly what README documents."""

import pytest
from hydra.core.override_parser.overrides_parser import OverridesParser

from configs import compose_config


def _sweep(cfg):
    """The sweep grid of a preset: {key: [values]}, as Hydra's basic sweeper would expand it."""
    parser = OverridesParser.create()
    grid = {}
    for key, value in cfg.hydra.sweeper.params.items():
        (override,) = parser.parse_overrides([f"{key}={value}"])
        grid[key] = list(override.sweep_iterator())
    return grid


@pytest.mark.parametrize("preset", ["quick", "paper"])
def test_experiment_preset_composes_at_the_thesis_budget(preset):
    cfg = compose_config(f"experiment={preset}", return_hydra_config=True)
    assert cfg.total_frames == 100_000 and cfg.frames_per_batch == 2_000
    grid = _sweep(cfg)
    assert grid["variant"] == ["ppo", "att_critic", "att_ppo"]
    assert grid["reward_norm"] == [False, True]
    for env in grid["env"]:  # every task names an env group file
        assert compose_config(f"experiment={preset}", f"env={env}", return_hydra_config=True).env.name.endswith("-v5")


def test_experiment_quick_resolves_to_documented_tasks_and_seeds():
    grid = _sweep(compose_config("experiment=quick", return_hydra_config=True))
    assert grid["env"] == ["inverted_pendulum", "inverted_double_pendulum"]
    assert grid["seed"] == [0, 1, 2]
    assert len(grid["env"]) * len(grid["variant"]) * len(grid["reward_norm"]) * len(grid["seed"]) == 36


def test_experiment_paper_is_nine_tasks_thirty_seeds():
    grid = _sweep(compose_config("experiment=paper", return_hydra_config=True))
    assert grid["env"] == ["inverted_pendulum", "inverted_double_pendulum", "hopper", "half_cheetah", "walker2d",
                           "reacher", "pusher", "ant", "humanoid"]
    assert grid["seed"] == list(range(30))
