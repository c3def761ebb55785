"""machine.json: the machine of each start of a run, and what the reproduction check makes of it."""
import json

import pytest
import torch

from torchrl_attention.experiments.tools import reproduced
from torchrl_attention.training.machine import (MACHINE_FILE, cpu_caches, machine_info, parse_cpuinfo, read_machines,
                                                record_machine)

CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 23
model\t\t: 49
model name\t: AMD EPYC
stepping\t: 0
microcode\t: 0x8301055
flags\t\t: fpu avx2

processor\t: 1
vendor_id\t: AuthenticAMD
cpu family\t: 25
model\t\t: 1
model name\t: another
"""


def test_parse_cpuinfo_reads_the_first_processor_only():
    assert parse_cpuinfo(CPUINFO) == {"cpu_vendor": "AuthenticAMD", "cpu_family": "23", "cpu_model_number": "49",
                                      "cpu_model": "AMD EPYC", "cpu_stepping": "0", "cpu_microcode": "0x8301055",
                                      "cpu_flags": "fpu avx2"}
    assert parse_cpuinfo("") == {}


def test_machine_info_names_torch_and_its_vector_path(monkeypatch):
    monkeypatch.delenv("MKL_CBWR", raising=False)
    info = machine_info()
    assert info["torch"] == torch.__version__ and info["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert "MKL_CBWR" not in info and info["cpu_model"] and int(info["cpu_count"]) >= 1
    monkeypatch.setenv("MKL_CBWR", "COMPATIBLE")
    assert machine_info()["MKL_CBWR"] == "COMPATIBLE"


def test_cpu_caches_lists_each_cache_in_index_order(tmp_path):
    for i, (level, kind, size) in enumerate([("1", "Data", "32K"), ("2", "Unified", "512K")]):
        entry = tmp_path / f"index{i}"
        entry.mkdir()
        for name, value in (("level", level), ("type", kind), ("size", size)):
            (entry / name).write_text(value + "\n")
    assert cpu_caches(tmp_path) == "L1 Data 32K, L2 Unified 512K"
    assert cpu_caches(tmp_path / "absent") == ""


def test_record_machine_appends_one_entry_per_start(tmp_path):
    assert read_machines(tmp_path) == []
    record_machine(tmp_path)
    entries = record_machine(tmp_path, {"cpu_model": "B"})
    assert len(entries) == 2 and entries[0]["torch"] == torch.__version__ and entries[1] == {"cpu_model": "B"}
    assert read_machines(tmp_path) == entries


def test_read_machines_refuses_a_file_that_is_not_a_list_of_objects(tmp_path):
    (tmp_path / MACHINE_FILE).write_text(json.dumps({"cpu_model": "A"}))
    with pytest.raises(ValueError, match="machine.json: expected a JSON list"):
        read_machines(tmp_path)


def test_read_machines_refuses_a_file_that_is_not_json(tmp_path):
    (tmp_path / MACHINE_FILE).write_text('[{"cpu_model": "A"}')  # cut short, as by a full disk
    with pytest.raises(ValueError, match="machine.json: not JSON"):
        read_machines(tmp_path)


def _run(folder, machine=None):
    folder.mkdir()
    (folder / "metrics.csv").write_text("iteration,loss\n1,0.5\n")
    (folder / "final_eval.json").write_text('{"eval/episode_return": 1.0}')
    if machine is not None:
        record_machine(folder, {"cpu_model": "AMD EPYC", "cpu_family": machine, "cpu_model_number": "1",
                                "cpu_capability": "AVX2"})
    return folder


@pytest.mark.parametrize("rerun, reference, note", [
    ("25", "25", "machines: the same, AMD EPYC (family 25, model 1, AVX2)"),
    ("23", "25", "machines DIFFER: rerun AMD EPYC (family 23, model 1, AVX2), reference AMD EPYC (family 25, model 1, "
                 "AVX2) (a difference may be the machine's)"),
    ("23", None, "machines: rerun AMD EPYC (family 23, model 1, AVX2), reference unknown (no machine.json)"),
])
def test_reproduced_names_the_two_machines(tmp_path, capsys, rerun, reference, note):
    a, b = _run(tmp_path / "a", rerun), _run(tmp_path / "b", reference)
    result = reproduced.compare(a, b)
    assert result.identical and reproduced.machine_note(result) == note  # the verdict is the files'
    reproduced.main([str(a), str(b)])
    assert capsys.readouterr().out.splitlines()[-2:] == ["  " + note, "IDENTICAL"]


def test_reproduced_tells_two_machines_apart_by_their_flags_microcode_caches_and_count(tmp_path):
    base = {"cpu_model": "AMD EPYC", "cpu_family": "25", "cpu_model_number": "1", "cpu_capability": "AVX2",
            "cpu_microcode": "0xa", "cpu_flags": "fpu avx2"}
    folders = {}
    for name, change in [("a", {}), ("same", {"cpu_flags": "avx2 fpu"}), ("flags", {"cpu_flags": "fpu avx2 vaes"}),
                         ("microcode", {"cpu_microcode": "0xb"}), ("caches", {"cpu_caches": "L3 Unified 16384K"}),
                         ("count", {"cpu_count": "4"})]:
        folders[name] = _run(tmp_path / name)
        record_machine(folders[name], {**base, **change})
    note = lambda other: reproduced.machine_note(reproduced.compare(folders["a"], folders[other]))  # noqa: E731
    assert note("same").startswith("machines: the same")  # the flags' order is not a difference
    assert all(note(other).startswith("machines DIFFER") for other in ("flags", "microcode", "caches", "count"))
