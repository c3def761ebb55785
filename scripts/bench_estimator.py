"""Benchmark attention_gae against its floor: one pass comparing every (next state, key) pair.

    python scripts/bench_estimator.py            # 6000 + 2000 transitions, d = 16 and 64; then 100k sparse
    python scripts/bench_estimator.py --quick    # smaller sizes, for a smoke run
    python scripts/bench_estimator.py --late SNAPSHOT.npz    # the estimator on a trained run's memory
    python scripts/bench_estimator.py --snapshot RUN_DIR SNAPSHOT.npz  # make one from a run's last checkpoint
    python scripts/bench_estimator.py --coarse SNAPSHOT.npz [...]  # GMRES with a coarse correction added

The benchmark ``torchrl_attention.benchmarks.estimator``, run from a checkout (the same arguments; ``--help``
describes them).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.benchmarks.estimator import main  # noqa: E402

if __name__ == "__main__":
    main()
