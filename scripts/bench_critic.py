"""Benchmark the attention critic's minibatch step against its FLOP floor, on trained runs' memories.

    python scripts/bench_critic.py docs/benchmarks/*.npz     # one row per snapshot (stage of a run)
    python scripts/bench_critic.py --quick SNAPSHOT.npz      # fewer steps, for a smoke run
    python scripts/bench_critic.py --compile --no-floors --samples 1500 SNAPSHOT.npz   # eager against compiled

The benchmark ``torchrl_attention.benchmarks.critic``, run from a checkout (the same arguments; ``--help``
describes them).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.benchmarks.critic import main  # noqa: E402

if __name__ == "__main__":
    main()
