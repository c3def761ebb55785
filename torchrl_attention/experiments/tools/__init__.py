"""The experiment tools (collect, compare, tabulate and plot runs), one module each with a ``main(argv)``: ``python -m torchrl_attention.experiments <tool>``."""

#: the subcommands of ``python -m torchrl_attention.experiments``, one module each
TOOLS = ('ablation_table', 'checkpoint_adam', 'collect_runs', 'compare_runs', 'plot_columns', 'plot_curves', 'plot_temperatures', 'screen_table', 'training_signals')
