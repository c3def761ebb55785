"""``scripts/`` holds thin entry points over the package, and the tests use the package, not the scripts.

A script sets the thread default, imports one ``main`` of the package and calls it: it defines nothing,
imports nothing but ``os``, ``sys`` and the package, and names no other script, so that what a script
does a test or a notebook can do by importing the package. No test loads a script as a module
(``importlib``'s file loaders) or runs one in its process (``runpy``); a test that runs a script as a
user types it, in a subprocess, is fine. Read from the source with ``ast``.
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "scripts").glob("*.py"))
TESTS = sorted((ROOT / "tests").glob("*.py"))

#: the most lines of code (docstring, comments and blank lines aside) a script may hold: today's shims have 5
MAX_CODE_LINES = 8
#: what a script may import: the package, and the standard library's os and sys
ALLOWED_IMPORTS = ("torchrl_attention", "os", "sys")
#: what loads or runs a Python file in-process: none of it belongs in a test or a script
IN_PROCESS_RUNNERS = ("runpy", "spec_from_file_location", "SourceFileLoader", "exec_module")


def _body(tree: ast.Module) -> list[ast.stmt]:
    """The module's statements, its docstring left out."""
    body = tree.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
            and isinstance(body[0].value.value, str):
        return body[1:]
    return body


def _code_lines(tree: ast.Module) -> int:
    """Lines that hold code (a statement's lines, the docstring aside; comments and blanks are not in the tree)."""
    lines = set()
    for stmt in _body(tree):
        for node in ast.walk(stmt):
            if hasattr(node, "lineno"):
                lines.update(range(node.lineno, (node.end_lineno or node.lineno) + 1))
    return len(lines)


def _names_in_strings(tree: ast.Module) -> set[str]:
    """The string constants outside the docstring."""
    return {node.value for stmt in _body(tree) for node in ast.walk(stmt)
            if isinstance(node, ast.Constant) and isinstance(node.value, str)}


def script_problems(source: str, name: str, others: list[str]) -> list[str]:
    """Why ``source`` (the script ``name``) is more than a thin entry point, one line per reason.

    ``others``: the file names of the other scripts (``"train.py"``), which it must not name."""
    tree = ast.parse(source)
    problems = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
            problems.append(f"{name}:{node.lineno} defines {getattr(node, 'name', 'a lambda')}: logic belongs in "
                            "the package")
        elif isinstance(node, ast.Import):
            modules = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            modules = ["." * node.level + (node.module or "")]
        else:
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            for module in modules:
                if module.split(".")[0] not in ALLOWED_IMPORTS:
                    problems.append(f"{name}:{node.lineno} imports {module}: a script imports the package only")
    lines = _code_lines(tree)
    if lines > MAX_CODE_LINES:
        problems.append(f"{name}: {lines} lines of code, more than a shim's {MAX_CODE_LINES}")
    for text in _names_in_strings(tree):
        for other in others:
            if other in text or "scripts/" in text:
                problems.append(f"{name}: names another script ({text!r}): import the package instead")
    if not any(isinstance(node, ast.ImportFrom) and (node.module or "").startswith("torchrl_attention")
               for node in ast.walk(tree)):
        problems.append(f"{name}: imports nothing of the package")
    return problems


def in_process_runs(source: str, name: str) -> list[str]:
    """Where ``source`` loads or runs a Python file in its own process (``runpy``, ``importlib``'s loaders),
    one line each; inside string constants too (a driver a test writes to a file and runs)."""
    found = []
    for number, line in enumerate(source.splitlines(), 1):
        for runner in IN_PROCESS_RUNNERS:
            if runner in line:
                found.append(f"{name}:{number} uses {runner}: {line.strip()}")
    return found


def test_scripts_are_thin_shims_over_the_package():
    names = [path.name for path in SCRIPTS]
    assert "train.py" in names and "bench_training.py" in names
    problems = []
    for path in SCRIPTS:
        problems += script_problems(path.read_text(), path.name, [n for n in names if n != path.name])
        problems += in_process_runs(path.read_text(), path.name)
    assert not problems, "\n".join(problems)


def test_scripts_layout_no_test_loads_or_runs_a_script_in_its_process():
    found = []
    for path in TESTS:
        if path.name != Path(__file__).name:  # this file names the runners it looks for
            found += in_process_runs(path.read_text(), path.name)
    assert not found, "\n".join(found)


SHIM = '''"""A tool."""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one thread

from torchrl_attention.experiments.tools.plot_curves import main  # noqa: E402

if __name__ == "__main__":
    main()
'''


def test_scripts_layout_a_shim_passes_and_each_breach_is_caught():
    assert script_problems(SHIM, "tool.py", ["train.py"]) == []
    breaches = {
        "def helper():\n    return 1\n": "defines helper",
        "class Table:\n    pass\n": "defines Table",
        "import runpy\n": "imports runpy",
        "import subprocess\n": "imports subprocess",
        "import bench_critic\n": "imports bench_critic",
        "from scripts import train\n": "imports scripts",
        "from . import train\n": "imports .",
        "PATH = 'train.py'\n": "names another script",
        "CMD = ['python', 'scripts/bench_critic.py']\n": "names another script",
        "x = 1\n" * (MAX_CODE_LINES + 1): "lines of code",
    }
    for extra, reason in breaches.items():
        problems = script_problems(SHIM + extra, "tool.py", ["train.py"])
        assert any(reason in p for p in problems), (extra, problems)
    assert any("imports nothing of the package" in p for p in script_problems('"""Doc."""\nimport os\n', "x.py", []))
    # a docstring may show the commands, as every shim's does
    assert script_problems('"""Run it: python scripts/train.py env=hopper."""\n' + SHIM.split("\n", 1)[1], "x.py",
                           ["train.py"]) == []


def test_scripts_layout_an_in_process_run_is_caught_in_every_form():
    for source in ("import runpy\nrunpy.run_path('scripts/train.py', run_name='__main__')\n",
                   "import importlib.util\nspec = importlib.util.spec_from_file_location('m', 'scripts/x.py')\n",
                   "spec.loader.exec_module(module)\n",
                   'DRIVER = """\nimport runpy\n"""\n'):
        assert in_process_runs(source, "test_x.py"), source
    assert in_process_runs("import subprocess\nsubprocess.run(['python', 'scripts/train.py'])\n", "test_x.py") == []
