"""How the tables write numbers: the one set of formatters every table and figure label uses.

:func:`number` is the one rule (significant digits, whole numbers from a size on, a text for
``NaN``, the sign's glyph); :func:`cell` is a table cell (``None`` empty, a float a number, anything
else its ``str``); :func:`on_off` a boolean setting. The tables' styles, each a call of
:func:`number`:

- results tables (``results.md``): ``number(x, digits=4)``;
- comparisons (``compare.md``, ``screen.md``, ``signals.md``): ``number(x)``, 3 significant digits
  below 100 and whole numbers from there;
- temperature maps: ``number(x, digits=4, whole_from=1000)``;
- axis values (a temperature map's betas, in its tables, notes and ticks): :func:`axis`,
  ``number(x, digits=6, whole_from=math.inf)`` (as ``f"{x:g}"``).
"""

from __future__ import annotations

import math

__all__ = ["axis", "cell", "number", "on_off"]


def number(x: float, *, digits: int = 3, whole_from: float = 100.0, nan: str = "nan", minus: str = "-",
           plus: str = "") -> str:
    """``x`` with ``digits`` significant digits, or as a whole number once ``abs(x) >= whole_from``.

    Args:
        x (float): the number.

    Keyword Args:
        digits (int): significant digits below ``whole_from`` (``f"{x:.{digits}g}"``).
        whole_from (float): from this size on, no decimals (``f"{x:.0f}"``); ``math.inf``: never.
        nan (str): the text for ``NaN``.
        minus (str): the sign of a negative number: ``"-"`` as Python writes it, or another glyph
            (``"−"``, the typographic minus) put before the number's size.
        plus (str): the sign put before a number that is not negative (``"+"`` for differences).

    Returns:
        str: the text.

    Examples:
        >>> number(12.345), number(-1234.5), number(float("nan"), nan="–")
        ('12.3', '-1234', '–')
        >>> number(-12.345, minus="−"), number(1408.2, digits=4, whole_from=1000, plus="+")
        ('−12.3', '+1408')
        >>> number(300.0, digits=6, whole_from=math.inf), number(0.000123456, digits=4, whole_from=math.inf)
        ('300', '0.0001235')
    """
    if x != x:
        return nan
    if minus != "-":
        return (minus if x < 0 else plus) + number(abs(x), digits=digits, whole_from=whole_from)
    text = f"{x:.{digits}g}" if abs(x) < whole_from else f"{x:.0f}"
    return (plus if x >= 0 else "") + text


def cell(x, *, digits: int = 4) -> str:
    """A table cell: ``""`` for ``None``, a float as :func:`number` (``digits`` significant, never
    whole-number rounding), anything else as ``str``.

    Args:
        x: the value.

    Keyword Args:
        digits (int): significant digits of a float.

    Returns:
        str: the text.

    Examples:
        >>> cell(None), cell(1234.567), cell(float("nan")), cell(3), cell("ppo")
        ('', '1235', 'nan', '3', 'ppo')
    """
    if x is None:
        return ""
    if isinstance(x, float):
        return number(x, digits=digits, whole_from=math.inf)
    return str(x)


def axis(x: float) -> str:
    """An axis value (a temperature map's beta): ``number(x, digits=6, whole_from=math.inf)``, as ``f"{x:g}"``.

    Args:
        x (float): the value.

    Returns:
        str: the text.

    Examples:
        >>> axis(300.0), axis(0.5), axis(1234567.0)
        ('300', '0.5', '1.23457e+06')
    """
    return number(x, digits=6, whole_from=math.inf)


def on_off(setting: bool) -> str:
    """``"on"`` or ``"off"``: a boolean setting (reward normalisation) in a title.

    Args:
        setting (bool): the setting.

    Returns:
        str: ``"on"`` if it is true, else ``"off"``.

    Examples:
        >>> on_off(True), on_off(False)
        ('on', 'off')
    """
    return "on" if setting else "off"
