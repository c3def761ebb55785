"""Train PPO / Attention-Augmented PPO on a MuJoCo task: the package's training app, run from a checkout.

    python scripts/train.py                                   # att_ppo, InvertedPendulum-v5, 100k frames
    python scripts/train.py env=hopper variant=ppo seed=3
    python scripts/train.py -m experiment=thesis9             # a rerun skips finished runs

The same app as the installed ``torchrl-attention-train`` command: ``torchrl_attention.app``
(the loop) over ``torchrl_attention/conf/`` (the configs).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread (see the README)

from torchrl_attention.app import main  # noqa: E402

if __name__ == "__main__":
    main()
