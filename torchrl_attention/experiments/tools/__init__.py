"""The tools, one module each with a ``main(argv)``: ``python -m torchrl_attention.experiments <tool>``.

The experiment tools (collect, compare, tabulate and plot runs) are the modules of this package; the
analysis tools (the thesis's rocks world, bias/variance experiment and bias bound) are those of
:mod:`torchrl_attention.analysis.tools`.
"""

_EXPERIMENTS = ("ablation_table", "checkpoint_adam", "collect_runs", "compare_runs", "critic_table", "plot_columns",
                "plot_curves", "plot_temperatures", "reach_table", "reproduced", "screen_table", "training_signals")
_ANALYSIS = ("bound_check", "toy_bias_variance", "toy_stitching")

#: the subcommands of ``python -m torchrl_attention.experiments``: name -> the module holding its ``main``
TOOLS = {**{name: f"torchrl_attention.experiments.tools.{name}" for name in _EXPERIMENTS},
         **{name: f"torchrl_attention.analysis.tools.{name}" for name in _ANALYSIS}}
