"""Would warm-starting attention-GAE's solve from the previous iteration's advantages save GMRES products?

    python3 scripts/bench_warm_start.py -- env.name=InvertedDoublePendulum-v5 total_frames=50000

The benchmark ``torchrl_attention.benchmarks.warm_start``, run from a checkout (the same arguments; ``--help``
describes them).
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread

from torchrl_attention.benchmarks.warm_start import main  # noqa: E402

if __name__ == "__main__":
    main()
