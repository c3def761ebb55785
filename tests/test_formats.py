"""experiments/formats.py: the one set of number formatters, and the styles each table writes."""

import math

import pytest

from torchrl_attention.experiments.formats import axis, cell, number, on_off


@pytest.mark.parametrize("x, want", [(12.345, "12.3"), (99.94, "99.9"), (100.0, "100"), (-1234.5, "-1234"),
                                     (float("nan"), "nan"), (0.000123456, "0.000123"), (-0.5, "-0.5")])
def test_number_comparison_style_three_digits_whole_from_100(x, want):
    assert number(x) == want == (f"{x:.3g}" if abs(x) < 100 else f"{x:.0f}")


def test_number_nan_text_minus_glyph_and_plus():
    assert number(float("nan"), nan="–") == "–"
    assert number(-12.345, minus="−") == "−12.3" and number(12.345, minus="−") == "12.3"
    assert number(-0.0, minus="−") == "0"  # not negative: no sign
    assert number(2.5, minus="−", plus="+") == "+2.5" and number(-2.5, minus="−", plus="+") == "−2.5"
    assert number(float("nan"), minus="−", plus="+") == "nan"


def test_number_digits_and_whole_from():
    assert number(1408.2, digits=4, whole_from=1000) == "1408" and number(999.95, digits=4, whole_from=1000) == "1000"
    assert number(12.345, digits=4, whole_from=1000) == "12.35"
    assert number(812.4, whole_from=0) == "812" == f"{812.4:.0f}"
    assert number(300.0, digits=6, whole_from=math.inf) == "300" == f"{300.0:g}"
    assert number(1e7, digits=4, whole_from=math.inf) == "1e+07"


def test_cell_none_empty_float_four_digits_other_str():
    assert (cell(None), cell(1234.567), cell(float("nan")), cell(7), cell("ppo"), cell(True)) == (
        "", "1235", "nan", "7", "ppo", "True")


@pytest.mark.parametrize("x", [300.0, 3.0, 0.5, 1000.0, 0.000123456, 1234567.0, 10])
def test_axis_is_the_g_format(x):
    assert axis(x) == f"{x:g}" == number(x, digits=6, whole_from=math.inf)


def test_on_off():
    assert (on_off(True), on_off(False)) == ("on", "off")
