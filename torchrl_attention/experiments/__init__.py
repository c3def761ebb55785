"""Experiment tooling: reading training run folders (:mod:`.run_folders`), summary tables
over runs (:mod:`.tables`), the statistics behind them (:mod:`.stats`) and the temperature map of
``experiment=temperatures`` (:mod:`.temperatures`).  Nothing here
launches a run: the training app's multirun (``torchrl-attention-train -m``) does; the tools
(:mod:`.tools`: ``python -m torchrl_attention.experiments <tool>``, e.g. ``plot_curves``,
``compare_runs``) read what it wrote."""
