"""AttentionValueOperator: V(s) as an attention average of the value targets in a memory.

The attention critic of the thesis (section 4.4, docs/method.md#the-attention-critic): no value
network, only an encoder phi; ``V(s) = sum_j softmax_j(beta * k(phi(s), phi(s_j))) v_j``
over the transitions j of an :class:`~torchrl_attention.memory.AttentionMemory`.
Its temperature (docs/temperatures.md) is an object passed in as ``temperature=``
(:mod:`torchrl_attention.temperature`): fixed (the thesis's; a float is the short way to write it),
learned, or calibrated per query to an effective number of keys; its kernel, likewise an object
passed in as ``kernel=`` (:mod:`torchrl_attention.kernel`), the thesis's (``RBFKernel``: logits
``beta * k`` in ``[0, beta]``) or the gaussian one (``GaussianKernel``: logits
``beta * log k = -beta * beta_ker * d^2``, no cap on the softmax's sharpness).  What it computes on a
non-empty memory, and ``compile=True`` compiles, is :func:`~torchrl_attention.critic_step.critic_step`.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import torch
from tensordict import NestedKey, TensorDictBase, unravel_key
from tensordict.nn import TensorDictModuleBase
from torch import nn

from torchrl_attention.critic_step import check_compilable, critic_step
from torchrl_attention.functional import attention_value
from torchrl_attention.functional.checks import _is_wrapped
from torchrl_attention.kernel import Kernel, as_kernel
from torchrl_attention.memory import AttentionMemory
from torchrl_attention.temperature import Temperature, temperature_from_older_arguments

__all__ = ["AttentionValueOperator", "check_compilable", "critic_step"]


class AttentionValueOperator(TensorDictModuleBase):
    """A TensorDict module writing ``"state_value"`` by attention over a memory of past transitions.

    ``V(s) = attention_value(phi(s), phi(memory observations), memory value targets)``, with the
    gradient flowing through the query and the key embeddings (phi is the only learned part).
    The memory is held by reference (not a buffer, not a key) and read on every call, so the
    keys are always the memory as it stands: add the current batch only after the update
    (docs/method.md#no-self-leakage).

    Empty memory: before anything is stored there are no keys; V is then ``empty_value``
    (default 0) for every state, still connected to the graph (its gradient is zero), so a loss
    built on it runs and stays finite.  With ``empty_memory="batch_returns"``, an estimator
    that has the batch (:class:`~torchrl_attention.estimator.AttentionGAE`) values its states
    instead by leave-one-out attention over the batch's own Monte Carlo returns
    (:meth:`values_over_memory`); the critic's own forward, which the loss calls, keeps
    ``empty_value``: the batch never serves as keys for its own critic regression (docs/method.md#the-empty-memory).

    Args:
        encoder: any ``nn.Module`` mapping observations ``[*B, *obs_shape]`` to ``[*B, d]``.
        memory: the :class:`AttentionMemory` to attend over.

    Keyword Args:
        temperature: how the softmax's inverse temperature is set (default: a
            :class:`~torchrl_attention.temperature.FixedTemperature` of 10, the thesis's beta_critic):
            a :class:`~torchrl_attention.temperature.Temperature` (``FixedTemperature(beta)``,
            ``LearnedTemperature(beta)``: ``exp(log_beta)``, a parameter of this module trained by the
            critic loss; ``CalibratedTemperature(effective_keys)``: per query, no gradient through it),
            or a number, short for a fixed one.  Held as the submodule :attr:`temperature`;
            :attr:`beta` reads its value now.
        beta, learn_beta, target_keys: the same, the older way: ``beta=b`` is ``temperature=b``,
            ``learn_beta=True`` is ``LearnedTemperature(b)``, ``target_keys=n`` is
            ``CalibratedTemperature(n)`` (learned and calibrated exclude each other).  Not with
            ``temperature``.
        kernel: the attention's kernel (default: ``RBFKernel(1.0)``): a
            :class:`~torchrl_attention.kernel.Kernel` (``RBFKernel(beta_ker)``, the thesis's: logits
            ``beta * exp(-beta_ker * d^2)``; ``GaussianKernel(beta_ker)``: logits ``-beta * beta_ker * d^2``),
            or its name, ``"rbf"`` or ``"gaussian"``; see :func:`~torchrl_attention.functional.attention_value`.
            Held as :attr:`kernel`.
        beta_ker: with a kernel's name, its inverse width (default 1); not with a
            :class:`~torchrl_attention.kernel.Kernel`, which holds its own.  :attr:`beta_ker` reads the
            kernel's.
        in_keys: one observation key (default: the memory's observation key,
            ``memory.tensor_keys.observation``, ``"observation"`` unless the memory was built with
            another).  The critic compares the batch's states under this key with the memory's stored
            states, so a key other than the memory's is refused.
        out_keys: one value key (default ``["state_value"]``).
        empty_value: the value returned while the memory is empty.
        empty_memory: what an estimator uses while the memory is empty: ``"constant"``
            (``empty_value``) or ``"batch_returns"`` (see above).
        memory_sample: keys per training call (a sampled softmax; default ``None``: the whole
            memory).  When gradients are recorded (the loss's call), :meth:`forward` attends over
            this many memory entries drawn uniformly without replacement (``torch.randperm``, the
            global generator), anew at every call: the softmax's numerator and denominator are
            both estimated from the subset, and the encoder is run over the subset's states only,
            so a call costs about ``memory_sample / len(memory)`` of an exact one.  A call without
            gradients (an estimator's values, an evaluation) attends over the whole memory.
            A calibrated temperature calibrates a sampled call to ``effective_keys * memory_sample /
            len(memory)`` keys of its subset (at least 1), the same bandwidth the whole memory's
            ``effective_keys`` would give.
        validate: run the attention's value checks (NaN / inf in the embeddings and the stored
            values, a device sync each; default ``True``); ``False`` skips them, shapes are still
            checked (:func:`~torchrl_attention.functional.attention_value`'s ``validate``).
        compile: run the calls with gradient (the loss's steps) through
            ``torch.compile(critic_step, fullgraph=True)`` (default ``False``: eagerly), held as
            :attr:`step`: the encoder over the queries and the keys, the attention and, on
            ``backward``, its gradient, as compiled graphs.  The memory read and ``memory_sample``'s
            draw stay eager; calls without gradient (an estimator's values) run eagerly.  Not with a
            calibrated temperature (the calibration is no part of the step).  What it saves:
            docs/benchmarks.md.
        base: a value network ``b`` (an ``nn.Module`` mapping observations ``[*B, *obs_shape]`` to
            ``[*B, 1]``, e.g. an MLP critic's network; default ``None``: none, the thesis's critic).  With
            it the critic is **residual**: ``V(s) = b(s) + sum_j w_j(s) (v_j - b(s_j))``, the network
            corrected by attention over its residuals at the memory's states (leave-one-out as the
            values are), trained together by the critic loss (gradient through ``b`` at the query and
            at the keys, and through the encoder); with an empty memory ``V = b(s)``
            (docs/method.md#the-residual-critic).  A submodule: its parameters are the critic's.

    Examples:
        >>> from tensordict import TensorDict
        >>> from torchrl_attention.encoder import make_encoder
        >>> memory = AttentionMemory(capacity=100)
        >>> critic = AttentionValueOperator(make_encoder(3), memory, beta=10.0)
        >>> td = TensorDict({"observation": torch.randn(5, 3)}, batch_size=[5])
        >>> critic(td)["state_value"].shape
        torch.Size([5, 1])
        >>> critic(td)["state_value"].abs().sum().item()  # empty memory: empty_value
        0.0
        >>> from torchrl_attention.temperature import LearnedTemperature
        >>> learned = AttentionValueOperator(make_encoder(3), memory, temperature=LearnedTemperature(10.0))
        >>> "temperature.log_beta" in dict(learned.named_parameters()), round(learned.beta, 4)
        (True, 10.0)
    """

    def __init__(
        self,
        encoder: nn.Module,
        memory: AttentionMemory,
        *,
        temperature: Temperature | float | None = None,
        beta: float | None = None,
        beta_ker: float | None = None,
        in_keys: Sequence[NestedKey] | None = None,
        out_keys: Sequence[NestedKey] = ("state_value",),
        empty_value: float = 0.0,
        empty_memory: str = "constant",
        memory_sample: int | None = None,
        learn_beta: bool = False,
        kernel: Kernel | str = "rbf",
        target_keys: float | None = None,
        validate: bool = True,
        compile: bool = False,
        base: nn.Module | None = None,
    ):
        super().__init__()
        if base is not None and not isinstance(base, nn.Module):
            raise ValueError(f"base must be an nn.Module or None, got {type(base).__name__}")
        if not isinstance(encoder, nn.Module):
            raise ValueError(f"encoder must be an nn.Module, got {type(encoder).__name__}")
        if not isinstance(memory, AttentionMemory):
            raise ValueError(f"memory must be an AttentionMemory, got {type(memory).__name__}")
        temperature = temperature_from_older_arguments("temperature", temperature, beta_name="beta", beta=beta,
                                                       default_beta=10.0, learn_beta=learn_beta,
                                                       target_keys=target_keys)
        kernel = as_kernel("kernel", kernel, beta_ker)
        memory_key = memory.tensor_keys.observation
        in_keys = [memory_key] if in_keys is None else [unravel_key(k) for k in in_keys]
        out_keys = list(out_keys)
        if len(in_keys) != 1 or len(out_keys) != 1:
            raise ValueError(f"in_keys and out_keys must each hold one key, got {in_keys} and {out_keys}")
        if in_keys[0] != memory_key:
            raise ValueError(
                f"in_keys {in_keys} is not the memory's observation key {memory_key!r}: the critic would "
                f"compare the batch's {in_keys[0]!r} with stored {memory_key!r} states; rename the memory's "
                f"key first, memory.set_keys(observation={in_keys[0]!r}) (or leave in_keys out: it follows the memory)")
        self.in_keys, self.out_keys = in_keys, out_keys
        if temperature.learned:  # on the encoder's device (the critic itself is not moved by make_agent)
            temperature.to(next(iter(encoder.parameters()), torch.empty(0)).device)
        # registered before the encoder: a learned log_beta is the first parameter, as it was when the critic
        # held it itself (the optimiser's order, and so the rounding of its gradient-norm sums, unchanged)
        self.temperature = temperature
        self.encoder = encoder
        self.__dict__["memory"] = memory  # by reference: not a submodule, not a buffer
        #: the attention's :class:`~torchrl_attention.kernel.Kernel`
        self.kernel = kernel
        self._register_load_state_dict_pre_hook(_rename_log_beta, with_module=True)
        self.empty_value = float(empty_value)
        if empty_memory not in ("constant", "batch_returns"):
            raise ValueError(f"empty_memory must be 'constant' or 'batch_returns', got {empty_memory!r}")
        self.empty_memory = empty_memory
        if memory_sample is not None and not (isinstance(memory_sample, int) and not isinstance(memory_sample, bool)
                                              and memory_sample > 0):
            raise ValueError(f"memory_sample must be a positive int or None, got {memory_sample!r}")
        self.memory_sample = memory_sample
        for name, value in (("validate", validate), ("compile", compile)):
            if not isinstance(value, bool):
                raise ValueError(f"{name} must be a bool, got {value!r}")
        if target_keys is None:
            check_compilable(temperature, compile)
        else:  # asked for by the older argument: the error names it
            check_compilable(temperature, compile, temperature_name="target_keys")
        self.validate = validate
        #: the value network the attention corrects (``None``: the thesis's critic)
        self.base = base
        #: what the calls with gradient run: :func:`critic_step`, or its ``torch.compile`` (``compile=True``)
        self.step = torch.compile(critic_step, fullgraph=True) if compile else critic_step

    @property
    def beta(self) -> float | None:
        """The softmax temperature now (:attr:`temperature`'s ``beta``): the fixed beta, ``exp(log_beta)``
        when learned; calibrated: the mean beta over the query rows of the calls with gradient on the
        memory as it stands or last stood (one iteration's optimise phase), ``None`` before any such call."""
        return self.temperature.beta

    @property
    def beta_ker(self) -> float:
        """The kernel's inverse width (:attr:`kernel`'s ``beta_ker``)."""
        return self.kernel.beta_ker

    @property
    def learn_beta(self) -> bool:
        """Whether the temperature is learned (a :class:`~torchrl_attention.temperature.LearnedTemperature`)."""
        return self.temperature.learned

    @property
    def effective_keys(self) -> float | None:
        """A calibrated temperature's effective number of keys; ``None`` for any other."""
        return getattr(self.temperature, "effective_keys", None)

    @property
    def target_keys(self) -> float | None:
        """:attr:`effective_keys`' older name, deprecated (a ``DeprecationWarning``)."""
        warnings.warn("AttentionValueOperator.target_keys is deprecated: read effective_keys (the same number)",
                      DeprecationWarning, stacklevel=2)
        return self.effective_keys

    @property
    def log_beta(self) -> nn.Parameter:
        """A learned temperature's ``log_beta`` parameter (``AttributeError`` for any other)."""
        if not self.temperature.learned:
            raise AttributeError("log_beta: the critic's temperature is not learned")
        return self.temperature.log_beta

    def _stored(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(observations [N, *obs], value targets [N])`` of the live (non-empty) memory.

        Read once per :attr:`AttentionMemory.version`: the optimise phase calls the critic a few
        hundred times on an unchanged memory, and each read costs a gather plus TensorDict work.
        """
        cached = self.__dict__.get("_stored_cache")
        if cached is not None and cached[0] is self.memory and cached[1] == self.memory.version:
            return cached[2], cached[3]
        keys = self.memory.tensor_keys
        stored = self.memory.read(keys=[keys.observation, keys.value_target])
        obs, values = stored.get(keys.observation), stored.get(keys.value_target).reshape(-1)
        self.__dict__["_stored_cache"] = (self.memory, self.memory.version, obs, values)
        return obs, values

    def memory_keys(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        """``(phi(memory observations) [N, d], values [N])`` of the live memory, or None if empty: the values
        the attention averages, the value targets, or with a :attr:`base` their residuals ``v_j - b(s_j)``."""
        if len(self.memory) == 0:
            return None
        obs, values = self._stored()
        keys = self.encoder(obs)
        values = values.to(keys.dtype)
        return keys, values if self.base is None else values - self._base_value(obs, keys.dtype)

    def _base_value(self, obs: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
        """The :attr:`base` network's values ``[N]`` of ``obs`` ``[N, *obs_shape]``."""
        return self.base(obs).reshape(obs.shape[0]).to(dtype)

    def value(self, embedding: torch.Tensor, memory_keys=None, exclude: torch.Tensor | None = None,
              share: float = 1.0) -> torch.Tensor:
        """V for query embeddings ``[M, d]`` (``exclude``: leave-one-out indices into the memory).

        ``memory_keys`` is what :meth:`memory_keys` returns (computed here when not given); with
        no keys (empty memory) V is ``empty_value``.  With a :attr:`base` this is the attention's
        correction alone (over the residuals :meth:`memory_keys` returns, 0 with no keys): the critic
        adds ``b(s)``.  ``share``: the keys' share of the memory
        (a sampled call's ``memory_sample / len(memory)``), which a calibrated temperature reads.
        """
        if memory_keys is None:
            memory_keys = self.memory_keys()
        if memory_keys is None:
            return self._empty_value(embedding) if self.base is None else embedding.sum(-1) * 0.0
        keys, values = memory_keys
        beta = self.temperature(embedding, keys, exclude=exclude, share=share, beta_ker=self.kernel.beta_ker,
                                kernel=self.kernel.name, validate=self.validate, token=self.memory.version)
        return attention_value(embedding, keys, values, beta=beta, beta_ker=self.kernel.beta_ker, exclude=exclude,
                               kernel=self.kernel.name, validate=self.validate)

    def _empty_value(self, embedding: torch.Tensor) -> torch.Tensor:
        """``empty_value`` for each row of ``embedding``, connected to the graph (zero gradient)."""
        return embedding.sum(-1) * 0.0 + self.empty_value

    def values_over_memory(
        self,
        obs: torch.Tensor,
        next_obs: torch.Tensor,
        *,
        n_memory: int,
        memory_values: torch.Tensor,
        returns: torch.Tensor | None = None,
        embedding: torch.Tensor | None = None,
        next_embedding: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The values an estimator needs: of memory states, of batch states, of other next states.

        ``obs`` holds ``n_memory`` memory states (their keys ``phi(obs[:n_memory])``, their values
        ``memory_values``) followed by batch states.  A memory state is valued leave-one-out (it
        never attends to its own stored target), a batch state and each row of ``next_obs`` (the
        dangling next states) by attention over all the memory keys.  With no memory
        (``n_memory == 0``) the empty-memory rule applies (``empty_memory``): ``empty_value``
        everywhere (``"constant"``), or, with ``"batch_returns"`` and at least two states,
        leave-one-out attention of the states over ``(phi(obs), returns)`` and plain attention of
        ``next_obs`` over it.

        Args:
            obs: ``[N, *obs_shape]``, the memory's states first.
            next_obs: ``[K, *obs_shape]``, other states to value.

        Keyword Args:
            n_memory: how many leading rows of ``obs`` are memory entries.
            memory_values: ``[n_memory]`` their value targets.
            returns: ``[N]`` Monte Carlo returns of ``obs``: needed only with no memory under
                ``"batch_returns"`` (a ``ValueError`` names it when it is needed and missing).
            embedding, next_embedding: ``phi(obs)`` and ``phi(next_obs)`` when already computed
                with this critic's encoder (else computed here).

        Returns:
            ``(values [N], next values [K])``.
        """
        embedding = self.encoder(obs) if embedding is None else embedding
        next_embedding = self.encoder(next_obs) if next_embedding is None else next_embedding
        n, k = embedding.shape[0], next_embedding.shape[0]
        # with a base network: its values, which the attention corrects by the residuals at the keys
        base = (self._base_value(obs, embedding.dtype) if self.base is not None
                else embedding.new_zeros(n))
        next_base = (self._base_value(next_obs, embedding.dtype) if self.base is not None and k
                     else embedding.new_zeros(k))
        if n_memory == 0:
            if self.empty_memory == "constant" or n < 2:
                if self.base is not None:
                    return base, next_base
                return self._empty_value(embedding), self._empty_value(next_embedding)
            if returns is None:
                raise ValueError("returns is needed: the memory is empty and empty_memory='batch_returns'")
            keys = (embedding, returns.to(embedding.dtype) - base)
            exclude = torch.arange(n, device=embedding.device)
        else:
            keys = (embedding[:n_memory], memory_values.reshape(-1).to(embedding.dtype) - base[:n_memory])
            exclude = torch.full((n,), -1, dtype=torch.long, device=embedding.device)
            exclude[:n_memory] = torch.arange(n_memory, device=embedding.device)  # leave-one-out
        value = self.value(embedding, keys, exclude=exclude) + base
        next_value = self.value(next_embedding, keys) + next_base if k else embedding.new_zeros(0)
        return value, next_value

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = tensordict.get(self.in_keys[0], None)
        if obs is None:
            raise ValueError(f"tensordict is missing the critic's input key {self.in_keys[0]!r}")
        batch_shape = tensordict.batch_size
        obs = obs.reshape(-1, *obs.shape[len(batch_shape):])
        if len(self.memory) == 0:
            embedding = self.encoder(obs)
            value = self._empty_value(embedding) if self.base is None else self._base_value(obs, embedding.dtype)
        else:  # queries and memory keys through the encoder in one call (one pass per layer)
            stored_obs, values = self._stored()
            sample, share = self.memory_sample, 1.0
            if sample is not None and sample < values.shape[0] and torch.is_grad_enabled():
                idx = self.memory.sampler.positions(values.shape[0], sample, device=values.device)
                share = sample / values.shape[0]
                stored_obs, values = stored_obs[idx], values[idx]
            if not self.temperature.per_query:  # the step with gradient runs compiled when asked (compile=True)
                step = self.step if torch.is_grad_enabled() and not _is_wrapped(obs) else critic_step
                value = step(self.encoder, obs, stored_obs, values, self.temperature(), beta_ker=self.kernel.beta_ker,
                             kernel=self.kernel.name, validate=self.validate, base=self.base)
            else:
                both = torch.cat([obs, stored_obs.to(obs.dtype)])
                embedding = self.encoder(both)
                n = obs.shape[0]
                values = values.to(embedding.dtype)
                base = self._base_value(both, embedding.dtype) if self.base is not None else None
                if base is not None:
                    values = values - base[n:]
                value = self.value(embedding[:n], (embedding[n:], values), share=share)
                if base is not None:
                    value = value + base[:n]
        tensordict.set(self.out_keys[0], value.reshape(*batch_shape, 1))
        return tensordict


def _rename_log_beta(module, state_dict, prefix, *args) -> None:
    """Load a state dict saved before the temperature was a submodule: its ``log_beta`` is the learned
    temperature's ``temperature.log_beta``."""
    old = prefix + "log_beta"
    if old in state_dict and prefix + "temperature.log_beta" not in state_dict:
        state_dict[prefix + "temperature.log_beta"] = state_dict.pop(old)
