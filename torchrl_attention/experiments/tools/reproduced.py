"""Whether a rerun reproduces a committed run: every metrics.csv cell and final_eval.json value, exactly.

Usage:
    python -m torchrl_attention.experiments reproduced RERUN REFERENCE [RERUN REFERENCE ...] [--out check.txt] \
        [--ignore COLUMN ...]

Each pair is two run folders (``metrics.csv`` and ``final_eval.json`` in each). Compared as text, cell by
cell: every ``metrics.csv`` column both runs have except the timings (``time/*``), row by row, and every
``final_eval.json`` key both have. A column only one run logs (a newer commit's extra metric) is named and
not compared; a differing row count is a difference. ``--ignore`` leaves out more columns by name: a
logged metric whose definition changed between the two commits while the training did not (the report
names them). One paragraph per pair ends ``IDENTICAL`` or
``DIFFERENT``; the exit status is 1 when any pair differs, so a sweep that reuses committed runs as a
baseline can check one rerun of them first. A run need not reproduce byte for byte on another machine,
even one reporting the same processor: the report names the two runs' processors (``machine.json``: model,
microcode, a digest of the flags) and says when they differ or are unknown, where a difference may be the
machine's, not the code's.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from torchrl_attention.training.machine import read_machines

#: the metrics.csv columns that differ between two identical runs: wall-clock timings
TIMING_PREFIX = "time/"


@dataclass(frozen=True)
class Reproduction:
    """What differs between a rerun and its reference.

    Attributes:
        rows: the two runs' metrics.csv row counts (rerun, reference).
        compared: the metrics.csv columns compared.
        ignored: the columns both runs log that were left out by name, sorted.
        only_in_one: the columns one run logs and the other does not (not compared), sorted.
        cells: ``(row, column, rerun's text, reference's text)`` for each differing cell.
        final_eval: ``(key, rerun's value, reference's value)`` for each differing final_eval.json key.
        machines: the processors the two ran on (``machine.json``'s ``cpu_model``, family, model and
            torch's ``cpu_capability``, of each start), ``()`` for a run without the file.
    """

    rows: tuple
    compared: tuple
    ignored: tuple
    only_in_one: tuple
    cells: tuple
    final_eval: tuple
    machines: tuple = ((), ())

    @property
    def identical(self) -> bool:
        return self.rows[0] == self.rows[1] and not self.cells and not self.final_eval


def _rows(path: Path) -> tuple[list[str], list[dict]]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def compare(rerun: Path, reference: Path, *, ignore=()) -> Reproduction:
    """Compare a rerun's metrics.csv and final_eval.json with its reference's, exactly.

    Args:
        rerun (Path): the rerun's folder.
        reference (Path): the committed run's folder.

    Keyword Args:
        ignore (iterable of str): metrics.csv columns not to compare (besides the timings).

    Returns:
        Reproduction: what differs.

    Examples:
        >>> import tempfile
        >>> a, b = Path(tempfile.mkdtemp()), Path(tempfile.mkdtemp())
        >>> for d, t in ((a, "0.5"), (b, "0.7")):
        ...     _ = (d / "metrics.csv").write_text(f"frames,loss,time/fps\\n100,0.25,{t}\\n")
        ...     _ = (d / "final_eval.json").write_text('{"eval/episode_return": 3.0}')
        >>> compare(a, b).identical  # the timings are not compared
        True
    """
    for folder, name in ((rerun, "rerun"), (reference, "reference")):
        for file in ("metrics.csv", "final_eval.json"):
            if not (folder / file).is_file():
                raise ValueError(f"{name}: {folder} has no {file}")
    columns_a, rows_a = _rows(rerun / "metrics.csv")
    columns_b, rows_b = _rows(reference / "metrics.csv")
    ignore = set(ignore)
    shared = [c for c in columns_a if c in columns_b and not c.startswith(TIMING_PREFIX)]
    compared = tuple(c for c in shared if c not in ignore)
    ignored = tuple(sorted(set(shared) & ignore))
    only = tuple(sorted(set(columns_a) ^ set(columns_b)))
    cells = tuple((i, c, x[c], y[c]) for i, (x, y) in enumerate(zip(rows_a, rows_b)) for c in compared if x[c] != y[c])
    eval_a = json.loads((rerun / "final_eval.json").read_text())
    eval_b = json.loads((reference / "final_eval.json").read_text())
    final = tuple((k, eval_a[k], eval_b[k]) for k in eval_a if k in eval_b and eval_a[k] != eval_b[k])
    machines = tuple(tuple(_processor(e) for e in read_machines(d)) for d in (rerun, reference))
    return Reproduction((len(rows_a), len(rows_b)), compared, ignored, only, cells, final, machines)


def _processor(entry: dict) -> str:
    """A machine.json entry in one line: the fields that decide the rounding (flags, caches and processor count
    as one digest)."""
    extra = ""
    if "cpu_microcode" in entry:
        extra += f", microcode {entry['cpu_microcode']}"
    features = [" ".join(sorted(entry.get("cpu_flags", "").split())), entry.get("cpu_caches", ""),
                entry.get("cpu_count", "")]
    if any(features):
        extra += f", features {hashlib.sha1(repr(features).encode()).hexdigest()[:8]}"
    return (f"{entry.get('cpu_model', 'unknown')} (family {entry.get('cpu_family', '?')}, model "
            f"{entry.get('cpu_model_number', '?')}{extra}, {entry.get('cpu_capability', '?')})")


def machine_note(result: Reproduction) -> str:
    """Whether the two runs' machine.json files name the same processor, in words.

    Examples:
        >>> r = Reproduction((1, 1), (), (), (), (), (), (("A (family 23, model 49, AVX2)",), ()))
        >>> machine_note(r)
        'machines: rerun A (family 23, model 49, AVX2), reference unknown (no machine.json)'
    """
    a, b = (", ".join(sorted(set(m))) if m else "unknown (no machine.json)" for m in result.machines)
    if result.machines[0] and set(result.machines[0]) == set(result.machines[1]):
        return f"machines: the same, {a}"
    if result.machines[0] and result.machines[1]:
        return f"machines DIFFER: rerun {a}, reference {b} (a difference may be the machine's)"
    return f"machines: rerun {a}, reference {b}"


def report(rerun: Path, reference: Path, result: Reproduction) -> str:
    """One paragraph: the pair, what was compared, the first differences, and the verdict."""
    lines = [f"{rerun} against {reference}: rows {result.rows[0]} vs {result.rows[1]}, "
             f"{len(result.compared)} columns compared, only in one: {list(result.only_in_one)}"
             + (f", left out by name: {list(result.ignored)}" if result.ignored else ""),
             f"  differing cells: {len(result.cells)} {list(result.cells[:3])}; "
             f"final_eval differing: {list(result.final_eval[:3])}",
             "  " + machine_note(result),
             "IDENTICAL" if result.identical else "DIFFERENT"]
    return "\n".join(lines) + "\n"


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pairs", nargs="+", type=Path, metavar="RERUN REFERENCE",
                        help="run folders in pairs: a rerun, then the committed run it should reproduce")
    parser.add_argument("--out", type=Path, help="also write the report to this file")
    parser.add_argument("--ignore", nargs="+", default=[], metavar="COLUMN",
                        help="metrics.csv columns not to compare: a metric whose definition changed between the commits")
    args = parser.parse_args(argv)
    if len(args.pairs) % 2:
        parser.error(f"pairs: {len(args.pairs)} folders given; they come in pairs (RERUN REFERENCE)")
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    pairs = list(zip(args.pairs[0::2], args.pairs[1::2]))
    results = [compare(a, b, ignore=args.ignore) for a, b in pairs]
    text = "".join(report(a, b, r) for (a, b), r in zip(pairs, results))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    print(text, end="")
    if not all(r.identical for r in results):
        raise SystemExit(1)


if __name__ == "__main__":
    main()
