"""Figures for people: console lines and report pages."""

from __future__ import annotations

import math


def significant(x: float, digits: int = 3) -> str:
    """``x`` rounded to ``digits`` significant digits, in plain notation: 0.391, 12.3, 1180
    (a rate of 0.39 steps/s is not "0", and 1,177 steps/s is not "1.18e+03")."""
    x = float(x)
    if x == 0 or not math.isfinite(x):
        return f"{x:g}"
    r = float(f"{x:.{digits}g}")           # rounded first: 9.996 becomes 10.0, with one decimal
    e = math.floor(math.log10(abs(r)))
    return f"{r:.{max(0, digits - 1 - e)}f}"
