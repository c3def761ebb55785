"""An ablation's cells as Markdown: ``ablation_table``'s ``ablation.md`` (:func:`ablation_markdown`).

The rows are :func:`~torchrl_attention.experiments.ablations.summarise_cells`'.
"""

from __future__ import annotations

import math
import os

from torchrl_attention.experiments.formats import number
from torchrl_attention.experiments.run_folders import COMPLETE

__all__ = ["ablation_markdown"]


def ablation_markdown(rows, runs, *, metric: str, fraction: float, extra) -> str:
    """:func:`~torchrl_attention.experiments.ablations.summarise_cells`' rows as ``ablation.md``.

    Args:
        rows (list of dict): the cells' rows.
        runs (sequence of Run): every run found (those not complete are listed as not scored).

    Keyword Args:
        metric (str), fraction (float): as scored, for the text.
        extra (sequence of str): the four gradient-norm and Adam-step columns of the rows
            (actor, critic; actor, critic).

    Returns:
        str: the document.

    Examples:
        >>> row = {"cell": "-", "variant": "ppo", "n_seeds": 1, "seeds": "0", "auc_mean": 812.4,
        ...        "auc_se": float("nan"), "final_mean": 900.0, "final_se": float("nan"), "g": float("nan")}
        >>> ablation_markdown([row], [], metric="m", fraction=0.1, extra=("g",) * 4).splitlines()[4]
        '| - | ppo | 1 (0) | 812 | 900 |  |  |'
    """
    def fmt(m, se):
        return f"{number(m, whole_from=0)} ± {number(se, whole_from=0)}" if math.isfinite(se) else number(m, whole_from=0)

    def g(x):
        return number(x, whole_from=math.inf)

    lines = [f"Metric `{metric}`; final = mean over the last {fraction:.0%} of frames; "
             "AUC = mean over training (trapezoid); ± one standard error over seeds.", "",
             "| cell | variant | seeds | AUC | final | grad norm actor / critic | Adam step actor / critic |",
             "|---|---|---|---:|---:|---:|---:|"]
    for r in rows:
        grads = " / ".join(g(r[c]) for c in extra[:2]) if math.isfinite(r[extra[0]]) else ""
        steps = " / ".join(g(r[c]) for c in extra[2:]) if math.isfinite(r[extra[2]]) else ""
        lines.append(f"| {r['cell']} | {r['variant']} | {r['n_seeds']} ({r['seeds']}) | "
                     f"{fmt(r['auc_mean'], r['auc_se'])} | {fmt(r['final_mean'], r['final_se'])} | {grads} | {steps} |")
    unfinished = [r for r in runs if r.status != COMPLETE]
    if unfinished:
        lines += ["", "Not scored (not complete): " + ", ".join(
            f"`{os.path.relpath(r.path)}` ({r.status})" for r in unfinished)]
    return "\n".join(lines) + "\n"
