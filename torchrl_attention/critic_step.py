"""The attention critic's step as a pure function of tensors, and the one rule on compiling it.

:func:`critic_step` is what :class:`~torchrl_attention.critic.AttentionValueOperator` computes on a
non-empty memory once it has read it: the encoder over the queries and the keys, then the attention.
The critic's ``compile=True`` runs it through ``torch.compile(critic_step, fullgraph=True)``;
:func:`check_compilable` says when it cannot: the step takes beta as given, so a temperature that is
calibrated from the embeddings inside the call (a per-query one) is no part of it.
"""

from __future__ import annotations

import torch
from torch import nn

from torchrl_attention.functional import attention_value
from torchrl_attention.functional.attention import residual_attention_value

__all__ = ["check_compilable", "critic_step"]


def critic_step(
    encoder: nn.Module,
    obs: torch.Tensor,
    stored_obs: torch.Tensor,
    values: torch.Tensor,
    beta: float | torch.Tensor,
    *,
    beta_ker: float = 1.0,
    kernel: str = "rbf",
    validate: bool = True,
    base: nn.Module | None = None,
) -> torch.Tensor:
    """The attention critic's values of ``obs`` over stored observations: a pure function of tensors.

    ``attention_value(phi(obs), phi(stored_obs), values)``, the encoder run over the queries and the
    keys in one call (one pass per layer).  This is what
    :class:`~torchrl_attention.critic.AttentionValueOperator` computes on a non-empty memory once it has
    read it (and drawn its ``memory_sample``); it holds no memory, reads no length and calls no
    ``.item()``, so ``torch.compile(critic_step, fullgraph=True)`` makes it one graph, its backward (the
    attention's hand-written one and the encoder's) included: the value checks are skipped while
    ``torch.compile`` traces.

    Args:
        encoder: phi, mapping ``[*, *obs_shape]`` to ``[*, d]``.
        obs: ``[M, *obs_shape]`` query observations.
        stored_obs: ``[N, *obs_shape]`` the keys' observations, N >= 1.
        values: ``[N]`` the keys' value targets.
        beta: the softmax temperature: a number, or a 0-dim tensor (a learned one: its gradient is
            recorded).

    Keyword Args:
        beta_ker: kernel inverse width, > 0.
        kernel: ``"rbf"`` or ``"gaussian"`` (see :func:`~torchrl_attention.functional.attention_value`).
        validate: run the attention's value checks (see ``attention_value``).
        base: a value network (``[*, *obs_shape]`` to ``[*, 1]``): the values are then its own,
            corrected by attention over its residuals at the keys,
            ``b(obs) + sum_j w_j (values_j - b(stored_obs_j))``
            (:func:`~torchrl_attention.functional.attention.residual_attention_value`).

    Returns:
        ``[M]`` values, the encoder's dtype.

    Examples:
        >>> from torchrl_attention.encoder import make_encoder
        >>> encoder = make_encoder(3)
        >>> critic_step(encoder, torch.randn(5, 3), torch.randn(20, 3), torch.randn(20), 10.0).shape
        torch.Size([5])
    """
    both = torch.cat([obs, stored_obs.to(obs.dtype)])
    embedding = encoder(both)
    n = obs.shape[0]
    if isinstance(beta, torch.Tensor):
        beta = beta.to(embedding.dtype)
    if base is not None:
        b = base(both).reshape(-1).to(embedding.dtype)
        return residual_attention_value(embedding[:n], embedding[n:], values.to(embedding.dtype), b[:n], b[n:],
                                        beta=beta, beta_ker=beta_ker, kernel=kernel, validate=validate)
    return attention_value(embedding[:n], embedding[n:], values.to(embedding.dtype), beta=beta, beta_ker=beta_ker,
                           kernel=kernel, validate=validate)


def check_compilable(temperature, compile: bool, *, compile_name: str = "compile",
                     temperature_name: str = "a calibrated temperature (effective_keys)") -> None:
    """Refuse to compile the critic's step with a temperature it cannot take: a per-query one (calibrated).

    :func:`critic_step` takes beta as given; a calibrated temperature sets beta from the query and key
    embeddings that the step itself computes, so the calibration is no part of the compiled graph.

    Args:
        temperature: the critic's :class:`~torchrl_attention.temperature.Temperature` (its ``per_query``
            is read).
        compile: whether the step is to be compiled.

    Keyword Args:
        compile_name, temperature_name: how the error names the two, in the words the caller's user wrote
            them (by default the critic's: ``compile`` and a calibrated temperature).

    Raises:
        ValueError: ``compile`` with a per-query temperature.

    Examples:
        >>> from torchrl_attention.temperature import CalibratedTemperature, FixedTemperature
        >>> check_compilable(FixedTemperature(10.0), True)
        >>> check_compilable(CalibratedTemperature(64), False)
        >>> check_compilable(CalibratedTemperature(64), True)
        Traceback (most recent call last):
        ...
        ValueError: compile and a calibrated temperature (effective_keys) exclude each other: the calibration is no part of the compiled step
    """
    if compile and temperature.per_query:
        raise ValueError(f"{compile_name} and {temperature_name} exclude each other: the calibration is no part "
                         f"of the compiled step")
