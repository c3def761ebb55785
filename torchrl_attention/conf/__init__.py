"""The training app's Hydra configs (``config.yaml`` and its groups), shipped inside the package.

``CONFIG_DIR`` is this folder: what ``hydra.initialize_config_dir`` (or a sweep's expected-runs
list, :func:`torchrl_attention.experiments.sweeps.preset_runs`) composes from.
"""

from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parent
