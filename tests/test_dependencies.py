"""pyproject.toml declares ranges, constraints.txt pins one point inside them: every pin is exact and
satisfies the range its package is declared with, and every version-critical dependency is pinned."""

import pathlib

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: pytest itself depends on tomli there
    import tomli as tomllib

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = pathlib.Path(__file__).resolve().parents[1]

#: The dependencies whose version decides what a run computes or whether it runs at all:
#: pyproject gives each a range with both bounds, constraints.txt an exact pin.
VERSION_CRITICAL = (
    "torch", "torchrl", "tensordict", "gymnasium", "mujoco", "hydra-core",
    "hydra-joblib-launcher", "hydra-submitit-launcher",
)


def _declared():
    """{canonical name: [Requirement, ...]} over `dependencies` and every optional-dependency extra."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    lines = list(project["dependencies"])
    lines += [line for extra in project.get("optional-dependencies", {}).values() for line in extra]
    declared = {}
    for line in lines:
        requirement = Requirement(line)
        declared.setdefault(canonicalize_name(requirement.name), []).append(requirement)
    return declared


def _constraints():
    """constraints.txt's requirements in file order (comments and blank lines skipped)."""
    lines = (line.split("#", 1)[0].strip() for line in (ROOT / "constraints.txt").read_text().splitlines())
    return [Requirement(line) for line in lines if line]


def _pin(requirement):
    """The version an exact pin names, or None if the requirement is anything but one `==`."""
    specifiers = list(requirement.specifier)
    if len(specifiers) != 1 or specifiers[0].operator != "==" or "*" in specifiers[0].version:
        return None
    return Version(specifiers[0].version)


def test_constraints_pins_are_exact():
    for constraint in _constraints():
        assert _pin(constraint) is not None, f"constraints.txt: {constraint} is not an exact == pin"
        assert not constraint.extras and constraint.marker is None, (
            f"constraints.txt: {constraint} has extras or a marker (pip refuses extras in constraints)")
    names = [canonicalize_name(c.name) for c in _constraints()]
    assert len(names) == len(set(names)), f"constraints.txt pins a package twice: {names}"


def test_constraints_pins_satisfy_declared_ranges():
    declared = _declared()
    outside = [
        f"{constraint} is outside pyproject's {requirement}"
        for constraint in _constraints()
        for requirement in declared.get(canonicalize_name(constraint.name), [])
        if _pin(constraint) is not None  # a pin that is not exact fails the test above
        and not requirement.specifier.contains(_pin(constraint), prereleases=True)
    ]
    assert not outside, outside


def test_constraints_pin_every_version_critical_dependency():
    declared = _declared()
    pinned = {canonicalize_name(c.name) for c in _constraints()}
    undeclared = [name for name in VERSION_CRITICAL if name not in declared]
    assert not undeclared, f"not declared in pyproject.toml (update VERSION_CRITICAL): {undeclared}"
    unpinned = [name for name in VERSION_CRITICAL if name not in pinned]
    assert not unpinned, f"declared but without a pin in constraints.txt: {unpinned}"


def test_pyproject_declares_ranges_not_pins():
    for name in VERSION_CRITICAL:
        for requirement in _declared()[name]:
            operators = {specifier.operator for specifier in requirement.specifier}
            assert ">=" in operators and "<" in operators and "==" not in operators, (
                f"pyproject.toml: {requirement} should be a range (>= known to work, < next that may break)")


def test_every_third_party_import_of_the_package_is_declared():
    """A module the package imports at its top level is a declared dependency (not only a transitive one)."""
    import ast
    import sys

    names = {"torch", "torchrl", "tensordict", "gymnasium", "mujoco", "hydra", "omegaconf", "matplotlib", "numpy",
             "tqdm", "imageio"}
    provided = {"hydra": "hydra-core", "omegaconf": "hydra-core"}  # imported under another name, or through it
    imported = set()
    for path in (ROOT / "torchrl_attention").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                imported.add(node.module.split(".")[0])
    third_party = {m for m in imported if m not in sys.stdlib_module_names and m != "torchrl_attention"}
    unknown = third_party - names
    assert not unknown, f"imports not in this test's list (declare them in pyproject, then add them here): {unknown}"
    declared = _declared()
    missing = [m for m in third_party if canonicalize_name(provided.get(m, m)) not in declared]
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"
