"""The networks of the training app: the Gaussian MLP actor and the ``ppo`` variant's MLP critic."""
from __future__ import annotations

import math
from typing import Any

from tensordict.nn import AddStateIndependentNormalScale, TensorDictModule
from torch import nn
from torchrl.envs import ExplorationType
from torchrl.modules import MLP, IndependentNormal, ProbabilisticActor, ValueOperator

__all__ = ["make_actor", "make_mlp_critic"]


def _orthogonal_init(module: nn.Module, last_gain: float) -> None:
    """SB3 / CleanRL initialisation: orthogonal weights, zero biases."""
    linears = [m for m in module.modules() if isinstance(m, nn.Linear)]
    for i, layer in enumerate(linears):
        gain = last_gain if i == len(linears) - 1 else math.sqrt(2.0)
        nn.init.orthogonal_(layer.weight, gain=gain)
        nn.init.zeros_(layer.bias)


def make_actor(obs_dim: int, action_spec: Any, *, num_cells: tuple[int, ...] = (64, 64),
               preprocess: nn.Module | None = None) -> ProbabilisticActor:
    """Gaussian MLP policy with a state-independent scale (SB3 / CleanRL style).

    ``observation -> MLP(tanh) -> loc``; ``scale = exp(log_std)`` with
    ``log_std`` a free parameter initialised at 0; the action is an
    :class:`~torchrl.modules.IndependentNormal` sample (not squashed: MuJoCo
    clamps controls to their range, as SB3 clips them). The log-probability is
    written under the key ``ClipPPOLoss`` reads. ``preprocess`` (a
    :class:`~torchrl_attention.obs_norm.RunningObservationNorm`, say) runs first.

    Examples:
        >>> import torch
        >>> from torchrl.data import Bounded
        >>> actor = make_actor(3, Bounded(-1, 1, shape=(2,)))
        >>> from tensordict import TensorDict
        >>> td = actor(TensorDict({"observation": torch.zeros(5, 3)}, [5]))
        >>> td["action"].shape
        torch.Size([5, 2])
    """
    action_dim = action_spec.shape[-1]
    net = MLP(in_features=obs_dim, out_features=action_dim, num_cells=list(num_cells),
              activation_class=nn.Tanh)
    _orthogonal_init(net, last_gain=0.01)
    layers = [net, AddStateIndependentNormalScale(action_dim, scale_mapping="exp")]
    module = TensorDictModule(
        nn.Sequential(*([preprocess] if preprocess is not None else []), *layers),
        in_keys=["observation"], out_keys=["loc", "scale"],
    )
    return ProbabilisticActor(
        module, in_keys=["loc", "scale"], spec=action_spec,
        distribution_class=IndependentNormal, return_log_prob=True,
        default_interaction_type=ExplorationType.RANDOM,
    )


def make_mlp_critic(obs_dim: int, *, num_cells: tuple[int, ...] = (64, 64),
                    preprocess: nn.Module | None = None) -> ValueOperator:
    """The ``ppo`` critic: ``observation -> [preprocess] -> MLP(tanh) -> "state_value"``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> critic = make_mlp_critic(3)
        >>> critic(TensorDict({"observation": torch.zeros(5, 3)}, [5]))["state_value"].shape
        torch.Size([5, 1])
    """
    net = MLP(in_features=obs_dim, out_features=1, num_cells=list(num_cells),
              activation_class=nn.Tanh)
    _orthogonal_init(net, last_gain=1.0)
    return ValueOperator(nn.Sequential(preprocess, net) if preprocess is not None else net,
                         in_keys=["observation"])

