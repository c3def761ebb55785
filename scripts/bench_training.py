"""Training speed: frames per second of ppo, att_critic and att_ppo (and SB3 PPO) on one task.

    python scripts/bench_training.py                                  # InvertedPendulum-v5, 20k frames
    python scripts/bench_training.py --env Hopper-v5 --frames 20000 --repeats 3
    python scripts/bench_training.py --whole-run                      # IDP, reward_norm, 100k: ppo vs att_ppo
    python scripts/bench_training.py --device cuda --no-sb3           # on a GPU: networks, memory, estimator there
    python scripts/bench_training.py --variants att_ppo --compile     # att_ppo eager and with compile=true
    python scripts/bench_training.py --whole-run --no-exact --also 'ppo reuse.batches=2' --also 'att_ppo residual_critic=true'

The benchmark ``torchrl_attention.benchmarks.training``, run from a checkout (the same arguments; ``--help``
describes them).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.benchmarks.training import main  # noqa: E402

if __name__ == "__main__":
    main()
