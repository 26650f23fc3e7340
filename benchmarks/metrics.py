r"""Metrics of the benchmark, as qpbenchmark defines them, for QPs in ProxSuite's form

.. math::
    \min_x \tfrac12 x^T H x + g^T x \quad\text{s.t.}\quad Ax = b,\ l \le Cx \le u,\ l_b \le x \le u_b

(``|bound| >= 1e19`` means no bound), with multipliers ``y`` (equalities), ``z`` (rows of ``C``:
positive when the upper bound is active, negative at the lower one) and ``z_box`` (the variable bounds,
same signs), so that stationarity reads :math:`Hx + g + A^Ty + C^Tz + z_{box} = 0`:

- primal residual :math:`\max(|Ax - b|_\infty, [Cx - u]^+, [l - Cx]^+, [x - u_b]^+, [l_b - x]^+)`, handplan's own
  (:func:`handplan.step.backends.primal_residual`, the one the step core accepts solutions by; an absent bound,
  ``+-1e20``, is never violated by a finite ``x`` below it);
- dual residual :math:`|Hx + g + A^Ty + C^Tz + z_{box}|_\infty`;
- duality gap :math:`|x^THx + g^Tx + b^Ty + u^Tz^+ + l^Tz^- + u_b^Tz_{box}^+ + l_b^Tz_{box}^-|` over the
  finite bounds (``v^+ = max(v, 0)``, ``v^- = min(v, 0)``) -- qpsolvers' ``Solution.duality_gap`` with
  ``G = [C; -C]``;
- cost error :math:`|f(x) - f^*| / \max(1, |f^*|)` against a reference optimum (relative: the test set
  mixes objectives of very different scales);
- shifted geometric mean (:func:`shgeom`) of a metric over the test set, shift ``sh = 10``, a solver that
  found no solution counted at the tolerance (or, for the runtime, at the time limit), then divided by
  the best solver's: 1.0 is the best.
"""

from __future__ import annotations

import numpy as np

from handplan.step.backends import objective_value as cost  # noqa: F401  (the benchmark's metrics)
from handplan.step.backends import primal_residual

BIG = 1e19  # |bound| >= BIG: no bound (ProxSuite's convention is 1e20)
SHIFT = 10.0  # qpbenchmark's shift


def shgeom(values, shift: float = SHIFT) -> float:
    """Shifted geometric mean ``exp(mean(log(v + shift))) - shift`` of non-negative values.

    Computed as ``shift * expm1(mean(log1p(v / shift)))``, the same number without the rounding of
    ``log(10 + 1e-15)`` (which would swamp residuals of 1e-15).
    """
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return float("nan")
    if np.any(v < 0) or not np.all(np.isfinite(v)):
        raise ValueError("shifted geometric mean of negative or non-finite values")
    if shift < 1.0:
        raise ValueError(f"invalid shift {shift} (qpbenchmark requires >= 1)")
    return float(shift * np.expm1(np.mean(np.log1p(v / shift))))


def _finite(v):
    return np.abs(v) < BIG


def dual_residual(p, x, y, z, z_box) -> float:
    r = p.H @ x + p.g
    if len(p.b):
        r = r + p.A.T @ y
    if len(p.l):
        r = r + p.C.T @ z
    if z_box is not None:
        r = r + z_box
    return float(np.max(np.abs(r), initial=0.0))


def duality_gap(p, x, y, z, z_box) -> float:
    val = float(x @ p.H @ x + p.g @ x)
    if len(p.b):
        val += float(p.b @ y)
    if len(p.l):
        zp, zm = np.maximum(z, 0.0), np.minimum(z, 0.0)
        val += float(np.sum(np.where(_finite(p.u), p.u, 0.0) * zp) + np.sum(np.where(_finite(p.l), p.l, 0.0) * zm))
    if z_box is not None:
        zp, zm = np.maximum(z_box, 0.0), np.minimum(z_box, 0.0)
        val += float(np.sum(np.where(_finite(p.ub), p.ub, 0.0) * zp) + np.sum(np.where(_finite(p.lb), p.lb, 0.0) * zm))
    return abs(val)


def cost_error(p, x, ref_cost: float) -> float:
    return abs(cost(p, x) - ref_cost) / max(1.0, abs(ref_cost))


def qp_metrics(p, x, y=None, z=None, z_box=None, ref_cost: float | None = None) -> dict:
    """``primal_residual, dual_residual, duality_gap, cost_error`` of a solution (``nan`` where the
    multipliers or the reference are missing)."""
    out = {"primal_residual": primal_residual(p, x)}
    have_duals = (y is not None or not len(p.b)) and (z is not None or not len(p.l))
    if have_duals:
        y = np.zeros(len(p.b)) if y is None else y
        z = np.zeros(len(p.l)) if z is None else z
        out["dual_residual"] = dual_residual(p, x, y, z, z_box)
        out["duality_gap"] = duality_gap(p, x, y, z, z_box)
    else:
        out["dual_residual"] = out["duality_gap"] = float("nan")
    out["cost_error"] = float("nan") if ref_cost is None else cost_error(p, x, ref_cost)
    return out


def relative_excess(value: float, best: float, floor: float = 1e-9) -> float:
    """``(value - best) / max(|best|, floor)``: how much worse ``value`` is than ``best`` (relative)."""
    return (value - best) / max(abs(best), floor)
