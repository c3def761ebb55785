"""Theorem 1 of the thesis, checked: the implicit MDP's measured bias against the bias bound.

The tool ``python -m torchrl_attention.experiments bound_check``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.analysis.tools.bound_check import main  # noqa: E402

if __name__ == "__main__":
    main()
