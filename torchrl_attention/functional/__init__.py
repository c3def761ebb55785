"""Pure tensor math of attention over the past: kernel, attention values, attention-GAE.

Every function here takes flat tensors (leading dim N = transitions), keeps the
input dtype and device, has no hidden state and never modifies its inputs.
``tests/reference.py`` holds the slow float64 truths these are tested against.

- :mod:`.distances`: :func:`squared_distances` (one matrix product, each row's nearest pairs exact);
- :mod:`.attention`: :func:`rbf_kernel`, :func:`attention_weights`, :func:`attention_value`;
- :mod:`.temperature`: :func:`calibrate_beta` (per-row beta for a target effective number of keys),
  :func:`calibrate_beta_shared` (one beta: the geometric mean over a strided subset of rows),
  :func:`calibrate_beta_ret` (attention-GAE's beta_ret from its soft transitions), :func:`effective_keys`;
- :mod:`.soft_transitions`: the soft-transition matrix W' of attention-GAE, chunk by chunk;
- :mod:`.solvers`: GMRES, fixed-point iteration, the backward recurrence;
- :mod:`.gae`: :func:`attention_gae` (and its :class:`SolveInfo`), :func:`segment_returns`,
  :func:`episode_ends_terminated`;
- :mod:`.reuse`: :func:`reuse_clip_bounds`, :func:`reuse_clip_epsilon`, :func:`reuse_total_variation` (GePPO's
  clip and distance for recent batches in the policy update);
- :mod:`.bisimulation`: :func:`bisimulation_loss`, :func:`bisimulation_targets` (the encoder objective: embedding
  distances regressed onto a sampled on-policy bisimulation metric);
- :mod:`.checks`: the input checks, each a ``ValueError`` naming the argument.
"""

from torchrl_attention.functional.attention import attention_value, attention_weights, rbf_kernel
from torchrl_attention.functional.bisimulation import bisimulation_loss, bisimulation_targets
from torchrl_attention.functional.checks import _is_wrapped
from torchrl_attention.functional.distances import squared_distances
from torchrl_attention.functional.gae import SolveInfo, attention_gae, episode_ends_terminated, segment_returns
from torchrl_attention.functional.reuse import reuse_clip_bounds, reuse_clip_epsilon, reuse_total_variation
from torchrl_attention.functional.solvers import _backward_recurrence
from torchrl_attention.functional.temperature import (calibrate_beta, calibrate_beta_ret, calibrate_beta_shared,
                                                       effective_keys, strided_rows)

__all__ = ["rbf_kernel", "attention_value", "attention_weights", "attention_gae", "segment_returns",
           "episode_ends_terminated",
           "SolveInfo", "calibrate_beta", "calibrate_beta_shared", "calibrate_beta_ret", "effective_keys",
           "strided_rows", "squared_distances", "reuse_clip_bounds", "reuse_clip_epsilon", "reuse_total_variation",
           "bisimulation_loss", "bisimulation_targets"]
