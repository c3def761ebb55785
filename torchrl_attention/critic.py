"""AttentionValueOperator: V(s) as an attention average of the value targets in a memory.

The attention critic of the thesis (section 4.4, SPEC "Attention critic"): no value
network, only an encoder phi; ``V(s) = sum_j softmax_j(beta * k(phi(s), phi(s_j))) v_j``
over the transitions j of an :class:`~torchrl_attention.memory.AttentionMemory`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict import NestedKey, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torch.autograd.function import once_differentiable

from torchrl_attention.functional import _is_wrapped, attention_value
from torchrl_attention.memory import AttentionMemory

__all__ = ["AttentionValueOperator", "FastTanh", "TanhMLP", "make_encoder"]


class _TanhFunction(torch.autograd.Function):
    generate_vmap_rule = True

    @staticmethod
    def forward(x):
        if _is_wrapped(x):  # under vmap / grad transforms: out of place (no in-place batching rules)
            return torch.sigmoid(x * 2.0) * 2.0 - 1.0
        return x.mul(2.0).sigmoid_().mul_(2.0).sub_(1.0)

    @staticmethod
    def setup_context(ctx, inputs, output):
        ctx.save_for_backward(output)

    @staticmethod
    def backward(ctx, grad):
        (y,) = ctx.saved_tensors
        return torch.ops.aten.tanh_backward(grad, y)


class FastTanh(nn.Module):
    """``tanh(x)`` computed as ``2 * sigmoid(2x) - 1``, the encoder's activation.

    The same function as :class:`torch.nn.Tanh` to float32 rounding (absolute error below
    3e-7), twice as fast on CPU: PyTorch's vectorised ``tanh`` costs ~3.5x its ``sigmoid``
    here, and the attention critic runs its encoder over the whole memory (6000 x 64 hidden
    units per layer) at every minibatch step. The backward is tanh's, ``g * (1 - y^2)``.

    Examples:
        >>> x = torch.linspace(-3, 3, 7)
        >>> bool((FastTanh()(x) - torch.tanh(x)).abs().max() < 3e-7)
        True
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _TanhFunction.apply(x)



def _weight_grad(grad: torch.Tensor, inp: torch.Tensor) -> torch.Tensor:
    """``grad.T @ inp``, the gradient of a linear layer's weight ``[out, in]``.

    For a narrow input (``in < out``: an encoder's first layer) MKL is ~6x faster on the
    transposed product ``(inp.T @ grad).T`` (0.14 ms against 0.89 ms for 6,064 rows, 9 -> 64).
    """
    if inp.shape[1] < grad.shape[1]:
        return (inp.T @ grad).T
    return grad.T @ inp


class _TanhMLPFunction(torch.autograd.Function):
    """Forward and backward of ``Linear -> FastTanh -> ... -> Linear`` in one autograd node.

    The same operations as the layer-by-layer modules (``addmm`` per layer, tanh as
    ``2 * sigmoid(2x) - 1`` in place, its backward ``g * (1 - y^2)``): one node instead of a
    dozen, no intermediate kept but each hidden layer's output, and each weight gradient
    computed in the faster of its two layouts (:func:`_weight_grad`).  Inputs: ``x`` then
    ``weight, bias`` of every layer.
    """

    @staticmethod
    def forward(ctx, x, *params):
        weights, hidden, h = params[0::2], [], x
        for i, (weight, bias) in enumerate(zip(weights, params[1::2])):
            h = torch.addmm(bias, h, weight.T)
            if i < len(weights) - 1:
                h = h.mul_(2.0).sigmoid_().mul_(2.0).sub_(1.0)
                hidden.append(h)
        ctx.save_for_backward(x, *hidden, *weights)
        return h

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):
        x, *saved = ctx.saved_tensors
        n_layers = (len(saved) + 1) // 2
        hidden, weights = saved[: n_layers - 1], saved[n_layers - 1 :]
        grads = [None] * (1 + 2 * n_layers)
        for i in reversed(range(n_layers)):
            inp = x if i == 0 else hidden[i - 1]
            if ctx.needs_input_grad[1 + 2 * i]:
                grads[1 + 2 * i] = _weight_grad(grad, inp)
            if ctx.needs_input_grad[2 + 2 * i]:
                grads[2 + 2 * i] = grad.sum(0)
            if i > 0:
                grad = torch.ops.aten.tanh_backward(grad @ weights[i], inp)
            elif ctx.needs_input_grad[0]:
                grads[0] = grad @ weights[0]
        return tuple(grads)


class TanhMLP(nn.Sequential):
    """``Linear -> FastTanh -> ... -> Linear`` (the default encoder) with a fused forward and backward.

    A plain :class:`torch.nn.Sequential` of :class:`torch.nn.Linear` and :class:`FastTanh`
    layers (same parameters, same ``state_dict`` keys), whose forward on a plain tensor runs as
    one autograd node (:class:`_TanhMLPFunction`): the attention critic runs its encoder
    forward and backward over the whole memory (6,064 rows) at every minibatch step, and the
    node cuts that step's encoder time by ~15% (most of it the first layer's weight gradient).
    Under ``vmap`` / ``grad`` transforms, with a layer without bias, or with other layers, the
    forward runs layer by layer instead; the fused node is once-differentiable (for a second-order gradient call
    ``nn.Sequential.forward(mlp, x)``), and module hooks on the layers are not run by it.

    Examples:
        >>> mlp = TanhMLP(nn.Linear(3, 8), FastTanh(), nn.Linear(8, 2))
        >>> x = torch.randn(5, 3)
        >>> bool(torch.allclose(mlp(x), nn.Sequential.forward(mlp, x)))
        True
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        layers = list(self)
        kinds = [type(layer) for layer in layers]
        if x.ndim < 1 or kinds != [nn.Linear, FastTanh] * (len(layers) // 2) + [nn.Linear]:
            return super().forward(x)  # not (or no longer) Linear / FastTanh alternating
        params = [t for layer in layers[0::2] for t in (layer.weight, layer.bias)]
        if any(t is None or _is_wrapped(t) for t in [x, *params]):
            return super().forward(x)  # no bias, or under function transforms: layer by layer
        lead = x.shape[:-1]
        out = _TanhMLPFunction.apply(x.reshape(-1, x.shape[-1]), *params)
        return out.reshape(*lead, out.shape[-1])


def make_encoder(
    obs_dim: int, embed_dim: int = 16, num_cells: Sequence[int] = (64, 64), init: str = "default"
) -> nn.Module:
    """The default encoder phi: an MLP ``obs_dim -> num_cells (tanh) -> embed_dim`` (linear out).

    The hidden activation is :class:`FastTanh` (tanh to float32 rounding, twice as fast).

    Args:
        obs_dim: observation size.
        embed_dim: embedding size d.
        num_cells: hidden layer widths.
        init: ``"default"`` (PyTorch's ``nn.Linear`` initialisation) or ``"orthogonal"``
            (orthogonal weights of gain sqrt(2) on every layer, the output included, zero biases).

    Returns:
        a :class:`TanhMLP` (an ``nn.Sequential`` with a fused forward and backward).

    Examples:
        >>> make_encoder(4, embed_dim=8)(torch.zeros(3, 4)).shape
        torch.Size([3, 8])
    """
    if not (isinstance(obs_dim, int) and obs_dim > 0):
        raise ValueError(f"obs_dim must be a positive int, got {obs_dim!r}")
    if not (isinstance(embed_dim, int) and embed_dim > 0):
        raise ValueError(f"embed_dim must be a positive int, got {embed_dim!r}")
    layers, width = [], obs_dim
    for cells in num_cells:
        layers += [nn.Linear(width, cells), FastTanh()]
        width = cells
    layers.append(nn.Linear(width, embed_dim))
    if init == "orthogonal":
        for layer in layers:
            if isinstance(layer, nn.Linear):
                nn.init.orthogonal_(layer.weight, gain=math.sqrt(2.0))
                nn.init.zeros_(layer.bias)
    elif init != "default":
        raise ValueError(f"init must be 'default' or 'orthogonal', got {init!r}")
    return TanhMLP(*layers)


class AttentionValueOperator(TensorDictModuleBase):
    """A TensorDict module writing ``"state_value"`` by attention over a memory of past transitions.

    ``V(s) = attention_value(phi(s), phi(memory observations), memory value targets)``, with the
    gradient flowing through the query and the key embeddings (phi is the only learned part).
    The memory is held by reference (not a buffer, not a key) and read on every call, so the
    keys are always the memory as it stands: add the current batch only after the update
    (SPEC rule 1, no self-leakage).

    Empty memory: before anything is stored there are no keys; V is then ``empty_value``
    (default 0) for every state, still connected to the graph (its gradient is zero), so a loss
    built on it runs and stays finite.  With ``empty_memory="batch_returns"``, an estimator
    that has the batch (:class:`~torchrl_attention.estimator.AttentionGAE`) values its states
    instead by leave-one-out attention over the batch's own Monte Carlo returns
    (:meth:`batch_values`); the critic's own forward, which the loss calls, keeps
    ``empty_value``: the batch never serves as keys for its own critic regression (SPEC).

    Args:
        encoder: any ``nn.Module`` mapping observations ``[*B, *obs_shape]`` to ``[*B, d]``.
        memory: the :class:`AttentionMemory` to attend over.

    Keyword Args:
        beta: softmax inverse temperature (beta_critic, thesis default 10).
        beta_ker: RBF kernel inverse width (default 1).
        in_keys: one observation key (default ``["observation"]``).
        out_keys: one value key (default ``["state_value"]``).
        empty_value: the value returned while the memory is empty.
        empty_memory: what an estimator uses while the memory is empty: ``"constant"``
            (``empty_value``) or ``"batch_returns"`` (see above).

    Examples:
        >>> from tensordict import TensorDict
        >>> memory = AttentionMemory(capacity=100)
        >>> critic = AttentionValueOperator(make_encoder(3), memory, beta=10.0)
        >>> td = TensorDict({"observation": torch.randn(5, 3)}, batch_size=[5])
        >>> critic(td)["state_value"].shape
        torch.Size([5, 1])
        >>> critic(td)["state_value"].abs().sum().item()  # empty memory: empty_value
        0.0
    """

    def __init__(
        self,
        encoder: nn.Module,
        memory: AttentionMemory,
        *,
        beta: float = 10.0,
        beta_ker: float = 1.0,
        in_keys: Sequence[NestedKey] = ("observation",),
        out_keys: Sequence[NestedKey] = ("state_value",),
        empty_value: float = 0.0,
        empty_memory: str = "constant",
    ):
        super().__init__()
        if not isinstance(encoder, nn.Module):
            raise ValueError(f"encoder must be an nn.Module, got {type(encoder).__name__}")
        if not isinstance(memory, AttentionMemory):
            raise ValueError(f"memory must be an AttentionMemory, got {type(memory).__name__}")
        for name, value in (("beta", beta), ("beta_ker", beta_ker)):
            if not (isinstance(value, (int, float)) and value > 0):
                raise ValueError(f"{name} must be > 0, got {value!r}")
        in_keys, out_keys = list(in_keys), list(out_keys)
        if len(in_keys) != 1 or len(out_keys) != 1:
            raise ValueError(f"in_keys and out_keys must each hold one key, got {in_keys} and {out_keys}")
        self.in_keys, self.out_keys = in_keys, out_keys
        self.encoder = encoder
        self.__dict__["memory"] = memory  # by reference: not a submodule, not a buffer
        self.beta = float(beta)
        self.beta_ker = float(beta_ker)
        self.empty_value = float(empty_value)
        if empty_memory not in ("constant", "batch_returns"):
            raise ValueError(f"empty_memory must be 'constant' or 'batch_returns', got {empty_memory!r}")
        self.empty_memory = empty_memory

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
        """``(phi(memory observations) [N, d], value targets [N])`` of the live memory, or None if empty."""
        if len(self.memory) == 0:
            return None
        obs, values = self._stored()
        keys = self.encoder(obs)
        return keys, values.to(keys.dtype)

    def value(self, embedding: torch.Tensor, memory_keys=None, exclude: torch.Tensor | None = None) -> torch.Tensor:
        """V for query embeddings ``[M, d]`` (``exclude``: leave-one-out indices into the memory).

        ``memory_keys`` is what :meth:`memory_keys` returns (computed here when not given).
        """
        if memory_keys is None:
            memory_keys = self.memory_keys()
        if memory_keys is None:
            return embedding.sum(-1) * 0.0 + self.empty_value
        keys, values = memory_keys
        return attention_value(embedding, keys, values, beta=self.beta, beta_ker=self.beta_ker, exclude=exclude)

    def batch_values(self, embedding: torch.Tensor, returns: torch.Tensor,
                     next_embedding: torch.Tensor | None = None):
        """Values while the memory is empty, by the ``empty_memory`` rule.

        Args:
            embedding: ``[N, d]`` embeddings of a batch's states.
            returns: ``[N]`` their Monte Carlo returns (used by ``"batch_returns"`` only).
            next_embedding: ``[K, d]`` embeddings of other states to value (dangling next states).

        Returns:
            ``(values [N], next values [K])``: ``empty_value`` everywhere (``"constant"``), or
            leave-one-out attention of the batch states over ``(embedding, returns)`` and plain
            attention of the other states over it (``"batch_returns"``, needs ``N >= 2``).
        """
        k = 0 if next_embedding is None else next_embedding.shape[0]
        n = embedding.shape[0]
        if self.empty_memory == "constant" or n < 2:
            return (embedding.new_full((n,), self.empty_value), embedding.new_full((k,), self.empty_value))
        keys = (embedding, returns.to(embedding.dtype))
        value = self.value(embedding, keys, exclude=torch.arange(n, device=embedding.device))
        next_value = self.value(next_embedding, keys) if k else embedding.new_zeros(0)
        return value, next_value

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = tensordict.get(self.in_keys[0])
        batch_shape = tensordict.batch_size
        obs = obs.reshape(-1, *obs.shape[len(batch_shape):])
        if len(self.memory) == 0:
            value = self.value(self.encoder(obs))
        else:  # queries and memory keys through the encoder in one call (one pass per layer)
            stored_obs, values = self._stored()
            embedding = self.encoder(torch.cat([obs, stored_obs.to(obs.dtype)]))
            n = obs.shape[0]
            value = self.value(embedding[:n], (embedding[n:], values.to(embedding.dtype)))
        tensordict.set(self.out_keys[0], value.reshape(*batch_shape, 1))
        return tensordict
