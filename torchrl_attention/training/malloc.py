"""Keep freed memory in the process: glibc ``malloc`` settings for CPU training loops.

PyTorch's CPU tensors come from the C allocator. With glibc's defaults a freed block of a few
megabytes (one attention matrix of 64 x 6,000 floats is 1.5 MB) is handed back to the kernel
(``munmap``, or a trim of the heap top), so the next tensor of that size page-faults on every
4 KB page it touches. The attention critic allocates and frees a dozen such blocks per
minibatch step: measured, 860 page faults per step and half of the attention's forward and
backward time. :func:`keep_freed_memory` raises the thresholds so that these blocks stay in
the heap and are reused; the process's resident memory then stays at its peak instead of
shrinking after it (at most ``trim_threshold`` more). Glibc only (Linux); elsewhere it does
nothing.
"""
from __future__ import annotations

import ctypes
import sys

__all__ = ["keep_freed_memory"]

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def keep_freed_memory(mmap_threshold: int = 32 << 20, trim_threshold: int = 256 << 20) -> bool:
    """Keep freed blocks in the heap for reuse (glibc ``mallopt``); a process-wide setting.

    Args:
        mmap_threshold: blocks up to this size (bytes) come from the heap, not from their own
            ``mmap`` (glibc caps it at 32 MiB on 64-bit).
        trim_threshold: free memory at the top of the heap is handed back only above this.

    Returns:
        True if both settings were applied (glibc), False otherwise (nothing changed).

    Examples:
        >>> keep_freed_memory() in (True, False)
        True
    """
    for name, value in (("mmap_threshold", mmap_threshold), ("trim_threshold", trim_threshold)):
        if not (isinstance(value, int) and 0 < value < 2**31):
            raise ValueError(f"{name} must be an int in (0, 2**31), got {value!r}")
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return mallopt(_M_MMAP_THRESHOLD, mmap_threshold) == 1 and mallopt(_M_TRIM_THRESHOLD, trim_threshold) == 1
