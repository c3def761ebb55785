"""Results of a sweep: learning curves, per-task tables and aggregate scores over runs.

Its rows are data (what goes to the csv files); their Markdown is
:mod:`torchrl_attention.experiments.render`'s. Runs are scored and groups compared by
:mod:`torchrl_attention.experiments.scores` (the one-seed rule included); two sets of runs compared
task by task are :mod:`~torchrl_attention.experiments.comparisons`' and an ablation's cells
:mod:`~torchrl_attention.experiments.ablations`'.

Runs (from :mod:`torchrl_attention.experiments.run_folders`) are grouped by
``(reward_norm, env_name, variant)`` (:func:`group_runs`, by
:func:`~torchrl_attention.experiments.groups.group_by`); the runs of a group are its seeds.
Runs with reward normalisation on and off are always separate groups, and
every table is split by ``reward_norm``.

Definitions (the numbers come from :mod:`torchrl_attention.experiments.stats`):

- final return of a run: :func:`~torchrl_attention.experiments.stats.final_return`, the mean
  of the metric over the rows in the last ``fraction`` (10%) of the run's
  frames, rows without a value skipped (the last valued row if none is left);
- AUC of a run: :func:`~torchrl_attention.experiments.stats.auc`, the trapezoid integral of
  the metric over frames divided by the frame span (the mean of the metric
  over training);
- per group: mean and standard error (ddof=1) over seeds of both;
- variant minus baseline (``ppo``): the difference of the final-return means,
  with a percentile bootstrap interval resampling the two groups' seeds
  independently (none where either group has a single seed);
- aggregate: each run's final return is min-max normalised per task, over all
  used runs of that task (every variant, both reward_norm values), so 0 is the
  worst and 1 the best run of the task; per reward_norm and variant, the
  interquartile mean of the pooled normalised scores over tasks with a
  stratified bootstrap interval (runs resampled within each task), every
  variant of one reward_norm setting over the same tasks (those where all of
  them have runs);
- curves: the seeds of a group put on one frame grid
  (:func:`~torchrl_attention.experiments.stats.align_curves`: their common ``frames``, or
  the union with linear interpolation if they differ) and averaged, with one
  standard error; unsmoothed.
"""

from __future__ import annotations

import math

import numpy as np

from torchrl_attention.experiments import stats
from torchrl_attention.experiments.formats import on_off
from torchrl_attention.experiments.groups import group_by
from torchrl_attention.experiments.scores import SCORES, get_interval_estimates, run_scores, score_runs, summarise, verdict
from torchrl_attention.training.variants import VARIANTS

__all__ = [
    "VARIANT_ORDER",
    "aggregate_scores",
    "group_curves",
    "group_runs",
    "summarise_groups",
    "variant_sort_key",
    "write_csv",
]

#: Display order of the variants; others follow, sorted.
VARIANT_ORDER = VARIANTS  # the training app's variants, in its order


def variant_sort_key(variant: str) -> tuple:
    """Sort key putting the variants in :data:`VARIANT_ORDER` first, then the others by name.

    Args:
        variant (str): a variant's name.

    Returns:
        tuple: its place in :data:`VARIANT_ORDER` (or after them), then its name.

    Examples:
        >>> sorted(["zeta", "att_ppo", "ppo", "alpha"], key=variant_sort_key)
        ['ppo', 'att_ppo', 'alpha', 'zeta']
    """
    return (VARIANT_ORDER.index(variant), "") if variant in VARIANT_ORDER else (len(VARIANT_ORDER), variant)


def _group_key(group: tuple) -> tuple:
    reward_norm, env_name, variant = group
    return (reward_norm, env_name, variant_sort_key(variant))


def group_runs(runs) -> dict:
    """Runs by ``(reward_norm, env_name, variant)``, groups sorted, seeds sorted within.

    Args:
        runs (sequence of Run): the used runs.

    Returns:
        dict: group tuple -> list of Run.

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> def run(variant, seed, last, env="A-v5"):
        ...     return Run(Path(f"{variant}{seed}"), env, variant, seed, True, 20, 10, status="complete",
        ...                metrics={"frames": np.array([10.0, 20.0]), "m": np.array([0.0, last])})
        >>> {g: [r.seed for r in rs] for g, rs in group_runs([run("att_ppo", 1, 2.0), run("ppo", 1, 2.0),
        ...                                                   run("ppo", 0, 4.0)]).items()}
        {(True, 'A-v5', 'ppo'): [0, 1], (True, 'A-v5', 'att_ppo'): [1]}
    """
    return group_by(runs, key=lambda run: run.group, sort_groups=_group_key, sort_runs=lambda run: run.seed)


def summarise_groups(
    runs,
    *,
    metric: str,
    baseline: str = "ppo",
    fraction: float = 0.1,
    num_resamples: int = 10_000,
    confidence: float = 0.95,
    seed: int = 0,
) -> list[dict]:
    """One table row per group: final return and AUC over seeds, and the difference to ``baseline``.

    Args:
        runs (sequence of Run): the used runs.

    Keyword Args:
        metric (str): metrics.csv column.
        baseline (str): variant the others are compared with (same task and reward_norm).
        fraction (float): share of the frames that forms the final window.
        num_resamples, confidence, seed: of the bootstrap.

    Returns:
        list[dict]: rows with keys ``reward_norm, env_name, variant, n_seeds, seeds,
        final_mean, final_se, auc_mean, auc_se, baseline, n_baseline, final_diff,
        final_diff_ci_low, final_diff_ci_high, auc_diff, auc_diff_ci_low, auc_diff_ci_high``
        (the last eight ``None`` for the baseline itself, or where the baseline group is
        absent; the intervals ``NaN`` where either group has a single seed). The final
        return's and the AUC's bootstraps use the same ``seed``. And ``verdict``
        (:func:`verdict`, from the AUC's interval; ``None`` for the baseline).

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> def run(variant, seed, last, env="A-v5"):
        ...     return Run(Path(f"{variant}{seed}"), env, variant, seed, True, 20, 10, status="complete",
        ...                metrics={"frames": np.array([10.0, 20.0]), "m": np.array([0.0, last])})
        >>> runs = [run("ppo", 0, 2.0), run("ppo", 1, 4.0), run("att_ppo", 0, 6.0), run("att_ppo", 1, 8.0)]
        >>> ppo, att = summarise_groups(runs, metric="m", num_resamples=100)
        >>> att["final_mean"], att["final_diff"], att["auc_diff"], att["verdict"], ppo["verdict"]
        (7.0, 4.0, 2.0, 'helps', None)
    """
    groups = group_runs(runs)
    scores_of = score_runs(groups, metric=metric, fraction=fraction)
    rows = [{"reward_norm": group[0], "env_name": group[1], "variant": group[2], "n_seeds": len(members),
             "seeds": " ".join(str(r.seed) for r in members), **_means(scores_of[group])}
            for group, members in groups.items()]
    pairs = {}
    for row in rows:
        group, base = (row["reward_norm"], row["env_name"], row["variant"]), (row["reward_norm"], row["env_name"], baseline)
        if row["variant"] != baseline and base in scores_of:
            for column, measure in enumerate(SCORES):
                pairs[group, measure] = (scores_of[group][:, column], scores_of[base][:, column])
    points, intervals = get_interval_estimates(pairs, num_resamples=num_resamples, confidence=confidence, seed=seed)
    for row in rows:
        group = (row["reward_norm"], row["env_name"], row["variant"])
        diff = dict.fromkeys(["baseline", "n_baseline"] + [f"{m}_diff{x}" for m in SCORES
                                                           for x in ("", "_ci_low", "_ci_high")])
        if (group, "final") in pairs:
            diff.update(baseline=baseline, n_baseline=len(scores_of[(group[0], group[1], baseline)]))
            for measure in SCORES:
                low, high = intervals[group, measure]
                diff.update({f"{measure}_diff": points[group, measure], f"{measure}_diff_ci_low": low,
                             f"{measure}_diff_ci_high": high})
        row.update(diff)
        row["verdict"] = None if diff["auc_diff"] is None else verdict(diff["auc_diff_ci_low"], diff["auc_diff_ci_high"])
    return rows


def _means(scores) -> dict:
    """:func:`~torchrl_attention.experiments.scores.summarise` of a score array, without its count."""
    summary = summarise(scores)
    return {k: summary[k] for k in ("final_mean", "final_se", "auc_mean", "auc_se")}


def aggregate_scores(
    runs,
    *,
    metric: str,
    fraction: float = 0.1,
    score: str = "final",
    num_resamples: int = 10_000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[list[dict], list[str]]:
    """IQM over tasks of min-max normalised scores (final return or AUC), per reward_norm and variant.

    Each run's score is normalised with the minimum and maximum score over
    all the given runs of its task (every variant, both reward_norm
    values). A task whose runs all score the same cannot be
    normalised and is left out (with a note). Within one reward_norm setting,
    every variant is aggregated over the same tasks: those where each of that
    setting's variants has runs. A task that only some variants have (a sweep
    still running) is left out of that setting's aggregate, with a note, so
    that no variant's IQM rests on tasks the others were not scored on. The IQM
    and its interval are :func:`~torchrl_attention.experiments.scores.get_interval_estimates`
    of :func:`~torchrl_attention.experiments.stats.pooled_iqm`, each task a stratum
    (its runs resampled within it; a task with one run is kept).

    Args:
        runs (sequence of Run): the used runs.

    Keyword Args:
        metric (str): metrics.csv column.
        fraction (float): share of the frames that forms the final window.
        score (str): ``"final"`` (final return) or ``"auc"`` (AUC), of :func:`run_scores`.
        num_resamples, confidence, seed: of the stratified bootstrap.

    Returns:
        (rows, notes): rows with keys ``reward_norm, variant, score, n_tasks,
        n_runs, tasks, iqm, iqm_ci_low, iqm_ci_high, normalisation``; notes on
        left-out tasks.

    Examples:
        >>> aggregate_scores([], metric="train/episode_return", score="return")
        Traceback (most recent call last):
        ...
        ValueError: score must be 'final' or 'auc', got 'return'
    """
    if score not in SCORES:
        raise ValueError(f"score must be {' or '.join(map(repr, SCORES))}, got {score!r}")
    name = SCORES[score]
    values_of = {}
    for run in runs:
        value = run_scores(run, metric=metric, fraction=fraction)[0 if score == "final" else 1]
        values_of.setdefault(run.env_name, []).append((run, value))
    normalised, notes = {}, []
    for env_name in sorted(values_of):
        values = np.array([f for _, f in values_of[env_name]])
        low, high = float(values.min()), float(values.max())
        if not high > low:
            notes.append(f"aggregate ({name}): {env_name} left out, all its runs have {name} {low}")
            continue
        for (run, _), value in zip(values_of[env_name], stats.normalise_min_max(values, low=low, high=high)):
            normalised.setdefault((run.reward_norm, run.variant), {}).setdefault(env_name, []).append(value)
    common = {}
    for reward_norm in sorted({k[0] for k in normalised}):
        per_variant = {v: set(tasks) for (n, v), tasks in normalised.items() if n == reward_norm}
        common[reward_norm] = set.intersection(*per_variant.values())
        variants = sorted(per_variant, key=variant_sort_key)
        for env_name in sorted(set.union(*per_variant.values()) - common[reward_norm]):
            have = [v for v in variants if env_name in per_variant[v]]
            notes.append(f"aggregate ({name}, reward_norm {on_off(reward_norm)}): {env_name} left out, only "
                         f"{', '.join(have)} of {', '.join(variants)} have runs there")
    # per (reward_norm, variant) its tasks' normalised scores, each task a stratum of the bootstrap
    strata = {}
    for key in sorted(normalised, key=lambda k: (k[0], variant_sort_key(k[1]))):
        per_task = {t: scores for t, scores in normalised[key].items() if t in common[key[0]]}
        if per_task:
            strata[key] = {t: per_task[t] for t in sorted(per_task)}
    points, intervals = get_interval_estimates(
        {key: tuple(per_task.values()) for key, per_task in strata.items()}, stats.pooled_iqm,
        num_resamples=num_resamples, confidence=confidence, seed=seed, min_scores=1)
    rows = []
    for key, per_task in strata.items():
        rows.append(
            {
                "reward_norm": key[0],
                "variant": key[1],
                "score": score,
                "n_tasks": len(per_task),
                "n_runs": sum(len(scores) for scores in per_task.values()),
                "tasks": " ".join(per_task),
                "iqm": points[key],
                "iqm_ci_low": intervals[key][0],
                "iqm_ci_high": intervals[key][1],
                "normalisation": f"min-max of {name} over all used runs of the task",
            }
        )
    return rows, notes


def group_curves(runs, *, metric: str) -> dict:
    """Mean learning curve of each group with one standard error, on the group's frame grid.

    Args:
        runs (sequence of Run): the used runs.

    Keyword Args:
        metric (str): metrics.csv column.

    Returns:
        dict: group -> ``(frames, mean, se, n)``, arrays of one length; ``n`` is
        the number of seeds with a value at each frame (``se`` is ``NaN`` where
        ``n < 2``).

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> def run(variant, seed, last, env="A-v5"):
        ...     return Run(Path(f"{variant}{seed}"), env, variant, seed, True, 20, 10, status="complete",
        ...                metrics={"frames": np.array([10.0, 20.0]), "m": np.array([0.0, last])})
        >>> ((frames, mean, se, n),) = group_curves([run("ppo", 0, 2.0), run("ppo", 1, 4.0)], metric="m").values()
        >>> frames.tolist(), mean.tolist(), se.tolist(), n.tolist()
        ([10.0, 20.0], [0.0, 3.0], [0.0, 1.0], [2, 2])
    """
    curves = {}
    for group, members in group_runs(runs).items():
        grid, values = stats.align_curves([r.metrics["frames"] for r in members], [r.metrics[metric] for r in members])
        mean, se, n = stats.mean_se(values, axis=0)
        curves[group] = (grid, mean, se, n)
    return curves


def write_csv(rows, path) -> None:
    """Write dict rows (one key set) as a csv file; ``None`` becomes an empty cell.

    Args:
        rows (sequence of dict): the rows; the first row's keys are the columns.
        path (path-like): the file to write.

    Returns:
        None (an empty file for no rows).

    Examples:
        >>> import tempfile
        >>> from pathlib import Path
        >>> path = Path(tempfile.mkdtemp()) / "t.csv"
        >>> write_csv([{"a": 1, "b": None}, {"a": 2.5, "b": "x"}], path)
        >>> path.read_text().splitlines()
        ['a,b', '1,', '2.5,x']
    """
    import csv

    with open(path, "w", newline="") as f:
        if not rows:
            return
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
