"""Plot metrics.csv columns of individual runs, one panel per column, one line per run (a diagnosis figure).

The tool ``python -m torchrl_attention.experiments plot_columns``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.experiments.tools.plot_columns import main  # noqa: E402

if __name__ == "__main__":
    main()
