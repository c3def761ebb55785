"""Tabulate and plot an ablation: runs grouped by the overrides in which they differ.

The tool ``python -m torchrl_attention.experiments ablation_table``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.experiments.tools.ablation_table import main  # noqa: E402

if __name__ == "__main__":
    main()
