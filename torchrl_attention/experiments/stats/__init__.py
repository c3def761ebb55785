"""Statistics over run results: small pure numpy functions over arrays.

In the manner of rliable's ``library.py``: every function takes arrays (and keyword-only settings),
returns numbers or arrays, holds no state and never modifies its inputs. Two modules:

- :mod:`.curves`: a learning curve's numbers: a run's final return (:func:`final_return`) and AUC
  (:func:`auc`), several runs on one frame grid (:func:`align_curves`), mean and standard error over
  runs (:func:`mean_se`), min-max normalisation (:func:`normalise_min_max`), the frames a curve takes
  to reach a level (:func:`frames_to_reach`);
- :mod:`.bootstrap`: the one resampling routine, :func:`bootstrap_interval` (an aggregate of groups of
  scores with a percentile bootstrap interval, each group resampled on its own), and its aggregates,
  :func:`mean_difference` and :func:`pooled_iqm` (with the tasks as the groups, rliable's stratified
  bootstrap of the interquartile mean); :func:`bootstrap_diff_ci` and :func:`stratified_bootstrap_iqm_ci`
  are those two calls by the names the results' READMEs give them.

The interquartile mean and its stratified bootstrap confidence interval follow rliable (Agarwal et
al., 2021, "Deep RL at the Edge of the Statistical Precipice") but are written here rather than
imported: rliable 1.2.0 fails to import with the current ``arch`` and pandas 3 (it needs
``arch==7.2.0`` and ``pandas<3``, and a bare ``import rliable`` succeeds even when it is broken), and
we chose these few lines over pinning ``arch`` and pandas for everyone.
"""

from torchrl_attention.experiments.stats.bootstrap import (  # noqa: F401  (the two shorthands: not in __all__)
    bootstrap_diff_ci,
    bootstrap_interval,
    check_resampling,
    iqm,
    mean_difference,
    pooled_iqm,
    stratified_bootstrap_iqm_ci,
)
from torchrl_attention.experiments.stats.curves import (
    align_curves,
    auc,
    final_return,
    frames_to_reach,
    mean_se,
    normalise_min_max,
)

__all__ = [
    "align_curves",
    "auc",
    "bootstrap_interval",
    "check_resampling",
    "final_return",
    "frames_to_reach",
    "iqm",
    "mean_difference",
    "mean_se",
    "normalise_min_max",
    "pooled_iqm",
]
