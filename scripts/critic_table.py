"""Which critic predicts better, held out: the attention critic against the MLP in runs with a shadow critic.

The tool ``python -m torchrl_attention.experiments critic_table``, run from a checkout (the same arguments).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.experiments.tools.critic_table import main  # noqa: E402

if __name__ == "__main__":
    main()
