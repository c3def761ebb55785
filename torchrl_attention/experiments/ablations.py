"""An ablation's tables: runs grouped into cells by the command-line overrides in which they differ.

A cell (:func:`ablation_cells`) is the set of overrides (``.hydra/overrides.yaml``) that not every
run shares, seed and variant aside; :func:`summarise_cells` scores each cell's runs as every table
does (:mod:`torchrl_attention.experiments.scores`). ``ablation_table`` writes them.
"""

from __future__ import annotations

import numpy as np

from torchrl_attention.experiments import stats
from torchrl_attention.experiments.groups import group_by
from torchrl_attention.experiments.scores import score_runs, summarise

__all__ = ["ablation_cells", "summarise_cells"]


def ablation_cells(runs, overrides, *, ignore=("seed", "hydra.run.dir")) -> dict:
    """Group runs into ablation cells: the overrides in which runs differ, seed and variant aside.

    An override set on every run with the same value (the task, the budget) names no cell;
    ``variant`` is kept apart so that each cell compares variants. The runs are grouped by
    :func:`~torchrl_attention.experiments.groups.group_by`, their key ``(cell, variant)``.

    Args:
        runs (sequence of Run): the runs.
        overrides (sequence of dict): each run's overrides (:func:`~torchrl_attention.experiments.run_folders.run_overrides`).

    Keyword Args:
        ignore: override keys that never name a cell.

    Returns:
        dict: ``(cell, variant) -> [Run]``, ``cell`` a string such as ``"optim.clip_grad=joint"``
        (``"-"`` where a run has none of the varying overrides), in the order first seen.

    Examples:
        >>> from types import SimpleNamespace as R
        >>> runs = [R(variant="ppo"), R(variant="ppo"), R(variant="att_ppo")]
        >>> ov = [{"env": "idp", "seed": "0", "obs_clip": "10"}, {"env": "idp", "seed": "1"},
        ...       {"env": "idp", "seed": "0"}]
        >>> {k: len(v) for k, v in ablation_cells(runs, ov).items()}
        {('obs_clip=10', 'ppo'): 1, ('-', 'ppo'): 1, ('-', 'att_ppo'): 1}
    """
    skip = set(ignore) | {"variant"}
    keys = {k for o in overrides for k in o} - skip
    common = {k for k in keys if all(k in o for o in overrides) and len({o[k] for o in overrides}) == 1}
    names = [" ".join(f"{k}={o[k]}" for k in sorted(o) if k in keys - common) or "-" for o in overrides]
    cells = group_by(zip(runs, names), key=lambda pair: (pair[1], pair[0].variant))
    return {cell: [run for run, _ in pairs] for cell, pairs in cells.items()}


def summarise_cells(cells: dict, *, metric: str, fraction: float = 0.1,
                    extra: tuple = ()) -> list[dict]:
    """One row per ablation cell: final return and AUC (mean, SE over seeds), and means of ``extra``.

    Args:
        cells (dict): ``(cell, variant) -> [Run]`` (:func:`ablation_cells`).

    Keyword Args:
        metric (str): metrics.csv column scored.
        fraction (float): share of the frames that forms the final window.
        extra (tuple of str): other columns reported as their mean over rows and seeds.

    Returns:
        list[dict]: keys ``cell, variant, n_seeds, seeds, final_mean, final_se, auc_mean,
        auc_se`` and one per ``extra`` column (``NaN`` where a run lacks it).

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> def run(variant, seed, last, env="A-v5"):
        ...     return Run(Path(f"{variant}{seed}"), env, variant, seed, True, 20, 10, status="complete",
        ...                metrics={"frames": np.array([10.0, 20.0]), "m": np.array([0.0, last])})
        >>> (row,) = summarise_cells({("-", "ppo"): [run("ppo", 1, 4.0), run("ppo", 0, 2.0)]}, metric="m", extra=("m",))
        >>> row["seeds"], row["final_mean"], row["auc_mean"], row["m"]
        ('0 1', 3.0, 1.5, 1.5)
    """
    rows = []
    scores_of = score_runs(cells, metric=metric, fraction=fraction)
    for (cell, variant), members in cells.items():
        row = {"cell": cell, "variant": variant, "n_seeds": len(members),
               "seeds": " ".join(str(r.seed) for r in sorted(members, key=lambda r: r.seed)),
               **{k: v for k, v in summarise(scores_of[cell, variant]).items() if k != "n_seeds"}}
        for column in extra:
            per_run = [float(np.nanmean(r.metrics[column])) if column in r.metrics and
                       np.isfinite(r.metrics[column]).any() else float("nan") for r in members]
            row[column] = stats.mean_se(per_run)[0]
        rows.append(row)
    return rows
