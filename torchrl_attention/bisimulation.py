"""BisimulationLoss: the encoder objective as a TorchRL loss module.

Keys and wiring only: the math is :mod:`torchrl_attention.functional.bisimulation`
(docs/method.md#the-encoder-objective).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import NestedKey, TensorDict, TensorDictBase
from torch import nn
from torchrl.objectives import LossModule

from torchrl_attention.functional.bisimulation import _check_positive, _check_unit, bisimulation_loss

__all__ = ["BisimulationLoss"]


class BisimulationLoss(LossModule):
    """Regress an encoder's embedding distances onto a sampled on-policy bisimulation metric.

    Each call pairs every transition of the (flattened) batch with another of the same batch,
    drawn as ``torch.randperm`` (the global generator), runs the encoder over the states and the
    next states in one pass, and writes ``"loss_bisim"``: ``coeff`` times
    :func:`~torchrl_attention.functional.bisimulation.bisimulation_loss`.  Add it to the other loss
    terms, as ClipPPOLoss's ``"loss_critic"`` is added; its gradient reaches the encoder alone (give
    it the attention critic's ``critic.encoder``, whose parameters the critic's optimiser holds).

    Args:
        encoder: phi, mapping observations ``[*B, *obs_shape]`` to ``[*B, d]``.

    Keyword Args:
        gamma: the metric's discount, in ``[0, 1]`` (the run's own by default in the app).
        reward_scale: embedding distance per unit of reward difference, > 0 (default 1).
        coeff: the term's weight, > 0 (default 1).
        validate: run the metric's checks that read tensor values (the pairs' range, no NaN or inf
            in the rewards; default ``True``); ``False`` skips them.

    Examples:
        >>> from tensordict import TensorDict
        >>> from torchrl_attention.encoder import make_encoder
        >>> loss = BisimulationLoss(make_encoder(3), gamma=0.99)
        >>> td = TensorDict({"observation": torch.randn(8, 3),
        ...                  "next": {"observation": torch.randn(8, 3), "reward": torch.randn(8, 1),
        ...                           "terminated": torch.zeros(8, 1, dtype=torch.bool)}}, [8])
        >>> out = loss(td)
        >>> out["loss_bisim"].shape, out["loss_bisim"].requires_grad
        (torch.Size([]), True)
    """

    @dataclass
    class _AcceptedKeys:
        """The keys the loss reads.

        Attributes:
            observation: the state. Defaults to ``"observation"``.
            next_observation: the next state. Defaults to ``("next", "observation")``.
            reward: the transition's reward. Defaults to ``("next", "reward")``.
            terminated: whether the transition ended in termination. Defaults to ``("next", "terminated")``.
        """

        observation: NestedKey = "observation"
        next_observation: NestedKey = ("next", "observation")
        reward: NestedKey = ("next", "reward")
        terminated: NestedKey = ("next", "terminated")

    default_keys = _AcceptedKeys
    out_keys = ["loss_bisim"]

    def __init__(self, encoder: nn.Module, *, gamma: float, reward_scale: float = 1.0, coeff: float = 1.0,
                 validate: bool = True):
        super().__init__()
        if not isinstance(encoder, nn.Module):
            raise ValueError(f"encoder must be an nn.Module, got {type(encoder).__name__}")
        if not isinstance(validate, bool):
            raise ValueError(f"validate must be a bool, got {validate!r}")
        self.validate = validate
        self.gamma = _check_unit("gamma", gamma)
        self.reward_scale, self.coeff = _check_positive("reward_scale", reward_scale), _check_positive("coeff", coeff)
        self.encoder = encoder

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass  # no value estimator

    @property
    def in_keys(self) -> list[NestedKey]:
        keys = self.tensor_keys
        return [keys.observation, keys.next_observation, keys.reward, keys.terminated]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        keys = self.tensor_keys
        flat = tensordict.reshape(-1)
        n = flat.shape[0]
        obs, next_obs = flat.get(keys.observation), flat.get(keys.next_observation)
        reward, terminated = flat.get(keys.reward), flat.get(keys.terminated)
        for name, key, t in (("reward", keys.reward, reward), ("terminated", keys.terminated, terminated)):
            if t.numel() != n:
                raise ValueError(f"{name} ({key}) must hold one entry per transition, got shape {tuple(t.shape)} "
                                 f"for {n} transitions")
        embedding = self.encoder(torch.cat([obs, next_obs.to(obs.dtype)]))
        loss = bisimulation_loss(embedding[:n], embedding[n:], reward.reshape(n), terminated.reshape(n),
                                 torch.randperm(n, device=embedding.device),
                                 gamma=self.gamma, reward_scale=self.reward_scale, validate=self.validate)
        return TensorDict({"loss_bisim": self.coeff * loss}, batch_size=[])
