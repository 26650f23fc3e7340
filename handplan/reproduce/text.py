"""Numbers as the report writes them (:mod:`handplan.reproduce`): significant digits, tolerances,
percentages and Markdown table rows; values at the noise level as "< tol", so the report regenerates
identically."""

from __future__ import annotations

import math
import re

import numpy as np


def _fmt(x: float | None, sig: int = 3) -> str:
    """A number for the report: ``sig`` significant digits; ``nan`` as "n/a"."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    x = float(x)
    if x == 0:
        return "0"
    if 1e3 <= abs(x) < 1e5:
        return f"{float(f'{x:.{sig}g}'):.0f}"
    if 1e-3 <= abs(x) < 1e3:
        return f"{x:.{sig}g}"
    m, e = f"{x:.{sig - 1}e}".split("e")
    return f"{m}e{int(e)}"


#: Joint-velocity differences [rad/s] and slip speeds [m/s] below these are rounding noise: runs of
#: the same plan differ by about 1e-9 rad/s. They are reported as "< tol" so that the report
#: regenerates identically.
QDOT_NOISE = 1e-6
SLIP_NOISE = 1e-9


def _tol(t: float) -> str:
    """A tolerance, compactly: ``1e-06`` -> ``1e-6``."""
    m = re.fullmatch(r"([0-9.]+)e([+-])0*([0-9]+)", f"{t:g}")
    return f"{m.group(1)}e{'-' if m.group(2) == '-' else ''}{m.group(3)}" if m else f"{t:g}"


def _fmt_tol(x: float | None, tol: float, sig: int = 3) -> str:
    """``_fmt(x)``, or ``"< tol"`` when ``|x| < tol`` (a value at the noise level)."""
    if x is not None and math.isfinite(x) and abs(x) < tol:
        return f"< {_tol(tol)}"
    return _fmt(x, sig)


def _eq(x: float | None, tol: float, sig: int = 3) -> str:
    """``"= x"``, or ``"< tol"`` for a value at the noise level."""
    if x is not None and math.isfinite(x) and abs(x) < tol:
        return f"< {_tol(tol)}"
    return f"= {_fmt(x, sig)}"


def _dq(d: dict) -> str:
    """A joint-velocity difference: max and relative RMS, or "< noise" when it is noise."""
    if d["max_abs"] < QDOT_NOISE:
        return f"max |\u0394q'| < {_tol(QDOT_NOISE)} rad/s"
    return f"max |\u0394q'| = {_fmt(d['max_abs'])} rad/s (relative RMS {_pct(d['rel_rms'])})"


def _pct(x: float | None) -> str:
    """A share in [0, 1] as a percentage (small non-zero shares in scientific notation)."""
    if x is None or not math.isfinite(x):
        return "n/a"
    if x != 0 and abs(100 * x) < 0.05:
        return f"{_fmt(100 * x, 2)} %"
    return f"{100 * x:.1f} %"


def _row(*cells: object) -> str:
    """A Markdown table row; ``|`` inside a cell is escaped."""
    return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"
