"""The two critics compared, as Markdown: ``critic_table``'s ``critic_gaps.md`` (:func:`critic_gaps_markdown`,
and :func:`attention_worse_markdown` for its last section).

The rows are those of :func:`torchrl_attention.experiments.critics.critic_gaps` and
:func:`~torchrl_attention.experiments.critics.attention_worse`.
"""

from __future__ import annotations

import math

from torchrl_attention.experiments.formats import number, on_off

__all__ = ["attention_worse_markdown", "critic_gaps_markdown", "verdict_text"]


def _gap(row: dict) -> str:
    point, low, high = row["seed_gap"], row["seed_gap_low"], row["seed_gap_high"]
    if math.isnan(low):
        return f"{number(point, nan='–')} (no interval)"
    text = f"{number(point)} [{number(low)}, {number(high)}]"
    return f"**{text}**" if low > 0 or high < 0 else text


def verdict_text(row: dict) -> str:
    """A verdict table's row (``results.csv``) as one cell: the AUC difference with its interval, and the verdict.

    Examples:
        >>> verdict_text({"auc_diff": "546.2", "auc_diff_ci_low": "32.1", "auc_diff_ci_high": "1060",
        ...               "verdict": "helps"})
        '+546 [+32.1, +1060] helps'
    """
    diff, low, high = (number(float(row[k]), plus="+", minus="−") for k in
                       ("auc_diff", "auc_diff_ci_low", "auc_diff_ci_high"))
    return f"{diff} [{low}, {high}] {row['verdict']}"


def critic_gaps_markdown(rows, *, frames, verdicts=None) -> str:
    """The rows as tables, one per reward setting: a line per task and variant, the Monte Carlo targets
    and the value targets side by side.

    Args:
        rows (list of dict): ``critic_gaps`` rows for either targets (matched by reward setting, task
            and variant).

    Keyword Args:
        frames (tuple): the window the rows were taken over, for the caption.
        verdicts (dict or None): ``(reward_norm, env_name, frames_per_batch)`` to the text of att_ppo's
            verdict against ppo there (:func:`verdict_text`): a last column, on both of a task's rows at
            that ratio (``–`` where there is none). None: no such column.

    Returns:
        str: the Markdown.

    Examples:
        >>> row = {"reward_norm": True, "env_name": "A-v5", "variant": "ppo@500", "critic": "mlp",
        ...        "seeds": "0 1", "iterations": 4, "mlp": 0.5, "attention": 0.7, "median_gap": 0.2,
        ...        "attention_ahead": 3, "seed_gap": 0.2, "seed_gap_low": 0.1, "seed_gap_high": 0.3}
        >>> rows = [dict(row, targets="Monte Carlo returns"), dict(row, targets="value targets")]
        >>> critic_gaps_markdown(rows, frames=(0, 10)).splitlines()[-1]
        '| A-v5 | ppo@500 (mlp) | 0 1 | 0.5 | 0.7 | **0.2 [0.1, 0.3]** | 3 of 4 | **0.2 [0.1, 0.3]** | 3 of 4 |'
    """
    by_key = {}
    for r in rows:
        by_key.setdefault((r["reward_norm"], r["env_name"], r["variant"]), {})[r["targets"]] = r
    lines = []
    for reward_norm in sorted({k[0] for k in by_key}, key=lambda rn: not rn):
        lines += ["", f"## reward_norm = {on_off(reward_norm)}", "",
                  f"Held-out explained variance over the iterations at frames {frames[0]:,.0f}-{frames[1]:,.0f}. "
                  "Monte Carlo returns: the discounted returns of the episodes that terminate in the batch, targets "
                  "neither critic made; value targets: the run's own, which bootstrap from its own critic. "
                  "Gap: attention minus MLP, each seed's median over the window, mean over seeds "
                  "[95% bootstrap CI over seeds] (bold: the interval excludes 0); ahead: iterations with a "
                  "gap above 0, seeds pooled. An episode cut by the time limit has no Monte Carlo return, so a task "
                  "that ends only by its time limit has none.", "",
                  "| task | run (its own critic) | seeds | MLP, MC (median) | attention, MC (median) | "
                  "gap, MC | ahead, MC | gap, value targets | ahead, value targets |"
                  + (" att_ppo vs ppo, AUC (verdict runs) |" if verdicts is not None else ""),
                  "|---|---|---|---:|---:|---:|---:|---:|---:|" + ("---|" if verdicts is not None else "")]
        for (rn, env_name, variant), sides in by_key.items():
            if rn != reward_norm:
                continue
            mc, vt = sides.get("Monte Carlo returns"), sides.get("value targets")
            first = mc or vt
            cells = [f"{number(mc['mlp'], nan='–')} | {number(mc['attention'], nan='–')} | {_gap(mc)} | "
                     f"{mc['attention_ahead']} of {mc['iterations']}" if mc and mc["iterations"]
                     else "– | – | no episode terminates | –" if mc else "– | – | – | –",
                     f"{_gap(vt)} | {vt['attention_ahead']} of {vt['iterations']}" if vt else "– | –"]
            line = f"| {env_name} | {variant} ({first['critic']}) | {first['seeds']} | {cells[0]} | {cells[1]} |"
            if verdicts is not None:
                ratio = int(variant.rpartition("@")[2]) if "@" in variant else None
                line += f" {verdicts.get((rn, env_name, ratio), '–')} |"
            lines.append(line)
    return "\n".join(lines).lstrip("\n") + "\n"


def attention_worse_markdown(found, *, margin: float) -> str:
    """:func:`~torchrl_attention.experiments.critics.attention_worse`'s rows as a section: the rule, a count
    and a line per reward setting, task and ratio.

    Examples:
        >>> found = [{"reward_norm": True, "env_name": "A-v5", "ratio": "500", "basis": "Monte Carlo returns",
        ...           "gaps": {"ppo@500": -0.05, "att_ppo@500": -0.03}, "worse": True}]
        >>> text = attention_worse_markdown(found, margin=0.01)
        >>> text.splitlines()[-1]
        '| on | A-v5 | 500 | Monte Carlo returns | ppo@500 -0.05, att_ppo@500 -0.03 | **worse** |'
    """
    worse = sum(f["worse"] for f in found)
    lines = ["## Where the attention critic predicts worse", "",
             "On targets that do not favour it: the Monte Carlo returns where both kinds of run have them, "
             "else (no episode terminates) the attention run's own value targets, which bootstrap from it; a "
             "task where only one kind of run has Monte Carlo returns cannot count. Worse: the gap's interval "
             f"lies below 0 and the gap is more than {margin:g} below it, on every gap read. "
             f"**Worse on {worse} of {len(found)}.**", "",
             "| reward_norm | task | frames per iteration | judged on | gaps (attention minus MLP) | attention |",
             "|---|---|---|---|---|---|"]
    for f in found:
        gaps = ", ".join(f"{v} {number(g, nan='–')}" for v, g in f["gaps"].items()) or "–"
        verdict = "**worse**" if f["worse"] else ("cannot count" if f["basis"] == "none" else "not worse")
        lines.append(f"| {on_off(f['reward_norm'])} | {f['env_name']} | {f['ratio'] or '–'} | {f['basis']} | "
                     f"{gaps} | {verdict} |")
    return "\n".join(lines) + "\n"
