"""Environments of the thesis's analyses: the 2D rocks world (section 6.1).

Importing this package registers ``"torchrl_attention/RocksWorld-v0"`` with
gymnasium (200-step time limit), so ``gymnasium.make`` and TorchRL's
``GymEnv`` can build it by id.

Examples:
    >>> import gymnasium as gym
    >>> import torchrl_attention.envs
    >>> env = gym.make(ROCKS_WORLD_ID)
    >>> env.reset(seed=0)[0].shape
    (2,)
"""

import gymnasium as gym

from torchrl_attention.envs.rocks import (
    RocksWorldEnv,
    crossroad_policy,
    crossroad_rollout,
    discounted_return,
    path_string,
)

__all__ = [
    "ROCKS_WORLD_ID",
    "RocksWorldEnv",
    "crossroad_policy",
    "crossroad_rollout",
    "discounted_return",
    "path_string",
]

ROCKS_WORLD_ID = "torchrl_attention/RocksWorld-v0"

if ROCKS_WORLD_ID not in gym.registry:
    gym.register(
        id=ROCKS_WORLD_ID,
        entry_point="torchrl_attention.envs.rocks:RocksWorldEnv",
        max_episode_steps=200,
    )
