"""The project's tools as subcommands: ``python -m torchrl_attention.experiments <tool> [arguments]``.

``python -m torchrl_attention.experiments`` alone lists them; ``<tool> --help`` gives each one's
arguments.  Each tool is a module with a ``main(argv)`` (:data:`torchrl_attention.experiments.tools.TOOLS`:
the experiment tools, and the analysis tools of :mod:`torchrl_attention.analysis.tools`)
(``scripts/<tool>.py`` in a checkout runs the same).
"""

import importlib
import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")

from torchrl_attention.experiments.tools import TOOLS  # noqa: E402


def main(argv=None) -> None:
    """Run the tool named by ``argv[0]`` on the rest of ``argv`` (default: the command line)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    prog = "python -m torchrl_attention.experiments"
    if not argv or argv[0] in ("-h", "--help"):
        print(f"usage: {prog} <tool> [arguments]   (<tool> --help for its own)\n\ntools:")
        for name in TOOLS:
            doc = importlib.import_module(TOOLS[name]).__doc__ or ""
            print(f"  {name:<20} {doc.strip().splitlines()[0] if doc.strip() else ''}")
        return
    name, rest = argv[0], argv[1:]
    if name not in TOOLS:
        raise SystemExit(f"{prog}: unknown tool {name!r}; the tools are {', '.join(TOOLS)}")
    sys.argv = [f"{prog} {name}", *rest]  # argparse's prog in the tool's usage line
    importlib.import_module(TOOLS[name]).main(rest)


if __name__ == "__main__":
    main()
