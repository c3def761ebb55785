"""Recent batches in the policy update (``reuse.batches``): their samples, their advantages, the learning rate.

With ``reuse.batches = K`` the last K collected batches (:class:`~torchrl_attention.memory.RecentBatches`)
join each iteration's clipped objective beside the new batch (:class:`~torchrl_attention.loss.ReuseClipPPOLoss`,
GePPO's correction, docs/reuse.md). Their advantages are recomputed every iteration under the current
critic, by the variant's own estimator: for ``ppo`` TorchRL's GAE over the stored segments, for ``att_ppo``
the memory's rows of this iteration's attention-GAE solve (the stored batches are the memory's most recent
rows). After the update, the total-variation distance it moved the policy, estimated on all of its samples,
shrinks the actor's learning rate when it exceeds half the band (``reuse.adapt_lr``).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from tensordict import TensorDict, TensorDictBase

from torchrl_attention.functional.reuse import reuse_total_variation

if TYPE_CHECKING:
    from torchrl_attention.training.agent import Agent

__all__ = ["actor_lr", "mark_new_samples", "reused_samples", "shrink_actor_lr", "update_distance"]


def _log_prob(agent: Agent, samples: TensorDictBase) -> torch.Tensor:
    """The actor's log-probability of each sample's action (no gradient), ``[N]``."""
    with torch.no_grad():
        dist = agent.actor.get_dist(samples.select("observation"))
        return dist.log_prob(samples.get("action")).reshape(-1)


def mark_new_samples(agent: Agent, batch: TensorDictBase) -> TensorDictBase:
    """The new batch's keys for :class:`ReuseClipPPOLoss`: its starting policy is its behaviour policy, not reused.

    Args:
        agent: the :class:`Agent` (its loss names the keys).
        batch: the estimated batch, written in place.

    Returns:
        ``batch``.
    """
    keys = agent.loss.tensor_keys
    behaviour = batch.get(keys.sample_log_prob)
    batch.set(keys.proximal_log_prob, behaviour.clone())
    batch.set(keys.reused, torch.zeros((*batch.batch_size, 1), dtype=torch.bool, device=behaviour.device))
    return batch


def reused_samples(agent: Agent) -> TensorDictBase | None:
    """The stored batches' samples for this iteration's update (call after the estimate phase), or None.

    Each sample holds ``"observation"``, ``"action"``, its behaviour log-probability, its advantage under the
    current critic, the current policy's log-probability of its action (the update's starting policy),
    ``"reused"`` (True) and a placeholder ``"value_target"`` (the critic's loss does not read reused samples).

    Args:
        agent: the :class:`Agent`, with ``agent.recent``; for an attention memory, its estimator has just
            estimated this iteration's batch (its ``last_memory_estimate`` holds the memory rows').

    Returns:
        A flat TensorDict of the stored batches' transitions, oldest first; None when nothing is stored.

    Raises:
        RuntimeError: the stored batches are not the memory's most recent rows.
    """
    recent = agent.recent
    if recent is None or len(recent) == 0:
        return None
    keys = agent.loss.tensor_keys
    stored = recent.read()
    segments = stored.reshape(-1, stored.batch_size[-1])  # [K * num_envs, T]: each row a segment, time last
    if agent.memory is None:  # ppo: GAE over the stored segments, under the current critic
        with torch.no_grad():
            agent.estimator(segments)
        advantage = segments.get(keys.advantage).reshape(-1, 1)
    else:  # att_ppo: the memory's rows of this iteration's solve over memory and batch
        estimate = agent.estimator.last_memory_estimate
        n = segments.numel()
        if estimate is None or estimate.batch_size[0] < n:
            raise RuntimeError(f"the memory holds {0 if estimate is None else estimate.batch_size[0]} estimated rows, "
                               f"fewer than the {n} reused: the stored batches must be its most recent rows")
        observation = agent.memory.read([agent.memory.tensor_keys.observation])
        if not torch.equal(observation.get(agent.memory.tensor_keys.observation)[-n:],
                           segments.get("observation").reshape(n, -1).to(observation.device)):
            raise RuntimeError("the stored batches are not the memory's most recent rows (each batch must join both "
                               "after the update)")
        advantage = estimate.get(agent.estimator.tensor_keys.advantage)[-n:]
    flat = segments.reshape(-1)
    samples = TensorDict({
        "observation": flat.get("observation"), "action": flat.get("action"),
        keys.sample_log_prob: flat.get(keys.sample_log_prob), keys.advantage: advantage.to(flat.get("observation").dtype),
        keys.value_target: torch.zeros_like(advantage),
        keys.reused: torch.ones(flat.batch_size[0], 1, dtype=torch.bool),
    }, batch_size=flat.batch_size)
    samples.set(keys.proximal_log_prob, _log_prob(agent, samples).reshape(samples.get(keys.sample_log_prob).shape))
    return samples


def update_distance(agent: Agent, batch: TensorDictBase, reused: TensorDictBase | None) -> float:
    """How far the update moved the policy: the total-variation distance ``0.5 * mean |pi / pi_b - pi_k / pi_b|``
    over its samples, new and reused (:func:`~torchrl_attention.functional.reuse.reuse_total_variation`).

    Args:
        agent: the :class:`Agent`, its actor updated.
        batch: the new batch, marked by :func:`mark_new_samples`.
        reused: :func:`reused_samples` (None: the batch alone).
    """
    keys = agent.loss.tensor_keys
    names = ["observation", "action", keys.sample_log_prob, keys.proximal_log_prob]
    samples = batch.select(*names).reshape(-1)
    if reused is not None:
        samples = torch.cat([samples, reused.select(*names)])
    return float(reuse_total_variation(_log_prob(agent, samples), samples.get(keys.proximal_log_prob).reshape(-1),
                                       samples.get(keys.sample_log_prob).reshape(-1)))


def shrink_actor_lr(agent: Agent, distance: float, *, clip_epsilon: float, factor: float) -> float:
    """GePPO's learning-rate rule: the actor's learning rate over ``1 + factor`` when the update's
    ``distance`` exceeds ``clip_epsilon / 2`` (the distance PPO's clip allows); never raised again.

    Args:
        agent: the :class:`Agent` (its optimiser's parameter group named ``"actor"``).
        distance: :func:`update_distance`.

    Keyword Args:
        clip_epsilon: the band (``reuse.clip_epsilon``).
        factor: the shrink factor (``reuse.adapt_factor``).

    Returns:
        The actor's learning rate now.
    """
    group = _actor_group(agent)
    if distance > clip_epsilon / 2:
        group["lr"] = group["lr"] / (1.0 + factor)
    return group["lr"]


def actor_lr(agent: Agent) -> float:
    """The actor's learning rate now (the optimiser's parameter group named ``"actor"``)."""
    return _actor_group(agent)["lr"]


def _actor_group(agent: Agent) -> dict:
    return next(g for g in agent.optimizer.param_groups if g.get("name") == "actor")
