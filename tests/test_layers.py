"""The package's imports run one way, in floors: a module imports its own floor or lower, never a higher one,
so the math never depends on the modules built on it, nor those on the training app or the tools above them.
Read from the source with ``ast``: every ``import``, at module level or inside a function, absolute or
relative."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "torchrl_attention"

#: Each part of the package and its floor, lowest first: the math; storage and the default embedding; the
#: TorchRL modules (the critic, then the estimator, which imports it); what trains an agent and the analyses;
#: the experiment tooling; the training app; the benchmarks.
FLOORS = {
    "functional": 1, "conf": 1,  # conf: the app's Hydra configs (CONFIG_DIR), no imports
    "memory": 2, "encoder": 2, "temperature": 2, "kernel": 2,  # temperature, kernel: the attention's beta, its kernel, as objects
    "critic": 3, "loss": 3,  # loss: ClipPPOLoss for reused batches (the functional band, nothing of ours above)
    "bisimulation": 3,  # the encoder objective as a TorchRL loss (the functional metric, nothing of ours above)
    "critic_step": 3,  # the critic's step as a pure function of tensors, and the rule on compiling it
    "estimator": 4,
    "training": 5, "analysis": 5, "hooks": 5,  # hooks: the memory's store as TorchRL trainer ops
    "experiments": 6, "configs": 6,  # configs: the parts as TorchRL trainer configs (they build hooks)
    "app": 7,  # the training app: the loop over training's pieces, experiments' failure marker
    "benchmarks": 8,  # they time the modules and run the app; nothing of the package imports them
}
#: The package's own ``__init__.py`` re-exports public names from every floor: it sits above them all,
#: and a module that imports from it (``from torchrl_attention import AttentionGAE``) imports the top.
TOP = max(FLOORS.values()) + 1


def _module_name(path: Path) -> str:
    """``torchrl_attention/training/metrics.py`` -> ``torchrl_attention.training.metrics`` (a package's
    ``__init__.py`` is the package)."""
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _floor(module: str) -> int:
    """The floor of a module of the package (``torchrl_attention.training.metrics``: training's)."""
    parts = module.split(".")
    if parts == ["torchrl_attention"]:
        return TOP
    return FLOORS[parts[1]]


def _imported_modules(source: str, module: str, *, is_package: bool = False) -> list[tuple[int, str]]:
    """``(line, module)`` for every import of the package in ``source``, the source of ``module``.

    ``from X import name`` imports ``X.name`` when that is a module of the package (``from torchrl_attention
    import critic``), else ``X``; relative imports are resolved against ``module`` (its own package when
    ``is_package``)."""
    package = module.split(".") if is_package else module.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(package[:len(package) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module
            for alias in node.names:
                candidate = f"{base}.{alias.name}"
                is_module = (PACKAGE.parent / Path(*candidate.split("."))).with_suffix(".py").is_file() or (
                    PACKAGE.parent / Path(*candidate.split(".")) / "__init__.py").is_file()
                found.append((node.lineno, candidate if is_module else base))
    return [(line, name) for line, name in found if name.split(".")[0] == "torchrl_attention"]


def _upward_imports(source: str, module: str, *, is_package: bool = False) -> list[str]:
    """One line per import in ``source`` (of ``module``) of a higher floor than ``module``'s."""
    own = _floor(module)
    return [f"{module}:{line} (floor {own}) imports {target} (floor {_floor(target)})"
            for line, target in _imported_modules(source, module, is_package=is_package) if _floor(target) > own]


def test_layers_every_part_of_the_package_has_a_floor():
    parts = {p.stem for p in PACKAGE.glob("*.py") if p.name != "__init__.py"}
    parts |= {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert parts == set(FLOORS)  # a new module or sub-package needs its floor here


def test_layers_imports_run_one_way():
    upward = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = _module_name(path)
        if module == "torchrl_attention":
            continue  # the package's __init__: the top, it imports every floor
        upward += _upward_imports(path.read_text(), module, is_package=path.name == "__init__.py")
    assert not upward, "\n".join(upward)


def test_layers_nothing_imports_the_benchmarks():
    """Not even the package's ``__init__`` (the top floor, which the test above leaves out)."""
    importers = [f"{_module_name(path)}:{line}" for path in sorted(PACKAGE.rglob("*.py"))
                 if "benchmarks" not in path.relative_to(PACKAGE).parts
                 for line, target in _imported_modules(path.read_text(), _module_name(path),
                                                       is_package=path.name == "__init__.py")
                 if target.startswith("torchrl_attention.benchmarks")]
    assert not importers, importers


def test_layers_an_upward_import_is_caught_in_every_form():
    functional = "torchrl_attention.functional.gae"
    for source in ("from torchrl_attention.critic import AttentionValueOperator",
                   "import torchrl_attention.critic",
                   "from torchrl_attention import critic",
                   "from torchrl_attention import AttentionGAE",  # the package's __init__: the top
                   "from ..critic import AttentionValueOperator",
                   "def f():\n    from torchrl_attention.training import metrics\n"):
        (line,) = _upward_imports(source, functional)
        assert line.startswith(f"{functional}:")
    (line,) = _upward_imports("from torchrl_attention.benchmarks import critic", "torchrl_attention.app")
    assert line.endswith("imports torchrl_attention.benchmarks.critic (floor 8)")
    (line,) = _upward_imports("from ..experiments import run_folders", "torchrl_attention.training", is_package=True)
    assert line.endswith("imports torchrl_attention.experiments.run_folders (floor 6)")
    # the same floor or lower is fine: training and analysis share theirs
    assert _upward_imports("from torchrl_attention.analysis import rocks\nfrom . import config\n"
                           "from torchrl_attention.functional import attention_gae\nimport torch",
                           "torchrl_attention.training.agent") == []
