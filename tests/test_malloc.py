"""keep_freed_memory: glibc keeps freed blocks, so repeated same-size tensors stop page-faulting."""

import subprocess
import sys

import pytest

from torchrl_attention.training.malloc import keep_freed_memory

CHURN = """
import resource, sys, torch
from torchrl_attention.training.malloc import keep_freed_memory
torch.set_num_threads(1)
if sys.argv[1] == "keep":
    assert keep_freed_memory()
def step():  # a dozen 1.5 MB blocks alive at once, then freed: the attention critic's pattern
    live = [torch.ones(64, 6000) * i for i in range(12)]
    return sum(float(t[0, 0]) for t in live)
for _ in range(20):
    step()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(100):
    step()
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 100)
"""


def _faults_per_step(mode):
    out = subprocess.run([sys.executable, "-c", CHURN, mode], check=True, capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc only")
def test_keep_freed_memory_applies_and_stops_page_faults_on_reuse():
    assert keep_freed_memory() is True
    # 12 blocks of 375 pages each: without reuse a step faults thousands of pages
    assert _faults_per_step("keep") < 50


@pytest.mark.parametrize("kwargs", [{"mmap_threshold": 0}, {"trim_threshold": -1}, {"mmap_threshold": 2.5},
                                    {"trim_threshold": 2**40}])
def test_keep_freed_memory_bad_values_raise(kwargs):
    with pytest.raises(ValueError, match=f"^{next(iter(kwargs))} must be an int"):
        keep_freed_memory(**kwargs)
