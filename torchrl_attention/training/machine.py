"""The machine a run ran on, written beside its results as ``machine.json``.

A run is deterministic on one machine and need not reproduce byte for byte on another, even one
that reports the same processor: the kernels' rounding differs (docs/results/behaviour_check). So
each run folder records, for every start of the run (a resumed run may continue elsewhere), the
processor and the numerical libraries it used, and a reproduction check can tell a rerun on
another machine from a change in the code.
"""
from __future__ import annotations

import json
import os
import platform
from pathlib import Path

#: the file a run folder holds the machine of each of its starts in
MACHINE_FILE = "machine.json"

#: the fields of /proc/cpuinfo that name a processor and what it offers the kernels
_CPUINFO_FIELDS = {"model name": "cpu_model", "vendor_id": "cpu_vendor", "cpu family": "cpu_family",
                   "model": "cpu_model_number", "stepping": "cpu_stepping", "microcode": "cpu_microcode",
                   "flags": "cpu_flags"}


def parse_cpuinfo(text: str) -> dict[str, str]:
    """The processor's fields from the text of ``/proc/cpuinfo`` (its first processor).

    Args:
        text (str): the file's text.

    Returns:
        dict: ``cpu_model``, ``cpu_vendor``, ``cpu_family``, ``cpu_model_number``, ``cpu_stepping``,
        ``cpu_microcode`` and ``cpu_flags`` (the instruction-set flags the machine exposes), those the
        text has.

    Examples:
        >>> parse_cpuinfo("processor\\t: 0\\nvendor_id\\t: AuthenticAMD\\ncpu family\\t: 23\\nmodel\\t\\t: 49\\n"
        ...               "model name\\t: AMD EPYC\\n\\nprocessor\\t: 1\\nmodel\\t\\t: 50\\n")
        {'cpu_vendor': 'AuthenticAMD', 'cpu_family': '23', 'cpu_model_number': '49', 'cpu_model': 'AMD EPYC'}
    """
    info = {}
    for line in text.split("\n\n", 1)[0].splitlines():
        key, sep, value = line.partition(":")
        if sep and key.strip() in _CPUINFO_FIELDS:
            info[_CPUINFO_FIELDS[key.strip()]] = value.strip()
    return info


def cpu_caches(root: str | Path = "/sys/devices/system/cpu/cpu0/cache") -> str:
    """The first processor's caches as Linux lists them, e.g. ``"L1 Data 32K, L1 Instruction 32K, L2 ..."``.

    Math libraries size their blocks by the caches, so two machines reporting one processor model
    may still sum in different orders.

    Args:
        root (str or Path): the folder of the ``index*`` cache entries.

    Returns:
        str: one ``L<level> <type> <size>`` per cache, in index order; ``""`` where the folder is absent.

    Examples:
        >>> cpu_caches("/nonexistent")
        ''
    """
    entries = []
    for index in sorted(Path(root).glob("index*")):
        try:
            level, kind, size = ((index / name).read_text().strip() for name in ("level", "type", "size"))
        except OSError:
            continue
        entries.append(f"L{level} {kind} {size}")
    return ", ".join(entries)


def machine_info() -> dict[str, str]:
    """What decides a run's rounding: the processor, torch's build and its vector code path.

    Returns:
        dict of str: ``platform`` and ``machine`` (``platform.platform()``, ``platform.machine()``), the
        processor's fields of :func:`parse_cpuinfo` where ``/proc/cpuinfo`` exists, ``cpu_caches``
        (:func:`cpu_caches`, where Linux lists them), ``cpu_count`` (the processors this process may
        use), ``torch``, ``cpu_capability`` (the vector instructions torch's kernels use) and
        ``MKL_CBWR`` when set.

    Examples:
        >>> import torch
        >>> info = machine_info()
        >>> info["torch"] == torch.__version__, "cpu_capability" in info
        (True, True)
    """
    import torch  # here: the run-folder tools read machine.json without torch

    info = {"platform": platform.platform(), "machine": platform.machine()}
    try:
        info.update(parse_cpuinfo(Path("/proc/cpuinfo").read_text()))
    except OSError:
        info["cpu_model"] = platform.processor() or "unknown"
    if caches := cpu_caches():
        info["cpu_caches"] = caches
    info["cpu_count"] = str(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count())
    info["torch"] = torch.__version__
    info["cpu_capability"] = torch.backends.cpu.get_cpu_capability()
    if "MKL_CBWR" in os.environ:
        info["MKL_CBWR"] = os.environ["MKL_CBWR"]
    return info


def record_machine(run_dir: str | Path, info: dict | None = None) -> list[dict]:
    """Add this start's machine to ``<run_dir>/machine.json`` (a list, one entry per start).

    Args:
        run_dir (str or Path): the run folder.
        info (dict, optional): the entry (default: :func:`machine_info`).

    Returns:
        list of dict: the file's entries, this one last.

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     _ = record_machine(tmp, {"cpu_model": "A"})
        ...     [e["cpu_model"] for e in record_machine(tmp, {"cpu_model": "B"})]
        ['A', 'B']
    """
    path = Path(run_dir) / MACHINE_FILE
    entries = read_machines(run_dir)
    entries.append(machine_info() if info is None else dict(info))
    path.write_text(json.dumps(entries, indent=2) + "\n")
    return entries


def read_machines(run_dir: str | Path) -> list[dict]:
    """The machines of ``<run_dir>/machine.json``, one per start; ``[]`` without the file.

    Args:
        run_dir (str or Path): the run folder.

    Returns:
        list of dict: the entries, oldest first.

    Raises:
        ValueError: the file is not JSON, or not a list of objects.

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     read_machines(tmp)
        []
    """
    path = Path(run_dir) / MACHINE_FILE
    if not path.is_file():
        return []
    try:
        entries = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not JSON ({err}); expected a list of objects, one per start of the run") from None
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise ValueError(f"{path}: expected a JSON list of objects, one per start of the run")
    return entries
