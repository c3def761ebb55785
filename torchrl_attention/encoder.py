"""The default encoder phi of the attention critic and its activation.

:func:`make_encoder` builds an MLP ``obs -> 64 -> 64 (tanh) -> d`` as a :class:`TanhMLP`
(one autograd node for the whole forward and backward) whose activation is :class:`FastTanh`
(``tanh`` as ``2 * sigmoid(2x) - 1``, twice as fast on CPU).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.autograd.function import once_differentiable

from torchrl_attention.functional import _is_wrapped

__all__ = ["FastTanh", "TanhMLP", "make_encoder"]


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
