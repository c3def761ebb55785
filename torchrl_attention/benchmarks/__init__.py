"""The benchmarks, one module each with a ``main(argv)``: what ``scripts/bench_*.py`` run from a checkout.

- :mod:`~torchrl_attention.benchmarks.training`: frames per second and seconds per phase of whole
  training runs (``scripts/bench_training.py``);
- :mod:`~torchrl_attention.benchmarks.critic`: the attention critic's minibatch step against its
  floors, on trained runs' snapshots (``scripts/bench_critic.py``);
- :mod:`~torchrl_attention.benchmarks.estimator`: attention-GAE against its floor, on random walks
  and on snapshots (``scripts/bench_estimator.py``);
- :mod:`~torchrl_attention.benchmarks.warm_start`: GMRES products of warm-started solves beside a
  training run's own (``scripts/bench_warm_start.py``).

Each prints its ratios from one invocation, interleaving what it compares; ``docs/benchmarks.md``
holds the measurements. The benchmarks sit above the training app (they run it) and nothing in the
package imports them.
"""
