"""Per-module Adam state of runs' last checkpoints: how large a step Adam took at the end.

The tool ``python -m torchrl_attention.experiments checkpoint_adam``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.experiments.tools.checkpoint_adam import main  # noqa: E402

if __name__ == "__main__":
    main()
