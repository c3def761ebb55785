"""The front page's promises: README.md's pipeline example runs, its commands are the ones CI runs,
and docs/training.md, where README sends readers for the metrics, lists every metrics.csv column."""

import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TRAINING_DOC = ROOT / "docs" / "training.md"


def _blocks(lang):
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_pipeline_example_runs(capsys):
    (example,) = [b for b in _blocks("python") if "Collector(" in b]
    exec(compile(example, "README.md", "exec"), {})
    assert "3000 transitions in memory" in capsys.readouterr().out


def test_readme_test_command_is_what_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text()
    commands = [b.strip() for b in _blocks("bash")]
    test_command = next(c for c in commands if "pytest" in c)
    for part in test_command.split(" && "):
        assert part.strip() in ci, part


def test_readme_installs_at_the_constraints_pins():
    installs = [c for c in _blocks("bash") if "pip install" in c]
    assert installs, "README has no install command"
    for command in installs:
        assert "pip install -c constraints.txt -e " in command, command


def test_training_doc_lists_every_metrics_column():
    from torchrl_attention.training.metrics import COLUMNS

    table = TRAINING_DOC.read_text().split("| `iteration`, `frames` |", 1)[1].split("\n\n", 1)[0]
    missing = [c for c in COLUMNS if c not in ("iteration", "frames") and f"`{c}`" not in table]
    assert not missing, f"metrics.csv columns without a line in docs/training.md's metric table: {missing}"
