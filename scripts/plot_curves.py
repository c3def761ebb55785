"""Plot learning curves and tabulate results of one or more training sweeps.

The tool ``python -m torchrl_attention.experiments plot_curves``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.experiments.tools.plot_curves import main  # noqa: E402

if __name__ == "__main__":
    main()
