"""Training environments: a MuJoCo task in a synchronous vector env, its transforms,
observation statistics, and deterministic evaluation.

The environment is a gymnasium *synchronous* vector env of ``num_envs`` copies inside one
:class:`~torchrl.envs.GymEnv` (one collector step = many env steps, no worker processes, so a
sweep's worker process can run it).
"""
from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import torch
from torchrl.envs import (
    ClipTransform,
    Compose,
    DoubleToFloat,
    ExplorationType,
    GymEnv,
    ObservationNorm,
    RewardSum,
    StepCounter,
    TransformedEnv,
)
from torchrl.modules import ProbabilisticActor

__all__ = ["SyncGymEnv", "evaluate", "make_env", "max_episode_steps", "observation_stats"]

# Floor of the observation-normalisation scale: a coordinate that barely moves
# during the warm-up (a contact force at rest, say) is not blown up later.
_MIN_OBS_SCALE = 1e-2


class SyncGymEnv(GymEnv):
    """A :class:`~torchrl.envs.GymEnv` whose ``num_envs`` copies step in-process.

    ``GymEnv(..., num_envs=n)`` builds a gymnasium ``AsyncVectorEnv`` (one
    worker process per copy); for MuJoCo tasks of a few microseconds per step
    the inter-process traffic costs more than the physics, and a sweep job must
    not start worker processes of its own. This subclass builds a
    ``SyncVectorEnv`` instead, with gymnasium's ``AutoresetMode.DISABLED`` (the
    mode TorchRL prefers: TorchRL resets finished copies itself, and the true
    final observation of a truncated episode is kept).

    Examples:
        >>> env = SyncGymEnv("InvertedPendulum-v5", num_envs=2)
        >>> env.batch_size
        torch.Size([2])
        >>> env.close()
    """

    def _async_env(self, *args: Any, **kwargs: Any) -> gym.vector.VectorEnv:
        return gym.vector.SyncVectorEnv(
            *args, autoreset_mode=gym.vector.AutoresetMode.DISABLED, **kwargs
        )



def make_env(
    env_name: str,
    *,
    num_envs: int,
    seed: int,
    device: str | torch.device = "cpu",
    obs_loc: torch.Tensor | None = None,
    obs_scale: torch.Tensor | None = None,
    obs_clip: float | None = None,
) -> TransformedEnv:
    """A seeded MuJoCo environment with the training transforms.

    Transforms: ``DoubleToFloat`` (MuJoCo observations are float64),
    ``StepCounter`` (``"step_count"``), ``RewardSum`` (``"episode_reward"``, the
    raw undiscounted return of the running episode), and, when ``obs_loc`` and
    ``obs_scale`` are given, ``ObservationNorm`` with those fixed statistics,
    followed, when ``obs_clip`` is given, by a clamp of the normalised
    observation to ``[-obs_clip, obs_clip]``.

    Args:
        env_name (str): a gymnasium id, e.g. ``"InvertedPendulum-v5"``.

    Keyword Args:
        num_envs (int): copies stepped together (batch size ``[num_envs]``).
        seed (int): seed of the copies (gymnasium seeds copy ``i`` with ``seed + i``).
        device: where the env's tensors live.
        obs_loc, obs_scale (Tensor, optional): normalisation statistics.
        obs_clip (float, optional): bound of the normalised observation (no clamp if None).

    Returns:
        The :class:`~torchrl.envs.TransformedEnv`.

    Examples:
        >>> env = make_env("InvertedPendulum-v5", num_envs=2, seed=0)
        >>> td = env.rollout(3)
        >>> td.batch_size, td["observation"].dtype
        (torch.Size([2, 3]), torch.float32)
        >>> env.close()
    """
    base = SyncGymEnv(env_name, num_envs=num_envs, device=device)
    transforms = [DoubleToFloat(), StepCounter(), RewardSum()]
    if obs_loc is not None:
        transforms.append(
            ObservationNorm(
                loc=obs_loc.to(device), scale=obs_scale.to(device),
                in_keys=["observation"], standard_normal=True,
            )
        )
        if obs_clip is not None:
            transforms.append(ClipTransform(in_keys=["observation"], low=-obs_clip, high=obs_clip))
    env = TransformedEnv(base, Compose(*transforms))
    env.set_seed(seed)
    return env


@torch.no_grad()
def observation_stats(env: TransformedEnv, frames: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and standard deviation of the observations under random actions.

    Args:
        env: an environment without observation normalisation.
        frames (int): how many frames (over all copies) the warm-up runs.

    Returns:
        ``(loc, scale)``, each of the observation's shape; ``scale`` is floored
        at ``1e-2`` so a coordinate that is constant during the warm-up is not
        blown up later.

    Examples:
        >>> env = make_env("InvertedPendulum-v5", num_envs=2, seed=0)
        >>> loc, scale = observation_stats(env, 100)
        >>> loc.shape, bool((scale >= 1e-2).all())
        (torch.Size([4]), True)
        >>> env.close()
    """
    steps = max(1, math.ceil(frames / max(1, env.batch_size.numel())))
    rollout = env.rollout(steps, break_when_any_done=False)
    obs = rollout["observation"].reshape(-1, rollout["observation"].shape[-1])
    return obs.mean(0), obs.std(0).clamp_min(_MIN_OBS_SCALE)


def max_episode_steps(env_name: str) -> int:
    """The gymnasium time limit of ``env_name`` (1000 for most MuJoCo tasks).

    Examples:
        >>> max_episode_steps("Reacher-v5")
        50
    """
    steps = gym.spec(env_name).max_episode_steps
    return int(steps) if steps else 1000


@torch.no_grad()
def evaluate(env: TransformedEnv, actor: ProbabilisticActor, *, seed: int, max_steps: int) -> torch.Tensor:
    """Deterministic (mean-action) returns of one episode per copy of ``env``.

    The environment is re-seeded with ``seed`` first, so an evaluation depends
    only on the policy and ``seed`` (not on earlier evaluations: a resumed run
    evaluates as an uninterrupted one). No global random number is drawn.

    Args:
        env: an environment with ``RewardSum`` (``make_env``); one episode per copy.
        actor: the policy, evaluated with ``ExplorationType.DETERMINISTIC``.

    Keyword Args:
        seed (int): seed of the evaluation episodes.
        max_steps (int): an upper bound of the episode length.

    Returns:
        The ``[num_envs]`` raw-reward returns.
    """
    from torchrl.envs.utils import set_exploration_type

    env.set_seed(seed)
    n = env.batch_size.numel()
    returns = torch.zeros(n)
    finished = torch.zeros(n, dtype=torch.bool)
    td = env.reset()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(max_steps + 1):
            td = actor(td)
            out, td = env.step_and_maybe_reset(td)
            done = out.get(("next", "done")).reshape(n)
            new = done & ~finished
            returns[new] = out.get(("next", "episode_reward")).reshape(n)[new].to(returns.dtype)
            finished |= done
            if bool(finished.all()):
                break
    return returns
