"""Fig 6.2 and 6.3 of the thesis: trajectories of the crossroad policy and their attention-return trees.

The tool ``python -m torchrl_attention.experiments toy_stitching``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.analysis.tools.toy_stitching import main  # noqa: E402

if __name__ == "__main__":
    main()
