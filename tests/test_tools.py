"""python -m torchrl_attention.experiments: every tool, experiments' and the analyses', as a subcommand."""
import importlib
import sys

import pytest

from torchrl_attention.experiments import __main__ as tools_main
from torchrl_attention.experiments.tools import TOOLS


def test_every_tool_is_a_module_with_a_main_and_a_first_docstring_line():
    assert {"collect_runs", "compare_runs", "plot_curves", "training_signals", "bound_check", "toy_stitching",
            "toy_bias_variance"} <= set(TOOLS)
    for name, module in TOOLS.items():
        mod = importlib.import_module(module)
        assert callable(mod.main) and mod.__doc__.strip(), name


def test_no_tool_lists_them_all(capsys):
    tools_main.main([])
    out = capsys.readouterr().out
    assert out.startswith("usage: python -m torchrl_attention.experiments <tool>")
    assert all(f"  {name} " in out for name in TOOLS)


def test_a_tool_gets_the_rest_of_the_arguments_and_its_own_usage_name(monkeypatch):
    seen = []
    module = importlib.import_module(TOOLS["bound_check"])
    monkeypatch.setattr(module, "main", lambda argv: seen.append((list(argv), sys.argv[0])))
    monkeypatch.setattr(sys, "argv", ["x"])
    tools_main.main(["bound_check", "--fast", "--seed", "3"])
    assert seen == [(["--fast", "--seed", "3"], "python -m torchrl_attention.experiments bound_check")]


def test_an_unknown_tool_is_refused_naming_the_tools():
    with pytest.raises(SystemExit, match="unknown tool 'nope'; the tools are ablation_table, "):
        tools_main.main(["nope"])
