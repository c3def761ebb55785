"""AttentionGAE: TorchRL value estimator whose next states soft-transition over memory + batch.

Keys and wiring only; the math is :func:`torchrl_attention.functional.attention_gae`.
"""

from __future__ import annotations

import warnings
from contextlib import nullcontext
from dataclasses import dataclass

import torch
from tensordict import NestedKey, TensorDict, TensorDictBase, unravel_key
from torch import nn
from torchrl.objectives.utils import register_value_estimator
from torchrl.objectives.value import ValueEstimatorBase

from torchrl_attention.critic import AttentionValueOperator
from torchrl_attention.functional import attention_gae, segment_returns
from torchrl_attention.functional.checks import _as_number
from torchrl_attention.kernel import Kernel, as_kernel
from torchrl_attention.memory import AttentionMemory
from torchrl_attention.temperature import Temperature, temperature_from_older_arguments

__all__ = ["AttentionGAE", "VALUE_ESTIMATOR_NAME"]

VALUE_ESTIMATOR_NAME = "attention_gae"


#: GAE's arguments that cannot hold here, with the value AttentionGAE computes for and why.
_REFUSED = (
    ("differentiable", False, "the solve runs without gradient: the advantages and value targets are "
                              "constants of the loss, as GAE's are with differentiable=False"),
    ("skip_existing", None, "the values are computed over the memory and the batch at every call; a value "
                            "already in the batch would mix another critic's (or an older memory's) into the solve"),
    ("auto_reset_env", False, "the next state of a done step must be the episode's last state (TorchRL's "
                              "collectors keep it under 'next'), not the reset state"),
    ("group_key", None, "multi-agent groups are not supported: one agent's transitions per call"),
)


def _observation_key(value_network: nn.Module, memory: AttentionMemory | None, observation_key) -> NestedKey:
    """The estimator's observation key: the one given, else the critic's input key (an attention critic's,
    or any value network's with a single input key), else the memory's, else ``"observation"``.  The
    batch's states are read under it, and the memory's under the memory's own key: a key given that
    differs from the critic's or the memory's is refused, so states of two keys are never joined."""
    in_keys = getattr(value_network, "in_keys", None)
    critic_key = unravel_key(in_keys[0]) if isinstance(in_keys, (list, tuple)) and len(in_keys) == 1 else None
    memory_key = None if memory is None else memory.tensor_keys.observation
    key = unravel_key(observation_key) if observation_key is not None else critic_key or memory_key or "observation"
    for who, other in (("the value_network's input key", critic_key), ("the memory's observation key", memory_key)):
        if other is not None and other != key:
            raise ValueError(f"observation_key {key!r} differs from {who} {other!r}: the estimator would "
                             f"join states of two keys; leave observation_key out (it follows the critic)")
    return key


@register_value_estimator(VALUE_ESTIMATOR_NAME, default_kwargs={"gamma": 0.99, "lmbda": 0.95})
class AttentionGAE(ValueEstimatorBase):
    """Attention-GAE (thesis 4.3, docs/method.md#attention-gae-and-attention-returns): advantages over memory + batch.

    The next state of every transition soft-transitions to similar states among all the
    transitions of the memory and the batch (and the dangling next states), with weights
    ``softmax(beta_ret * k(phi(s'_i), phi(key_j)))``; the advantage solves the implicit-MDP
    system exactly (``recursion="implicit"``) or runs along the real trajectory
    (``recursion="trajectory"``).  Values: with an :class:`AttentionValueOperator` critic,
    batch states (and dangling next states) are valued by attention over the memory and memory
    states leave-one-out; with any other value network, by that network.  While the memory is
    empty the critic's empty-memory rule values the batch: its ``empty_value``, or leave-one-out
    attention over the batch's own Monte Carlo returns
    (:meth:`~torchrl_attention.critic.AttentionValueOperator.values_over_memory`).

    A drop-in for :class:`torchrl.objectives.value.GAE`: ``AttentionGAE(gamma=, lmbda=,
    value_network=)`` with any value network and nothing else attends over **the batch alone**
    (no memory) with the **identity embedding** of the observation (``nn.Identity()``); in the
    hard-transition limit (large ``beta_ret``, or ``beta_ker``, on distinct states) it is GAE.
    With an :class:`AttentionValueOperator` the defaults are the critic's memory and encoder.

    ``forward`` writes ``"advantage"``, ``"value_target"`` and ``"state_value"`` for the batch
    (shape ``[*B, T, 1]``, time last, like :class:`torchrl.objectives.value.GAE`); the last step
    of every row is the end of its segment and bootstraps from its next state.  The batch is
    not added to the memory: do that after the update (no self-leakage). The same solve gives the
    memory's rows theirs: ``last_memory_estimate`` holds them after each call (a TensorDict of
    ``[len(memory)]`` in :meth:`AttentionMemory.read` order, with ``"advantage"``, ``"value_target"``
    and ``"state_value"``; ``None`` while the memory is empty), the advantages of past transitions
    under the current critic that a policy update reusing them reads.

    Three ways to use it: call it on the batch before the loss; ``loss.make_value_estimator(
    estimator)`` (ClipPPOLoss, A2CLoss, ReinforceLoss), after which the loss calls it when the
    batch has no ``"advantage"``; or by name, ``"attention_gae"``, through TorchRL's registry:
    ``torchrl.objectives.utils.build_value_estimator(loss, "attention_gae", memory=...)`` then
    ``loss.make_value_estimator(that)``.  (``loss.make_value_estimator("attention_gae")`` itself
    is refused by the stock losses, which check ``SUPPORTED_VALUE_ESTIMATORS``.)

    Keyword Args:
        gamma: discount in [0, 1].
        lmbda: GAE lambda in [0, 1].
        value_network: the critic: an :class:`AttentionValueOperator` (its encoder and memory
            are used unless given here) or any module writing the value key.
        memory: the :class:`AttentionMemory` of past transitions (default: the critic's for an
            attention critic; none for any other value network: the batch alone).
        encoder: the embedding phi for the soft transitions (default: the critic's encoder for
            an attention critic; ``nn.Identity()``, the observation itself, for any other).
        ret_temperature: how the soft transitions' inverse temperature ``beta_ret`` is set (default: a
            :class:`~torchrl_attention.temperature.FixedTemperature` of 100, the thesis's): a fixed one
            (a number is short for it) or ``CalibratedTemperature(effective_keys)``, chosen from the data at
            every call: the geometric mean of the betas at which W''s rows have ``effective_keys``
            effective successors ``1 / sum_j W'_ij^2`` (>= 1; the true successor counts), calibrated on at
            most ``max_rows`` (512) evenly strided rows
            (:func:`~torchrl_attention.functional.calibrate_beta_ret`, the estimator's kernel and
            ``beta_ker``; docs/temperatures.md, design 4).  Not a learned one: the solve has no gradient.
            ``last_beta_ret`` holds the ``beta_ret`` of the latest call (``None`` before any call, and
            for a calibrated one after a call whose transitions are all terminated).
        beta_ret, target_keys: the same, the older way: ``beta_ret=b`` is ``ret_temperature=b``,
            ``target_keys=n`` is ``CalibratedTemperature(n)``.  Not with ``ret_temperature``.
        beta_ker: with a kernel's name, its inverse width (default 1); not with a
            :class:`~torchrl_attention.kernel.Kernel`, which holds its own.  :attr:`beta_ker` reads the
            kernel's.
        recursion: ``"implicit"`` (default) or ``"trajectory"``.
        kernel: the soft transitions' kernel (default: ``RBFKernel(1.0)``): a
            :class:`~torchrl_attention.kernel.Kernel` (``RBFKernel(beta_ker)``, ``softmax(beta_ret * k)``,
            the thesis's; ``GaussianKernel(beta_ker)``, ``softmax(-beta_ret * beta_ker * d^2)``, no cap on
            its sharpness; docs/temperatures.md), or its name, ``"rbf"`` or ``"gaussian"``.  Held as
            :attr:`kernel`.
        average_gae: normalise the batch's advantages to zero mean, unit std (as GAE's).
        observation_key: the batch's observation key (default: the critic's input key, for an
            attention critic or any value network with one input key; else the memory's; else
            ``"observation"``).  The memory's rows are read under the memory's own key, so a key
            given that differs from the critic's or the memory's is refused.
        solver_kwargs: extra keyword arguments for ``attention_gae`` (``topk``, ``tol``, ...).
        time_dim: ``None`` or ``-1``: time is the last batch dim (the default of :meth:`forward`).
        differentiable, skip_existing, auto_reset_env, group_key: :class:`~torchrl.objectives.value.GAE`'s,
            taken at GAE's defaults only; any other value is refused with the reason
            (docs/drop_in.md).
        vectorized, shifted, deactivate_vmap, value_chunk_size, num_chunks, num_chunk, value_chunk_dim,
            shifted_budget: :class:`~torchrl.objectives.value.GAE`'s, taken (and checked as GAE checks
            them) but without effect: the values of memory, batch and next states are computed in
            one pass, without ``vmap`` (docs/drop_in.md).
        gamma, lmbda, beta_ret and beta_ker may be 0-dim tensors (as GAE's gamma and lmbda may).
        validate: run the value checks of ``attention_gae`` and of the calibration (NaN / inf in
            the embeddings, rewards and values; default ``True``); ``False`` skips them (shapes are
            still checked).  An attention critic's values are checked by its own ``validate``.

    Examples:
        >>> from tensordict import TensorDict
        >>> from torchrl_attention import AttentionMemory, AttentionValueOperator, make_encoder
        >>> memory = AttentionMemory(capacity=100)
        >>> critic = AttentionValueOperator(make_encoder(3), memory)
        >>> estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, beta_ret=100.0)
        >>> n = 10
        >>> batch = TensorDict({"observation": torch.randn(n, 3),
        ...     "next": {"observation": torch.randn(n, 3), "reward": torch.ones(n, 1),
        ...              "done": torch.zeros(n, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(n, 1, dtype=torch.bool)}}, batch_size=[n])
        >>> batch = estimator(batch)
        >>> sorted(k for k in ("advantage", "value_target", "state_value") if k in batch.keys())
        ['advantage', 'state_value', 'value_target']
        >>> memory.extend(batch)  # after the update
        >>> len(memory)
        10

        As a drop-in for ``GAE``, over the batch alone and the raw observations:

        >>> from torchrl.modules import ValueOperator
        >>> mlp = ValueOperator(torch.nn.Linear(3, 1), in_keys=["observation"])
        >>> plain = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=mlp)
        >>> plain.memory is None, type(plain.encoder).__name__
        (True, 'Identity')
        >>> plain(batch)["advantage"].shape
        torch.Size([10, 1])
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys (``set_keys``), as in :class:`torchrl.objectives.value.GAE`.

        Attributes:
            advantage: where the advantage is written. Defaults to ``"advantage"``.
            value_target: where the value target is written. Defaults to ``"value_target"``.
            value: where the state value is written. Defaults to ``"state_value"``.
            reward: reward, under ``"next"``. Defaults to ``"reward"``.
            done: done flag, under ``"next"``. Defaults to ``"done"``.
            terminated: terminated flag, under ``"next"``. Defaults to ``"terminated"``.
            steps_to_next_obs: unused (no multi-step), kept for TorchRL compatibility.
            sample_log_prob: unused, kept for TorchRL compatibility.
        """

        advantage: NestedKey = "advantage"
        value_target: NestedKey = "value_target"
        value: NestedKey = "state_value"
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"
        steps_to_next_obs: NestedKey = "steps_to_next_obs"
        sample_log_prob: NestedKey = "action_log_prob"

    default_keys = _AcceptedKeys

    def __init__(
        self,
        *,
        gamma: float | torch.Tensor,
        lmbda: float | torch.Tensor,
        value_network: nn.Module,
        memory: AttentionMemory | None = None,
        encoder: nn.Module | None = None,
        ret_temperature: Temperature | float | None = None,
        beta_ret: float | torch.Tensor | None = None,
        beta_ker: float | torch.Tensor | None = None,
        recursion: str = "implicit",
        kernel: Kernel | str = "rbf",
        target_keys: float | None = None,
        average_gae: bool = False,
        observation_key: NestedKey | None = None,
        solver_kwargs: dict | None = None,
        device: torch.device | None = None,
        time_dim: int | None = None,
        differentiable: bool = False,
        skip_existing: bool | None = None,
        auto_reset_env: bool = False,
        group_key: NestedKey | None = None,
        vectorized: bool | None = None,
        shifted: bool = False,
        deactivate_vmap: bool = False,
        value_chunk_size: int | None = None,
        num_chunks: int | None = None,
        num_chunk: int | None = None,
        value_chunk_dim: int = 0,
        shifted_budget: int = 1,
        validate: bool = True,
        **kwargs,
    ):
        if value_network is None:
            raise ValueError("value_network is required: AttentionGAE values the states of the memory and the "
                             "batch with it (an AttentionValueOperator, or any module writing the value key)")
        if not callable(value_network):
            raise ValueError(f"value_network must be a module, got {type(value_network).__name__}")
        given = {"differentiable": differentiable, "skip_existing": skip_existing, "auto_reset_env": auto_reset_env,
                 "group_key": group_key}
        for name, value, why in _REFUSED:
            if given[name] != value:
                raise ValueError(f"{name}={given[name]!r} cannot hold here: {why}")
        # GAE's arguments without effect here (docs/drop_in.md) are taken and checked as GAE checks them
        super().__init__(value_network=value_network, device=device, shifted=shifted, deactivate_vmap=deactivate_vmap,
                         value_chunk_size=value_chunk_size, num_chunks=num_chunks, num_chunk=num_chunk,
                         value_chunk_dim=value_chunk_dim, shifted_budget=shifted_budget, **kwargs)
        self.vectorized = vectorized
        ret_temperature = temperature_from_older_arguments("ret_temperature", ret_temperature, beta_name="beta_ret",
                                                           beta=beta_ret, default_beta=100.0, target_keys=target_keys,
                                                           takes_learn_beta=False)
        gamma, lmbda = _as_number("gamma", gamma), _as_number("lmbda", lmbda)
        for name, value in (("gamma", gamma), ("lmbda", lmbda)):
            if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
                raise ValueError(f"{name} must be in [0, 1], got {value!r}")
        kernel = as_kernel("kernel", kernel, beta_ker)
        if recursion not in ("implicit", "trajectory"):
            raise ValueError(f"recursion must be 'implicit' or 'trajectory', got {recursion!r}")
        if time_dim is not None and not (isinstance(time_dim, int) and time_dim == -1):
            raise ValueError(f"time_dim must be None or -1 (time is the last batch dim), got {time_dim!r}")
        self.time_dim = time_dim
        #: the soft transitions' :class:`~torchrl_attention.kernel.Kernel`
        self.kernel = kernel
        if ret_temperature.learned:
            raise ValueError("ret_temperature cannot be learned: attention-GAE's solve runs without gradient, so "
                             "nothing would train it; use a FixedTemperature or a CalibratedTemperature")
        self.ret_temperature = ret_temperature
        attention_critic = isinstance(value_network, AttentionValueOperator)
        if memory is None and attention_critic:
            memory = value_network.memory
        if memory is not None and not isinstance(memory, AttentionMemory):
            raise ValueError(f"memory must be an AttentionMemory or None, got {type(memory).__name__}")
        if encoder is None:
            encoder = value_network.encoder if attention_critic else nn.Identity()
        if not isinstance(encoder, nn.Module):
            raise ValueError(f"encoder must be an nn.Module, got {type(encoder).__name__}")
        self.gamma, self.lmbda = float(gamma), float(lmbda)
        self.recursion = recursion
        self.average_gae = bool(average_gae)
        self.observation_key = _observation_key(value_network, memory, observation_key)
        self.solver_kwargs = dict(solver_kwargs or {})
        if not isinstance(validate, bool):
            raise ValueError(f"validate must be a bool, got {validate!r}")
        self.validate = validate
        self.__dict__["memory"] = memory  # by reference, like the critic's (None: the batch alone)
        self.__dict__["encoder"] = encoder  # the critic's own module: not registered twice
        self.last_solve = None  # the functional SolveInfo of the latest call
        self.last_beta_ret = None  # the beta_ret of the latest call (fixed, or calibrated)
        self.last_memory_estimate = None  # the memory rows' advantage, value target and value of the latest call
        self.__dict__["_workspace"] = None  # W' is written here once it is dense (see _solve_kwargs)

    def _solve_kwargs(self) -> dict:
        """``solver_kwargs``, plus the estimator's workspace for a dense W' (unless given)."""
        if self._workspace is None or "workspace" in self.solver_kwargs:
            return self.solver_kwargs
        return {**self.solver_kwargs, "workspace": self._workspace}

    def _keep_workspace(self, embedding: torch.Tensor, n_dangling: int) -> None:
        """After a call whose W' was dense: keep room for the next one's (N x (N + D)), so that
        it is written into memory already mapped instead of ~65k freshly faulted pages."""
        solve = self.last_solve
        if solve is None or solve.sparse:
            return
        n = embedding.shape[0]
        need = n * (n + n_dangling)
        ws = self._workspace
        if ws is None or ws.numel() < need or ws.dtype != embedding.dtype or ws.device != embedding.device:
            # room for a few more dangling keys than this batch had: D varies from batch to batch
            self.__dict__["_workspace"] = embedding.new_empty(n * (n + n_dangling + 64))

    @property
    def beta_ret(self) -> float | None:
        """The fixed ``beta_ret`` (:attr:`ret_temperature`'s beta); ``None`` for a calibrated one (its latest
        value is :attr:`last_beta_ret`)."""
        return None if self.ret_temperature.per_query else self.ret_temperature.beta

    @property
    def beta_ker(self) -> float:
        """The soft transitions' kernel's inverse width (:attr:`kernel`'s ``beta_ker``)."""
        return self.kernel.beta_ker

    @property
    def effective_keys(self) -> float | None:
        """A calibrated ``ret_temperature``'s effective number of successors; ``None`` for a fixed one."""
        return getattr(self.ret_temperature, "effective_keys", None)

    @property
    def target_keys(self) -> float | None:
        """:attr:`effective_keys`' older name, deprecated (a ``DeprecationWarning``)."""
        warnings.warn("AttentionGAE.target_keys is deprecated: read effective_keys (the same number)",
                      DeprecationWarning, stacklevel=2)
        return self.effective_keys

    @property
    def in_keys(self):
        obs = self.observation_key
        k = self.tensor_keys
        return [obs, ("next", obs), ("next", k.reward), ("next", k.done), ("next", k.terminated)]

    @property
    def out_keys(self):
        return [self.tensor_keys.advantage, self.tensor_keys.value_target, self.tensor_keys.value]

    def value_estimate(self, tensordict: TensorDictBase, target_params=None, next_value=None, **kwargs):
        """The value target of every transition of ``tensordict`` (runs :meth:`forward` on a copy)."""
        return self.forward(tensordict.clone(False)).get(self.tensor_keys.value_target)

    # ----------------------------------------------------------------- values

    def _values(self, obs: torch.Tensor, next_obs: torch.Tensor, n_memory: int, memory_values: torch.Tensor | None,
                dangling: torch.Tensor, reward: torch.Tensor, done: torch.Tensor):
        """Embeddings and values of all N states, and values of the dangling next states (0 elsewhere).

        An attention critic values them itself (:meth:`AttentionValueOperator.values_over_memory`:
        memory states leave-one-out, the rest over the memory, its empty-memory rule before any);
        any other value network is called on the states.
        """
        critic = self.value_network
        embedding, next_embedding = self.encoder(obs), self.encoder(next_obs)
        next_value = embedding.new_zeros(obs.shape[0])
        if isinstance(critic, AttentionValueOperator):
            shared = critic.encoder is self.encoder  # the critic's embeddings are these: not recomputed
            # the batch's own returns are read by the empty-memory rule only: not computed otherwise
            returns = (segment_returns(reward.to(embedding.dtype), done, gamma=self.gamma, validate=self.validate)
                       if n_memory == 0 else None)
            value, next_value[dangling] = critic.values_over_memory(
                obs, next_obs[dangling], n_memory=n_memory,
                memory_values=embedding.new_zeros(0) if memory_values is None else memory_values,
                returns=returns, embedding=embedding if shared else None,
                next_embedding=next_embedding[dangling] if shared else None)
            return embedding, next_embedding, value, next_value
        value_key = self.tensor_keys.value
        value = critic(TensorDict({self.observation_key: obs}, batch_size=obs.shape[:1])).get(value_key)
        if dangling.any():
            td = TensorDict({self.observation_key: next_obs[dangling]}, batch_size=[int(dangling.sum())])
            next_value[dangling] = critic(td).get(value_key).reshape(-1).to(next_value.dtype)
        return embedding, next_embedding, value.reshape(-1).to(embedding.dtype), next_value

    # ---------------------------------------------------------------- forward

    def forward(
        self,
        tensordict: TensorDictBase,
        *,
        params: TensorDictBase | None = None,
        target_params: TensorDictBase | None = None,
        time_dim: int | None = None,
    ) -> TensorDictBase:
        """Write advantage, value target and state value into ``tensordict`` (``[*B, T]``, time last)."""
        if tensordict.batch_dims < 1:
            raise ValueError(f"tensordict must have at least one batch dim (time), got {tensordict.batch_size}")
        if tensordict.batch_size.numel() == 0:
            raise ValueError(f"tensordict is empty (batch size {tuple(tensordict.batch_size)}): no transition to estimate")
        time_dim = self.time_dim if time_dim is None else time_dim
        if time_dim is not None and time_dim not in (-1, tensordict.batch_dims - 1):
            raise ValueError(f"time_dim must be the last batch dim, got {time_dim}")
        k = self.tensor_keys
        obs_key = self.observation_key
        for key in (obs_key, ("next", obs_key), ("next", k.reward), ("next", k.done), ("next", k.terminated)):
            if key not in tensordict.keys(include_nested=True):
                raise ValueError(f"tensordict is missing the key {key!r}")
        batch_shape = tensordict.batch_size
        flat = tensordict.reshape(-1)
        obs, next_obs = flat.get(obs_key), flat.get(("next", obs_key))
        reward = flat.get(("next", k.reward)).reshape(-1)
        terminated = flat.get(("next", k.terminated)).reshape(-1).bool()
        done = flat.get(("next", k.done)).reshape(-1).bool().clone()
        done.view(-1, batch_shape[-1])[:, -1] = True  # the end of each row ends its segment

        stored = self.memory.read() if self.memory is not None and len(self.memory) else None
        n_memory = 0 if stored is None else stored.batch_size[0]
        memory_values = None
        if stored is not None:
            m_keys = self.memory.tensor_keys
            memory_values = stored.get(m_keys.value_target).reshape(-1)
            stored_shape, batch_shape_obs = stored.get(m_keys.observation).shape[1:], obs.shape[1:]
            if stored_shape != batch_shape_obs:
                raise ValueError(
                    f"the batch's {obs_key!r} has per-transition shape {tuple(batch_shape_obs)}, but the memory "
                    f"stores {m_keys.observation!r} of shape {tuple(stored_shape)}: they cannot be attended together")
            obs = torch.cat([stored.get(m_keys.observation).to(obs.dtype), obs])
            next_obs = torch.cat([stored.get(("next", m_keys.observation)).to(obs.dtype), next_obs])
            reward = torch.cat([stored.get(("next", m_keys.reward)).reshape(-1).to(reward.dtype), reward])
            done = torch.cat([stored.get(("next", m_keys.done)).reshape(-1).bool(), done])
            terminated = torch.cat([stored.get(("next", m_keys.terminated)).reshape(-1).bool(), terminated])
        if self.recursion == "trajectory":
            # the flat order is a trajectory only where the next state is the next row's state
            jump = torch.ones_like(done)
            jump[:-1] = (next_obs[:-1] != obs[1:]).reshape(obs.shape[0] - 1, -1).any(-1)
            done = done | jump
        dangling = done & ~terminated

        context = params.to_module(self.value_network) if params is not None else nullcontext()
        with torch.no_grad(), context:
            embedding, next_embedding, value, next_value = self._values(
                obs, next_obs, n_memory, memory_values, dangling, reward, done)
            reward = reward.to(embedding.dtype)
            embedding = embedding.reshape(obs.shape[0], -1)
            next_embedding = next_embedding.reshape(obs.shape[0], -1)
            # one scalar for the call (a calibrated one: over attention_gae's own rows and keys)
            beta_ret = self.last_beta_ret = self.ret_temperature.soft_transitions(
                embedding, next_embedding, done, terminated, beta_ker=self.kernel.beta_ker, kernel=self.kernel.name,
                validate=self.validate)
            advantage, value_target, self.last_solve = attention_gae(
                embedding, next_embedding, reward, value, next_value, done, terminated,
                gamma=self.gamma, lmbda=self.lmbda, beta_ker=self.kernel.beta_ker,
                beta_ret=1.0 if beta_ret is None else beta_ret,  # None: all terminated, W' is 0 whatever beta_ret
                recursion=self.recursion, kernel=self.kernel.name, return_info=True, validate=self.validate,
                **self._solve_kwargs(),
            )
            self._keep_workspace(embedding, int(dangling.sum()))
        # the memory's rows of the same solve (oldest first, as read): a policy update that reuses them reads these
        self.last_memory_estimate = None if n_memory == 0 else TensorDict(
            {k.advantage: advantage[:n_memory, None], k.value_target: value_target[:n_memory, None],
             k.value: value[:n_memory, None]}, batch_size=[n_memory])
        advantage, value_target, value = (x[n_memory:].reshape(*batch_shape, 1) for x in (advantage, value_target, value))
        if self.average_gae:
            advantage = (advantage - advantage.mean()) / advantage.std().clamp_min(1e-6)
        tensordict.set(k.advantage, advantage)
        tensordict.set(k.value_target, value_target)
        tensordict.set(k.value, value)
        return tensordict
