"""torchrl_attention.configs, run in a fresh interpreter (tests/torchrl_configs_cases.py says why)."""
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_torchrl_configs_cases_and_doctest_pass_in_their_own_process():
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:benchmark", "--doctest-modules",
         "--override-ini", "addopts=", str(ROOT / "tests" / "torchrl_configs_cases.py"),
         str(ROOT / "torchrl_attention" / "configs.py")],
        cwd=ROOT, capture_output=True, text=True, timeout=900, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    assert re.search(r"\b7 passed\b", out.stdout), out.stdout[-2000:]  # 5 cases, the module's doctest and make_memory's
