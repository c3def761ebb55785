"""docs/bad_inputs.md is true: every row of its two tables is run and gives exactly what it says."""
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "bad_inputs.md"
_ROW = re.compile(r"^\| `(?P<case>[^`]+)` \| `(?P<got>[^`]+)`")


def _section(title):
    return DOC.read_text().split(f"## {title}", 1)[1].split("\n## ", 1)[0]


def _rows(title):
    return [(m["case"], m["got"]) for m in map(_ROW.match, _section(title).splitlines()) if m]


CONFIG_ROWS = _rows("Training configurations")
API_ROWS = _rows("Library calls")


def test_bad_inputs_doc_tables_hold_the_cases_of_the_issue():
    configs = [case for case, _ in CONFIG_ROWS]
    assert len(CONFIG_ROWS) >= 25 and len(API_ROWS) >= 25
    assert all(case.startswith("python scripts/train.py ") for case in configs)
    assert "python scripts/train.py optim.epochs=true" in configs
    assert "python scripts/train.py seed=-1" in configs  # a gymnasium traceback before validate_config checked it
    calls = " ".join(case for case, _ in API_ROWS)
    for needle in ("math.nan", "math.inf", "beta=-1.0", ".double()", "value_network=mlp)"):
        assert needle in calls, needle


@pytest.fixture(scope="module")
def config_results(tmp_path_factory):
    """Every config row through scripts/train.py, in one subprocess (tests/train_cases.py)."""
    cases = [case.split()[2:] for case, _ in CONFIG_ROWS]
    run_root = tmp_path_factory.mktemp("bad_configs")
    out = subprocess.run([sys.executable, str(ROOT / "tests" / "train_cases.py"), str(run_root), json.dumps(cases)],
                         cwd=ROOT, capture_output=True, text=True, timeout=600,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stderr[-3000:]
    return {" ".join(r["case"]): r for r in json.loads(out.stdout)}


@pytest.mark.parametrize("case, got", CONFIG_ROWS, ids=[case.split(" ", 2)[2] for case, _ in CONFIG_ROWS])
def test_bad_inputs_config_row_is_what_train_py_prints(config_results, case, got):
    result = config_results[case.split(" ", 2)[2]]
    assert result["code"] == 1
    assert "Traceback" not in result["stderr"], result["stderr"]
    assert not (Path(result["run_dir"]) / "metrics.csv").exists()
    if got.startswith("train.py: "):  # ours: exactly one line
        assert result["stderr"].strip() == got
    else:  # Hydra's own: the line, among the options it lists
        assert got in result["stderr"].splitlines(), result["stderr"]


def _setup():
    (code,) = re.findall(r"```python\n(.*?)```", _section("Library calls"), flags=re.S)
    namespace = {}
    exec(compile(code, str(DOC), "exec"), namespace)
    return namespace


@pytest.mark.parametrize("case, got", API_ROWS, ids=[case for case, _ in API_ROWS])
def test_bad_inputs_library_row_raises_what_it_says(case, got):
    kind, _, message = got.partition(": ")
    assert kind == "ValueError"
    with pytest.raises(ValueError) as info:
        eval(case, _setup())
    assert str(info.value) == message
