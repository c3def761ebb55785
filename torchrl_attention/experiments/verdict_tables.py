"""A verdict table read back: ``plot_curves``' ``results.csv``, for a tool that shows a sweep's verdicts beside
rows of its own (``critic_table``, ``training_signals``).

A verdict table has a row per reward setting, task and variant, with the AUC difference against its
baseline, the difference's bootstrap interval and the verdict read from it. Its ``runs.csv`` (written
beside it by the same tool) lists the runs it was made from, which tells at which update-to-data ratio
(frames per batch) they were made.
"""
from __future__ import annotations

import csv
from pathlib import Path

from torchrl_attention.experiments import run_folders

__all__ = ["VERDICT_COLUMNS", "check_ratio", "read_verdict_rows", "verdict_ratios"]

#: the columns of a verdict table that :func:`read_verdict_rows` reads
VERDICT_COLUMNS = ("reward_norm", "env_name", "variant", "baseline", "auc_diff", "auc_diff_ci_low", "auc_diff_ci_high",
                   "verdict")


def verdict_ratios(path) -> set[int] | None:
    """The ``frames_per_batch`` values of the runs a verdict table was made from: those its ``runs.csv``
    (written beside ``results.csv`` by the same tool) marks used, read from their run folders' configs.

    Args:
        path (path-like): the verdict table's ``results.csv``.

    Returns:
        set of int, or None where that cannot be read (no ``runs.csv`` beside it, or none of its run
        folders is here).

    Examples:
        >>> import tempfile
        >>> verdict_ratios(Path(tempfile.mkdtemp()) / "results.csv") is None  # no runs.csv beside it
        True
    """
    listing = Path(path).parent / "runs.csv"
    if not listing.is_file():
        return None
    with open(listing) as f:
        used = [Path(r["path"]) for r in csv.DictReader(f) if r.get("used") == "True" and r.get("path")]
    ratios = {run_folders.read_run(p).frames_per_batch for p in used if (p / ".hydra" / "config.yaml").is_file()}
    ratios.discard(None)
    return ratios or None


def check_ratio(path, ratio: int) -> str | None:
    """Whether a verdict table was made from runs at ``ratio`` frames per batch (:func:`verdict_ratios`).

    Args:
        path (path-like): the verdict table's ``results.csv``.
        ratio (int): the frames per batch the table's verdicts are to stand for.

    Returns:
        str or None: a note where that cannot be checked (no ``runs.csv`` beside it, or its run folders are
        not here), else None.

    Raises:
        ValueError: the table's runs were made at another ratio, or at several.

    Examples:
        >>> import tempfile
        >>> check_ratio(Path(tempfile.mkdtemp()) / "results.csv", 500)  # doctest: +ELLIPSIS
        'cannot check that .../results.csv was made at frames_per_batch=500: no runs.csv beside it, ...'
    """
    made_at = verdict_ratios(path)
    if made_at is None:
        return (f"cannot check that {path} was made at frames_per_batch={ratio}: no runs.csv beside it, or its run "
                "folders are not here")
    if made_at != {int(ratio)}:
        raise ValueError(f"its runs (runs.csv beside it) were made at frames_per_batch {sorted(made_at)}, not {ratio}")
    return None


def read_verdict_rows(path, *, variant: str = "att_ppo", baseline: str = "ppo") -> dict:
    """The rows of ``variant`` against ``baseline`` in a verdict table, by reward setting and task.

    Args:
        path (path-like): the verdict table's ``results.csv``.

    Keyword Args:
        variant, baseline (str): the two groups' names as the table gives them.

    Returns:
        dict: ``{(reward_norm, env_name): row}``, each row a dict of the table's strings.

    Raises:
        ValueError: the file lacks a column of :data:`VERDICT_COLUMNS`, has no row of ``variant``
            against ``baseline``, or a row's ``reward_norm`` is neither ``True`` nor ``False``.

    Examples:
        >>> import tempfile
        >>> path = Path(tempfile.mkdtemp()) / "results.csv"
        >>> _ = path.write_text(",".join(VERDICT_COLUMNS) + "\\nTrue,Hopper-v5,ppo,,,,,\\n"
        ...                     "True,Hopper-v5,att_ppo,ppo,-12.5,-40,3,cannot be told apart\\n")
        >>> read_verdict_rows(path)[(True, "Hopper-v5")]["verdict"]
        'cannot be told apart'
    """
    with open(path) as f:
        reader = csv.DictReader(f)
        missing = [c for c in VERDICT_COLUMNS if c not in (reader.fieldnames or ())]
        if missing:
            raise ValueError(f"{path} is no verdict table (plot_curves' results.csv): it lacks the column(s) {missing}")
        rows = [r for r in reader if r["variant"] == variant and r["baseline"] == baseline]
    if not rows:
        raise ValueError(f"{path} has no row of {variant} against {baseline} (a table made with --by-ratio names "
                         f"them {variant}@N: make it without)")
    found = {}
    for row in rows:
        if row["reward_norm"] not in ("True", "False"):
            raise ValueError(f"{path}: reward_norm must be True or False, got {row['reward_norm']!r}")
        found[(row["reward_norm"] == "True", row["env_name"])] = row
    return found
