"""The attention's temperature as an object: fixed, learned, or calibrated to an effective number of keys.

The critic's softmax ``softmax_j(beta * k(q, key_j))`` and attention-GAE's soft transitions each take
one of these (``temperature=`` and ``ret_temperature=``), so the choice of how beta is set is made
once, by the object passed in, and each object checks its own arguments (docs/temperatures.md):

- :class:`FixedTemperature`: one beta, as the thesis has it (a float ``beta`` is the short way to
  write it);
- :class:`LearnedTemperature`: ``beta = exp(log_beta)``, ``log_beta`` a parameter that the critic
  loss trains (the critic only: attention-GAE's solve carries no gradient);
- :class:`CalibratedTemperature`: per query, the beta at which the attention's effective number of
  keys ``1 / sum_j w_j^2`` is ``effective_keys`` (no gradient through it); for attention-GAE one
  scalar over its soft transitions.

A temperature maps what the attention knows (the query and key embeddings, the key each query
leaves out, the keys' share of the memory) to beta: :meth:`Temperature.forward` for the critic,
:meth:`Temperature.soft_transitions` for attention-GAE.  The math is in
:mod:`torchrl_attention.functional.temperature`.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from torchrl_attention.functional import calibrate_beta, calibrate_beta_ret
from torchrl_attention.functional.checks import _as_number, _check_effective_keys, _check_positive_int, _positive_number

__all__ = ["CalibratedTemperature", "FixedTemperature", "LearnedTemperature", "Temperature", "as_temperature",
           "temperature_from_older_arguments"]


class Temperature(nn.Module):
    """What sets the attention's inverse temperature beta; subclasses say how.

    Attributes:
        per_query: whether beta depends on the query and key embeddings (a calibration: the critic
            then computes them before asking, and its compiled step, which takes beta as given, does
            not apply).
        learned: whether beta carries a gradient (a parameter trained by the critic loss).
    """

    per_query = False
    learned = False

    def forward(self, query: Tensor | None = None, keys: Tensor | None = None, *, exclude: Tensor | None = None,
                share: float = 1.0, beta_ker: float = 1.0, kernel: str = "rbf", validate: bool = True,
                dtype: torch.dtype | None = None, token=None) -> float | Tensor:
        """Beta for the critic's attention of ``query`` over ``keys``.

        Args:
            query: ``[M, d]`` query embeddings (read by a per-query temperature only).
            keys: ``[N, d]`` key embeddings (likewise).

        Keyword Args:
            exclude: ``[M]`` the key each query leaves out (``-1``: none).
            share: the keys' share of the memory (a sampled softmax's ``memory_sample / len(memory)``).
            beta_ker, kernel: the attention's kernel width and form.
            validate: run the checks that read tensor values.
            dtype: the dtype of a beta that is a tensor (default: ``query``'s, else as held).
            token: what the memory is now (its version): a temperature that reports a mean over calls
                restarts it when this changes.

        Returns:
            A float, a 0-dim tensor (learned: with its gradient), or ``[M]`` per-query betas.
        """
        raise NotImplementedError

    def soft_transitions(self, embedding: Tensor, next_embedding: Tensor, done: Tensor, terminated: Tensor, *,
                         beta_ker: float = 1.0, kernel: str = "rbf", validate: bool = True) -> float | None:
        """attention-GAE's ``beta_ret`` for one call: a float, or ``None`` when there is nothing to set it
        from (every transition terminated: the soft transitions are then zero whatever beta)."""
        raise NotImplementedError

    @property
    def beta(self) -> float | None:
        """Beta now, as a float (``None`` where it is not known yet)."""
        raise NotImplementedError


class FixedTemperature(Temperature):
    """One beta for every query (the thesis's: beta_critic 10, beta_ret 100).

    Args:
        beta: the inverse temperature, > 0.

    Examples:
        >>> FixedTemperature(10.0)(), FixedTemperature(10.0).beta
        (10.0, 10.0)
        >>> FixedTemperature(0)
        Traceback (most recent call last):
        ...
        ValueError: beta must be a finite number > 0, got 0
    """

    def __init__(self, beta: float = 10.0):
        super().__init__()
        self._beta = _positive_number("beta", beta)

    def forward(self, query=None, keys=None, **kwargs) -> float:
        return self._beta

    def soft_transitions(self, embedding, next_embedding, done, terminated, **kwargs) -> float:
        return self._beta

    @property
    def beta(self) -> float:
        return self._beta

    def extra_repr(self) -> str:
        return f"beta={self._beta}"


class LearnedTemperature(Temperature):
    """``beta = exp(log_beta)``, ``log_beta`` an ``nn.Parameter`` initialised at ``log(beta)``.

    Passed to the critic, it is one of the critic's parameters (beside the encoder's), so the critic
    loss trains it: the loss's keys are the memory before the batch is stored, a leave-one-out
    cross-validation of the softmax's bandwidth.  Not for attention-GAE (its solve has no gradient).

    Args:
        beta: the initial inverse temperature, > 0.

    Keyword Args:
        device: where ``log_beta`` lives (the critic moves it to its encoder's device).

    Examples:
        >>> temperature = LearnedTemperature(10.0)
        >>> [name for name, _ in temperature.named_parameters()], round(temperature.beta, 4)
        (['log_beta'], 10.0)
        >>> temperature().requires_grad
        True
    """

    learned = True

    def __init__(self, beta: float = 10.0, *, device: torch.device | str | None = None):
        super().__init__()
        self.log_beta = nn.Parameter(torch.tensor(math.log(_positive_number("beta", beta)), device=device))

    def forward(self, query=None, keys=None, *, dtype=None, **kwargs) -> Tensor:
        beta = self.log_beta.exp()
        dtype = query.dtype if dtype is None and query is not None else dtype
        return beta if dtype is None else beta.to(dtype)

    def soft_transitions(self, *args, **kwargs):
        raise ValueError("a LearnedTemperature cannot set attention-GAE's soft transitions: the solve runs "
                         "without gradient, so nothing would train it; use a FixedTemperature or a "
                         "CalibratedTemperature")

    @property
    def beta(self) -> float:
        return float(self.log_beta.detach().exp())


class CalibratedTemperature(Temperature):
    """Beta chosen from the data at every call: ``effective_keys`` effective keys ``1 / sum_j w_j^2``.

    For the critic, per query (:func:`~torchrl_attention.functional.calibrate_beta`, no gradient
    through it); a sampled call (the keys a share of the memory) calibrates to ``effective_keys *
    share`` keys of its subset (at least 1), the bandwidth the whole memory would give.  For
    attention-GAE, one scalar per call: the geometric mean of the per-row betas of at most
    ``max_rows`` evenly strided rows of its soft transitions
    (:func:`~torchrl_attention.functional.calibrate_beta_ret`; the true successor counts among the
    keys, so 1 is the hard-transition limit).

    :attr:`beta` reports the mean beta over the query rows of the critic's calls with gradient (the
    loss's) since the memory last changed (``record``'s ``token``), ``None`` before any; for
    attention-GAE the estimator reports each call's beta itself.

    Args:
        effective_keys: the effective number of keys wanted, >= 1 (the perplexity of t-SNE).

    Keyword Args:
        max_rows: attention-GAE's calibrated rows, >= 1 (default 512).

    Examples:
        >>> temperature = CalibratedTemperature(3.0)
        >>> query, keys = torch.zeros(1, 1), torch.arange(10.0).reshape(-1, 1) / 3
        >>> beta = temperature(query, keys)
        >>> from torchrl_attention.functional import attention_weights, effective_keys
        >>> effective_keys(attention_weights(query, keys, beta=beta)).round(decimals=4)
        tensor([3.])
        >>> CalibratedTemperature(0.5)
        Traceback (most recent call last):
        ...
        ValueError: effective_keys must be a number >= 1, got 0.5
    """

    per_query = True

    def __init__(self, effective_keys: float, *, max_rows: int = 512):
        super().__init__()
        effective_keys = _as_number("effective_keys", effective_keys)
        _check_effective_keys(effective_keys)
        _check_positive_int("max_rows", max_rows)
        self.effective_keys, self.max_rows = float(effective_keys), max_rows
        self._trace = None  # [token, sum of betas, rows] of the calls with gradient since token changed

    def forward(self, query, keys, *, exclude=None, share=1.0, beta_ker=1.0, kernel="rbf", validate=True,
                dtype=None, token=None) -> Tensor:
        beta = calibrate_beta(query, keys, effective_keys=max(1.0, self.effective_keys * share), beta_ker=beta_ker,
                              kernel=kernel, exclude=exclude, validate=validate)
        if torch.is_grad_enabled():  # the loss's calls: their mean is what :attr:`beta` reports
            self.record(beta, token)
        return beta

    def record(self, beta: Tensor, token=None) -> None:
        """Add ``beta``'s rows to :attr:`beta`'s mean, restarted when ``token`` (the memory's version)
        differs from the last call's."""
        trace = self._trace
        if trace is None or trace[0] != token:
            trace = self._trace = [token, 0.0, 0]
        trace[1], trace[2] = trace[1] + beta.sum(), trace[2] + beta.numel()

    def soft_transitions(self, embedding, next_embedding, done, terminated, *, beta_ker=1.0, kernel="rbf",
                         validate=True) -> float | None:
        beta = calibrate_beta_ret(embedding, next_embedding, done, terminated, effective_keys=self.effective_keys,
                                  beta_ker=beta_ker, kernel=kernel, max_rows=self.max_rows, validate=validate)
        return None if beta is None else float(beta)

    @property
    def beta(self) -> float | None:
        trace = self._trace
        return None if trace is None else float(trace[1] / trace[2])

    def extra_repr(self) -> str:
        return f"effective_keys={self.effective_keys}"


def as_temperature(name: str, temperature) -> Temperature:
    """A :class:`Temperature` as given, or a number as the :class:`FixedTemperature` it is short for.

    Args:
        name: the argument's name, for the error.
        temperature: a :class:`Temperature`, a number > 0, or a 0-dim tensor holding one.

    Returns:
        The temperature.

    Examples:
        >>> as_temperature("temperature", 3.0)
        FixedTemperature(beta=3.0)
        >>> as_temperature("temperature", "hot")
        Traceback (most recent call last):
        ...
        ValueError: temperature must be a Temperature (FixedTemperature, LearnedTemperature, CalibratedTemperature) or a number > 0, got 'hot'
    """
    if isinstance(temperature, Temperature):
        return temperature
    value = _as_number(name, temperature)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a Temperature (FixedTemperature, LearnedTemperature, "
                         f"CalibratedTemperature) or a number > 0, got {temperature!r}")
    try:
        return FixedTemperature(value)
    except ValueError:
        raise ValueError(f"{name} must be a Temperature or a number > 0, got {temperature!r}") from None


def temperature_from_older_arguments(name: str, temperature, *, beta_name: str, beta, default_beta: float,
                                     learn_beta: bool = False, target_keys: float | None = None,
                                     takes_learn_beta: bool = True) -> Temperature:
    """A module's temperature from its arguments: ``temperature`` as given (:func:`as_temperature`), or the
    one its older arguments name (docs/temperatures.md, "The older arguments").

    ``beta`` alone is a :class:`FixedTemperature` (``default_beta`` when not given), with ``learn_beta``
    a :class:`LearnedTemperature` from it, ``target_keys`` a :class:`CalibratedTemperature` of that
    effective number of keys.  The older arguments are checked (each ``ValueError`` names its argument)
    and refused beside ``temperature``.

    Args:
        name: the temperature's argument (``"temperature"``, ``"ret_temperature"``), for the errors.
        temperature: a :class:`Temperature`, a number, or ``None`` (built from the older arguments).

    Keyword Args:
        beta_name: the older fixed beta's argument (``"beta"``, ``"beta_ret"``), for the errors.
        beta: its value (``None``: not given), a number > 0 or a 0-dim tensor holding one.
        default_beta: the fixed beta when neither ``temperature`` nor ``beta`` is given.
        learn_beta: the older flag of a learned temperature, a bool (where ``takes_learn_beta``).
        target_keys: the older effective number of keys of a calibrated temperature, a number >= 1 or
            ``None``; not with ``learn_beta``.
        takes_learn_beta: whether the module has the ``learn_beta`` argument (the critic; attention-GAE's
            solve has no gradient to learn a temperature by): the errors name it only where it does.

    Returns:
        The temperature.

    Examples:
        >>> temperature_from_older_arguments("temperature", None, beta_name="beta", beta=3.0, default_beta=10.0)
        FixedTemperature(beta=3.0)
        >>> temperature_from_older_arguments("ret_temperature", None, beta_name="beta_ret", beta=None,
        ...                                  default_beta=100.0, target_keys=8)
        CalibratedTemperature(effective_keys=8.0)
        >>> temperature_from_older_arguments("ret_temperature", 3.0, beta_name="beta_ret", beta=3.0,
        ...                                  default_beta=100.0, takes_learn_beta=False)
        Traceback (most recent call last):
        ...
        ValueError: ret_temperature and beta_ret / target_keys set the same thing: give ret_temperature alone (e.g. CalibratedTemperature(n))
    """
    if temperature is not None and (beta is not None or learn_beta is not False or target_keys is not None):
        older = " / ".join([beta_name] + (["learn_beta"] if takes_learn_beta else []) + ["target_keys"])
        learned = "LearnedTemperature(beta), " if takes_learn_beta else ""
        raise ValueError(f"{name} and {older} set the same thing: give {name} alone "
                         f"(e.g. {learned}CalibratedTemperature(n))")
    beta = _as_number(beta_name, default_beta if beta is None else beta)
    if not (isinstance(beta, (int, float)) and beta > 0):
        raise ValueError(f"{beta_name} must be > 0, got {beta!r}")
    if not isinstance(learn_beta, bool):
        raise ValueError(f"learn_beta must be a bool, got {learn_beta!r}")
    _check_effective_keys(target_keys, name="target_keys", optional=True)
    if target_keys is not None and learn_beta:
        raise ValueError("learn_beta and target_keys exclude each other: beta is learned or calibrated")
    if temperature is None:  # the older arguments, as the temperature they name
        temperature = (CalibratedTemperature(target_keys) if target_keys is not None
                       else LearnedTemperature(beta) if learn_beta else FixedTemperature(beta))
    return as_temperature(name, temperature)
