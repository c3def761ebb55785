"""Whether a rerun reproduces a committed run: every metrics.csv cell and final_eval.json value, exactly.

The tool ``python -m torchrl_attention.experiments reproduced``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.experiments.tools.reproduced import main  # noqa: E402

if __name__ == "__main__":
    main()
