"""Compare a sweep's runs with reference runs of the same variant, task by task (a learning check).

The tool ``python -m torchrl_attention.experiments compare_runs``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.experiments.tools.compare_runs import main  # noqa: E402

if __name__ == "__main__":
    main()
