"""Draw the temperature map of ``experiment=temperatures``: AUC over beta_ret x beta_critic.

The tool ``python -m torchrl_attention.experiments plot_temperatures``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.experiments.tools.plot_temperatures import main  # noqa: E402

if __name__ == "__main__":
    main()
