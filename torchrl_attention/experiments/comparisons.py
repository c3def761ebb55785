"""Two sets of runs compared task by task: a sweep against reference runs, and designs against a
baseline, the thesis's pair and their fixed-temperature corner.

Every comparison here scores and compares through :mod:`torchrl_attention.experiments.scores`
(its one-seed rule included): :func:`compare_tasks` (``compare_runs``' table; ``paired``: a bootstrap
of the per-seed differences), :func:`column_differences` (``training_signals``': other metrics.csv
columns beside the AUC), :func:`reach` (``reach_table``'s: how soon a variant's mean curve reaches the
reference's final return) and :func:`screen` (``screen_table``'s: each design of a screening sweep
against three references, every side on the seeds the design shares with all of them).
"""

from __future__ import annotations

import numpy as np

from torchrl_attention.experiments import run_folders, stats
from torchrl_attention.experiments.groups import group_by
from torchrl_attention.experiments.run_folders import COMPLETE
from torchrl_attention.experiments.scores import get_interval_estimates, mean_of, run_mean, run_scores, verdict

__all__ = ["CORNER_KEYS", "column_differences", "compare_tasks", "corner_of", "design_of", "final_beta", "reach",
           "screen"]

#: the config keys whose command-line values name a corner of the temperature map
CORNER_KEYS = ("beta_ret", "beta_critic")
#: each corner key as a run's command line gives it today (the fixed temperatures' beta); runs made when the
#: temperatures were top-level keys give it by its own name
_CORNER_OVERRIDES = {"beta_ret": "ret_temperature.beta", "beta_critic": "critic_temperature.beta"}


def _complete_scores(runs, metric):
    """{seed: (final, auc)} of complete runs."""
    return {r.seed: run_scores(r, metric=metric) for r in runs if r.status == COMPLETE}


def _complete_by_task(runs, reference):
    """``(task, runs' complete ones, reference's complete ones)`` for each task both sides have complete runs of."""
    for task in sorted({r.env_name for r in runs} & {r.env_name for r in reference}):
        a = [r for r in runs if r.env_name == task and r.status == COMPLETE]
        b = [r for r in reference if r.env_name == task and r.status == COMPLETE]
        if a and b:
            yield task, a, b


def compare_tasks(sweep, reference, *, metric: str, paired: bool = False) -> list[dict]:
    """One row per task of ``sweep``: both sides' scores on the seeds both have, and the difference.

    ``paired``: the two sides ran the same seeds as a pair each (same seed, two settings): the
    differences' interval resamples the per-seed differences (a paired bootstrap), not the two sides
    independently, so what the seed fixes on both sides drops out of it.

    Args:
        sweep, reference: lists of :class:`~torchrl_attention.experiments.run_folders.Run` (one
            variant and reward setting each: the caller selects them); only complete runs count.

    Keyword Args:
        metric (str): the metrics.csv column scored (AUC and final return, :func:`run_scores`).

    Returns:
        One dict per task with complete runs on both sides on at least one shared seed:
        ``task``, ``seeds`` (space-separated), ``auc``/``auc_se``, ``ref_auc``/``ref_auc_se``, the
        reference mean's 95% bootstrap interval ``ref_auc_low``/``ref_auc_high`` and whether the
        sweep's mean lies in it (``inside``), the difference of the means ``auc_diff`` with its
        interval and :func:`verdict`, and the same for the final return (``final_diff`` ...).
        One shared seed gives the differences without intervals (NaN, ``"no interval"``: the
        one-seed rule of :func:`~torchrl_attention.experiments.scores.get_interval_estimates`). With
        ``paired``, also ``auc_diff_share``: the AUC difference over the reference's mean AUC.

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> def run(variant, seed, last, env="A-v5"):
        ...     return Run(Path(f"{variant}{seed}"), env, variant, seed, True, 20, 10, status="complete",
        ...                metrics={"frames": np.array([10.0, 20.0]), "m": np.array([0.0, last])})
        >>> (row,) = compare_tasks([run("ppo", 0, 6.0), run("ppo", 1, 8.0)], [run("ppo", 1, 4.0), run("ppo", 2, 0.0)],
        ...                        metric="m")
        >>> row["seeds"], row["auc_diff"], row["verdict"]
        ('1', 2.0, 'no interval')
    """
    rows = []
    for task in sorted({r.env_name for r in sweep}):
        new = _complete_scores([r for r in sweep if r.env_name == task], metric)
        ref = _complete_scores([r for r in reference if r.env_name == task], metric)
        seeds = sorted(set(new) & set(ref))
        if not seeds:
            continue
        a_auc, b_auc = (np.array([side[s][1] for s in seeds]) for side in (new, ref))
        a_fin, b_fin = (np.array([side[s][0] for s in seeds]) for side in (new, ref))
        # the reference mean's own interval, and the differences (paired: the mean of the per-seed
        # differences, its interval over resampled seeds)
        (ref_low, ref_high), = get_interval_estimates({"ref": (b_auc,)}, mean_of)[1].values()
        if paired:
            points, intervals = get_interval_estimates({"auc": (a_auc - b_auc,), "final": (a_fin - b_fin,)}, mean_of)
        else:
            points, intervals = get_interval_estimates({"auc": (a_auc, b_auc), "final": (a_fin, b_fin)})
        (diff, (low, high)), (fdiff, (flow, fhigh)) = ((points[k], intervals[k]) for k in ("auc", "final"))
        rows.append({
            "task": task, "seeds": " ".join(map(str, seeds)),
            "auc": a_auc.mean(), "auc_se": stats.mean_se(a_auc)[1],
            "ref_auc": b_auc.mean(), "ref_auc_se": stats.mean_se(b_auc)[1], "ref_auc_low": ref_low,
            "ref_auc_high": ref_high, "inside": bool(ref_low <= a_auc.mean() <= ref_high) if len(seeds) > 1 else None,
            "auc_diff": diff, "auc_diff_low": low, "auc_diff_high": high, "verdict": verdict(low, high),
            "final": a_fin.mean(), "ref_final": b_fin.mean(), "final_diff": fdiff, "final_diff_low": flow,
            "final_diff_high": fhigh,
        })
        if paired:  # the difference as a share of the reference's mean AUC
            rows[-1]["auc_diff_share"] = diff / abs(b_auc.mean()) if b_auc.mean() else float("nan")
    return rows


def column_differences(runs, reference, *, columns, metric: str = "train/episode_return") -> list[dict]:
    """What else differs between two groups of runs, task by task: each column's run means.

    For each task both sides have complete runs of, the AUC of ``metric`` and each of ``columns``
    as each run's mean over training (:func:`run_mean`), per side the mean over runs, and the
    difference of the means (``runs`` minus ``reference``) with its 95% bootstrap interval over
    runs (the two sides resampled independently: different variants are not pairs).

    Args:
        runs, reference: lists of :class:`~torchrl_attention.experiments.run_folders.Run`, one
            variant and reward setting each (the caller selects them).

    Keyword Args:
        columns: metrics.csv columns; a column a side never logged is NaN there (no interval).
        metric: the column whose AUC heads each row.

    Returns:
        One dict per task: ``task``, ``n``, ``ref_n`` and, for ``"auc"`` and each column ``c``,
        ``c``, ``ref_c``, ``c_diff``, ``c_low``, ``c_high`` (no interval where a side has one run:
        the one-seed rule of :func:`~torchrl_attention.experiments.scores.get_interval_estimates`).

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> def run(variant, seed, last, env="A-v5"):
        ...     return Run(Path(f"{variant}{seed}"), env, variant, seed, True, 20, 10, status="complete",
        ...                metrics={"frames": np.array([10.0, 20.0]), "m": np.array([0.0, last])})
        >>> (row,) = column_differences([run("att_ppo", 0, 6.0), run("att_ppo", 1, 8.0)], [run("ppo", 0, 4.0)],
        ...                             columns=["m"], metric="m")
        >>> row["n"], row["ref_n"], row["auc_diff"], row["m_diff"], row["m_low"]
        (2, 1, 1.5, 1.5, nan)
    """
    rows = []
    for task, a, b in _complete_by_task(runs, reference):
        row = {"task": task, "n": len(a), "ref_n": len(b)}
        measures = {"auc": lambda r: run_scores(r, metric=metric)[1],
                    **{c: (lambda r, c=c: run_mean(r, c)) for c in columns}}
        sides = {name: (np.array([measure(r) for r in a]), np.array([measure(r) for r in b]))
                 for name, measure in measures.items()}
        points, intervals = get_interval_estimates(sides)  # a column a side never logged: no interval
        for name, (va, vb) in sides.items():
            row[name], row[f"ref_{name}"] = float(va.mean()), float(vb.mean())
            row[f"{name}_diff"], (row[f"{name}_low"], row[f"{name}_high"]) = points[name], intervals[name]
        rows.append(row)
    return rows


def _mean_curve(runs, metric):
    """(grid, mean over runs) of the runs' ``metric`` on one frame grid."""
    grid, values = stats.align_curves([r.metrics["frames"] for r in runs], [r.metrics[metric] for r in runs])
    return grid, stats.mean_se(values, axis=0)[0]


def reach(runs, reference, *, metric: str = "train/episode_return", fraction: float = 0.1,
          share: float = 0.5) -> list[dict]:
    """How soon each side's mean curve reaches the reference's final return, task by task.

    For each task both sides have complete runs of: the reference's final return (the mean over its
    runs of :func:`~torchrl_attention.experiments.stats.final_return`, as the results tables give it),
    the frames at which each side's mean curve over its runs first reaches it
    (:func:`~torchrl_attention.experiments.stats.frames_to_reach`; unsmoothed, so a mean curve that
    only touches the level once counts), the first over the second (the share of the reference's
    frames ``runs`` need: 0.5 is twice as data-efficient), and how many of ``runs`` reach it on their
    own curve within ``share`` of the frames the reference's mean curve needs.

    Args:
        runs, reference: lists of :class:`~torchrl_attention.experiments.run_folders.Run`, one
            variant and reward setting each (the caller selects them).

    Keyword Args:
        metric (str): the metrics.csv column.
        fraction (float): share of the frames that forms the final window.
        share (float): the share of the frames the reference's mean curve needs that a run of ``runs`` must
            reach the level within (``runs_within``) and the mean curve of ``runs`` (``within``), in (0, 1].

    Returns:
        One dict per task: ``task``, ``n``, ``ref_n``, ``target`` (the reference's final return),
        ``frames`` and ``ref_frames`` (where each mean curve first reaches ``target``; NaN: never),
        ``share`` (``frames / ref_frames``), ``within`` (``share`` at most the ``share`` asked for) and
        ``runs_within`` (of the ``n`` runs).

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> def run(variant, seed, curve):
        ...     return Run(Path(f"{variant}{seed}"), "A-v5", variant, seed, True, 40, 10, status="complete",
        ...                metrics={"frames": np.array([10.0, 20.0, 30.0, 40.0]), "m": np.array(curve)})
        >>> (row,) = reach([run("att", 0, [2.0, 4.0, 4.0, 4.0]), run("att", 1, [0.0, 2.0, 4.0, 4.0])],
        ...                [run("ppo", 0, [0.0, 1.0, 2.0, 3.0])], metric="m", fraction=0.25)
        >>> row["target"], row["frames"], row["ref_frames"], row["share"], row["within"], row["runs_within"]
        (3.0, 20.0, 40.0, 0.5, True, 1)
    """
    if not 0.0 < share <= 1.0:
        raise ValueError(f"share must lie in (0, 1], got {share}")
    rows = []
    for task, a, b in _complete_by_task(runs, reference):
        target = float(np.mean([run_scores(r, metric=metric, fraction=fraction)[0] for r in b]))
        frames = stats.frames_to_reach(*_mean_curve(a, metric), target)
        ref_frames = stats.frames_to_reach(*_mean_curve(b, metric), target)
        runs_within = sum(stats.frames_to_reach(r.metrics["frames"], r.metrics[metric], target)
                          <= share * ref_frames for r in a)
        rows.append({"task": task, "n": len(a), "ref_n": len(b), "target": target, "frames": frames,
                     "ref_frames": ref_frames, "share": frames / ref_frames,
                     "within": bool(frames <= share * ref_frames), "runs_within": int(runs_within)})
    return rows


def corner_of(run) -> tuple:
    """The temperatures a run's command line set (``.hydra/overrides.yaml``), as floats.

    Args:
        run (Run): a run whose folder holds its overrides.

    Returns:
        tuple: ``((key, value), ...)`` of :data:`CORNER_KEYS` it set, in that order; ``()`` for none.

    Examples:
        >>> import tempfile
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> d = Path(tempfile.mkdtemp()); (d / ".hydra").mkdir()
        >>> _ = (d / ".hydra" / "overrides.yaml").write_text("[seed=0, beta_critic=3, cell=att_ppo_rn_learned]")
        >>> corner_of(Run(d, "A-v5", "att_ppo", 0, True)), design_of(Run(d, "A-v5", "att_ppo", 0, True))
        ((('beta_critic', 3.0),), 'learned at beta_critic 3')
        >>> _ = (d / ".hydra" / "overrides.yaml").write_text("[seed=0, ret_temperature.beta=10.0, cell=att_ppo_rn]")
        >>> corner_of(Run(d, "A-v5", "att_ppo", 0, True))  # today's key, under the map's name
        (('beta_ret', 10.0),)
    """
    overrides = run_folders.run_overrides(run.path)
    given = {k: overrides.get(k, overrides.get(_CORNER_OVERRIDES[k])) for k in CORNER_KEYS}
    return tuple((k, float(v)) for k, v in given.items() if v is not None)


def design_of(run) -> str:
    """A run's design (the key :func:`screen` groups runs by): its cell
    (:func:`~torchrl_attention.experiments.run_folders.cell_of`) without the ``<variant>_rn_`` (or
    ``_raw_``) prefix, and its corner.

    Args:
        run (Run): a run whose folder holds its overrides (its variant if it has no ``cell``).

    Returns:
        str: ``"learned"``, or ``"learned at beta_ret 10, beta_critic 3"`` for a corner's run
        (the example of :func:`corner_of`).
    """
    cell = run_folders.cell_of(run)
    name = cell.removeprefix(f"{run.variant}_rn_").removeprefix(f"{run.variant}_raw_")
    corner = corner_of(run)
    return name + (" at " + ", ".join(f"{k} {v:g}" for k, v in corner) if corner else "")


def final_beta(runs, task: str, seeds: list[int]) -> float:
    """Mean over ``seeds`` of the last logged ``critic/beta`` of ``task``'s runs (NaN when not logged).

    Args:
        runs (sequence of Run): the runs.
        task (str): the task (``env_name``).
        seeds (list of int): the seeds averaged.

    Returns:
        float: the mean of each run's last finite ``critic/beta``.

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> runs = [Run(Path(str(s)), "A-v5", "att_ppo", s, True, metrics={"critic/beta": np.array([1.0, b, np.nan])})
        ...         for s, b in ((0, 4.0), (1, 6.0), (2, 100.0))]
        >>> final_beta(runs, "A-v5", [0, 1])
        5.0
    """
    values = []
    for r in runs:
        column = r.metrics.get("critic/beta")
        if r.env_name == task and r.seed in seeds and column is not None and np.isfinite(column).any():
            values.append(column[np.isfinite(column)][-1])
    return float(np.mean(values)) if values else float("nan")


def screen(sweep, reference, *, corners=(), baseline_variant: str = "ppo", metric: str,
           design: str | None = None) -> list[dict]:
    """One row per (design, task): the design against the baseline, the thesis's pair and its corner's run.

    Args:
        sweep: the screening's runs (one variant and reward setting).
        reference: runs holding the baseline variant and the sweep's variant at the thesis's temperatures.

    Keyword Args:
        corners: fixed-temperature runs of the sweep's variant (the temperature map).
        baseline_variant: the reference's variant the designs must beat.
        metric: the metrics.csv column scored.
        design: a name for every run of ``sweep`` (one design); default: :func:`design_of` each.

    Returns:
        dicts with ``design``, ``task``, ``seeds``, ``auc``, ``auc_se``, ``final_beta`` and, for each of
        ``vs_baseline``, ``vs_pair`` and (corner designs) ``vs_corner``: ``<side>_auc``,
        ``<side>_diff``, ``<side>_low``, ``<side>_high``, ``<side>_verdict``. Every side of a row is
        compared on the same seeds (those the design shares with all its references), by
        :func:`compare_tasks`.

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> def run(variant, seed, last):
        ...     return Run(Path(f"/nowhere/{variant}{seed}"), "A-v5", variant, seed, True, 20, 10, status="complete",
        ...                metrics={"frames": np.array([10.0, 20.0]), "m": np.array([0.0, last])})
        >>> (row,) = screen([run("att_ppo", 0, 6.0), run("att_ppo", 1, 8.0)], [run("ppo", 0, 4.0), run("ppo", 1, 4.0),
        ...                  run("att_ppo", 1, 6.0), run("att_ppo", 2, 6.0)], metric="m", design="learned")
        >>> row["seeds"], float(row["auc"]), row["vs_baseline_diff"], row["vs_pair_diff"], row["vs_pair_verdict"]
        ('1', 4.0, 2.0, 1.0, 'no interval')
    """
    sweep = [r for r in sweep if r.status == run_folders.COMPLETE]
    (variant,), (reward_norm,) = {r.variant for r in sweep}, {r.reward_norm for r in sweep}
    same = lambda runs, v: [r for r in runs if r.variant == v and r.reward_norm == reward_norm]  # noqa: E731
    sides = {"vs_baseline": same(reference, baseline_variant), "vs_pair": same(reference, variant)}
    corner_runs = same(corners, variant)
    rows = []
    if design is not None and any(corner_of(r) for r in sweep):
        raise ValueError(f"design={design!r} names every run one design, but some runs start from a corner")
    name_of = design_of if design is None else (lambda run: design)
    for name, runs in group_by(sweep, key=name_of, sort_groups=lambda name: name).items():
        corner = corner_of(runs[0])
        against = dict(sides)
        if corner:
            against["vs_corner"] = [r for r in corner_runs if corner_of(r) == corner]
        by_task = {}
        for side, ref in against.items():
            for c in compare_tasks(runs, ref, metric=metric):
                by_task.setdefault(c["task"], {})[side] = c
        for task, found in sorted(by_task.items()):
            if "vs_baseline" not in found or "vs_pair" not in found:
                continue
            # every side on the same seeds: those the design shares with all its references
            seeds = sorted(set.intersection(*(set(map(int, c["seeds"].split())) for c in found.values())))
            if not seeds:
                continue
            keep = lambda runs_: [r for r in runs_ if r.seed in seeds]  # noqa: E731
            row = {"design": name, "task": task, "seeds": " ".join(map(str, seeds)), "auc": None, "auc_se": None}
            row.update({f"{side}_{k}": None for side in ("vs_baseline", "vs_pair", "vs_corner")
                        for k in ("auc", "diff", "low", "high", "verdict")})
            for side in found:
                (c,) = [c for c in compare_tasks(keep(runs), keep(against[side]), metric=metric)
                        if c["task"] == task]
                row.update({"auc": c["auc"], "auc_se": c["auc_se"], f"{side}_auc": c["ref_auc"],
                            f"{side}_diff": c["auc_diff"], f"{side}_low": c["auc_diff_low"],
                            f"{side}_high": c["auc_diff_high"], f"{side}_verdict": c["verdict"]})
            row["final_beta"] = final_beta(runs, task, seeds)
            rows.append(row)
    return rows
