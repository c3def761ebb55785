"""How soon a variant's mean curve reaches the reference's final return, task by task.

The tool ``python -m torchrl_attention.experiments reach_table``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.experiments.tools.reach_table import main  # noqa: E402

if __name__ == "__main__":
    main()
