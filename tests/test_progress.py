"""Progress display: a bar on a terminal, periodic plain lines otherwise."""
import pytest

from torchrl_attention.training.progress import Progress


def test_progress_lines_mode_prints_about_ten_lines(capsys):
    progress = Progress("lines", total=100 * 200)
    for i in range(100):
        progress.update(200, iteration=i + 1, fps=1000.0, ret=None if i == 9 else float(i))
    progress.close()
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 10
    assert lines[0] == "frames 2000/20000 (10%) | iteration 10 | 1000 fps | return -"
    assert lines[-1].startswith("frames 20000/20000 (100%) | iteration 100")


def test_progress_bar_mode_shows_frames_fps_and_return(capsys):
    progress = Progress("bar", total=400)
    progress.update(200, iteration=1, fps=1234.0, ret=5.5)
    progress.update(200, iteration=2, fps=1234.0, ret=6.5)
    progress.close()
    err = capsys.readouterr().err
    assert "400/400" in err and "1234 fps" in err and "return 6.50" in err


def test_progress_auto_is_lines_when_not_a_terminal():
    assert Progress("auto", total=10).mode == "lines"  # pytest captures stderr: not a TTY


def test_progress_bad_mode_raises():
    with pytest.raises(ValueError, match="progress mode"):
        Progress("fancy", total=10)


def test_log_to_file_sends_info_to_the_file_and_warnings_to_both(tmp_path, capsys):
    import logging

    from torchrl_attention.training.progress import log_to_file

    torchrl_logger = logging.getLogger("torchrl")
    handlers_before = list(torchrl_logger.handlers)
    with log_to_file(tmp_path / "train.log"):
        torchrl_logger.info("Initialized LazyTensorStorage")
        logging.getLogger("torchrl_attention.training.checkpointing").info("saved checkpoint c-1")
        torchrl_logger.warning("version skew")
    out = capsys.readouterr()
    assert "LazyTensorStorage" not in out.out + out.err and "saved checkpoint" not in out.out + out.err
    assert out.err.strip() == "[torchrl][WARNING] version skew"
    log = (tmp_path / "train.log").read_text()
    assert "[torchrl][INFO] - Initialized LazyTensorStorage" in log
    assert "[torchrl_attention.training.checkpointing][INFO] - saved checkpoint c-1" in log
    assert "[torchrl][WARNING] - version skew" in log
    # put back as it was: TorchRL's own terminal handler, no propagation
    assert torchrl_logger.handlers == handlers_before and torchrl_logger.propagate is False
    assert logging.getLogger("torchrl_attention").propagate is True
