"""The tables as Markdown: every rendering of the experiments' tables, apart from the tables' data.

The data (rows of dicts, the same that go to the csv files) come from
:mod:`torchrl_attention.experiments.tables`, :mod:`~torchrl_attention.experiments.sweeps`,
:mod:`~torchrl_attention.experiments.comparisons`, :mod:`~torchrl_attention.experiments.ablations`, :mod:`~torchrl_attention.experiments.critics` and
:mod:`~torchrl_attention.experiments.grid_map`; the numbers are written by
:mod:`~torchrl_attention.experiments.formats`. Nothing here computes a statistic. One module per
family of tables:

- :mod:`.results`: :func:`results_markdown`, ``plot_curves``' ``results.md`` (with :func:`costs_markdown`);
- :mod:`.comparisons`: :func:`compare_markdown`, ``compare_runs``' ``compare.md``;
  :func:`screen_markdown` (with :func:`tally`), ``screen_table``'s ``screen.md``;
  :func:`signals_markdown`, ``training_signals``' ``signals.md``; :func:`reach_markdown`, ``reach_table``'s
  ``reach.md``;
- :mod:`.critics`: :func:`critic_gaps_markdown`, ``critic_table``'s ``critic_gaps.md``;
- :mod:`.ablations`: :func:`ablation_markdown`, ``ablation_table``'s ``ablation.md``;
- :mod:`.temperature_map`: :func:`grid_markdown`, :func:`cell_label`, :func:`difference_label`,
  :func:`baseline_caption`: ``plot_temperatures``' ``temperatures.md`` and its figure's labels.
"""

from torchrl_attention.experiments.render.ablations import ablation_markdown
from torchrl_attention.experiments.render.critics import critic_gaps_markdown
from torchrl_attention.experiments.render.comparisons import (
    compare_markdown,
    reach_markdown,
    screen_markdown,
    signals_markdown,
    tally,
)
from torchrl_attention.experiments.render.results import costs_markdown, results_markdown
from torchrl_attention.experiments.render.temperature_map import (
    baseline_caption,
    cell_label,
    difference_label,
    grid_markdown,
)

__all__ = ["ablation_markdown", "baseline_caption", "cell_label", "compare_markdown", "costs_markdown", "critic_gaps_markdown",
           "difference_label", "grid_markdown", "reach_markdown", "results_markdown", "screen_markdown", "signals_markdown", "tally"]
