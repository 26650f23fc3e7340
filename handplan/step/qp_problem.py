r"""The step's QPs as data: the problem in ProxSuite's form

.. math::
    \min_x \tfrac12 x^T H x + g^T x \quad \text{s.t.}\quad Ax = b,\quad l \le Cx \le u,\quad
    l_b \le x \le u_b,

with ``+-1e20`` standing for an absent bound; a solve's outcome; the primal residual and cost solutions are
judged by; the polish of a solution; the QPs derived from a problem (the elastic form, the phase-1
least-squares feasibility QP). The solvers are in :mod:`handplan.step.backends`, which re-exports these.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from handplan.step.active_set import _kkt

INF = 1e20


class QPProblem(NamedTuple):
    """A QP in ProxSuite's form (see the module docstring)."""

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    lb: np.ndarray
    ub: np.ndarray


class QPSolution(NamedTuple):
    """Outcome of a QP solve.

    Attributes:
        x: Primal solution (``None`` when infeasible).
        status: ``"solved"``, ``"infeasible"`` or ``"failed"``.
        objective: :math:`\\tfrac12 x^T H x + g^T x` (``inf`` when not solved).
        iterations: Solver iterations (all attempts).
        attempts: Which attempts ran: e.g. ``["warm"]``, ``["warm", "cold", "elastic"]``.
        eq_violation: Per equality row, the elastic slack (only when the elastic QP ran).
        in_violation: Per inequality row, the elastic slack.
        box_violation: Per variable, the elastic slack of its bounds.
    """

    x: np.ndarray | None
    status: str
    objective: float
    iterations: int = 0
    attempts: tuple = ()
    eq_violation: np.ndarray | None = None
    in_violation: np.ndarray | None = None
    box_violation: np.ndarray | None = None


def primal_residual(p: QPProblem, x: np.ndarray) -> float:
    """Largest violation of any constraint of ``p`` at ``x``."""
    r = 0.0
    if len(p.b):
        r = max(r, float(np.max(np.abs(p.A @ x - p.b))))
    if len(p.l):
        Cx = p.C @ x
        r = max(r, float(np.max(np.maximum(p.l - Cx, 0.0))), float(np.max(np.maximum(Cx - p.u, 0.0))))
    r = max(r, float(np.max(np.maximum(p.lb - x, 0.0), initial=0.0)),
            float(np.max(np.maximum(x - p.ub, 0.0), initial=0.0)))
    return r


def objective_value(p: QPProblem, x: np.ndarray) -> float:
    return float(0.5 * x @ p.H @ x + p.g @ x)


def polish(p: QPProblem, x: np.ndarray, active_tol: float = 1e-8, feasibility_tol: float = 1e-7) -> np.ndarray:
    r"""Re-solve the KKT system of the active set of ``x`` (a direct solve, :func:`handplan.step.active_set._kkt`).

    ProxSuite's vectorised builds give results that depend on memory alignment (differences of about
    1e-19 on one QP, amplified to 1e-14 over a run), so two runs of one plan would not be bit-identical.
    The equality-constrained QP of the constraints active at ``x`` (within ``active_tol``) has the same
    solution, and solving it here is deterministic (and exact to rounding). The polished point is kept
    only if it is feasible and no worse than ``x``; otherwise ``x`` is returned.
    """
    n = p.H.shape[0]
    rows, rhs = [p.A], [p.b]
    if len(p.l):
        Cx = p.C @ x
        lo = np.abs(Cx - p.l) <= active_tol
        hi = np.abs(Cx - p.u) <= active_tol
        rows += [p.C[lo], p.C[hi]]
        rhs += [p.l[lo], p.u[hi]]
    blo = (p.lb > -INF / 2) & (np.abs(x - p.lb) <= active_tol)
    bhi = (p.ub < INF / 2) & (np.abs(x - p.ub) <= active_tol)
    E = np.eye(n)
    rows += [E[blo], E[bhi]]
    rhs += [p.lb[blo], p.ub[bhi]]
    G = np.vstack(rows)
    h = np.concatenate(rhs)
    m = G.shape[0]
    K = np.zeros((n + m, n + m))
    K[:n, :n] = p.H
    K[:n, n:] = G.T
    K[n:, :n] = G
    sol = _kkt(K, np.concatenate((-p.g, h)), n, 1e-10)  # LU, regularised on dependent rows; never raises
    if sol is None:
        return x
    xp = sol[:n]
    if (np.all(np.isfinite(xp)) and primal_residual(p, xp) <= feasibility_tol
            and objective_value(p, xp) <= objective_value(p, x) + 1e-7 * (1.0 + abs(objective_value(p, x)))):
        return xp
    return x


def elastic_problem(p: QPProblem, rho: float = 1e6, eps: float = 1e-10) -> tuple[QPProblem, dict]:
    r"""The always-feasible elastic version of ``p``.

    Variables ``(x, e+, e-, t_in, t_box)``, all slacks non-negative:
    :math:`Ax + e^+ - e^- = b`, :math:`l \le Cx + t_{in}`, :math:`Cx - t_{in} \le u`, and the same with
    ``t_box`` for each finite variable bound; cost
    :math:`\tfrac12 x^THx + g^Tx + \rho\,\mathbf 1^T(e^+ + e^- + t) + \tfrac{\epsilon}2|slacks|^2`.
    The L1 penalty is exact: when ``p`` is feasible and ``rho`` exceeds its multipliers, the slacks
    are zero and ``x`` solves ``p``.

    Returns:
        The elastic problem and a dict of slices of its variables (``x``, ``ep``, ``em``, ``tin``,
        ``tbox``) with the indices of the bounded variables (``box_idx``).
    """
    n, me, mi = p.H.shape[0], p.A.shape[0], p.C.shape[0]
    box_idx = np.flatnonzero((p.lb > -INF / 2) | (p.ub < INF / 2))
    mb = len(box_idx)
    N = n + 2 * me + mi + mb
    H = np.zeros((N, N))
    H[:n, :n] = p.H
    H[n:, n:] = eps * np.eye(N - n)
    g = np.concatenate((p.g, rho * np.ones(N - n)))
    A = np.zeros((me, N))
    A[:, :n] = p.A
    A[:, n:n + me] = np.eye(me)
    A[:, n + me:n + 2 * me] = -np.eye(me)
    rows: list[np.ndarray] = []
    lo: list[float] = []
    hi: list[float] = []
    o = n + 2 * me
    o2 = o + mi

    def elastic_pair(coef: np.ndarray, slack: int, low: float, up: float) -> None:
        # coef x + t >= low and coef x - t <= up, t >= 0 (the row's slack)
        r1 = np.zeros(N)
        r1[:n] = coef
        r1[slack] = 1.0
        r2 = r1.copy()
        r2[slack] = -1.0
        rows.extend((r1, r2))
        lo.extend((low, -INF))
        hi.extend((INF, up))

    for i in range(mi):
        elastic_pair(p.C[i], o + i, p.l[i], p.u[i])
    unit = np.eye(n)
    for j, v in enumerate(box_idx):
        elastic_pair(unit[v], o2 + j, p.lb[v], p.ub[v])
    C = np.array(rows).reshape(-1, N)
    lb = np.full(N, -INF)
    lb[n:] = 0.0
    ub = np.full(N, INF)
    sl = {"x": slice(0, n), "ep": slice(n, n + me), "em": slice(n + me, n + 2 * me), "tin": slice(o, o + mi),
          "tbox": slice(o2, o2 + mb), "box_idx": box_idx}
    return QPProblem(H, g, A, np.array(p.b, dtype=float), C, np.array(lo, dtype=float), np.array(hi, dtype=float),
                     lb, ub), sl


def phase1_problem(p: QPProblem, eps: float = 1e-10) -> tuple[QPProblem, dict]:
    r"""The phase-1 (least-squares feasibility) QP of ``p``.

    Variables ``(x, e, t_in, t_box)``, slacks free: :math:`Ax + e = b`, :math:`l \le Cx + t_{in} \le u`,
    :math:`l_b \le x + t_{box} \le u_b` for variables bounded on both sides; one-sided bounds (the
    non-negativity of force and slip variables) stay hard. Cost :math:`\tfrac12(|e|^2 + |t|^2) +
    \tfrac{\epsilon}2|x|^2`.
    """
    n, me, mi = p.H.shape[0], p.A.shape[0], p.C.shape[0]
    two = np.flatnonzero((p.lb > -INF / 2) & (p.ub < INF / 2))
    mb = len(two)
    N = n + me + mi + mb
    H = np.eye(N)
    H[:n, :n] *= eps
    g = np.zeros(N)
    A = np.hstack((p.A, np.eye(me), np.zeros((me, mi + mb))))
    C = np.zeros((mi + mb, N))
    C[:mi, :n] = p.C
    C[:mi, n + me:n + me + mi] = np.eye(mi)
    C[mi + np.arange(mb), two] = 1.0
    C[mi:, n + me + mi:] = np.eye(mb)
    l = np.concatenate((p.l, p.lb[two]))
    u = np.concatenate((p.u, p.ub[two]))
    lb = np.full(N, -INF)
    ub = np.full(N, INF)
    lb[:n] = np.where(np.isin(np.arange(n), two), -INF, p.lb)
    ub[:n] = np.where(np.isin(np.arange(n), two), INF, p.ub)
    sl = {"x": slice(0, n), "e": slice(n, n + me), "tin": slice(n + me, n + me + mi),
          "tbox": slice(n + me + mi, N), "box_idx": two}
    return QPProblem(H, g, A, np.array(p.b, dtype=float), C, l, u, lb, ub), sl


def elastic_equilibrium(H: np.ndarray, g: np.ndarray, A: np.ndarray, C: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                        Y: np.ndarray, rho: float) -> tuple[np.ndarray, ...]:
    """The step QP's data with an elastic equilibrium (:class:`handplan.step.joint_qp.StepQP`'s ``elastic_rho``
    ``= rho > 0``): twelve slack columns on the first six (equilibrium) rows of ``A``, an L1 cost ``rho``."""
    nx = H.shape[0]
    # Elastic equilibrium: A_eq x + e+ - e- = w, e+-  >= 0, cost rho 1'(e+ + e-). Mode
    # assignments whose forces cannot balance the object are then feasible QPs with e != 0,
    # instead of infeasible QPs that ProxSuite misjudges or takes max_iter to reject.
    ne = 12
    Z = np.zeros((A.shape[0], ne))
    Z[:6, :6] = np.eye(6)
    Z[:6, 6:] = -np.eye(6)
    A = np.hstack((A, Z))
    C = np.hstack((C, np.zeros((C.shape[0], ne))))
    H2 = np.zeros((nx + ne, nx + ne))
    H2[:nx, :nx] = H
    H2[nx:, nx:] = 1e-4 * np.eye(ne)  # strictly convex for active-set solvers; e = 0 when feasible
    H = H2
    # The L1 penalty is exact when it exceeds the equilibrium multipliers, which scale with the
    # objective's curvature and gradient (|qddot|^2 carries 1/dt^2): scale it with them.
    g = np.concatenate((g, np.full(ne, rho)))
    lb = np.concatenate((lb, np.zeros(ne)))
    ub = np.concatenate((ub, np.full(ne, INF)))
    Y = np.hstack((Y, np.zeros((Y.shape[0], ne))))
    return H, g, A, C, lb, ub, Y
