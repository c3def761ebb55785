"""Experiment tooling: reading training run folders (:mod:`.run_folders`), summary tables
over runs (:mod:`.tables`), the statistics behind them (:mod:`.stats`) and the temperature map of
``experiment=temperatures`` (:mod:`.temperatures`).  Nothing here
launches a run: ``scripts/train.py -m`` does, ``scripts/plot_curves.py`` and
``scripts/plot_temperatures.py`` read what it wrote."""
