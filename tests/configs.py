"""The training configs the tests compose: ``torchrl_attention/conf/`` through Hydra's compose API, and overrides
that make a run small enough for a unit test."""

from hydra import compose, initialize_config_dir

from torchrl_attention.conf import CONFIG_DIR

import torchrl_attention.training.config  # noqa: F401  (registers train_schema, torchrl_attention/conf/config.yaml's base)

CONF = CONFIG_DIR
SMALL = ["total_frames=400", "frames_per_batch=200", "num_envs=2", "obs_norm_warmup=100",
         "eval_episodes=2", "memory_capacity=400"]


def compose_config(*overrides, return_hydra_config=False):
    """``torchrl_attention/conf/config.yaml`` with ``overrides`` applied, as ``scripts/train.py`` would see it."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=list(overrides), return_hydra_config=return_hydra_config)
