"""conf/experiment presets: they compose, and quick sweeps exactly what README documents."""

import pathlib

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.override_parser.overrides_parser import OverridesParser

CONF = pathlib.Path(__file__).resolve().parents[1] / "conf"


def _cfg(*overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=list(overrides), return_hydra_config=True)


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
    cfg = _cfg(f"experiment={preset}")
    assert cfg.total_frames == 100_000 and cfg.frames_per_batch == 2_000
    grid = _sweep(cfg)
    assert grid["variant"] == ["ppo", "att_critic", "att_ppo"]
    assert grid["reward_norm"] == [False, True]
    for env in grid["env"]:  # every task names an env group file
        assert _cfg(f"experiment={preset}", f"env={env}").env.name.endswith("-v5")


def test_experiment_quick_resolves_to_documented_tasks_and_seeds():
    grid = _sweep(_cfg("experiment=quick"))
    assert grid["env"] == ["inverted_pendulum", "inverted_double_pendulum"]
    assert grid["seed"] == [0, 1, 2]
    assert len(grid["env"]) * len(grid["variant"]) * len(grid["reward_norm"]) * len(grid["seed"]) == 36


def test_experiment_paper_is_nine_tasks_thirty_seeds():
    grid = _sweep(_cfg("experiment=paper"))
    assert grid["env"] == ["inverted_pendulum", "inverted_double_pendulum", "hopper", "half_cheetah", "walker2d",
                           "reacher", "pusher", "ant", "humanoid"]
    assert grid["seed"] == list(range(30))
