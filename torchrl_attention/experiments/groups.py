"""Runs in groups: the one way the tables group runs, and what a sweep expected against what it has.

:func:`group_by` is the grouping every table and figure uses: runs in, a dict of group -> runs out, by a
key function (a run's ``(reward_norm, env_name, variant)``, an ablation's cell, a screening's design, the
``cell`` a run was started with). :func:`mixed_ratios` and :func:`by_ratio` keep two update-to-data
ratios out of one group; :func:`by_cell` names runs by their cell, so that designs of one variant are groups
of their own; :func:`labelled` is the two as a tool's ``--by-cell`` and ``--by-ratio`` ask, refusing groups
that mix ratios; :func:`one_ratio` refuses runs of more than one ratio where a table has no ratio axis.
:func:`expected_against_found` is the one "expected against found" routine (a sweep's runs against its
preset, :func:`missing_combinations`, a temperature map's cells and seeds). The runs are
:class:`~torchrl_attention.experiments.run_folders.Run` s; nothing here reads a folder but :func:`by_cell`
(each run's overrides).
"""

from __future__ import annotations

from dataclasses import replace

from torchrl_attention.experiments.run_folders import INVALID, cell_of

__all__ = ["by_cell", "by_ratio", "expected_against_found", "group_by", "labelled", "missing_combinations",
           "mixed_ratios", "one_ratio"]


def group_by(runs, key, *, sort_groups=None, sort_runs=None) -> dict:
    """Runs in groups: each run under ``key(run)``.

    Args:
        runs (iterable): the runs (or any items ``key`` takes).
        key (callable): a run's group, hashable (``key`` is called once per run).

    Keyword Args:
        sort_groups (callable, optional): a sort key of the groups; ``None``: the order first seen.
        sort_runs (callable, optional): a sort key of a group's runs; ``None``: their order in ``runs``.

    Returns:
        dict: group -> list of its runs.

    Examples:
        >>> group_by(["ppo1", "att0", "ppo0"], key=lambda name: name[:-1])
        {'ppo': ['ppo1', 'ppo0'], 'att': ['att0']}
        >>> group_by(["ppo1", "att0", "ppo0"], key=lambda name: name[:-1], sort_groups=str, sort_runs=str)
        {'att': ['att0'], 'ppo': ['ppo0', 'ppo1']}
    """
    groups: dict = {}
    for run in runs:
        groups.setdefault(key(run), []).append(run)
    order = groups if sort_groups is None else sorted(groups, key=sort_groups)
    return {g: groups[g] if sort_runs is None else sorted(groups[g], key=sort_runs) for g in order}


def mixed_ratios(runs) -> list[tuple]:
    """The groups (:attr:`~torchrl_attention.experiments.run_folders.Run.group`) whose runs differ in
    ``frames_per_batch``: their tables would pool two update-to-data ratios as if they were seeds of one
    setting.

    Args:
        runs (sequence of Run): the runs.

    Returns:
        list of tuple: the groups, in the order first seen.

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> runs = [Run(Path("a"), "Hopper-v5", "ppo", 0, True, 100, 2000), Run(Path("b"), "Hopper-v5", "ppo", 1, True, 100, 500)]
        >>> mixed_ratios(runs)
        [(True, 'Hopper-v5', 'ppo')]
        >>> mixed_ratios(by_ratio(runs))
        []
    """
    return [group for group, members in group_by(runs, key=lambda run: run.group).items()
            if len({run.frames_per_batch for run in members}) > 1]


def by_ratio(runs) -> list:
    """The runs with their ratio in the variant's name (``ppo@500``: 500 frames per iteration), so that
    each (variant, frames_per_batch) is a group of its own in every table and figure.

    Args:
        runs (sequence of Run): the runs.

    Returns:
        list[Run]: copies of the runs, ``variant`` renamed ``<variant>@<frames_per_batch>``.

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> [r.variant for r in by_ratio([Run(Path("a"), "Hopper-v5", "ppo", 0, True, 100, 500)])]
        ['ppo@500']
    """
    return [replace(run, variant=f"{run.variant}@{run.frames_per_batch}") for run in runs]


def by_cell(runs) -> list:
    """The runs with their cell as the variant's name (``ppo_rn_reuse``), so that two designs of one variant
    (the same ``variant.name``, other options) are groups of their own in every table and figure.

    Args:
        runs (sequence of Run): the runs.

    Returns:
        list[Run]: copies of the runs, ``variant`` renamed to the ``cell`` override they were started with
        (:func:`~torchrl_attention.experiments.run_folders.cell_of`; a run started without one keeps its
        variant's name).

    Examples:
        >>> import tempfile
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> d = Path(tempfile.mkdtemp()); (d / ".hydra").mkdir()
        >>> _ = (d / ".hydra" / "overrides.yaml").write_text("[seed=0, cell=ppo_rn_reuse]")
        >>> [r.variant for r in by_cell([Run(d, "Hopper-v5", "ppo", 0, True, 100, 500)])]
        ['ppo_rn_reuse']
    """
    return [replace(run, variant=cell_of(run)) for run in runs]


def labelled(runs, *, cell: bool = False, ratio: bool = False) -> list:
    """The runs named as a tool's ``--by-cell`` (:func:`by_cell`) and ``--by-ratio`` (:func:`by_ratio`) ask,
    refused where a group still mixes ratios (:func:`mixed_ratios`).

    Args:
        runs (sequence of Run): the runs.

    Keyword Args:
        cell (bool): name each run by the cell it was started with (``--by-cell``).
        ratio (bool): add each run's frames per batch to its name (``--by-ratio``).

    Returns:
        list[Run]: the runs, renamed as asked.

    Raises:
        ValueError: a group (readable runs only) mixes ``frames_per_batch`` values, naming the first.

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> runs = [Run(Path(name), "Hopper-v5", "ppo", 0, True, 100, fpb, status="complete")
        ...         for name, fpb in (("a", 2000), ("b", 500))]
        >>> [r.variant for r in labelled(runs, ratio=True)]
        ['ppo@2000', 'ppo@500']
        >>> labelled(runs)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: 1 groups mix frames_per_batch values (the first: (True, 'Hopper-v5', 'ppo')): ...
    """
    runs = by_cell(runs) if cell else list(runs)
    runs = by_ratio(runs) if ratio else runs
    mixed = mixed_ratios([r for r in runs if r.status != INVALID])
    if mixed:
        raise ValueError(f"{len(mixed)} groups mix frames_per_batch values (the first: {mixed[0]}): their runs are "
                         "not seeds of one setting; pass --by-ratio to compare the ratios")
    return runs


def one_ratio(runs) -> int | None:
    """The one ``frames_per_batch`` of the readable runs, for a table that compares them at one update-to-data
    ratio (a screen's designs against its references, an ablation's cells, a temperature map and its baseline).

    Args:
        runs (sequence of Run): the runs.

    Returns:
        int or None: the ratio (None: no readable run).

    Raises:
        ValueError: the runs hold more than one, naming them.

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> runs = [Run(Path(name), "Hopper-v5", "ppo", 0, True, 100, fpb, status="complete")
        ...         for name, fpb in (("a", 2000), ("b", 500))]
        >>> one_ratio(runs[:1])
        2000
        >>> one_ratio(runs)
        Traceback (most recent call last):
        ...
        ValueError: the runs mix frames_per_batch values [500, 2000]: the table compares them at one update-to-data ratio
    """
    ratios = sorted({r.frames_per_batch for r in runs if r.status != INVALID})
    if len(ratios) > 1:
        raise ValueError(f"the runs mix frames_per_batch values {ratios}: the table compares them at one "
                         "update-to-data ratio")
    return ratios[0] if ratios else None


def expected_against_found(expected, found: dict) -> tuple[list[tuple], list]:
    """What was expected against what was found: each expected key with what ``found`` holds for it,
    and the found keys that were not expected.

    The one "expected against found" routine: a sweep's runs against its preset
    (:func:`torchrl_attention.experiments.sweeps.expected_status`), the cross product of the values
    seen (:func:`missing_combinations`) and a grid's cells and seeds
    (:func:`torchrl_attention.experiments.grid_map.summarise_grid`).

    Args:
        expected (iterable of hashable): the expected keys, in the order to report them (a repeat is
            reported once, at its first place).
        found (dict): key -> what was found for it (a status, a score, ...; not ``None``).

    Returns:
        (pairs, extra): ``(key, found.get(key))`` per expected key in order (``None``: nothing
        found); the keys of ``found`` not expected, sorted by their ``str``.

    Examples:
        >>> expected_against_found([("a", 0), ("a", 1), ("a", 0)], {("a", 0): "complete", ("b", 0): "partial"})
        ([(('a', 0), 'complete'), (('a', 1), None)], [('b', 0)])
    """
    expected = list(dict.fromkeys(expected))
    return [(key, found.get(key)) for key in expected], sorted(set(found) - set(expected), key=str)


def missing_combinations(runs) -> list[tuple]:
    """Task x (variant, reward_norm) x seed combinations of the values seen, with no run directory.

    A sweep is usually a cross product of tasks, seeds and (variant, reward_norm) cells (every
    variant with reward_norm off and on, or chosen cells such as ``experiment=thesis9``'s five); a
    combination that no run directory holds (whatever its status) was never started, or was lost.
    A cell is one seen in at least one run.

    Args:
        runs (sequence of Run): every run found (invalid ones are ignored).

    Returns:
        list of ``(env_name, variant, reward_norm, seed)``, sorted.

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import COMPLETE, PARTIAL, Run
        >>> runs = [Run(Path("a"), "Hopper-v5", "ppo", 0, True, status=COMPLETE),
        ...         Run(Path("b"), "Hopper-v5", "att_ppo", 1, True, status=PARTIAL)]
        >>> missing_combinations(runs)
        [('Hopper-v5', 'att_ppo', True, 0), ('Hopper-v5', 'ppo', True, 1)]
    """
    valid = [r for r in runs if r.status != INVALID]
    present = {(r.env_name, r.variant, r.reward_norm, r.seed): r.status for r in valid}
    envs, seeds = sorted({k[0] for k in present}), sorted({k[3] for k in present})
    cells = sorted({(k[1], k[2]) for k in present})
    pairs, _ = expected_against_found(((e, v, n, s) for e in envs for v, n in cells for s in seeds), present)
    return sorted(key for key, status in pairs if status is None)
