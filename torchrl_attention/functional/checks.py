"""Input checks of the functional API: each raises a ``ValueError`` that names the argument.

Two kinds: the shape, dtype and argument checks read no tensor's values and always run; the value
checks (NaN / inf, ``beta > 0`` for a tensor, ``exclude``'s range, ``done`` / ``terminated`` being
0 or 1) read a tensor's values, which syncs the device and breaks a ``torch.compile`` graph.  A
value check runs only where :func:`_inspectable` says so: when the caller's ``validate`` is true
(the kernels' ``validate=`` keyword, default ``True``), not while ``torch.compile`` traces, and not
under ``torch.vmap`` / ``torch.func`` transforms (a wrapped tensor's values cannot drive Python
control flow).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

_functorch_wrapped = getattr(torch._C._functorch, "is_functorch_wrapped_tensor", lambda x: False)
_batched = getattr(torch._C._functorch, "is_batchedtensor", lambda x: False)


def _is_wrapped(x: Tensor) -> bool:
    """Whether ``x`` is wrapped by a ``torch.vmap`` / ``torch.func`` transform.  While
    ``torch.compile`` traces, whether ``vmap`` batches it: Dynamo cannot call functorch's general
    query (a graph break), but it evaluates this one while tracing."""
    if torch.compiler.is_compiling():
        return _batched(x)
    return _functorch_wrapped(x)


def _inspectable(x: Tensor, validate: bool = True) -> bool:
    """Whether a value check may read ``x``'s values: the caller's ``validate`` is true, and
    neither ``torch.compile`` traces (a value read is a graph break there) nor a ``torch.vmap`` /
    ``torch.func`` transform wraps ``x`` (TorchRL's GAE calls value networks under vmap)."""
    return validate and not torch.compiler.is_compiling() and not _functorch_wrapped(x)


def _all_finite(x: Tensor) -> bool:
    """One reduction instead of an elementwise test: a NaN or inf anywhere makes the sum non-finite
    (the full test runs only then, to tell an overflowing sum from a bad entry)."""
    return bool(torch.isfinite(x.sum())) or bool(torch.isfinite(x).all())


def _as_number(name: str, value):
    """A hyperparameter given as a 0-dim tensor, as the Python number it holds (as TorchRL's GAE takes gamma);
    anything else as it is (the range checks that follow name what is wrong)."""
    if isinstance(value, torch.Tensor):
        if value.ndim != 0:
            raise ValueError(f"{name} must be a number or a 0-dim tensor (one value for every transition), "
                             f"got a tensor of shape {tuple(value.shape)}")
        return value.item()
    return value


def _check_matrix(name: str, x: Tensor, *, validate: bool = True) -> None:
    if not isinstance(x, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim != 2:
        raise ValueError(f"{name} must have shape [N, d] (2 dims), got shape {tuple(x.shape)}")
    if not x.is_floating_point():
        raise ValueError(f"{name} must be a floating-point tensor, got {x.dtype}")
    if _inspectable(x, validate) and not _all_finite(x):
        raise ValueError(f"{name} contains NaN or inf")


def _check_vector(name: str, x: Tensor, n: int, *, flag: bool = False, validate: bool = True) -> None:
    if not isinstance(x, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim != 1:
        raise ValueError(f"{name} must be flat with shape [{n}], got shape {tuple(x.shape)}")
    if x.shape[0] != n:
        raise ValueError(f"{name} has length {x.shape[0]}, expected {n}")
    if not flag and not x.is_floating_point():
        raise ValueError(f"{name} must be a finite floating-point tensor, got {x.dtype}")
    if not flag and _inspectable(x, validate) and not _all_finite(x):
        raise ValueError(f"{name} must be a finite floating-point tensor: it contains NaN or inf")


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _positive_number(name: str, value) -> float:
    """A hyperparameter that must be a finite number > 0 (a 0-dim tensor read as its number, a bool refused),
    as a float; else a ``ValueError`` naming it."""
    value = _as_number(name, value)
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    _check_positive(name, value)
    return float(value)


def _check_unit(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")


def _check_same_dim(name_a: str, a: Tensor, name_b: str, b: Tensor) -> None:
    if a.shape[-1] != b.shape[-1]:
        raise ValueError(
            f"{name_a} and {name_b} have different embedding dims ({a.shape[-1]} and {b.shape[-1]})"
        )
    if a.dtype != b.dtype:
        raise ValueError(f"{name_a} and {name_b} have different dtypes ({a.dtype} and {b.dtype})")


#: The attention kernels: ``"rbf"`` (logits ``beta * k``, the thesis's) and ``"gaussian"``
#: (logits ``beta * log k = -beta * beta_ker * d^2``: Nadaraya-Watson with a Gaussian kernel).
KERNELS = ("rbf", "gaussian")


def _check_kernel(kernel) -> None:
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {list(KERNELS)}, got {kernel!r}")


def _check_effective_keys(effective_keys, *, name: str = "effective_keys", optional: bool = False) -> None:
    """An effective number of keys to calibrate to: a finite number >= 1 (or ``None`` where ``optional``:
    not calibrated); ``name`` is the argument's, for the error."""
    if optional and effective_keys is None:
        return
    if not (isinstance(effective_keys, (int, float)) and not isinstance(effective_keys, bool)
            and math.isfinite(effective_keys) and effective_keys >= 1):
        raise ValueError(f"{name} must be a number >= 1{' or None' if optional else ''}, got {effective_keys!r}")


def _check_beta(beta, query: Tensor, *, validate: bool = True) -> None:
    """``beta``: a finite number > 0, or a tensor of query's dtype, 0-dim or ``[M]``, every entry > 0."""
    if not isinstance(beta, Tensor):
        _check_positive("beta", beta)
        return
    m = query.shape[0]
    if beta.ndim > 1 or (beta.ndim == 1 and beta.shape[0] != m):
        raise ValueError(f"beta must be a number, a 0-dim tensor or a [{m}] tensor, got shape {tuple(beta.shape)}")
    if beta.dtype != query.dtype:
        raise ValueError(f"beta has dtype {beta.dtype}, query has {query.dtype}")
    if _inspectable(beta, validate) and not bool(((beta > 0) & torch.isfinite(beta)).all()):
        raise ValueError("beta must be finite and > 0 (every entry)")


def _check_attention_inputs(query, keys, beta, beta_ker, exclude, kernel: str = "rbf", *,
                            validate: bool = True) -> None:
    _check_matrix("query", query, validate=validate)
    _check_matrix("keys", keys, validate=validate)
    if keys.shape[0] == 0:
        raise ValueError("keys is empty: attention needs at least one key")
    _check_same_dim("query", query, "keys", keys)
    _check_beta(beta, query, validate=validate)
    _check_kernel(kernel)
    _check_positive("beta_ker", beta_ker)
    if exclude is not None:
        if not isinstance(exclude, Tensor) or exclude.dtype not in (torch.int32, torch.int64):
            raise ValueError("exclude must be an integer tensor of key indices (-1: none)")
        if exclude.shape != (query.shape[0],):
            raise ValueError(f"exclude must have shape [{query.shape[0]}], got {tuple(exclude.shape)}")
        if _inspectable(exclude, validate) and ((exclude < -1) | (exclude >= keys.shape[0])).any():
            raise ValueError(f"exclude holds indices outside [-1, {keys.shape[0] - 1}]")


def _check_positive_int(name: str, value) -> None:
    if not (isinstance(value, int) and value > 0):
        raise ValueError(f"{name} must be a positive int, got {value!r}")


def _check_gae_inputs(embedding, next_embedding, reward, value, next_value, done, terminated, *,
                      gamma, lmbda, beta_ret, beta_ker, recursion, solver, topk, max_iter, tol, prune,
                      workspace, validate=True) -> None:
    """The checks of :func:`~torchrl_attention.functional.attention_gae`, in the order of its arguments."""
    _check_matrix("embedding", embedding, validate=validate)
    _check_matrix("next_embedding", next_embedding, validate=validate)
    n = embedding.shape[0]
    if n == 0:
        raise ValueError("embedding is empty: attention_gae needs at least one transition")
    if next_embedding.shape[0] != n:
        raise ValueError(f"next_embedding has length {next_embedding.shape[0]}, expected {n}")
    _check_same_dim("embedding", embedding, "next_embedding", next_embedding)
    for name, x in (("reward", reward), ("value", value), ("next_value", next_value)):
        _check_vector(name, x, n, validate=validate)
        if x.dtype != embedding.dtype:
            raise ValueError(f"{name} has dtype {x.dtype}, embedding has {embedding.dtype}")
    for name, x in (("done", done), ("terminated", terminated)):
        _check_vector(name, x, n, flag=True)
        if x.dtype != torch.bool and _inspectable(x, validate) and not ((x == 0) | (x == 1)).all():
            raise ValueError(f"{name} must be boolean (or 0/1)")
    _check_unit("gamma", gamma)
    _check_unit("lmbda", lmbda)
    _check_positive("beta_ret", beta_ret)
    _check_positive("beta_ker", beta_ker)
    if recursion not in ("implicit", "trajectory"):
        raise ValueError(f"recursion must be 'implicit' or 'trajectory', got {recursion!r}")
    if solver not in ("gmres", "fixed_point", "dense"):
        raise ValueError(f"solver must be 'gmres', 'fixed_point' or 'dense', got {solver!r}")
    if topk is not None and not (isinstance(topk, int) and topk > 0):
        raise ValueError(f"topk must be a positive int or None, got {topk!r}")
    _check_positive_int("max_iter", max_iter)
    if tol is not None:
        _check_positive("tol", tol)
    if prune is not None and not (isinstance(prune, float) and 0.0 < prune < 1.0):
        raise ValueError(f"prune must be a float in (0, 1), got {prune!r}")
    if workspace is not None and not (isinstance(workspace, Tensor) and workspace.ndim == 1
                                      and workspace.dtype == embedding.dtype
                                      and workspace.device == embedding.device):
        raise ValueError("workspace must be a 1-D tensor of the embedding's dtype and device")
