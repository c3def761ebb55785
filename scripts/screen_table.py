"""The temperature designs' screening table: each design against ppo and the thesis's pair.

The tool ``python -m torchrl_attention.experiments screen_table``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.experiments.tools.screen_table import main  # noqa: E402

if __name__ == "__main__":
    main()
