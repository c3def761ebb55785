"""Copy the finished runs' small files of a sweep into the folder that gets committed.

The tool ``python -m torchrl_attention.experiments collect_runs``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.experiments.tools.collect_runs import main  # noqa: E402

if __name__ == "__main__":
    main()
