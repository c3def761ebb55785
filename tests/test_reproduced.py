"""The reproduced tool: a rerun against a committed run, every metrics.csv cell and final_eval.json value."""
import json

import pytest

from torchrl_attention.experiments.tools import reproduced


def _run(folder, *, loss="0.25", fps="812", extra=None, rows=2, ret=3.0):
    folder.mkdir(parents=True)
    header = "iteration,frames,loss/critic,time/fps" + ("," + extra if extra else "")
    lines = [f"{i},{100 * (i + 1)},{loss},{fps}" + (",1.5" if extra else "") for i in range(rows)]
    (folder / "metrics.csv").write_text("\n".join([header, *lines]) + "\n")
    (folder / "final_eval.json").write_text(json.dumps({"eval/episode_return": ret, "frames": 100 * rows}))
    return folder


def test_reproduced_ignores_timings_and_names_the_columns_only_one_run_logs(tmp_path, capsys):
    rerun = _run(tmp_path / "rerun", fps="300", extra="critic/explained_variance")
    committed = _run(tmp_path / "committed", fps="812")
    result = reproduced.compare(rerun, committed)
    assert result.identical and result.compared == ("iteration", "frames", "loss/critic")
    assert result.only_in_one == ("critic/explained_variance",)
    reproduced.main([str(rerun), str(committed)])
    assert capsys.readouterr().out.splitlines()[-1] == "IDENTICAL"


@pytest.mark.parametrize("change, where", [({"loss": "0.250001"}, "cells"), ({"ret": 3.5}, "final_eval"),
                                           ({"rows": 1}, "rows")])
def test_reproduced_any_difference_is_different_and_exits_1(tmp_path, capsys, change, where):
    rerun, committed = _run(tmp_path / "rerun", **change), _run(tmp_path / "committed")
    result = reproduced.compare(rerun, committed)
    assert not result.identical
    if where == "cells":
        assert result.cells[0] == (0, "loss/critic", "0.250001", "0.25") and len(result.cells) == 2
    if where == "final_eval":
        assert result.final_eval == (("eval/episode_return", 3.5, 3.0),)
    with pytest.raises(SystemExit) as exit_info:
        reproduced.main([str(rerun), str(committed), "--out", str(tmp_path / "check.txt")])
    assert exit_info.value.code == 1
    assert (tmp_path / "check.txt").read_text().splitlines()[-1] == "DIFFERENT" == capsys.readouterr().out.split()[-1]


def test_reproduced_leaves_out_the_columns_named_by_ignore_and_says_so(tmp_path, capsys):
    rerun, committed = _run(tmp_path / "rerun", loss="0.5"), _run(tmp_path / "committed")
    assert not reproduced.compare(rerun, committed).identical  # without it the column differs
    result = reproduced.compare(rerun, committed, ignore=["loss/critic", "not/logged"])
    assert result.identical and result.ignored == ("loss/critic",) and "loss/critic" not in result.compared
    reproduced.main([str(rerun), str(committed), "--ignore", "loss/critic"])
    out = capsys.readouterr().out
    assert "left out by name: ['loss/critic']" in out and out.splitlines()[-1] == "IDENTICAL"


def test_reproduced_bad_inputs(tmp_path):
    committed = _run(tmp_path / "committed")
    with pytest.raises(ValueError, match="rerun: .* has no metrics.csv"):
        reproduced.compare(tmp_path / "nowhere", committed)
    with pytest.raises(SystemExit):  # an odd number of folders: argparse's error
        reproduced.main([str(committed)])
