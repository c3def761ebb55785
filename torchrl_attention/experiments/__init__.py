"""Experiment tooling: reading training run folders (:mod:`.run_folders`), putting runs in groups
(:mod:`.groups`), scoring runs and comparing groups of them (:mod:`.scores`, over the statistics of
:mod:`.stats`), the summary tables over runs
(:mod:`.tables`, :mod:`.sweeps`) and the temperature map of ``experiment=temperatures`` or any task
(:mod:`.grid_map`), each table's Markdown (:mod:`.render`) and the numbers' formats (:mod:`.formats`).
Nothing here launches a run: the training app's multirun (``torchrl-attention-train -m``) does; the tools
(:mod:`.tools`: ``python -m torchrl_attention.experiments <tool>``, e.g. ``plot_curves``,
``compare_runs``) read what it wrote."""
