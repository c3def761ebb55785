"""A shadow critic: the other kind of critic, trained beside a run's own on the same data.

``shadow_critic=true`` (docs/training.md) gives a ``ppo`` run an attention critic (the default
encoder, ``beta_critic``, the whole memory of ``memory_capacity`` past transitions) and an attention
run ppo's MLP critic.  The shadow regresses on the run's own minibatches and value targets (one step
of its own Adam after each of the run's steps, the run's critic loss and gradient bound) and, for an
attention shadow, stores each batch with the run's value targets after the update, as the run's own
memory does.  What it is for is the held-out comparison of the two kinds on one run's data: both
critics value each new batch before either is updated on it (``critic/explained_variance``,
``shadow/explained_variance``).

It changes nothing the run computes: it is built under its own random stream (forked, seeded from
the run's seed), draws no random numbers afterwards (an attention shadow attends over its whole
memory), reads the batch without writing to it, and steps only its own parameters.
"""
from __future__ import annotations

import copy

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.objectives.utils import distance_loss

from torchrl_attention.critic import AttentionValueOperator
from torchrl_attention.encoder import make_encoder
from torchrl_attention.memory import AttentionMemory
from torchrl_attention.training.networks import make_mlp_critic

__all__ = ["SHADOW_SEED_OFFSET", "ShadowCritic"]

#: The shadow's networks are initialised from ``seed + SHADOW_SEED_OFFSET``, in a forked random stream.
SHADOW_SEED_OFFSET = 20_000


class ShadowCritic:
    """The other kind of critic than a run's, trained on the run's minibatches and value targets.

    Args:
        kind: ``"mlp"`` (ppo's critic) or ``"attention"`` (an attention critic over its own memory).
        obs_dim: the observation width.

    Keyword Args:
        seed: the run's seed (the shadow's initialisation uses ``seed + SHADOW_SEED_OFFSET``).
        num_cells: the MLP critic's hidden layers.
        beta: the attention critic's softmax temperature.
        memory_capacity: the attention critic's memory, in transitions.
        lr, eps: its Adam's.
        max_grad_norm: the gradient-norm bound of each step.
        loss_critic_type: the regression loss (``"l2"``, ``"l1"``, ``"smooth_l1"``), as the run's.
        preprocess: a first layer shared with the run's networks (running observation statistics).
        device: where it lives.

    Examples:
        >>> shadow = ShadowCritic("mlp", 3, seed=0, num_cells=(8,), beta=10.0, memory_capacity=10,
        ...                       lr=1e-3, eps=1e-5, max_grad_norm=0.5, loss_critic_type="l2")
        >>> td = TensorDict({"observation": torch.randn(6, 3), "value_target": torch.ones(6, 1)}, [6])
        >>> shadow.values(td).shape
        torch.Size([6])
        >>> before = shadow.values(td)
        >>> shadow.step(td); shadow.steps
        1
        >>> bool((shadow.values(td) - 1).abs().mean() < (before - 1).abs().mean())  # towards the targets
        True
    """

    def __init__(self, kind: str, obs_dim: int, *, seed: int, num_cells: tuple[int, ...], beta: float,
                 memory_capacity: int, lr: float, eps: float, max_grad_norm: float, loss_critic_type: str,
                 preprocess: nn.Module | None = None, device: torch.device | str = "cpu") -> None:
        if kind not in ("mlp", "attention"):
            raise ValueError(f"kind must be 'mlp' or 'attention', got {kind!r}")
        self.kind = kind
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed + SHADOW_SEED_OFFSET)
            if kind == "mlp":
                self.memory = None
                self.critic = make_mlp_critic(obs_dim, num_cells=tuple(num_cells), preprocess=preprocess).to(device)
            else:
                self.memory = AttentionMemory(memory_capacity, device=device)
                encoder = make_encoder(obs_dim)
                encoder = (nn.Sequential(preprocess, encoder) if preprocess is not None else encoder).to(device)
                self.critic = AttentionValueOperator(encoder, self.memory, beta=beta)
        own = [p for p in self.critic.parameters() if p.requires_grad]
        shared = set() if preprocess is None else {id(p) for p in preprocess.parameters()}
        self.params = [p for p in own if id(p) not in shared]
        self.optimizer = torch.optim.Adam(self.params, lr=lr, eps=eps)
        self.max_grad_norm = float(max_grad_norm)
        self.loss_critic_type = loss_critic_type
        self.steps, self._loss_sum = 0, 0.0

    def _value(self, observation: torch.Tensor) -> torch.Tensor:
        td = TensorDict({"observation": observation}, batch_size=observation.shape[:1])
        return self.critic(td).get("state_value").reshape(-1)

    @torch.no_grad()
    def values(self, batch: TensorDictBase) -> torch.Tensor:
        """The shadow's values of ``batch``'s states (flat), over its memory as it stands."""
        obs = batch.get("observation")
        return self._value(obs.reshape(-1, obs.shape[-1]))

    def step(self, minibatch: TensorDictBase) -> None:
        """One regression step on ``minibatch``'s ``"observation"`` and ``"value_target"``."""
        value = self._value(minibatch.get("observation"))
        loss = distance_loss(value, minibatch.get("value_target").reshape(-1).to(value.dtype),
                             self.loss_critic_type).mean()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.params, self.max_grad_norm)
        self.optimizer.step()
        self.steps += 1
        self._loss_sum += loss.item()

    def store(self, batch: TensorDictBase) -> None:
        """After the update: an attention shadow's memory takes the batch with the run's value targets."""
        if self.memory is not None:
            self.memory.extend(batch)

    def state_dict(self) -> dict:
        """The critic's and its optimiser's state, and the memory's (an attention shadow)."""
        state = {"critic": self.critic.state_dict(), "optimizer": self.optimizer.state_dict()}
        if self.memory is not None:
            state["memory"] = self.memory.state_dict()
        return state

    def load_state_dict(self, state_dict: dict) -> None:
        """Restore :meth:`state_dict`'s (a checkpoint's)."""
        self.critic.load_state_dict(state_dict["critic"])
        self.optimizer.load_state_dict(copy.deepcopy(state_dict["optimizer"]))  # Adam keeps what it is given
        if self.memory is not None:
            self.memory.load_state_dict(state_dict["memory"])

    def mean_loss(self) -> float | None:
        """The mean regression loss of the steps since the last call (None if none), then reset."""
        out = self._loss_sum / self.steps if self.steps else None
        self.steps, self._loss_sum = 0, 0.0
        return out
