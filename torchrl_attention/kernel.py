"""The attention's kernel as an object: the thesis's RBF one, or the gaussian one.

The critic's softmax ``softmax_j(beta * k(q, key_j))`` and attention-GAE's soft transitions each take
one of these (``kernel=``), so the kernel's form and its inverse width ``beta_ker`` are chosen once,
by the object passed in, and each object checks its own ``beta_ker`` (docs/temperatures.md):

- :class:`RBFKernel`: logits ``beta * exp(-beta_ker * d^2)``, in ``[0, beta]`` (the thesis's);
- :class:`GaussianKernel`: logits ``beta * log k = -beta * beta_ker * d^2`` (Nadaraya-Watson with a
  Gaussian kernel: no cap on the softmax's sharpness).

A kernel holds no tensors: its :attr:`Kernel.name` is what the functional layer takes as ``kernel=``
(:func:`~torchrl_attention.functional.attention_value`, :func:`~torchrl_attention.functional.attention_gae`),
its :attr:`Kernel.beta_ker` their ``beta_ker=``.
"""

from __future__ import annotations

from torchrl_attention.functional.checks import KERNELS, _positive_number

__all__ = ["GaussianKernel", "Kernel", "RBFKernel", "as_kernel"]


class Kernel:
    """The attention's kernel: its form (:attr:`name`) and its inverse width (:attr:`beta_ker`).

    Subclasses set :attr:`name`, one of the functional layer's kernels (``"rbf"``, ``"gaussian"``).
    Two kernels are equal when their class and ``beta_ker`` are.

    Args:
        beta_ker: the kernel's inverse width, a finite number > 0 (a 0-dim tensor holding one is read as
            its float).
    """

    #: what the functional layer takes as ``kernel=``
    name: str = ""

    def __init__(self, beta_ker: float = 1.0):
        self._beta_ker = _positive_number("beta_ker", beta_ker)

    @property
    def beta_ker(self) -> float:
        """The kernel's inverse width, a float."""
        return self._beta_ker

    def __eq__(self, other) -> bool:
        return type(other) is type(self) and other.beta_ker == self.beta_ker

    def __hash__(self) -> int:
        return hash((type(self), self._beta_ker))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(beta_ker={self._beta_ker})"


class RBFKernel(Kernel):
    """The thesis's kernel ``k = exp(-beta_ker * d^2)``: logits ``beta * k``, in ``[0, beta]``.

    Args:
        beta_ker: the inverse width, a finite number > 0 (default 1).

    Examples:
        >>> kernel = RBFKernel(0.5)
        >>> kernel.name, kernel.beta_ker
        ('rbf', 0.5)
        >>> RBFKernel(0)
        Traceback (most recent call last):
        ...
        ValueError: beta_ker must be a finite number > 0, got 0
    """

    name = "rbf"


class GaussianKernel(Kernel):
    """The gaussian kernel: logits ``beta * log k = -beta * beta_ker * d^2``, no cap on the sharpness.

    Args:
        beta_ker: the inverse width, a finite number > 0 (default 1).

    Examples:
        >>> kernel = GaussianKernel(0.7)
        >>> kernel.name, kernel.beta_ker
        ('gaussian', 0.7)
        >>> GaussianKernel(float("inf"))
        Traceback (most recent call last):
        ...
        ValueError: beta_ker must be a finite number > 0, got inf
    """

    name = "gaussian"


_BY_NAME = {"rbf": RBFKernel, "gaussian": GaussianKernel}
assert tuple(_BY_NAME) == KERNELS


def as_kernel(name: str, kernel, beta_ker=None) -> Kernel:
    """A :class:`Kernel` as given, or today's string and float as the kernel they name.

    Args:
        name: the argument's name, for the error.
        kernel: a :class:`Kernel`, or ``"rbf"`` / ``"gaussian"`` (``None``: ``"rbf"``).
        beta_ker: the inverse width for a string ``kernel`` (``None``: 1); not with a :class:`Kernel`,
            which holds its own.

    Returns:
        The kernel.

    Examples:
        >>> as_kernel("kernel", "gaussian", 0.7)
        GaussianKernel(beta_ker=0.7)
        >>> as_kernel("kernel", RBFKernel(2.0))
        RBFKernel(beta_ker=2.0)
        >>> as_kernel("kernel", RBFKernel(2.0), 0.5)
        Traceback (most recent call last):
        ...
        ValueError: kernel is a Kernel, which holds its beta_ker: give beta_ker in the kernel (RBFKernel(beta_ker=0.5)), not beside it
        >>> as_kernel("kernel", "laplace")
        Traceback (most recent call last):
        ...
        ValueError: kernel must be one of ['rbf', 'gaussian'], got 'laplace'
    """
    if isinstance(kernel, Kernel):
        if beta_ker is not None:
            raise ValueError(f"{name} is a Kernel, which holds its beta_ker: give beta_ker in the kernel "
                             f"({type(kernel).__name__}(beta_ker={beta_ker!r})), not beside it")
        return kernel
    kernel = "rbf" if kernel is None else kernel
    if not isinstance(kernel, str) or kernel not in KERNELS:
        raise ValueError(f"{name} must be one of {list(KERNELS)}, got {kernel!r}")
    return _BY_NAME[kernel](1.0 if beta_ker is None else beta_ker)
