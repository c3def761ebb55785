"""Copy the finished runs' small files of a sweep into the folder that gets committed.

    python -m torchrl_attention.experiments collect_runs multirun/thesis9 docs/results/thesis9/runs

Complete runs (every iteration in ``metrics.csv`` and ``final_eval.json``) and failed ones
(``failed.json``) are copied with their path relative to the sweep folder: ``metrics.csv``,
``final_eval.json``, ``failed.json``, ``machine.json``, ``.hydra/config.yaml``, ``.hydra/overrides.yaml``.
Checkpoints, logs and partial runs stay behind; a run already complete in the destination is kept as
it is. Copying them back into a sweep folder lets ``skip_complete=true`` skip them in the next sitting:

    cp -r docs/results/thesis9/runs/. multirun/thesis9/
"""

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

from torchrl_attention.experiments.sweeps import collect_runs  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", help="sweep folder (multirun/thesis9)")
    parser.add_argument("destination", help="where the copies go (docs/results/thesis9/runs)")
    args = parser.parse_args(argv)
    written = collect_runs(args.source, args.destination)
    print(f"copied {len(written)} finished runs from {args.source} to {args.destination}")


if __name__ == "__main__":
    main()
