"""The RBF kernel and attention values: ``V(q) = sum_j softmax_j(beta * k(q, key_j)) v_j``.

The attention weights are a softmax of an exponential (the RBF kernel) scaled
by a large ``beta``: they are computed in log space (row max subtracted), with
the exponent clamped before every ``exp`` (PyTorch's CPU ``exp`` takes a slow path
below ``-87``).  No subnormal float is ever produced (those cost a CPU ~10-100x an
ordinary one, in every product they enter):

- a kernel value below ``exp(-64) ~ 1.6e-28`` is set to exactly 0 (:data:`_WEIGHT_FLOOR`):
  the logit ``beta * k`` moves by at most ``beta * 1.6e-28``, and the critic's backward,
  which multiplies weights by kernel values, meets zeros instead of ``1e-38 * 1e-9``;
- a weight's exponent relative to its row's largest is floored at ``-64``: in the critic's
  weights (with gradient, above ``beta = 64``) a weight below ``1.6e-28`` of the row's largest
  is 0, elsewhere it is rounded up to that, a change of at most ``N * 1.6e-28`` of the row's
  mass; a normalised weight stays above ``1.6e-28 / N``, a normal float for any N below ``10^9``.

Both changes lie below float32's resolution (``6e-8``) and float64's (``1.1e-16``).

Two kernels (``kernel=``, docs/temperatures.md): ``"rbf"``, the thesis's logits ``beta * k`` (in
``[0, beta]`` whatever the embedding: beta caps the softmax's sharpness), and ``"gaussian"``, logits
``beta * log k = -beta * beta_ker * d^2`` (Nadaraya-Watson with a Gaussian kernel, no cap), whose
logits are always shifted by their row max and floored at ``-64`` as above.  ``beta`` may be a
tensor: 0-dim with a gradient (a learned temperature), or one per query row.

Squared distances come from one matrix product of augmented vectors (:func:`_augment`, in
:mod:`.distances`), everywhere in this package.  Where the order of near pairs can decide the
answer, each row's nearest entries are then recomputed as direct differences
(:func:`.distances.squared_distances`): always in :func:`rbf_kernel` and the temperature
calibration, in the soft transitions of attention-GAE where the product's rounding ``E`` can move
a logit by 1 or more (``beta_ret * beta_ker * E >= 1``, the hard-transition limit).  The critic's
attention here (:func:`attention_weights`, :func:`attention_value`) keeps the product alone: its
logits move by at most ``beta * beta_ker * E`` (``E`` bounded in :mod:`.distances`).
"""

from __future__ import annotations

import torch
from torch import Tensor

from torchrl_attention.functional.checks import (
    _check_attention_inputs,
    _check_matrix,
    _check_positive,
    _check_same_dim,
    _check_vector,
    _is_wrapped,
)
from torchrl_attention.functional.distances import _augment, _squared_distances

__all__ = ["attention_value", "attention_weights", "rbf_kernel"]

_EXP_FLOOR = -87.0  # exp(-87) ~ 1.6e-38; below it CPU exp is ~10x slower
#: Exponent floor of a weight (relative to its row's largest) and of a kernel value in the critic's
#: weights: exp(-64) ~ 1.6e-28, so that a weight (or a product of a weight and a kernel value) never
#: becomes a subnormal float.  Above ``beta = 64`` the logits are shifted by their row max first.
_WEIGHT_FLOOR = -64.0
_KERNEL_ZERO = float(torch.tensor(_WEIGHT_FLOOR).exp()) * (1.0 + 1e-5)  # at or below: set to 0
_CHUNK_ELEMENTS = 1 << 20  # ~4 MB of float32 per chunk of an attention matrix: its passes stay in cache


def rbf_kernel(a: Tensor, b: Tensor, *, beta_ker: float = 1.0, validate: bool = True) -> Tensor:
    """RBF kernel ``k(a_m, b_n) = exp(-beta_ker * ||a_m - b_n||^2)``.

    Args:
        a: tensor of shape ``[M, d]``.
        b: tensor of shape ``[N, d]``.

    Keyword Args:
        beta_ker: kernel inverse width, > 0.
        validate: check that ``a`` and ``b`` hold no NaN or inf (default ``True``); ``False`` skips
            that check, which reads the tensors' values (a device sync).  Shapes and dtypes are
            always checked; the value check is skipped anyway while ``torch.compile`` traces.

    Returns:
        Tensor of shape ``[M, N]`` with values in ``(0, 1]``.

    Examples:
        >>> a = torch.tensor([[0.0, 0.0]])
        >>> b = torch.tensor([[0.0, 0.0], [1.0, 0.0]])
        >>> rbf_kernel(a, b, beta_ker=2.0)
        tensor([[1.0000, 0.1353]])
    """
    _check_matrix("a", a, validate=validate)
    _check_matrix("b", b, validate=validate)
    _check_same_dim("a", a, "b", b)
    _check_positive("beta_ker", beta_ker)
    return torch.exp(-beta_ker * _squared_distances(a, b).clamp_min(0.0))


def _chunk_rows(n_rows: int, n_cols: int, chunk_size: int | None) -> int:
    if chunk_size is not None:
        if not (isinstance(chunk_size, int) and chunk_size > 0):
            raise ValueError(f"chunk_size must be a positive int, got {chunk_size!r}")
        return chunk_size
    return max(1, min(n_rows, _CHUNK_ELEMENTS // max(n_cols, 1)))



def _weights(query: Tensor, keys: Tensor, beta, beta_ker: float, exclude,
             kernel: str = "rbf") -> tuple[Tensor, Tensor]:
    """Normalised attention weights [M, N] (excluded entries exactly zero) and the kernel term.

    ``-beta_ker * d^2`` comes from one matrix product of augmented vectors, the softmax is
    PyTorch's fused one.  ``kernel="rbf"``: the logits are ``beta * k`` and the kernel term
    returned is ``k`` (a value below ``exp(-64)`` is 0); ``kernel="gaussian"``: the logits are
    ``beta * log k = -beta * beta_ker * d^2`` and the term returned is ``log k``.  For ``beta > 64``
    (rbf), a tensor ``beta`` (whatever its value: it may cross 64 while it is learned) and the
    gaussian kernel the logits are shifted by their row max (the excluded key left out of it) and
    a weight below ``exp(-64)`` of the row's largest is 0, so that no weight, nor its product with
    the kernel term in the backward, is a subnormal float (below ``beta = 64`` the rbf logits lie
    in ``[0, beta]`` already, and the shift changes nothing: the softmax subtracts the row max
    itself).  ``beta`` is a float, a 0-dim tensor or an ``[M, 1]`` tensor (one per query row).
    ``exclude`` is applied by index, one entry per row, not as an [M, N] mask.  Differentiable by
    autograd (:func:`attention_weights`); :class:`_AttentionValue` uses it as its forward.
    """
    q_aug, k_aug = _augment(query, keys)
    if kernel == "rbf":
        kern = ((-beta_ker * q_aug) @ k_aug.T).clamp(_WEIGHT_FLOOR, 0.0).exp_()  # (vmap has no clamp_)
        kern = torch.nn.functional.threshold(kern, _KERNEL_ZERO, 0.0)  # exactly 0, never subnormal
        shift = not isinstance(beta, float) or beta > -_WEIGHT_FLOOR
        left_out_logit = 0.0  # logits >= 0: 0 never raises the max
    else:  # log k <= 0 (a distance rounded below 0 is 0)
        kern = ((-beta_ker * q_aug) @ k_aug.T).clamp(max=0.0)
        shift, left_out_logit = True, float("-inf")
    logits = kern * beta
    if exclude is not None:
        rows = torch.nonzero(exclude >= 0).squeeze(-1)
        left_out = (rows, exclude[rows])
        logits.index_put_(left_out, logits.new_full((), left_out_logit))
    if shift:  # a weight below e^-64 of its row's largest is 0, so is its product with kern
        shifted = logits - logits.amax(-1, keepdim=True).detach()
        logits = torch.nn.functional.threshold(shifted, _WEIGHT_FLOOR, float("-inf"))
    if exclude is not None:
        logits.index_put_(left_out, logits.new_full((), float("-inf")))
    w = torch.softmax(logits, dim=-1)
    if exclude is not None and keys.shape[0] == 1:
        w = torch.nan_to_num(w, nan=0.0)
    return w, kern


class _AttentionValue(torch.autograd.Function):
    """``softmax_j(beta * k(q, k_j)) @ v`` (or ``beta * log k``) with a hand-written backward.

    Autograd through the generic ops keeps five [M, N] intermediates and runs a dozen passes
    over them; the analytic gradient needs the weights ``w`` and the kernel term only.  With
    ``P = g * w * (v - out)`` ([M, N], ``g`` the output's gradient) and ``s = -beta * beta_ker``::

        rbf (logits beta * k):          G = s * P * k,   dL/dbeta = sum(P * k)
        gaussian (logits beta * log k): G = s * P,       dL/dbeta = sum(P * log k)
        dL/dq  = 2 * (q * G.sum(1) - G @ keys),   dL/dkeys = 2 * (keys * G.sum(0) - G.T @ q)
        dL/dv  = w.T @ g

    ``beta`` is a float (no gradient), a 0-dim tensor or an ``[M, 1]`` tensor; a tensor's gradient
    is ``G``'s sum (over the rows it covers) divided by ``s`` (rbf: no extra [M, N] pass).
    """

    generate_vmap_rule = True

    @staticmethod
    def forward(query, keys, values, exclude, beta, beta_ker, kernel):
        w, kern = _weights(query, keys, beta, beta_ker, exclude, kernel)
        return w @ values, w, kern

    @staticmethod
    def setup_context(ctx, inputs, output):
        query, keys, values, _, beta, beta_ker, kernel = inputs
        out, w, kern = output
        ctx.beta_is_tensor = isinstance(beta, torch.Tensor)
        ctx.kernel = kernel
        ctx.beta_ker = beta_ker
        if ctx.beta_is_tensor:
            ctx.save_for_backward(query, keys, values, out, w, kern, beta)
        else:
            ctx.save_for_backward(query, keys, values, out, w, kern)
            ctx.scale = -beta * beta_ker
        ctx.mark_non_differentiable(w, kern)
        ctx.set_materialize_grads(False)

    @staticmethod
    def backward(ctx, grad_out, _grad_w, _grad_kern):
        query, keys, values, out, w, kern, *beta = ctx.saved_tensors
        grad_query = grad_keys = grad_values = grad_beta = None
        if grad_out is None:
            return None, None, None, None, None, None, None
        need_beta = ctx.beta_is_tensor and ctx.needs_input_grad[4]
        if ctx.needs_input_grad[0] or ctx.needs_input_grad[1] or need_beta:
            scale = -beta[0] * ctx.beta_ker if ctx.beta_is_tensor else ctx.scale
            coef = (scale.reshape(-1) if ctx.beta_is_tensor else scale) * grad_out
            # G itself, then one matrix product per side (a third of the FLOPs of expanding G's
            # product with the keys into w-products: these [M, d] products are most of the cost)
            grad = (w * kern if ctx.kernel == "rbf" else w.clone()).mul_(coef.unsqueeze(-1))
            grad.mul_(values.unsqueeze(0) - out.unsqueeze(-1))
            row_sum = grad.sum(1, keepdim=True) if ctx.needs_input_grad[0] or need_beta else None
            if need_beta:  # G / s is P * k (rbf) or P (gaussian, times log k here)
                total = row_sum if ctx.kernel == "rbf" else (grad * kern).sum(1, keepdim=True)
                grad_beta = (total / scale).sum().reshape(()) if beta[0].ndim == 0 else total / scale
            if ctx.needs_input_grad[0]:
                grad_query = 2.0 * (query * row_sum - grad @ keys)
            if ctx.needs_input_grad[1]:
                grad_keys = 2.0 * (keys * grad.sum(0).unsqueeze(-1) - grad.T @ query)
        if ctx.needs_input_grad[2]:
            grad_values = w.T @ grad_out
        return grad_query, grad_keys, grad_values, None, grad_beta, None, None


def _as_beta(beta, track: bool):
    """``beta`` as the kernels take it: a float, a 0-dim tensor when its gradient is recorded
    (``track``), an ``[M, 1]`` tensor when it is one per query row."""
    if not isinstance(beta, Tensor):
        return float(beta)
    if beta.ndim == 0:
        return beta if track and beta.requires_grad else float(beta)
    return beta.reshape(-1, 1) if track else beta.detach().reshape(-1, 1)


def attention_weights(
    query: Tensor,
    keys: Tensor,
    *,
    beta: float | Tensor,
    beta_ker: float = 1.0,
    exclude: Tensor | None = None,
    kernel: str = "rbf",
    validate: bool = True,
) -> Tensor:
    """Dense attention weights ``softmax_j(beta * k(query_m, keys_j))`` (``kernel="rbf"``) or
    ``softmax_j(beta * log k(query_m, keys_j)) = softmax_j(-beta * beta_ker * d^2)`` (``"gaussian"``).

    Differentiable by autograd in ``query``, ``keys`` and a tensor ``beta``.

    Args:
        query: ``[M, d]``.
        keys: ``[N, d]``, N >= 1.

    Keyword Args:
        beta: softmax inverse temperature, > 0: a number, a 0-dim tensor or an ``[M]`` tensor
            (one per query row), of query's dtype.
        beta_ker: kernel inverse width, > 0.
        exclude: optional ``[M]`` integer tensor; ``exclude[m]`` is the index of a key that
            query m must not attend to (``-1``: none).  A row left with no key is all zeros.
        kernel: ``"rbf"`` (the thesis's, logits in ``[0, beta]``) or ``"gaussian"`` (logits
            ``-beta * beta_ker * d^2``: no cap on the softmax's sharpness).
        validate: run the checks that read tensor values (default ``True``): no NaN or inf in
            ``query`` and ``keys``, a tensor ``beta`` finite and > 0, ``exclude`` within
            ``[-1, N - 1]``.  ``False`` skips them (each is a device sync); shapes and dtypes are
            always checked.  They are skipped anyway while ``torch.compile`` traces.

    Returns:
        ``[M, N]`` weights; each row sums to one (or is zero, see ``exclude``).

    Examples:
        >>> w = attention_weights(torch.zeros(1, 2), torch.tensor([[0.0, 0.0], [3.0, 0.0]]), beta=1.0)
        >>> w.sum().item()
        1.0
        >>> attention_weights(torch.zeros(1, 1), torch.tensor([[0.0], [1.0]]), beta=1.0, kernel="gaussian")
        tensor([[0.7311, 0.2689]])
    """
    _check_attention_inputs(query, keys, beta, beta_ker, exclude, kernel, validate=validate)
    return _weights(query, keys, _as_beta(beta, True), float(beta_ker), exclude, kernel)[0]


def attention_value(
    query: Tensor,
    keys: Tensor,
    values: Tensor,
    *,
    beta: float | Tensor,
    beta_ker: float = 1.0,
    exclude: Tensor | None = None,
    chunk_size: int | None = None,
    kernel: str = "rbf",
    validate: bool = True,
) -> Tensor:
    """Attention average of stored values: ``V(q) = sum_j softmax_j(beta * k(q, key_j)) * v_j``.

    Differentiable in ``query``, ``keys``, ``values`` and a 0-dim tensor ``beta`` (a learned
    temperature: ``dV/dbeta = sum_j w_j k_j (v_j - V)``, ``k_j`` replaced by ``log k_j`` for the
    gaussian kernel).  The query rows are processed in chunks so that at most about
    ``chunk_size * N`` weights exist at a time (without grad).

    Args:
        query: ``[M, d]`` query embeddings.
        keys: ``[N, d]`` key embeddings, N >= 1.
        values: ``[N]`` value of each key.

    Keyword Args:
        beta: softmax inverse temperature, > 0 (beta_critic = 10 in the thesis): a number, a
            0-dim tensor (its gradient is recorded when it requires one) or an ``[M]`` tensor (one
            per query row, e.g. :func:`calibrate_beta`'s), of query's dtype.
        beta_ker: kernel inverse width, > 0.
        exclude: optional ``[M]`` integer tensor, ``exclude[m]`` = index of a key that query m
            must not attend to (leave-one-out), ``-1`` for none.  A query left with no key
            (N = 1 and that key excluded) gets the value 0.
        chunk_size: query rows per chunk (default: about 1M weights per chunk).
        kernel: ``"rbf"`` (logits ``beta * k``, the thesis's) or ``"gaussian"`` (logits
            ``beta * log k = -beta * beta_ker * d^2``, Nadaraya-Watson with a Gaussian kernel).
        validate: run the checks that read tensor values (default ``True``): no NaN or inf in
            ``query``, ``keys`` and ``values``, a tensor ``beta`` finite and > 0, ``exclude``
            within ``[-1, N - 1]``.  ``False`` skips them (each is a device sync: a training step
            that knows its inputs are finite need not pay for them); shapes and dtypes are always
            checked.  They are skipped anyway while ``torch.compile`` traces, so that the whole
            call, its backward included, compiles as one graph (``fullgraph=True``).

    Returns:
        ``[M]`` attention values.

    Examples:
        >>> keys = torch.tensor([[0.0], [10.0]])
        >>> values = torch.tensor([1.0, 5.0])
        >>> attention_value(torch.tensor([[0.0], [10.0]]), keys, values, beta=10.0)
        tensor([1.0002, 4.9998])
        >>> attention_value(torch.tensor([[0.0]]), keys, values, beta=10.0, exclude=torch.tensor([0]))
        tensor([5.])
        >>> attention_value(torch.tensor([[5.0]]), keys, values, beta=0.01, kernel="gaussian")
        tensor([3.])
        >>> beta = torch.tensor(10.0, requires_grad=True)
        >>> attention_value(torch.tensor([[1.0]]), keys, values, beta=beta).backward()
        >>> beta.grad.abs().item() > 0
        True
    """
    _check_attention_inputs(query, keys, beta, beta_ker, exclude, kernel, validate=validate)
    _check_vector("values", values, keys.shape[0], validate=validate)
    if values.dtype != keys.dtype:
        raise ValueError(f"values has dtype {values.dtype}, keys has {keys.dtype}")
    rows = _chunk_rows(query.shape[0], keys.shape[0], chunk_size)
    inputs = (query, keys, values)
    track = torch.is_grad_enabled() and (any(x.requires_grad for x in inputs)
                                         or isinstance(beta, Tensor) and beta.requires_grad)
    beta = _as_beta(beta, track)
    if not track and not any(map(_is_wrapped, inputs)):
        return _attention_value_no_grad(query, keys, values, exclude, beta, float(beta_ker), rows, kernel)
    per_row = isinstance(beta, Tensor) and beta.ndim == 2
    out = []
    for start in range(0, query.shape[0], rows):
        ex = None if exclude is None else exclude[start : start + rows]
        b = beta[start : start + rows] if per_row else beta
        out.append(_AttentionValue.apply(query[start : start + rows], keys, values, ex, b, float(beta_ker),
                                         kernel)[0])
    return torch.cat(out) if out else query.new_zeros(0)


def _attention_value_no_grad(query, keys, values, exclude, beta, beta_ker, rows, kernel="rbf") -> Tensor:
    """:func:`attention_value` without autograd (the estimator's values), chunk by chunk in one
    reused buffer, in place: kernel, ``exp(beta * (k - shift))`` and ``(u @ v) / sum(u)``, the
    softmax without normalising the weights.  ``shift`` is ``1`` (the kernel's largest value)
    while a float ``beta`` is at most 64: the weights then lie in ``[exp(-beta), 1]``, no overflow
    and no subnormal; above that, for a per-row ``beta`` (``[M, 1]``) and for the gaussian kernel
    (``u = log k``), each row's largest ``u``, as in :func:`_weights`."""
    q_aug, k_aug = _augment(query, keys)
    q_aug.mul_(-beta_ker)
    k_t = k_aug.T.contiguous()
    out = query.new_empty(query.shape[0])
    buffer = query.new_empty(min(rows, query.shape[0]), keys.shape[0])
    rbf = kernel == "rbf"
    per_row = isinstance(beta, Tensor)
    row_max = per_row or not rbf or beta > -_WEIGHT_FLOOR
    for start in range(0, query.shape[0], rows):
        stop = min(query.shape[0], start + rows)
        u = torch.matmul(q_aug[start:stop], k_t, out=buffer[: stop - start])
        if rbf:
            u.clamp_(_EXP_FLOOR, 0.0).exp_()
        else:
            u.clamp_(max=0.0)
        if exclude is not None:
            ex = exclude[start:stop]
            hit = torch.nonzero(ex >= 0).squeeze(-1)
            # rbf: kernel values are > 0, so 0 never raises a row's largest
            u[hit, ex[hit]] = 0.0 if rbf else float("-inf")
        shift = u.amax(-1, keepdim=True).nan_to_num_(neginf=0.0) if row_max else 1.0
        u.sub_(shift).mul_(beta[start:stop] if per_row else beta).clamp_(min=_WEIGHT_FLOOR).exp_()
        if exclude is not None:
            u[hit, ex[hit]] = 0.0
        total = u.sum(-1)
        torch.div(u @ values, total, out=out[start:stop])
        if exclude is not None:  # a row left with no key (one key, excluded): value 0
            out[start:stop].masked_fill_(total == 0, 0.0)
    return out


def residual_attention_value(
    query: Tensor,
    keys: Tensor,
    values: Tensor,
    base_query: Tensor,
    base_keys: Tensor,
    **kwargs,
) -> Tensor:
    """A value network corrected by attention over its residuals: ``V(q) = b(q) + sum_j w_j (v_j - b(key_j))``.

    ``b`` is a parametric value estimate (an MLP critic's) given at the queries and the keys, ``w`` the
    attention weights of :func:`attention_value` (every keyword argument is its): where the weights spread
    over keys whose residuals cancel, ``V`` is ``b``; where they single out keys whose values ``b`` misses,
    ``V`` follows those values. Differentiable in all five tensors.

    Args:
        query: ``[M, d]`` query embeddings.
        keys: ``[N, d]`` key embeddings, N >= 1.
        values: ``[N]`` value of each key.
        base_query: ``[M]`` the value network's values of the queries.
        base_keys: ``[N]`` its values of the keys' states.

    Returns:
        ``[M]`` values.

    Examples:
        >>> keys = torch.tensor([[0.0], [10.0]])
        >>> values = torch.tensor([1.0, 5.0])
        >>> # a base that is right at the keys: the attention adds nothing
        >>> residual_attention_value(torch.tensor([[0.0]]), keys, values, torch.tensor([2.0]), values, beta=10.0)
        tensor([2.])
    """
    _check_vector("base_query", base_query, query.shape[0], validate=kwargs.get("validate", True))
    _check_vector("base_keys", base_keys, keys.shape[0], validate=kwargs.get("validate", True))
    return base_query + attention_value(query, keys, values - base_keys, **kwargs)
