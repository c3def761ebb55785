"""What else differs between two variants, task by task: training signals beside the AUC difference.

The tool ``python -m torchrl_attention.experiments training_signals``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.experiments.tools.training_signals import main  # noqa: E402

if __name__ == "__main__":
    main()
