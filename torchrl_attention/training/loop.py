"""The pieces of the training loop (thesis Algorithm 1): estimate, optimise, and what they log.

``scripts/train.py`` is a flat loop over these; README's pipeline example can call
:func:`optimise` the same way.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import torch
from tensordict import TensorDictBase
from torchrl.objectives import LossModule

from torchrl_attention.functional import segment_returns
from torchrl_attention.loss import ReuseClipPPOLoss

if TYPE_CHECKING:
    from torchrl_attention.training.agent import Agent

__all__ = ["adam_step_ratio", "clip_gradients", "estimate", "finished_episode_returns", "mark_segment_ends",
           "optimise", "prepare_batch", "spread_signal"]


def prepare_batch(agent: Agent, batch: TensorDictBase) -> TensorDictBase:
    """What the estimator is given: the rewards scaled (``reward_norm``), then the segments ended.

    Order matters: the reward scaler reads ``("next", "done")`` *before*
    :func:`mark_segment_ends` sets it at the batch end, so its running
    discounted return is reset at episode ends only and runs on across
    batches; the estimator then sees every row's last step as a segment end.

    Args:
        agent: the :class:`Agent` (its ``reward_scaler`` may be ``None``).
        batch: a collected ``[num_envs, T]`` batch.

    Returns:
        ``batch``, with scaled rewards and segment ends written in place.
    """
    if agent.reward_scaler is not None:
        batch.set(("next", "reward"),
                  agent.reward_scaler(batch.get(("next", "reward")), batch.get(("next", "done"))))
    return mark_segment_ends(batch)


def estimate(agent: Agent, batch: TensorDictBase) -> TensorDictBase:
    """The estimate phase: :func:`prepare_batch`, then the estimator.

    Args:
        agent: the :class:`Agent`.
        batch: a collected ``[num_envs, T]`` batch.

    Returns:
        ``batch``, with scaled rewards and ``"advantage"``, ``"value_target"``
        and ``"state_value"`` written in place.
    """
    prepare_batch(agent, batch)
    with torch.no_grad():
        agent.estimator(batch)
    return batch


def optimise(
    loss: LossModule,
    optimizer: torch.optim.Optimizer,
    batch: TensorDictBase,
    *,
    epochs: int,
    minibatch_size: int,
    max_grad_norm: float,
    per_module: bool = True,
    after_step: Callable[[TensorDictBase], None] | None = None,
    reused: TensorDictBase | None = None,
    extra_loss: LossModule | None = None,
) -> dict[str, float]:
    """The optimise phase: ``epochs`` passes of shuffled minibatches of the flat batch.

    Each minibatch step: the loss (a PPO-style loss writing ``"loss_objective"``,
    ``"loss_critic"``, ``"loss_entropy"``, ``"entropy"``, ``"kl_approx"`` and
    ``"clip_fraction"``), the backward of the sum of its three terms, the gradients clipped
    by :func:`clip_gradients` (each of the optimiser's parameter groups on its own, or all
    together), one optimiser step.  The minibatches are drawn with ``torch.randperm`` (the
    global generator).

    Args:
        loss: e.g. ``ClipPPOLoss``; its critic attends over the memory as it stands (add the
            batch to the memory after this call: no self-leakage).
        optimizer: over the loss's parameters; one parameter group per module, named by its
            ``"name"`` entry (its index when unnamed).
        batch: the estimated batch (``"advantage"`` and ``"value_target"`` written).

    Keyword Args:
        epochs: passes over the batch.
        minibatch_size: transitions per step.
        max_grad_norm: the gradient-norm bound.
        per_module: clip each parameter group to ``max_grad_norm`` on its own (else all together).
        after_step: called with each minibatch after its step (a shadow critic's regression on the
            same minibatches); it must not change the minibatch.
        reused: samples of reused batches (:func:`~torchrl_attention.training.reuse.reused_samples`), for
            a :class:`~torchrl_attention.loss.ReuseClipPPOLoss` whose batch is marked
            (:func:`~torchrl_attention.training.reuse.mark_new_samples`): each epoch shuffles them too and
            splits them into as many chunks as the batch's minibatches, each step's minibatch is the batch's
            with one chunk beside it (the same steps, the critic's loss on the batch's rows as without them;
            ``after_step`` sees the batch's rows).  None: the batch alone.
        extra_loss: a loss module over each minibatch's batch rows (its ``in_keys`` are selected from the
            batch), e.g. :class:`~torchrl_attention.bisimulation.BisimulationLoss`: each ``"loss_<name>"``
            it writes joins the sum that is backpropagated and is logged as ``loss/<name>``.

    Returns:
        Means over the steps, by ``metrics.csv`` column: ``loss/objective``, ``loss/critic``,
        ``loss/entropy``, ``loss/total``, ``train/entropy``, ``train/kl_approx``,
        ``train/clip_fraction``, ``train/grad_norm`` (all groups together),
        ``train/grad_norm_<group>`` for each parameter group and ``loss/<name>`` for each of
        ``extra_loss``'s terms.
    """
    keys = ["observation", "action", loss.tensor_keys.sample_log_prob, "advantage", "value_target"]
    if isinstance(loss, ReuseClipPPOLoss):  # the batch's marks (and the reused samples', when any)
        keys += [loss.tensor_keys.proximal_log_prob, loss.tensor_keys.reused]
    if reused is not None:
        reused = reused.select(*keys)
    if extra_loss is not None:
        keys += [key for key in extra_loss.in_keys if key not in keys]
    data = batch.select(*keys).reshape(-1)
    groups = [group["params"] for group in optimizer.param_groups]
    names = [group.get("name", str(i)) for i, group in enumerate(optimizer.param_groups)]
    sums: dict[str, torch.Tensor] = {}
    steps = 0
    for _ in range(epochs):
        minibatches = torch.randperm(data.shape[0]).split(minibatch_size)
        chunks = None if reused is None else torch.randperm(reused.shape[0]).tensor_split(len(minibatches))
        for i, idx in enumerate(minibatches):
            out = loss(data[idx] if chunks is None else torch.cat([data[idx], reused[chunks[i]]]))
            total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
            extra = {}
            if extra_loss is not None:
                extra = {f"loss/{key[5:]}": value for key, value in extra_loss(data[idx]).items()
                         if key.startswith("loss_")}
                total = total + sum(extra.values())
            optimizer.zero_grad(set_to_none=True)
            total.backward()
            norms = clip_gradients(groups, max_grad_norm, per_module=per_module)
            optimizer.step()
            step = {
                "loss/objective": out["loss_objective"], "loss/critic": out["loss_critic"],
                "loss/entropy": out["loss_entropy"], "loss/total": total, "train/entropy": out["entropy"],
                "train/kl_approx": out["kl_approx"], "train/clip_fraction": out["clip_fraction"],
                "train/grad_norm": norms.norm(),
                **{f"train/grad_norm_{name}": norm for name, norm in zip(names, norms)}, **extra,
            }
            for key, value in step.items():  # sums in the loss's dtype, from 0
                sums[key] = sums.get(key, 0.0) + value.detach()
            steps += 1
            if after_step is not None:
                after_step(data[idx])
    return {key: (value / steps).item() for key, value in sums.items()}


@torch.no_grad()
def adam_step_ratio(optimizer: torch.optim.Adam) -> torch.Tensor:
    """Adam's latest step of each parameter group, relative to the learning rate.

    Per element, Adam moves a parameter by ``lr * m_hat / (sqrt(v_hat) + eps)``; this returns,
    per group, the mean over its elements of ``|m_hat| / (sqrt(v_hat) + eps)``. A ratio near 1
    is a full step of ``lr``; a ratio far below 1 means the gradient's sign keeps changing, or
    that ``sqrt(v_hat)`` is small next to ``eps`` (gradients scaled down by a clip).

    Returns:
        ``[len(param_groups)]`` ratios (0 for a group not stepped yet).

    Examples:
        >>> w = torch.nn.Parameter(torch.zeros(3))
        >>> opt = torch.optim.Adam([w], lr=0.1, eps=1e-5)
        >>> w.grad = torch.full((3,), 1e-6); opt.step()
        >>> round(adam_step_ratio(opt).item(), 3)  # a gradient far below eps: a tenth of a step
        0.091
    """
    out = []
    for group in optimizer.param_groups:
        beta1, beta2 = group["betas"]
        total, count = 0.0, 0
        for p in group["params"]:
            state = optimizer.state.get(p, {})
            if "step" not in state:
                continue
            t = float(state["step"])
            m_hat = state["exp_avg"] / (1 - beta1 ** t)
            v_hat = state["exp_avg_sq"] / (1 - beta2 ** t)
            total += float((m_hat.abs() / (v_hat.sqrt() + group["eps"])).sum())
            count += p.numel()
        out.append(total / count if count else 0.0)
    return torch.tensor(out)


def clip_gradients(groups: list[list[torch.Tensor]], max_norm: float, *, per_module: bool) -> torch.Tensor:
    """Clip gradients in place to ``max_norm``, per group or over all; return each group's norm.

    Args:
        groups: lists of parameters (here: the actor's, the critic's).
        max_norm: the bound of the gradient norm.

    Keyword Args:
        per_module: clip each group on its own (one group's large gradient
            does not shrink another's step) or all groups as one vector (the
            ``clip_grad_norm_`` of all parameters).

    Returns:
        The ``[len(groups)]`` gradient norms before clipping.

    Examples:
        >>> a, b = torch.zeros(2, requires_grad=True), torch.zeros(1, requires_grad=True)
        >>> a.grad, b.grad = torch.tensor([3.0, 4.0]), torch.tensor([0.1])
        >>> clip_gradients([[a], [b]], 1.0, per_module=True)
        tensor([5.0000, 0.1000])
        >>> a.grad, b.grad
        (tensor([0.6000, 0.8000]), tensor([0.1000]))
    """
    with_grad = [[p for p in g if p.grad is not None] for g in groups]
    norms = torch.stack([
        torch.nn.utils.get_total_norm([p.grad for p in g]) if g else torch.zeros(()) for g in with_grad
    ])
    if per_module:
        for g, norm in zip(with_grad, norms):
            if g:
                torch.nn.utils.clip_grads_with_norm_(g, max_norm, norm)
    else:
        flat = [p for g in with_grad for p in g]
        torch.nn.utils.clip_grads_with_norm_(flat, max_norm, torch.nn.utils.get_total_norm([p.grad for p in flat]))
    return norms


def finished_episode_returns(batch: TensorDictBase) -> torch.Tensor:
    """Undiscounted (raw-reward) returns of the episodes that end in ``batch``.

    Reads ``("next", "episode_reward")`` (``RewardSum``) at the steps where
    ``("next", "done")`` is set; an episode that began in an earlier batch
    counts in full.

    Examples:
        >>> from tensordict import TensorDict
        >>> batch = TensorDict({"next": {
        ...     "episode_reward": torch.tensor([[1.0], [2.0], [1.0]]),
        ...     "done": torch.tensor([[False], [True], [False]])}}, [3])
        >>> finished_episode_returns(batch)
        tensor([2.])
    """
    done = batch.get(("next", "done"))
    return batch.get(("next", "episode_reward"))[done]


def spread_signal(batch: TensorDictBase) -> float | None:
    """How the batch's advantages push the Gaussian policy's spread: ``corr(A, u)``, ``u = mean_d(z_d^2 - 1)``.

    ``z = (action - loc) / scale`` is each action's standardised deviation under the policy that
    collected it.  The policy-gradient term of a Gaussian's log standard deviation is
    ``A * (z^2 - 1)`` per action dimension, so a negative correlation (actions far from the mean
    have lower advantage) narrows the policy under the update and a positive one widens it; near 0
    the advantages carry no information about the spread, and whatever the loss's per-minibatch
    advantage normalisation scales up moves it at random.  The correlation is scale-free: what
    normalisation does to ``A`` does not change it.

    Args:
        batch: a flat or ``[*B, T]`` batch with ``"advantage"``, ``"action"``, ``"loc"`` and ``"scale"``
            (what :func:`~torchrl_attention.training.networks.make_actor`'s collector batches hold).

    Returns:
        The Pearson correlation over the batch's transitions, or None when either side has no spread.

    Examples:
        >>> from tensordict import TensorDict
        >>> z = torch.tensor([[-2.0], [-0.5], [0.1], [1.5], [3.0]])
        >>> batch = TensorDict({"action": 1.0 + 0.5 * z, "loc": torch.ones(5, 1), "scale": torch.full((5, 1), 0.5),
        ...                     "advantage": -(z ** 2)}, [5])
        >>> round(spread_signal(batch), 6)  # advantage falls with the distance from the mean: narrowing
        -1.0
    """
    z = (batch.get("action") - batch.get("loc")) / batch.get("scale")
    u = (z.square() - 1).mean(-1).reshape(-1).double()
    advantage = batch.get("advantage").reshape(-1).double()
    if advantage.numel() != u.numel():
        raise ValueError(f"batch: advantage has {advantage.numel()} entries for {u.numel()} actions")
    a, u = advantage - advantage.mean(), u - u.mean()
    norm = float(a.norm() * u.norm())
    return float(a @ u) / norm if norm > 0 else None


def explained_variance(batch: TensorDictBase) -> float | None:
    """How much of the value targets' variance the critic's values explain: ``1 - Var(y - V) / Var(y)``.

    ``y`` is the batch's ``"value_target"`` and ``V`` its ``"state_value"``, both as the estimate phase
    wrote them: the critic's values of the batch before the update on it, and (for an attention
    critic) before the batch joins the memory, so the batch is held out for every critic.  1 is a
    perfect prediction, 0 no better than the targets' mean, below 0 worse (Stable-Baselines3 logs the
    same as ``train/explained_variance``).  :func:`explained_variance_of` is the same on tensors.

    Args:
        batch: a flat or ``[*B, T]`` batch with ``"value_target"`` and ``"state_value"``.

    Returns:
        The explained variance over the batch's transitions, or None when the targets do not vary.

    Examples:
        >>> from tensordict import TensorDict
        >>> y = torch.tensor([[1.0], [2.0], [3.0], [4.0]])
        >>> explained_variance(TensorDict({"value_target": y, "state_value": y + 0.5}, [4]))  # a constant offset
        1.0
        >>> explained_variance(TensorDict({"value_target": y, "state_value": torch.zeros(4, 1)}, [4]))
        0.0
    """
    return explained_variance_of(batch.get("value_target"), batch.get("state_value"))


def explained_variance_of(target: torch.Tensor, value: torch.Tensor) -> float | None:
    """``1 - Var(target - value) / Var(target)`` over all entries (in float64), None when ``target``
    does not vary (fewer than two entries included).

    Examples:
        >>> explained_variance_of(torch.tensor([1.0, 3.0]), torch.tensor([2.0, 2.0]))
        0.0
    """
    target, value = target.reshape(-1).double(), value.reshape(-1).double()
    if target.numel() != value.numel():
        raise ValueError(f"batch: state_value has {value.numel()} entries for {target.numel()} value targets")
    spread = float(target.var(unbiased=False)) if target.numel() > 1 else 0.0
    return 1.0 - float((target - value).var(unbiased=False)) / spread if spread > 0 else None


def finished_returns(batch: TensorDictBase, *, gamma: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Value targets that no critic made: each transition's discounted return to its episode's end.

    Only a transition whose episode terminates within the batch has one (``("next", "terminated")``).
    An episode cut by the time limit (``("next", "truncated")``) or by the end of the batch's row has
    no Monte Carlo return: its sum stops where the value a critic learns does not (the value after
    a time limit is bootstrapped, not zero), so the sum is short of that value by ``gamma ** k``
    times the value at the cut, ``k`` steps on, and no critic could predict it.  The rewards are the
    batch's as they stand (after reward scaling, in the value targets' units).

    Args:
        batch: a ``[*B, T]`` batch (time last) with ``("next", "reward")``, ``("next", "done")`` and
            ``("next", "terminated")``; its rows' last steps are segment ends (``done``) or are
            taken as such.

    Keyword Args:
        gamma: the discount.

    Returns:
        ``(returns [N], finished [N])`` over the flat batch: the discounted return of every
        transition to its segment's end, and whether its episode terminates in the batch (where the
        return is a Monte Carlo value target).

    Examples:
        >>> from tensordict import TensorDict
        >>> flag = lambda *v: torch.tensor(v).reshape(1, 4, 1)
        >>> batch = TensorDict({"next": {"reward": torch.ones(1, 4, 1), "done": flag(False, True, False, False),
        ...                              "terminated": flag(False, True, False, False)}}, [1, 4])
        >>> returns, finished = finished_returns(batch, gamma=0.5)
        >>> returns.tolist(), finished.tolist()  # the second episode is cut by the batch's end
        ([1.5, 1.0, 1.5, 1.0], [True, True, False, False])
    """
    reward = batch.get(("next", "reward")).reshape(-1)
    done = batch.get(("next", "done")).clone()
    done[..., -1, :] = True  # a row's last step ends its segment
    done = done.reshape(-1).bool()
    ended = batch.get(("next", "terminated")).reshape(-1).bool()
    returns = segment_returns(reward, done, gamma=gamma)
    index = torch.arange(done.numel(), device=done.device)
    last = torch.where(done, index, done.numel())  # each segment's last transition: the next done at or after
    last = torch.flip(torch.cummin(torch.flip(last, [0]), 0).values, [0])
    return returns, ended[last]


def mark_segment_ends(batch: TensorDictBase) -> TensorDictBase:
    """Set ``("next", "done")`` at the last step of every environment's segment.

    A collected batch is ``[num_envs, T]``; the step at ``T - 1`` continues in
    the next batch, but within this batch (and once flattened into the
    attention memory) its successor is not the following row. ``done``
    marks termination, truncation *or the end of a collected batch*
    (docs/method.md#objects);
    ``terminated`` is untouched, so every estimator bootstraps there. Call it
    after reading episode statistics (it is not a finished episode).

    Examples:
        >>> from tensordict import TensorDict
        >>> batch = TensorDict({"next": {"done": torch.zeros(2, 3, 1, dtype=torch.bool)}}, [2, 3])
        >>> mark_segment_ends(batch)["next", "done"].squeeze(-1)
        tensor([[False, False,  True],
                [False, False,  True]])
    """
    done = batch.get(("next", "done")).clone()
    done[..., -1, :] = True
    batch.set(("next", "done"), done)
    return batch


