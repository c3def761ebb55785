"""Experiment tooling: reading training run folders (:mod:`.run_folders`), summary tables
over runs (:mod:`.tables`) and the statistics behind them (:mod:`.stats`).  Nothing here
launches a run: ``scripts/train.py -m`` does, ``scripts/plot_curves.py`` reads what it wrote."""
