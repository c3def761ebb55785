"""experiments.failures: failed.json, and the sweep's report of the failed jobs."""

import json

import pytest

from fake_sweep import config_only_run
from torchrl_attention.experiments import run_folders
from torchrl_attention.experiments.failures import FailedJobsReport, record_failure


def test_record_failure_writes_failed_json_and_raises_unless_keep_going(tmp_path, capsys):
    marker = tmp_path / run_folders.FAILED_FILE
    with pytest.raises(RuntimeError, match="boom"):
        with record_failure(tmp_path, keep_going=False):
            raise RuntimeError("boom\nsecond line")
    failed = json.loads(marker.read_text())
    assert failed["error"] == "RuntimeError: boom" and failed["type"] == "RuntimeError"
    assert failed["traceback"].startswith("Traceback (most recent call last)")
    with record_failure(tmp_path, keep_going=True):  # a multirun job: reported, not raised
        raise SystemExit("train.py: bad configuration: beta_ret=-1 must be positive")
    assert json.loads(marker.read_text())["error"] == "train.py: bad configuration: beta_ret=-1 must be positive"
    assert capsys.readouterr().err == (f"train.py: bad configuration: beta_ret=-1 must be positive (this job failed and "
                                       f"left {marker}; the sweep goes on)\n")
    with record_failure(tmp_path, keep_going=True):  # success: the stale marker goes
        pass
    assert not marker.exists()
    for quiet in (SystemExit(0), KeyboardInterrupt()):  # a clean exit, an interrupt: not failures
        with pytest.raises(type(quiet)):
            with record_failure(tmp_path, keep_going=True):
                raise quiet
        assert not marker.exists()


def test_failed_jobs_report_lists_failed_jobs_and_exits_1(tmp_path):
    from omegaconf import OmegaConf

    config = OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path)}}})
    for name in ("0", "1", "2"):
        config_only_run(tmp_path, name, seed=int(name))
    report = FailedJobsReport()
    report.on_multirun_end(config)  # no failure: nothing happens
    (tmp_path / "1" / run_folders.FAILED_FILE).write_text(json.dumps({"error": "ValueError: boom"}))
    with pytest.raises(SystemExit) as exit_info:
        report.on_multirun_end(config)
    assert exit_info.value.code == f"1 of 3 jobs failed (the others' results are kept):\n  {tmp_path / '1'}: ValueError: boom"
