# Size, a deliberate exception (issue 13: no function over 60 lines of code): solve_active_set stays one
# function. The compiled kernel handplan.step._kernels._active_set mirrors it line for line (the same
# updates, tests and tolerances in the same order); split, the two would no longer read side by side,
# and this solver is the kernel's reference and its fallback.
r"""A verified active-set solve of small dense QPs: the step core's exact shortcut.

The QPs of the step are small (at most a few dozen variables) and change little from one step to the
next, so the set of constraints active at the optimum usually stays the same. Given a guess of that
*working set* ``W`` (which inequality rows and variable bounds hold with equality, and at which side),
the QP

.. math::
    \min_x \tfrac12 x^T H x + g^T x \quad\text{s.t.}\quad Ax = b,\quad l \le Cx \le u,\quad
    l_b \le x \le u_b

reduces to one linear (KKT) system: the variables at an active bound are fixed, and

.. math::
    \begin{pmatrix} H_{ff} & E^T \\ E & 0 \end{pmatrix}
    \begin{pmatrix} x_f \\ \lambda \end{pmatrix} = \begin{pmatrix} -g_f \\ e \end{pmatrix},
    \qquad E = \begin{pmatrix} A \\ C_W \end{pmatrix}_{\cdot f},

so that :math:`Hx + g + E^T\lambda + z = 0` (``z`` the multipliers of the fixed variables). The
solution is **accepted only when it satisfies the KKT conditions of the whole QP**: every inactive row
and bound holds (primal feasibility, ``primal_tol``), every active inequality's multiplier has the sign
that makes it a minimum (``lambda <= 0`` at a lower side, ``>= 0`` at an upper side, within
``dual_tol``), and the linear system was solved to ``kkt_tol``. A convex QP whose KKT conditions hold
is solved exactly: acceptance is a certificate, not a heuristic. When the guess is wrong, the working
set is updated (the most violated constraint added, or the most wrong-signed multiplier dropped) a few
times; when that does not verify, the caller falls back to a full solver (:mod:`handplan.step.backends`).

The KKT matrix is solved by LU (``numpy.linalg.solve``). When it is singular or ill-conditioned (nearly
dependent active rows), the solve is regularised (:math:`-\delta I` on the multiplier block) and refined
against the unregularised system, so a linear-algebra failure is a rejected guess, never an exception.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from handplan.exceptions import HandplanError

#: Stands for an absent bound (as in :mod:`handplan.step.backends`).
INF = 1e20
_BIG = INF / 2


class ActiveSetResult(NamedTuple):
    """Outcome of :func:`solve_active_set`.

    Attributes:
        x: The solution (``None`` when not verified).
        verified: Whether the KKT conditions of the whole QP hold at ``x``.
        rows: Working set of the inequality rows (``-1`` lower side, ``+1`` upper side, ``0`` inactive).
        bounds: Working set of the variable bounds (same coding).
        y: Multipliers of the equality rows (``Hx + g + A^T y + C^T z + z_b = 0``).
        z: Multipliers of the inequality rows (zero for inactive rows).
        zb: Multipliers of the variable bounds.
        iterations: Linear solves done.
    """

    x: np.ndarray | None
    verified: bool
    rows: np.ndarray
    bounds: np.ndarray
    y: np.ndarray | None
    z: np.ndarray | None
    zb: np.ndarray | None
    iterations: int


def _kkt(K: np.ndarray, rhs: np.ndarray, nf: int, tol: float) -> np.ndarray | None:
    """Solve ``K s = rhs``; regularised and refined when ``K`` is singular or ill-conditioned."""
    # backward error: the residual against |K| |s| + |rhs| (large multipliers of nearly dependent rows
    # are legitimate; LU is backward stable)
    kmax = float(np.max(np.abs(K), initial=0.0))
    rmax = max(1.0, float(np.max(np.abs(rhs), initial=0.0)))

    def ok(s: np.ndarray, factor: float = 1.0) -> bool:
        # stationarity rows against |K| |s| (large multipliers of nearly dependent rows are legitimate);
        # the constraint rows against |K| |x| only: an inconsistent system is not accepted
        if not np.all(np.isfinite(s)):
            return False
        r = np.abs(K @ s - rhs)
        top = rmax + kmax * float(np.max(np.abs(s), initial=0.0))
        bottom = rmax + kmax * float(np.max(np.abs(s[:nf]), initial=0.0))
        return (float(np.max(r[:nf], initial=0.0)) <= factor * tol * top
                and float(np.max(r[nf:], initial=0.0)) <= factor * tol * bottom)

    try:
        s = np.linalg.solve(K, rhs)
        if ok(s):
            return s
        # ill-conditioned (condition up to ~1e13 on nearly dependent rows): LU with iterative refinement
        import warnings

        import scipy.linalg

        with np.errstate(all="ignore"), warnings.catch_warnings():
            # a singular pivot is an expected outcome here (judged by ok() below), not a user's concern
            warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
            lu = scipy.linalg.lu_factor(K, check_finite=False)
            for _ in range(3):
                s = s + scipy.linalg.lu_solve(lu, rhs - K @ s, check_finite=False)
                if ok(s):
                    return s
    except (np.linalg.LinAlgError, ValueError):
        pass
    # dependent rows: primal-dual regularisation, then iterative refinement on the exact system
    Kr = K.copy()
    m = K.shape[0] - nf
    delta = 1e-10 * max(1.0, float(np.max(np.abs(K))))
    Kr[nf:, nf:] -= delta * np.eye(m)
    Kr[:nf, :nf] += 1e-14 * max(1.0, float(np.max(np.abs(K[:nf, :nf]), initial=0.0))) * np.eye(nf)
    try:
        s = np.linalg.solve(Kr, rhs)
        for _ in range(4):
            if ok(s):
                break
            s = s + np.linalg.solve(Kr, rhs - K @ s)
    except np.linalg.LinAlgError:
        return None
    # an inconsistent system (e.g. more independent active rows than free variables) has no solution
    return s if ok(s, 10.0) else None


def most_violated(value: np.ndarray, lower: np.ndarray, upper: np.ndarray, mask: np.ndarray
                  ) -> tuple[float, int, int]:
    """The largest violation of ``lower <= value <= upper`` over the entries in ``mask`` (absent bounds,
    ``+-1e20``, never violated): ``(violation, index, side)`` with ``side`` -1 (lower) or +1 (upper);
    ``(-inf, -1, 0)`` when nothing is in ``mask``."""
    if not len(value):
        return -np.inf, -1, 0
    vl = np.where(mask & (lower > -_BIG), lower - value, -np.inf)
    vu = np.where(mask & (upper < _BIG), value - upper, -np.inf)
    jl, ju = int(np.argmax(vl)), int(np.argmax(vu))
    if vu[ju] > vl[jl]:
        return float(vu[ju]), ju, 1
    return float(vl[jl]), jl, -1


def independent_rows(E: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Indices of a maximal set of linearly independent rows of ``E`` (QR with column pivoting of
    :math:`E^T`; a row is dependent when its pivot is below ``tol`` times the largest).

    Nearly dependent equality rows (pure rolling on the paper's hand has rank 9 of 12; the Allegro hand's
    finger blocks have condition ~1e6) make the KKT matrix singular to rounding; eliminating them first
    keeps it well conditioned, and the dropped rows are then checked, not assumed, to hold."""
    import scipy.linalg

    m = E.shape[0]
    if m <= 1 or E.shape[1] == 0:
        return np.arange(m) if E.shape[1] else np.zeros(0, dtype=int)
    _, R, piv = scipy.linalg.qr(E.T, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    if len(d) == 0 or d[0] == 0:
        return np.zeros(0, dtype=int)
    rank = int(np.sum(d > tol * d[0]))
    return np.sort(piv[:rank])


def _kkt_eliminating(H: np.ndarray, g: np.ndarray, E: np.ndarray, e: np.ndarray, tol: float,
                     always: bool = False) -> tuple[np.ndarray | None, np.ndarray]:
    """The KKT system of ``min 1/2 x'Hx + g'x, Ex = e``: ``(x, lambda)`` stacked, or ``None``; and the rows
    kept. With ``always``, the dependent rows are eliminated first (:func:`independent_rows`; their
    multipliers zero); otherwise every row is tried first, and the elimination follows only when that fails
    or its multipliers are huge (rows dependent to rounding)."""
    n, m = H.shape[0], E.shape[0]
    if always and m > 1:
        keep = independent_rows(E)
        Er = E[keep]
        K = np.zeros((n + len(keep), n + len(keep)))
        K[:n, :n] = H
        K[:n, n:] = Er.T
        K[n:, :n] = Er
        s = _kkt(K, np.concatenate((-g, e[keep])), n, tol)
        if s is None:
            return None, keep
        lam = np.zeros(m)
        lam[keep] = s[n:]
        return np.concatenate((s[:n], lam)), keep

    def solve(rows: np.ndarray) -> np.ndarray | None:
        Er = E[rows]
        mr = Er.shape[0]
        K = np.zeros((n + mr, n + mr))
        K[:n, :n] = H
        K[:n, n:] = Er.T
        K[n:, :n] = Er
        return _kkt(K, np.concatenate((-g, e[rows])), n, tol)

    every = np.arange(m)
    s = solve(every)
    big = 1e8 * (1.0 + float(np.max(np.abs(g), initial=0.0)) + float(np.max(np.abs(e), initial=0.0)))
    if s is not None and (m == 0 or float(np.max(np.abs(s[n:]))) <= big):
        return s, every
    keep = independent_rows(E)
    if len(keep) == m and s is not None:
        return s, every
    s2 = solve(keep)
    if s2 is None:
        return None, keep
    lam = np.zeros(m)
    lam[keep] = s2[n:]
    return np.concatenate((s2[:n], lam)), keep


def solve_active_set(H: np.ndarray, g: np.ndarray, A: np.ndarray, b: np.ndarray, C: np.ndarray, l: np.ndarray,
                     u: np.ndarray, lb: np.ndarray, ub: np.ndarray, rows: np.ndarray | None = None,
                     bounds: np.ndarray | None = None, max_changes: int = 8, primal_tol: float = 1e-9,
                     dual_tol: float = 1e-9, kkt_tol: float = 1e-10) -> ActiveSetResult:
    """Solve a QP from a working-set guess, verified by the KKT conditions (see the module docstring).

    Args:
        H, g, A, b, C, l, u, lb, ub: The QP (``+-1e20`` for an absent bound).
        rows: Working-set guess of the inequality rows (``-1``, ``0``, ``+1`` each); default none active.
        bounds: Working-set guess of the variable bounds; default none active.
        max_changes: How many working-set updates to try before giving up (unverified).
        primal_tol: Largest accepted violation of a row or bound (rows are expected unit-norm).
        dual_tol: Largest accepted wrong-signed multiplier, relative to the objective's gradient scale.
        kkt_tol: Accuracy of the linear solve.

    Returns:
        An :class:`ActiveSetResult`; ``verified`` says whether ``x`` solves the QP.
    """
    n, me, mi = H.shape[0], A.shape[0], C.shape[0]
    # the objective scaled to unit curvature (the solution is unchanged; the multipliers are scaled back):
    # the KKT matrix is then balanced whatever the objective's units (|q''|^2 carries 1/dt^2)
    hs = float(np.max(np.abs(H), initial=0.0))
    hs = hs if hs > 0 else 1.0
    if hs != 1.0:
        res = solve_active_set(H / hs, g / hs, A, b, C, l, u, lb, ub, rows, bounds, max_changes, primal_tol,
                               dual_tol, kkt_tol)
        if res.verified:
            if not (res.y is not None and res.z is not None and res.zb is not None):  # set when verified
                raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                    "(set when verified)")
            return res._replace(y=res.y * hs, z=res.z * hs, zb=res.zb * hs)
        return res
    wc = np.zeros(mi, dtype=np.int8) if rows is None else np.array(rows, dtype=np.int8)
    wb = np.zeros(n, dtype=np.int8) if bounds is None else np.array(bounds, dtype=np.int8)
    # a guess that names an absent bound is corrected (stale working sets across steps)
    wc[(wc < 0) & (l <= -_BIG)] = 0
    wc[(wc > 0) & (u >= _BIG)] = 0
    wb[(wb < 0) & (lb <= -_BIG)] = 0
    wb[(wb > 0) & (ub >= _BIG)] = 0
    restarted = rows is None and bounds is None
    fast = _compiled_active_set(H, g, A, b, C, l, u, lb, ub, wc, wb, restarted, max_changes, primal_tol,
                                dual_tol)
    if fast is not None:
        return fast
    gscale = max(1.0, float(np.max(np.abs(g), initial=0.0)))
    its = 0
    for _ in range(max_changes + 1):
        its += 1
        free = wb == 0
        fixed = ~free
        x = np.zeros(n)
        x[wb < 0] = lb[wb < 0]
        x[wb > 0] = ub[wb > 0]
        if mi and fixed.any():
            # a row none of whose variables is free is implied by (or contradicts) the fixed bounds
            dead = (wc != 0) & ~np.any(C[:, free] != 0, axis=1)
            wc[dead] = 0
        act = np.flatnonzero(wc)
        E = np.vstack((A, C[act])) if len(act) else A
        e = np.concatenate((b, np.where(wc[act] < 0, l[act], u[act]))) if len(act) else b
        if fixed.any():
            e = e - E[:, fixed] @ x[fixed]
            gf = g[free] + H[np.ix_(free, fixed)] @ x[fixed]
        else:
            gf = g
        Ef_all, e_all = E[:, free], e
        nf = int(free.sum())
        Hff = H[np.ix_(free, free)] if fixed.any() else H
        # dependent rows always eliminated here: the kinematic rows of pure rolling are dependent to
        # rounding (rank 9 of 12 on the paper's hand), which LU alone solves inaccurately
        s, keep = _kkt_eliminating(Hff, gf, Ef_all, e_all, kkt_tol, always=True)
        if s is not None and len(e_all) and np.max(np.abs(Ef_all @ s[:nf] - e_all)) > \
                primal_tol * max(1.0, float(np.max(np.abs(e_all)))):
            s = None  # the equalities are not met (inconsistent rows): not a solution
        if s is None:
            if restarted:
                break
            # the guess over-constrains the QP: start again from an empty working set
            wc[:] = 0
            wb[:] = 0
            restarted = True
            continue
        x[free] = s[:nf]
        lam = s[nf:]
        # primal feasibility of what is not in the working set
        worst, kind, idx, side = primal_tol, 0, -1, 0
        if mi:
            v, j, sd = most_violated(C @ x, l, u, wc == 0)
            if v > worst:
                worst, kind, idx, side = v, 1, j, sd
        if n:
            v, j, sd = most_violated(x, lb, ub, free)
            if v > worst:
                worst, kind, idx, side = v, 2, j, sd
        y = lam[:me]
        z = np.zeros(mi)
        z[act] = lam[me:]
        grad = H @ x + g + A.T @ y + (C.T @ z if mi else 0.0)
        zb = np.where(fixed, -grad, 0.0)
        if kind:
            if kind == 1:
                if not np.any(C[idx, free] != 0):
                    break  # a violated row of fixed variables: this working set cannot be repaired here
                wc[idx] = side
            else:
                wb[idx] = side
            continue
        # dual feasibility: the multipliers of the active inequalities have the right sign
        dtol = dual_tol * max(gscale, float(np.max(np.abs(grad - zb), initial=0.0)))
        wrong_c = -z * wc  # > 0: wrong sign
        wrong_b = -zb * wb
        jc = int(np.argmax(wrong_c)) if mi else -1
        jb = int(np.argmax(wrong_b)) if n else -1
        wcv = wrong_c[jc] if mi else -np.inf
        wbv = wrong_b[jb] if n else -np.inf
        if max(wcv, wbv) > dtol:
            if wcv >= wbv:
                wc[jc] = 0
            else:
                wb[jb] = 0
            continue
        # stationarity of the free variables (the linear solve's accuracy), relative to the gradient's terms
        hscale = max(gscale, float(np.max(np.abs(H @ x), initial=0.0)))
        if np.max(np.abs(grad[free]), initial=0.0) > 1e-7 * hscale:
            break
        return ActiveSetResult(x, True, wc, wb, y, z, zb, its)
    return ActiveSetResult(None, False, wc, wb, None, None, None, its)


def _compiled_active_set(H: np.ndarray, g: np.ndarray, A: np.ndarray, b: np.ndarray, C: np.ndarray, l: np.ndarray,
                         u: np.ndarray, lb: np.ndarray, ub: np.ndarray, wc: np.ndarray, wb: np.ndarray,
                         restarted: bool, max_changes: int, primal_tol: float,
                         dual_tol: float) -> ActiveSetResult | None:
    """The iteration compiled (:mod:`handplan.step._kernels`): its result, or ``None`` when Numba is absent or the
    kernel bails (a KKT system that needs the regularised solve below); ``wc``, ``wb`` are then unchanged."""
    from handplan.step import _kernels

    kern = _kernels.get("active_set")
    if kern is None:
        return None
    f = np.ascontiguousarray
    n = H.shape[0]
    wc2, wb2 = wc.astype(np.int64), wb.astype(np.int64)
    status, x, y, z, zb, its = kern(f(H, dtype=float), f(g, dtype=float), f(A, dtype=float).reshape(-1, n),
                                    f(b, dtype=float), f(C, dtype=float).reshape(-1, n), f(l, dtype=float),
                                    f(u, dtype=float), f(lb, dtype=float), f(ub, dtype=float), wc2, wb2,
                                    restarted, max_changes, primal_tol, dual_tol)
    if status == _kernels.BAIL:
        return None
    wc8, wb8 = wc2.astype(np.int8), wb2.astype(np.int8)
    if status == _kernels.VERIFIED:
        return ActiveSetResult(x, True, wc8, wb8, y, z, zb, int(its))
    return ActiveSetResult(None, False, wc8, wb8, None, None, None, int(its))


def working_set_of(x: np.ndarray, C: np.ndarray, l: np.ndarray, u: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                   tol: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
    """The working set of a point (rows and bounds met with equality within ``tol``), e.g. of another
    solver's solution, to start :func:`solve_active_set` from."""
    wc = np.zeros(C.shape[0], dtype=np.int8)
    if C.shape[0]:
        Cx = C @ x
        wc[(l > -_BIG) & (Cx - l <= tol)] = -1
        wc[(u < _BIG) & (u - Cx <= tol)] = 1
    wb = np.zeros(x.shape[0], dtype=np.int8)
    wb[(lb > -_BIG) & (x - lb <= tol)] = -1
    wb[(ub < _BIG) & (ub - x <= tol)] = 1
    return wc, wb
