"""Fig 6.4 of the thesis: the distribution of returns against that of attention returns in the rocks world.

The tool ``python -m torchrl_attention.experiments toy_bias_variance``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.analysis.tools.toy_bias_variance import main  # noqa: E402

if __name__ == "__main__":
    main()
