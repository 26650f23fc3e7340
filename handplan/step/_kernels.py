# Size, a deliberate exception (issue 13: no function over 60 lines of code, no module over 500 lines): this
# module (about 1,700 lines) and its long kernels (_force_faces, _active_set, _dual_shift, _nnls, _search) stay
# whole.
# The compiled loops mirror handplan.step.force_qp.solve_force_qp and handplan.step.active_set.solve_active_set
# line for line, so that the Python solvers stay their reference and their fallback (a kernel that bails hands
# the same guess to them) and a change to one is checked against the other by reading them side by side;
# Numba also compiles one long function faster than many small ones (each a compilation unit of its own).
r"""Compiled kernels of the step core's hot loops (Numba).

The step core solves some forty small force QPs and a dozen kinematic QPs a step (:mod:`handplan.step.split`).
Each is a few KKT solves of at most ~30 unknowns, so in Python the interpreter, not the arithmetic, sets
the cost (about 0.4 ms a force QP). The kernels here run the *common path* of those solvers compiled:

- ``force_faces``: the face iteration of :func:`handplan.step.force_qp.solve_force_qp` (same face
  updates, same acceptance tests), and ``force_part`` around it: the cached Farkas vector re-checked
  first, and a new one sought by non-negative least squares (Lawson-Hanson) when the faces do not verify;
  then, for a part still undecided, the dual active-set method of Goldfarb and Idnani on the
  equilibrium's null space (:func:`_force_dual`, which has no Python twin: its answer is checked by the
  KKT conditions, and what it does not verify goes to the Python fallbacks, DAQP and the phase-1 QP);
- ``active_set``: the working-set iteration of :func:`handplan.step.active_set.solve_active_set` (the
  kinematic QP), and ``kin_shortcut``, the whole kinematic part of an assignment around it (its slip
  columns, value and slip-angle gradient);
- ``eq_residual`` and ``project``: the equilibrium's residual over the slip angles and the Gauss-Newton
  projection onto its manifold (:meth:`handplan.step.split.SplitStep.equilibrium_residual`,
  :meth:`handplan.step.selection.ModeSelector._project`);
- ``search``: the whole slip-direction search of one loaded-sliding assignment
  (:meth:`handplan.step.selection.ModeSelector._directions`: starts, scan, Newton, on the manifold or
  not), each evaluation by ``force_part`` and ``kin_shortcut`` in :func:`_eval_point`; it stops for the
  Python search at the first evaluation that needs a Python fallback (:mod:`handplan.step.split_search`);
- the KKT solves under them: LU with partial pivoting and iterative refinement, which never raises (a
  zero pivot is reported, not thrown), and the rank-revealing row elimination of
  :func:`handplan.step.active_set.independent_rows`.

A kernel returns :data:`BAIL` whenever the Python solver would take one of its rare branches (a KKT
system that LU does not solve to the backward-error test, nearly dependent rows to eliminate, a face
that over-constrains the equilibrium): the Python solver then runs from the same guess, so the compiled
path changes the speed, never the answer, but for rounding (``search`` sums values and gradients in its
loops' order, not BLAS's). A verified answer is verified by the same KKT conditions either way.

Numba is imported lazily and optional: without it (``HANDPLAN_NO_NUMBA=1``, or not installed) the pure
Python solvers run. Kernels are compiled on first use and cached on disk (``cache=True``); the first
compilation is announced through :data:`handplan.progress.on_compile`.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numpy as np

#: Outcomes of a kernel.
VERIFIED, UNVERIFIED, BAIL, INFEASIBLE = 1, 0, 2, 3

# face kinds, as in handplan.step.force_qp
_INTERIOR, _FACET, _EDGE, _APEX, _ON, _OFF = 0, 1, 2, 3, 4, 5
_BIG = 0.5e20
_INF = 1e20  # handplan.step.active_set.INF: no bound


def _mv(A, x):
    """``A @ x`` (small dense; loops compile faster than Numba's BLAS bindings)."""
    m, n = A.shape
    out = np.zeros(m)
    for i in range(m):
        acc = 0.0
        for j in range(n):
            acc += A[i, j] * x[j]
        out[i] = acc
    return out


def _mtv(A, x):
    """``A.T @ x``."""
    m, n = A.shape
    out = np.zeros(n)
    for i in range(m):
        xi = x[i]
        if xi != 0.0:
            for j in range(n):
                out[j] += A[i, j] * xi
    return out


def _mm(A, B):
    """``A @ B``."""
    m, n = A.shape
    p = B.shape[1]
    out = np.zeros((m, p))
    for i in range(m):
        for k in range(n):
            a = A[i, k]
            if a != 0.0:
                for j in range(p):
                    out[i, j] += a * B[k, j]
    return out


def _mtm(A, B):
    """``A.T @ B``."""
    m, n = A.shape
    p = B.shape[1]
    out = np.zeros((n, p))
    for k in range(m):
        for i in range(n):
            a = A[k, i]
            if a != 0.0:
                for j in range(p):
                    out[i, j] += a * B[k, j]
    return out


def _norm(x):
    acc = 0.0
    for i in range(x.shape[0]):
        acc += x[i] * x[i]
    return np.sqrt(acc)


def _sub(a, b):
    """``a - b`` (1-D)."""
    out = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        out[i] = a[i] - b[i]
    return out


def _axpy(y, t, x):
    """``y += t x`` in place (1-D)."""
    for i in range(y.shape[0]):
        y[i] += t * x[i]


def _lu_factor(K):
    """LU with partial pivoting of ``K``: ``(LU, perm, ok)``; ``ok`` false on a zero pivot."""
    n = K.shape[0]
    A = K.copy()
    perm = np.arange(n)
    for c in range(n):
        p = c
        best = abs(A[c, c])
        for r in range(c + 1, n):
            v = abs(A[r, c])
            if v > best:
                best = v
                p = r
        if best == 0.0:
            return A, perm, False
        if p != c:
            for j in range(n):
                t = A[c, j]
                A[c, j] = A[p, j]
                A[p, j] = t
            t2 = perm[c]
            perm[c] = perm[p]
            perm[p] = t2
        piv = A[c, c]
        for r in range(c + 1, n):
            f = A[r, c] / piv
            A[r, c] = f
            if f != 0.0:
                for j in range(c + 1, n):
                    A[r, j] -= f * A[c, j]
    return A, perm, True


def _lu_apply(A, perm, rhs):
    """Solve with the factors of :func:`_lu_factor`."""
    n = A.shape[0]
    x = np.empty(n)
    for i in range(n):
        acc = rhs[perm[i]]
        for j in range(i):
            acc -= A[i, j] * x[j]
        x[i] = acc
    for i in range(n - 1, -1, -1):
        acc = x[i]
        for j in range(i + 1, n):
            acc -= A[i, j] * x[j]
        x[i] = acc / A[i, i]
    return x


def _kkt(K, rhs, nf, tol):
    """``K s = rhs`` by LU with up to three steps of iterative refinement, accepted by the backward-error
    test of :func:`handplan.step.active_set._kkt`: ``(s, ok)``. (The regularised solve that the Python code
    tries next is left to it: not ok means bail.)"""
    A, perm, good = _lu_factor(K)
    if not good:
        return rhs, False
    s = _lu_apply(A, perm, rhs)
    for r in range(s.shape[0]):
        if not np.isfinite(s[r]):
            return s, False
    if _kkt_ok(K, s, rhs, nf, tol):
        return s, True
    for _ in range(3):
        _axpy(s, 1.0, _lu_apply(A, perm, _sub(rhs, _mv(K, s))))
        if _kkt_ok(K, s, rhs, nf, tol):
            return s, True
    return s, False


def _independent_rows(E, tol):
    """A maximal set of independent rows of ``E`` (sorted), as :func:`handplan.step.active_set.independent_rows`
    (Gram-Schmidt with pivoting on the rows: the pivots are QR's diagonal with column pivoting of E^T)."""
    m, n = E.shape
    Q = E.copy()
    norms = np.empty(m)
    for i in range(m):
        norms[i] = _norm(Q[i])
    used = np.zeros(m, dtype=np.bool_)
    nc = 0
    d0 = 0.0
    for step in range(min(m, n)):
        p = -1
        best = -1.0
        for i in range(m):
            if not used[i] and norms[i] > best:
                best = norms[i]
                p = i
        if p < 0:
            break
        if step == 0:
            d0 = best
            if d0 == 0.0:
                break
        if best <= tol * d0:
            break
        used[p] = True
        nc += 1
        for i in range(m):
            if not used[i]:
                c = 0.0
                for j in range(n):
                    c += Q[p, j] * Q[i, j]
                c /= best * best
                for j in range(n):
                    Q[i, j] -= c * Q[p, j]
                norms[i] = _norm(Q[i])
    out = np.empty(nc, dtype=np.int64)
    a = 0
    for i in range(m):
        if used[i]:
            out[a] = i
            a += 1
    return out


def _kkt_rows(H, g, E, e, rows):
    n = H.shape[0]
    mr = rows.shape[0]
    K = np.zeros((n + mr, n + mr))
    rhs = np.empty(n + mr)
    for i in range(n):
        for j in range(n):
            K[i, j] = H[i, j]
        rhs[i] = -g[i]
    for a in range(mr):
        r = rows[a]
        for j in range(n):
            K[n + a, j] = E[r, j]
            K[j, n + a] = E[r, j]
        rhs[n + a] = e[r]
    return _kkt(K, rhs, n, 1e-10)


def _kkt_eliminating(H, g, E, e, always):
    """:func:`handplan.step.active_set._kkt_eliminating` (``tol`` 1e-10): ``(x and multipliers, ok, rows kept)``."""
    n = H.shape[0]
    m = E.shape[0]
    full = np.zeros(n + m)
    if always and m > 1:
        keep = _independent_rows(E, 1e-9)
        s, good = _kkt_rows(H, g, E, e, keep)
        if not good:
            return full, False, keep.shape[0]
        for i in range(n):
            full[i] = s[i]
        for a in range(keep.shape[0]):
            full[n + keep[a]] = s[n + a]
        return full, True, keep.shape[0]
    every = np.arange(m)
    s, good = _kkt_rows(H, g, E, e, every)
    gmax = 0.0
    for i in range(n):
        if abs(g[i]) > gmax:
            gmax = abs(g[i])
    emax = 0.0
    for i in range(m):
        if abs(e[i]) > emax:
            emax = abs(e[i])
    big = 1e8 * (1.0 + gmax + emax)
    if good:
        lmax = 0.0
        for i in range(n, n + m):
            if abs(s[i]) > lmax:
                lmax = abs(s[i])
        if m == 0 or lmax <= big:
            return s, True, m
    keep = _independent_rows(E, 1e-9) if m > 1 else every
    if keep.shape[0] == m and good:
        return s, True, m
    s2, good2 = _kkt_rows(H, g, E, e, keep)
    if not good2:
        return full, False, keep.shape[0]
    for i in range(n):
        full[i] = s2[i]
    for a in range(keep.shape[0]):
        full[n + keep[a]] = s2[n + a]
    return full, True, keep.shape[0]


def _dual_shift(E, W, C, act, fk, pk, Gin, Gout, rays, r, zr, wc, dtol):
    """:func:`handplan.step.force_qp._dual_shift` for a one-dimensional null space (an interval):
    ``(status, dy, dz, dr)`` with status 1 shifted, 0 no shift meets the conditions, 2 bail (a larger
    null space: the Python code's LP)."""
    mi = zr.shape[0]
    k = pk.shape[0]
    dy = np.zeros(6)
    dz = np.zeros(mi)
    dr = np.zeros(3 * k)
    U, sv, _ = np.linalg.svd(E)
    top = sv[0] if sv.shape[0] else 0.0
    rank = 0
    for i in range(sv.shape[0]):
        if sv[i] > 1e-9 * max(top, 1e-300):
            rank += 1
    d = E.shape[0] - rank
    if d == 0:
        return 0, dy, dz, dr
    if d > 1:
        return 2, dy, dz, dr
    nl = U[:, rank].copy()
    M = _mtv(W, nl[:6])
    nact = act.shape[0]
    for a in range(nact):
        _axpy(M, nl[6 + a], C[act[a]])
    # rows a t >= c
    nrows = 0
    for i in range(k):
        if pk[i] != 0:
            nrows += (Gin if pk[i] == 1 else Gout).shape[1]
        elif fk[i] == _OFF:
            nrows += 1
    nrows += nact
    if nrows == 0:
        return 0, dy, dz, dr
    av = np.empty(nrows)
    cv = np.empty(nrows)
    q = 0
    for i in range(k):
        if pk[i] != 0:
            G = Gin if pk[i] == 1 else Gout
            for f in range(G.shape[1]):
                av[q] = G[0, f] * M[3 * i] + G[1, f] * M[3 * i + 1] + G[2, f] * M[3 * i + 2]
                cv[q] = -(G[0, f] * r[3 * i] + G[1, f] * r[3 * i + 1] + G[2, f] * r[3 * i + 2]) - dtol
                q += 1
        elif fk[i] == _OFF:
            av[q] = rays[i, 0] * M[3 * i] + rays[i, 1] * M[3 * i + 1] + rays[i, 2] * M[3 * i + 2]
            cv[q] = -(rays[i, 0] * r[3 * i] + rays[i, 1] * r[3 * i + 1] + rays[i, 2] * r[3 * i + 2]) - dtol
            q += 1
    for a in range(nact):
        sg = float(wc[act[a]])
        av[q] = sg * nl[6 + a]
        cv[q] = -sg * zr[act[a]] - dtol
        q += 1
    scale = 1e-300
    for i in range(nrows):
        if abs(av[i]) > scale:
            scale = abs(av[i])
    lo = -np.inf
    hi = np.inf
    for i in range(nrows):
        if av[i] > 1e-12 * scale:
            lo = max(lo, cv[i] / av[i])
        elif av[i] < -1e-12 * scale:
            hi = min(hi, cv[i] / av[i])
        elif cv[i] > 0:
            return 0, dy, dz, dr
    if lo > hi:
        return 0, dy, dz, dr
    if lo <= 0.0 <= hi:
        t = 0.0
    elif np.isfinite(lo):
        t = lo
    else:
        t = hi
    for a in range(6):
        dy[a] = nl[a] * t
    for a in range(nact):
        dz[act[a]] = nl[6 + a] * t
    for a in range(3 * k):
        dr[a] = M[a] * t
    return 1, dy, dz, dr


def _kkt_ok(K, s, rhs, nf, tol):
    """The backward-error acceptance of :func:`handplan.step.active_set._kkt` (the same test)."""
    n = K.shape[0]
    kmax = 0.0
    for i in range(n):
        for j in range(n):
            v = abs(K[i, j])
            if v > kmax:
                kmax = v
    rmax = 1.0
    smax = 0.0
    sfmax = 0.0
    for i in range(n):
        if abs(rhs[i]) > rmax:
            rmax = abs(rhs[i])
        if abs(s[i]) > smax:
            smax = abs(s[i])
        if i < nf and abs(s[i]) > sfmax:
            sfmax = abs(s[i])
    top = rmax + kmax * smax
    bottom = rmax + kmax * sfmax
    r = _sub(_mv(K, s), rhs)
    for i in range(n):
        if i < nf:
            if abs(r[i]) > tol * top:
                return False
        elif abs(r[i]) > tol * bottom:
            return False
    return True


def _face_size(kind):
    if kind == _INTERIOR:
        return 3
    if kind == _FACET:
        return 2
    if kind == _EDGE or kind == _ON:
        return 1
    return 0


def _sector(F0, F1, F2, N):
    if F2 <= 0:
        return _APEX, 0
    phi = np.arctan2(F1, F0)
    if phi < 0:
        phi += 2 * np.pi
    j = int(phi // (2 * np.pi / N)) % N
    return _FACET, j


def _onto(kind, f, j, N):
    if kind == _INTERIOR:
        return _FACET, j
    if kind == _FACET:
        if j == (f + 1) % N:
            return _EDGE, (f + 1) % N
        if j == (f - 1 + N) % N:
            return _EDGE, f
        if (j - f + N) % N <= N // 2:
            return _EDGE, (f + 1) % N
        return _EDGE, f
    return _APEX, 0


def _release(kind, f, j, N):
    if kind == _APEX:
        return _EDGE, j
    if kind == _EDGE:
        if (j - f + N) % N <= N // 2:
            return _FACET, f
        return _FACET, (f - 1 + N) % N
    return _INTERIOR, 0


def _default_face(pk, isray):
    if pk != 0:
        return _INTERIOR
    if isray:
        return _ON
    return _APEX


def _force_faces(Hf, gf, W, w, pk, Gin, Nin, Gout, Nout, rays, isray, C, l, u, fk, fj, wc, restarted,
                 max_changes, primal_tol, dual_tol):
    """The face iteration of :func:`handplan.step.force_qp.solve_force_qp` (``Hf`` already at unit curvature).

    Args:
        pk: Per contact 1 (inscribed pyramid ``Gin``/``Nin``), 2 (circumscribed ``Gout``/``Nout``), 0 none.
        rays, isray: A sliding contact's unit-normal-force direction (k, 3) and whether it has one.
        fk, fj, wc: The faces' kinds and indices and the rows' working set, updated in place.
        restarted: Whether the guess is already the largest faces (no guess given).

    Returns:
        ``(status, F, y, iterations)`` with status :data:`VERIFIED`, :data:`UNVERIFIED` (the iteration cap,
        or a case where the Python solver gives up too), :data:`INFEASIBLE` (the equilibrium inconsistent
        on the largest faces) or :data:`BAIL` (``iterations`` then a negative reason code).
    """
    k = pk.shape[0]
    n3 = 3 * k
    mi = C.shape[0]
    gscale = 1.0
    for i in range(n3):
        if abs(gf[i]) > gscale:
            gscale = abs(gf[i])
    for i in range(6):
        if abs(w[i]) > gscale:
            gscale = abs(w[i])
    F = np.zeros(n3)
    y = np.zeros(6)
    its = 0
    alt_i, alt_k, alt_j = -1, 0, 0  # the neighbouring face to try when a smaller one over-constrains
    for _ in range(max_changes + 1):
        its += 1
        nz = 0
        for i in range(k):
            nz += _face_size(fk[i])
        V = np.zeros((n3, nz))
        c0 = 0
        for i in range(k):
            kind = fk[i]
            j = fj[i]
            if kind == _INTERIOR:
                for a in range(3):
                    V[3 * i + a, c0 + a] = 1.0
                c0 += 3
            elif kind == _FACET or kind == _EDGE:
                G = Gin if pk[i] == 1 else Gout
                N = G.shape[1]
                for a in range(3):
                    V[3 * i + a, c0] = G[a, j]
                if kind == _FACET:
                    for a in range(3):
                        V[3 * i + a, c0 + 1] = G[a, (j + 1) % N]
                    c0 += 2
                else:
                    c0 += 1
            elif kind == _ON:
                for a in range(3):
                    V[3 * i + a, c0] = rays[i, a]
                c0 += 1
        Cz = _mm(C, V)
        nact = 0
        for r in range(mi):
            if wc[r] != 0:
                live = False
                for c in range(nz):
                    if Cz[r, c] != 0.0:
                        live = True
                        break
                if live:
                    nact += 1
                else:
                    wc[r] = 0
        act = np.empty(nact, dtype=np.int64)
        a = 0
        for r in range(mi):
            if wc[r] != 0:
                act[a] = r
                a += 1
        m = 6 + nact
        E = np.empty((m, nz))
        WV = _mm(W, V)
        for a in range(6):
            for c in range(nz):
                E[a, c] = WV[a, c]
        e = np.empty(m)
        for a in range(6):
            e[a] = w[a]
        for a in range(nact):
            r = act[a]
            for c in range(nz):
                E[6 + a, c] = Cz[r, c]
            e[6 + a] = l[r] if wc[r] < 0 else u[r]
        Hz = _mtm(V, _mm(Hf, V))
        gz = _mtv(V, gf)
        s, good, nkeep = _kkt_eliminating(Hz, gz, E, e, m > nz)
        if not good:
            return BAIL, F, y, -1  # the Python code's regularised solve may still succeed
        res = _mv(E, s[:nz])
        for i in range(m):
            res[i] -= e[i]
        consistent = True
        for i in range(m):
            if abs(res[i]) > 1e-10 * gscale:
                consistent = False
                break
        if not consistent:
            # the equilibrium is not met to the audit's accuracy on this face
            if alt_i >= 0:
                # the smaller face over-constrains the equilibrium: take the neighbouring face instead
                fk[alt_i] = alt_k
                fj[alt_i] = alt_j
                alt_i = -1
                continue
            if restarted:
                at_default = True
                for i in range(k):
                    if fk[i] != _default_face(pk[i], isray[i]) or fj[i] != 0:
                        at_default = False
                for r in range(mi):
                    if wc[r] != 0:
                        at_default = False
                if at_default:
                    # even the largest faces cannot balance the object: infeasible
                    return INFEASIBLE, F, y, its
                return UNVERIFIED, F, y, its
            # the guess over-constrains the equilibrium: start again from the largest faces
            for i in range(k):
                fk[i] = _default_face(pk[i], isray[i])
                fj[i] = 0
            for r in range(mi):
                wc[r] = 0
            restarted = True
            continue
        alt_i = -1
        F = _mv(V, s[:nz])
        for i in range(6):
            y[i] = s[nz + i]
        zr = np.zeros(mi)
        for a in range(nact):
            zr[act[a]] = s[nz + 6 + a]
        rvec = _mv(Hf, F)
        _axpy(rvec, 1.0, gf)
        _axpy(rvec, 1.0, _mtv(W, y))
        if mi:
            _axpy(rvec, 1.0, _mtv(C, zr))
        fscale = 1.0
        for i in range(n3):
            if abs(F[i]) > fscale:
                fscale = abs(F[i])
        # primal: each force in its set, the inactive bounds met
        worst = primal_tol * fscale
        tag = 0  # 1 facet, 2 off, 3 row
        wi = -1
        wj = 0
        for i in range(k):
            kind = fk[i]
            if pk[i] != 0 and kind != _APEX:
                Nn = Nin if pk[i] == 1 else Nout
                best = -np.inf
                jj = 0
                for f in range(Nn.shape[0]):
                    v = -(Nn[f, 0] * F[3 * i] + Nn[f, 1] * F[3 * i + 1] + Nn[f, 2] * F[3 * i + 2])
                    if v > best:
                        best = v
                        jj = f
                if best > worst:
                    worst = best
                    tag, wi, wj = 1, i, jj
            elif kind == _ON:
                fn = F[3 * i + 2]
                if -fn > worst:
                    worst = -fn
                    tag, wi, wj = 2, i, 0
        if mi:
            CF = _mv(C, F)
            vl_best = -np.inf
            jl = 0
            vu_best = -np.inf
            ju = 0
            for r in range(mi):
                if wc[r] == 0:
                    if l[r] > -_BIG and l[r] - CF[r] > vl_best:
                        vl_best = l[r] - CF[r]
                        jl = r
                    if u[r] < _BIG and CF[r] - u[r] > vu_best:
                        vu_best = CF[r] - u[r]
                        ju = r
            if vu_best > vl_best:
                v, j, side = vu_best, ju, 1
            else:
                v, j, side = vl_best, jl, -1
            if v > worst:
                worst = v
                tag, wi, wj = 3, j, side
        if tag != 0:
            if tag == 3:
                live = False
                for c in range(nz):
                    if Cz[wi, c] != 0.0:
                        live = True
                        break
                if not live:
                    return UNVERIFIED, F, y, its
                wc[wi] = wj
            elif tag == 2:
                fk[wi] = _OFF
                fj[wi] = 0
            elif fk[wi] == _INTERIOR:
                N = Nin.shape[0] if pk[wi] == 1 else Nout.shape[0]
                kk, jj = _sector(F[3 * wi], F[3 * wi + 1], F[3 * wi + 2], N)
                fk[wi] = kk
                fj[wi] = jj
                if kk == _APEX:
                    alt_i, alt_k, alt_j = wi, _FACET, wj
            else:
                N = Nin.shape[0] if pk[wi] == 1 else Nout.shape[0]
                if fk[wi] == _FACET and (wj == (fj[wi] + 1) % N or wj == (fj[wi] - 1 + N) % N):
                    alt_i, alt_k, alt_j = wi, _FACET, wj
                kk, jj = _onto(fk[wi], fj[wi], wj, N)
                fk[wi] = kk
                fj[wi] = jj
            continue
        # dual: the gradient in the dual cone of each face, the active bounds' multipliers of the right sign
        hmax = 0.0
        HF = _mv(Hf, F)
        for i in range(n3):
            if abs(rvec[i]) > hmax:
                hmax = abs(rvec[i])
            if abs(HF[i]) > hmax:
                hmax = abs(HF[i])
        dtol = dual_tol * max(gscale, hmax)
        if nkeep < m:
            # dependent rows: the multipliers are not unique (see handplan.step.force_qp._dual_shift)
            shifted, dy, dz, dr = _dual_shift(E, W, C, act, fk, pk, Gin, Gout, rays, rvec, zr, wc, dtol)
            if shifted == 2:
                return BAIL, F, y, -3
            if shifted == 1:
                _axpy(y, 1.0, dy)
                _axpy(zr, 1.0, dz)
                _axpy(rvec, 1.0, dr)
        worst = dtol
        tag = 0  # 1 release, 2 on, 3 drop
        for i in range(k):
            if pk[i] != 0:
                G = Gin if pk[i] == 1 else Gout
                best = -np.inf
                jj = 0
                for f in range(G.shape[1]):
                    v = -(G[0, f] * rvec[3 * i] + G[1, f] * rvec[3 * i + 1] + G[2, f] * rvec[3 * i + 2])
                    if v > best:
                        best = v
                        jj = f
                if best > worst:
                    worst = best
                    tag, wi, wj = 1, i, jj
            elif fk[i] == _OFF:
                v = -(rays[i, 0] * rvec[3 * i] + rays[i, 1] * rvec[3 * i + 1] + rays[i, 2] * rvec[3 * i + 2])
                if v > worst:
                    worst = v
                    tag, wi, wj = 2, i, 0
        if mi:
            bestw = -np.inf
            jw = 0
            for r in range(mi):
                v = -zr[r] * wc[r]
                if v > bestw:
                    bestw = v
                    jw = r
            if bestw > worst:
                worst = bestw
                tag, wi, wj = 3, jw, 0
        if tag != 0:
            if tag == 3:
                wc[wi] = 0
            elif tag == 2:
                fk[wi] = _ON
                fj[wi] = 0
            else:
                N = Gin.shape[1] if pk[wi] == 1 else Gout.shape[1]
                kk, jj = _release(fk[wi], fj[wi], wj, N)
                fk[wi] = kk
                fj[wi] = jj
            continue
        return VERIFIED, F, y, its
    return UNVERIFIED, F, y, its


def _most_violated(value, lower, upper, mask):
    """:func:`handplan.step.active_set.most_violated`: ``(violation, index, side)``."""
    vl_best = -np.inf
    jl = 0
    vu_best = -np.inf
    ju = 0
    for r in range(value.shape[0]):
        if mask[r]:
            if lower[r] > -_BIG and lower[r] - value[r] > vl_best:
                vl_best = lower[r] - value[r]
                jl = r
            if upper[r] < _BIG and value[r] - upper[r] > vu_best:
                vu_best = value[r] - upper[r]
                ju = r
    if vu_best > vl_best:
        return vu_best, ju, 1
    return vl_best, jl, -1


def _active_set(H, g, A, b, C, l, u, lb, ub, wc, wb, restarted, max_changes, primal_tol, dual_tol):
    """The iteration of :func:`handplan.step.active_set.solve_active_set` (``H`` already at unit curvature;
    ``wc``, ``wb`` updated in place): ``(status, x, y, z, zb, iterations)``."""
    n = H.shape[0]
    me = A.shape[0]
    mi = C.shape[0]
    gscale = 1.0
    for i in range(n):
        if abs(g[i]) > gscale:
            gscale = abs(g[i])
    x = np.zeros(n)
    y = np.zeros(me)
    z = np.zeros(mi)
    zb = np.zeros(n)
    its = 0
    for _ in range(max_changes + 1):
        its += 1
        free = np.zeros(n, dtype=np.bool_)
        for i in range(n):
            free[i] = wb[i] == 0
        nf = 0
        for i in range(n):
            if free[i]:
                nf += 1
        anyfixed = nf < n
        x = np.zeros(n)
        for i in range(n):
            if wb[i] < 0:
                x[i] = lb[i]
            elif wb[i] > 0:
                x[i] = ub[i]
        if mi and anyfixed:
            # a row none of whose variables is free is implied by (or contradicts) the fixed bounds
            for r in range(mi):
                if wc[r] != 0:
                    live = False
                    for c in range(n):
                        if free[c] and C[r, c] != 0.0:
                            live = True
                            break
                    if not live:
                        wc[r] = 0
        nact = 0
        for r in range(mi):
            if wc[r] != 0:
                nact += 1
        act = np.empty(nact, dtype=np.int64)
        a = 0
        for r in range(mi):
            if wc[r] != 0:
                act[a] = r
                a += 1
        m = me + nact
        E = np.empty((m, n))
        e = np.empty(m)
        for a in range(me):
            for c in range(n):
                E[a, c] = A[a, c]
            e[a] = b[a]
        for a in range(nact):
            for c in range(n):
                E[me + a, c] = C[act[a], c]
            e[me + a] = l[act[a]] if wc[act[a]] < 0 else u[act[a]]
        fidx = np.empty(nf, dtype=np.int64)
        a = 0
        for i in range(n):
            if free[i]:
                fidx[a] = i
                a += 1
        if anyfixed:
            e = _sub(e, _mv(E, x))  # x is zero on the free variables
            Hx0 = _mv(H, x)
            gf = np.empty(nf)
            for a in range(nf):
                gf[a] = g[fidx[a]] + Hx0[fidx[a]]
        else:
            gf = g.copy()
        Ef = np.empty((m, nf))
        for a in range(nf):
            for r in range(m):
                Ef[r, a] = E[r, fidx[a]]
        Hff = np.empty((nf, nf))
        for a in range(nf):
            for c in range(nf):
                Hff[a, c] = H[fidx[a], fidx[c]]
        s, good, nkeep = _kkt_eliminating(Hff, gf, Ef, e, np.bool_(True))
        if not good:
            return BAIL, x, y, z, zb, -1
        if m:
            res = _mv(Ef, s[:nf])
            for i in range(m):
                res[i] -= e[i]
            emax = 1.0
            for i in range(m):
                if abs(e[i]) > emax:
                    emax = abs(e[i])
            for i in range(m):
                if abs(res[i]) > primal_tol * emax:
                    good = False
                    break
        if not good:
            if restarted:
                return UNVERIFIED, x, y, z, zb, its
            # the guess over-constrains the QP: start again from an empty working set
            for r in range(mi):
                wc[r] = 0
            for i in range(n):
                wb[i] = 0
            restarted = True
            continue
        for a in range(nf):
            x[fidx[a]] = s[a]
        worst = primal_tol
        kind = 0
        idx = -1
        side = 0
        if mi:
            inactive = np.zeros(mi, dtype=np.bool_)
            for r in range(mi):
                inactive[r] = wc[r] == 0
            v, j, sd = _most_violated(_mv(C, x), l, u, inactive)
            if v > worst:
                worst, kind, idx, side = v, 1, j, sd
        if n:
            v, j, sd = _most_violated(x, lb, ub, free)
            if v > worst:
                worst, kind, idx, side = v, 2, j, sd
        y = s[nf:nf + me].copy()
        z = np.zeros(mi)
        for a in range(nact):
            z[act[a]] = s[nf + me + a]
        grad = _mv(H, x)
        _axpy(grad, 1.0, g)
        _axpy(grad, 1.0, _mtv(A, y))
        if mi:
            _axpy(grad, 1.0, _mtv(C, z))
        zb = np.zeros(n)
        for i in range(n):
            if not free[i]:
                zb[i] = -grad[i]
        if kind:
            if kind == 1:
                live = False
                for c in range(n):
                    if free[c] and C[idx, c] != 0.0:
                        live = True
                        break
                if not live:
                    return UNVERIFIED, x, y, z, zb, its
                wc[idx] = side
            else:
                wb[idx] = side
            continue
        gm = 0.0
        for i in range(n):
            v = abs(grad[i] - zb[i])
            if v > gm:
                gm = v
        dtol = dual_tol * max(gscale, gm)
        wcv = -np.inf
        jc = -1
        for r in range(mi):
            v = -z[r] * wc[r]
            if v > wcv:
                wcv = v
                jc = r
        wbv = -np.inf
        jb = -1
        for i in range(n):
            v = -zb[i] * wb[i]
            if v > wbv:
                wbv = v
                jb = i
        if max(wcv, wbv) > dtol:
            if wcv >= wbv:
                wc[jc] = 0
            else:
                wb[jb] = 0
            continue
        Hx = _mv(H, x)
        hscale = gscale
        for i in range(n):
            if abs(Hx[i]) > hscale:
                hscale = abs(Hx[i])
        for i in range(n):
            if free[i] and abs(grad[i]) > 1e-7 * hscale:
                return UNVERIFIED, x, y, z, zb, its
        return VERIFIED, x, y, z, zb, its
    return UNVERIFIED, x, y, z, zb, its


def _svd_thin(A):
    """The thin SVD ``(U, s, Vt)`` of a tall matrix ``A`` (rows >= columns, a few columns) by one-sided
    Jacobi rotations (Hestenes): the columns are rotated pairwise until orthogonal, their norms are the
    singular values (in decreasing order), accurate to their own size, not only to the largest's. For the
    6 x 1-3 matrices of the equilibrium's residual and the projection it takes well under a microsecond,
    against a few for LAPACK's ``gesdd`` through NumPy's bindings."""
    m, n = A.shape
    U = A.copy()
    V = np.eye(n)
    for _ in range(30):
        rotated = False
        for p in range(n - 1):
            for q in range(p + 1, n):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for i in range(m):
                    alpha += U[i, p] * U[i, p]
                    beta += U[i, q] * U[i, q]
                    gamma += U[i, p] * U[i, q]
                if gamma == 0.0 or abs(gamma) <= 1e-15 * np.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = (1.0 if zeta >= 0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                c = 1.0 / np.sqrt(1.0 + t * t)
                sn = c * t
                for i in range(m):
                    up, uq = U[i, p], U[i, q]
                    U[i, p] = c * up - sn * uq
                    U[i, q] = sn * up + c * uq
                for i in range(n):
                    vp, vq = V[i, p], V[i, q]
                    V[i, p] = c * vp - sn * vq
                    V[i, q] = sn * vp + c * vq
        if not rotated:
            break
    sv = np.empty(n)
    for j in range(n):
        acc = 0.0
        for i in range(m):
            acc += U[i, j] * U[i, j]
        sv[j] = np.sqrt(acc)
    order = np.argsort(-sv)
    Us = np.zeros((m, n))
    ss = np.empty(n)
    Vt = np.empty((n, n))
    for a in range(n):
        j = order[a]
        ss[a] = sv[j]
        if sv[j] > 0.0:
            for i in range(m):
                Us[i, a] = U[i, j] / sv[j]
        for i in range(n):
            Vt[a, i] = V[i, j]
    return Us, ss, Vt


def _eq_residual(P, wp, Wst, mu, sl, th, jac, want):
    """:meth:`handplan.step.split.SplitStep.equilibrium_residual` past its cached projector: ``(r, rank of
    B, J)`` for the sliding contacts ``sl``, the angles ``th`` (k,) and the Jacobian's contacts ``jac``."""
    ns = sl.shape[0]
    B = np.empty((6, ns))
    c = np.empty(ns)
    s_ = np.empty(ns)
    for j in range(ns):
        i = sl[j]
        c[j] = np.cos(th[i])
        s_[j] = np.sin(th[i])
        for a in range(6):
            B[a, j] = -mu * c[j] * Wst[a, 3 * i] - mu * s_[j] * Wst[a, 3 * i + 1] + Wst[a, 3 * i + 2]
    B = _mm(P, B)
    U, sv, Vt = _svd_thin(B)
    top = sv[0] if sv.shape[0] else 0.0
    rB = 0
    for a in range(sv.shape[0]):
        if sv[a] > 1e-12 * max(1.0, top):
            rB += 1
    Bp = np.zeros((ns, 6))
    for a in range(rB):
        for j in range(ns):
            for b in range(6):
                Bp[j, b] += Vt[a, j] / sv[a] * U[b, a]
    coef = _mv(Bp, wp)
    r = _sub(wp, _mv(B, coef))
    J = np.zeros((6, jac.shape[0]))
    if want:
        PB = _mm(B, Bp)
        for col in range(jac.shape[0]):
            i = jac[col]
            j = -1
            for q in range(ns):
                if sl[q] == i:
                    j = q
            if j < 0:
                continue
            db0 = np.empty(6)
            for a in range(6):
                db0[a] = mu * s_[j] * Wst[a, 3 * i] - mu * c[j] * Wst[a, 3 * i + 1]
            db = _mv(P, db0)
            proj = _sub(db, _mv(PB, db))
            dr = 0.0
            for a in range(6):
                dr += db[a] * r[a]
            for a in range(6):
                J[a, col] = -proj[a] * coef[j] - Bp[j, a] * dr
    return r, rB, J


def _project(P, wp, Wst, mu, sl, th, idx, scale, iterations):
    """:meth:`handplan.step.selection.ModeSelector._project` (Gauss-Newton onto the equilibrium's manifold):
    ``(converged, th)``."""
    th = th.copy()
    for _ in range(iterations):
        r, _, J = _eq_residual(P, wp, Wst, mu, sl, th, idx, np.bool_(True))
        if _norm(r) <= 1e-14 * scale:
            return True, th
        # least squares, minimum norm, singular values below 1e-10 of the largest cut (lstsq's rcond)
        U, sv, Vt = _svd_thin(J)
        step = np.zeros(J.shape[1])
        for a in range(sv.shape[0]):
            if sv[a] > 1e-10 * sv[0]:
                ua = 0.0
                for b in range(6):
                    ua -= U[b, a] * r[b]
                for c in range(J.shape[1]):
                    step[c] += Vt[a, c] * ua / sv[a]
        n = 0.0
        for a in range(step.shape[0]):
            if abs(step[a]) > n:
                n = abs(step[a])
        if n > 0.5:
            for a in range(step.shape[0]):
                step[a] *= 0.5 / n
        for a in range(idx.shape[0]):
            th[idx[a]] += step[a]
    r, _, _ = _eq_residual(P, wp, Wst, mu, sl, th, idx, np.bool_(False))
    return _norm(r) <= 1e-13 * scale, th


def _kin_shortcut(A0, b0, sl, srow, dirs, n, Hs, gs, hs, Hq, gq, cq, reg, C, l, u, lb, ub, wc, wb, restarted):
    """The kinematic part of an assignment in one call: the slip columns of the sliding contacts ``sl``
    (row pair ``srow[j]``: ``[-B_t, -d_i] (q', s) = -a_t``, unit-scaled), the working-set iteration of
    :func:`_active_set`, the part's value and its slip-angle gradient (as
    :meth:`handplan.step.split.SplitStep.kinematic`): ``(status, x, y, value, grad, iterations)``."""
    ns = sl.shape[0]
    A = A0.copy()
    b = b0.copy()
    m = A.shape[0]
    na = np.ones(m)
    for j in range(ns):
        i = sl[j]
        for t in range(2):
            r = srow[j] + t
            A[r, n + j] = -dirs[i, t]
            nr = _norm(A[r])
            nr = nr if nr >= 1e-12 else 1.0
            na[r] = nr
            for c in range(A.shape[1]):
                A[r, c] /= nr
            b[r] /= nr
    status, x, y, z, zb, its = _active_set(Hs, gs, A, b, C, l, u, lb, ub, wc, wb, restarted, np.int64(8), 1e-9,
                                           1e-9)
    k = dirs.shape[0]
    grad = np.zeros(k)
    value = 0.0
    if status == VERIFIED:
        for a in range(y.shape[0]):
            y[a] *= hs
        Hx = _mv(Hq, x[:n])
        for a in range(n):
            value += 0.5 * x[a] * Hx[a] + gq[a] * x[a]
        value += cq
        for j in range(ns):
            value += reg * x[n + j] * x[n + j]
        for j in range(ns):
            i = sl[j]
            r = srow[j]
            s_ = x[n + j]
            grad[i] = y[r] / na[r] * (s_ * dirs[i, 1]) + y[r + 1] / na[r + 1] * (-s_ * dirs[i, 0])
    return status, x, y, value, grad, its


def _nnls(A, b, maxiter):
    """Non-negative least squares ``min |Ax - b|, x >= 0`` by Lawson and Hanson's active-set method (as
    SciPy's ``nnls``; the passive set's least squares by its normal equations, refined once):
    ``(x, converged)``."""
    m, n = A.shape
    x = np.zeros(n)
    passive = np.zeros(n, dtype=np.bool_)
    anorm = 0.0
    for j in range(n):
        col = 0.0
        for i in range(m):
            col += abs(A[i, j])
        anorm = max(anorm, col)
    tol = 10.0 * 2.220446049250313e-16 * anorm * max(m, n)
    it = 0
    while True:
        r = _sub(b, _mv(A, x))
        wv = _mtv(A, r)
        j = -1
        best = tol
        for c in range(n):
            if not passive[c] and wv[c] > best:
                best = wv[c]
                j = c
        if j < 0:
            return x, True
        passive[j] = True
        while True:
            it += 1
            if it > maxiter:
                return x, False
            npass = 0
            for c in range(n):
                if passive[c]:
                    npass += 1
            idx = np.empty(npass, dtype=np.int64)
            q = 0
            for c in range(n):
                if passive[c]:
                    idx[q] = c
                    q += 1
            AP = np.empty((m, npass))
            for q in range(npass):
                for i in range(m):
                    AP[i, q] = A[i, idx[q]]
            N = _mtm(AP, AP)
            rhs = _mtv(AP, b)
            LU, perm, good = _lu_factor(N)
            if not good:
                return x, False
            zP = _lu_apply(LU, perm, rhs)
            _axpy(zP, 1.0, _lu_apply(LU, perm, _sub(rhs, _mv(N, zP))))
            z = np.zeros(n)
            for q in range(npass):
                z[idx[q]] = zP[q]
            allpos = True
            for q in range(npass):
                if zP[q] <= tol:
                    allpos = False
                    break
            if allpos:
                x = z
                break
            alpha = np.inf
            for q in range(npass):
                c = idx[q]
                if z[c] <= tol:
                    d = x[c] - z[c]
                    if d > 0:
                        alpha = min(alpha, x[c] / d)
            if not np.isfinite(alpha):
                alpha = 0.0
            for c in range(n):
                x[c] += alpha * (z[c] - x[c])
            for c in range(n):
                if passive[c] and abs(x[c]) <= tol:
                    passive[c] = False
                    x[c] = 0.0


def _edge_farkas(W, w, pk, Gin, Gout, rays, isray):
    """A Farkas certificate of the equilibrium in edge form (``F_i`` a non-negative combination of its
    set's generators), as :func:`handplan.step.split._farkas_vector` on the unit-scaled rows: the NNLS
    residual ``r`` with ``A^T r >= 0`` and ``b^T r < 0``. Returns ``(found, y)`` with ``y`` in wrench
    space (the residual over the rows' norms)."""
    k = pk.shape[0]
    nx = 0
    for i in range(k):
        if pk[i] != 0:
            nx += (Gin if pk[i] == 1 else Gout).shape[1]
        elif isray[i]:
            nx += 1
    A = np.zeros((6, nx))
    c0 = 0
    for i in range(k):
        if pk[i] != 0:
            G = Gin if pk[i] == 1 else Gout
            for f in range(G.shape[1]):
                for a in range(6):
                    A[a, c0] = W[a, 3 * i] * G[0, f] + W[a, 3 * i + 1] * G[1, f] + W[a, 3 * i + 2] * G[2, f]
                c0 += 1
        elif isray[i]:
            for a in range(6):
                A[a, c0] = W[a, 3 * i] * rays[i, 0] + W[a, 3 * i + 1] * rays[i, 1] + W[a, 3 * i + 2] * rays[i, 2]
            c0 += 1
    norms = np.ones(6)
    b = np.empty(6)
    for a in range(6):
        nr = _norm(A[a])
        norms[a] = nr if nr >= 1e-12 else 1.0
        for c in range(nx):
            A[a, c] /= norms[a]
        b[a] = w[a] / norms[a]
    if nx == 0:
        r = -b
    else:
        x, ok = _nnls(A, b, 50 * nx)
        if not ok:
            return False, np.zeros(6)
        r = _sub(_mv(A, x), b)
        if _norm(r) <= 1e-6:
            return False, np.zeros(6)
    scale = _norm(r)
    if scale == 0.0:
        return False, np.zeros(6)
    Ar = _mtv(A, r)
    for c in range(nx):
        if Ar[c] < -1e-12 * scale:
            return False, np.zeros(6)
    br = 0.0
    for a in range(6):
        br += b[a] * r[a]
    if not br < -1e-7 * scale:
        return False, np.zeros(6)
    y = np.empty(6)
    for a in range(6):
        y[a] = r[a] / norms[a]
    return True, y


def _wrench_cert(y, W, w, pk, Gin, Gout, rays, isray):
    """:func:`handplan.step.split._wrench_certificate`: does ``y`` prove the equilibrium infeasible?"""
    scale = _norm(y) * max(1.0, _norm(w))
    yw = 0.0
    for a in range(6):
        yw += y[a] * w[a]
    if scale == 0.0 or not yw < -1e-7 * scale:
        return False
    M = _mtv(W, y)
    for i in range(pk.shape[0]):
        if pk[i] != 0:
            G = Gin if pk[i] == 1 else Gout
            for f in range(G.shape[1]):
                if M[3 * i] * G[0, f] + M[3 * i + 1] * G[1, f] + M[3 * i + 2] * G[2, f] < -1e-12 * scale:
                    return False
        elif isray[i]:
            if M[3 * i] * rays[i, 0] + M[3 * i + 1] * rays[i, 1] + M[3 * i + 2] * rays[i, 2] < -1e-12 * scale:
                return False
    return True


#: A force part proved infeasible by a new Farkas vector (returned in ``y``), or by the cached one.
FARKAS, CACHED = 4, 5

#: A force part solved (:data:`DUAL`) or proved infeasible (:data:`DUAL_INFEASIBLE`) by :func:`_force_dual`.
DUAL, DUAL_INFEASIBLE = 7, 8


def _face_of(F0, F1, F2, Nn, tol):
    """The face of a pyramid (``Nn`` (N, 3) its inward facet normals) that holds the force (as
    :func:`handplan.step.force_qp.classify`)."""
    N = Nn.shape[0]
    scale = np.sqrt(F0 * F0 + F1 * F1 + F2 * F2)
    if scale < 1e-9:
        return _APEX, 0
    na = 0
    a0 = -1
    a1 = -1
    for f in range(N):
        if Nn[f, 0] * F0 + Nn[f, 1] * F1 + Nn[f, 2] * F2 <= tol * scale:
            if na == 0:
                a0 = f
            elif na == 1:
                a1 = f
            na += 1
    if na == 0:
        return _INTERIOR, 0
    if na == 1:
        return _FACET, a0
    if na == 2:
        if (a0 + 1) % N == a1:
            return _EDGE, a1
        if (a1 + 1) % N == a0:
            return _EDGE, a0
    return _APEX, 0


def _range_null(M, tol):
    """For ``M`` (6, n): ``(R, s, Ur, Z, rank)`` with ``M = Ur diag(s) R^T`` over its rank (``R`` (n, rank)
    orthonormal, ``Ur`` (6, rank)) and ``Z`` (n, n - rank) an orthonormal basis of its null space."""
    m, n = M.shape
    if n <= m:
        U, sv, Vt = _svd_thin(M)
        left, right = U, Vt.T.copy()  # M = left diag(s) right^T, right square
    else:
        U2, sv, Vt2 = _svd_thin(M.T.copy())  # M^T = U2 S Vt2: M = Vt2^T S U2^T, right thin
        left, right = Vt2.T.copy(), U2
    rank = 0
    for a in range(sv.shape[0]):
        if sv[a] > tol * max(sv[0], 1e-300):
            rank += 1
    R = right[:, :rank].copy()
    Ur = left[:, :rank].copy()
    if right.shape[1] == n:
        return R, sv[:rank].copy(), Ur, right[:, rank:].copy(), rank
    return R, sv[:rank].copy(), Ur, _complement(R), rank


def _complement(R):
    """An orthonormal basis (n, n - r) of the complement of the orthonormal columns ``R`` (n, r): the unit
    vectors' parts off the span, orthonormalised (the largest first, twice)."""
    n, rank = R.shape
    Z = np.zeros((n, n - rank))
    Q = np.zeros((n, n))
    for a in range(rank):
        for j in range(n):
            Q[j, a] = R[j, a]
    nq = rank
    nb = 0
    used = np.zeros(n, dtype=np.bool_)
    while nb < n - rank:
        best = -1.0
        bj = -1
        bv = np.zeros(n)
        for e in range(n):
            if used[e]:
                continue
            v = np.zeros(n)
            v[e] = 1.0
            for _rep in range(2):
                for a in range(nq):
                    d = 0.0
                    for j in range(n):
                        d += Q[j, a] * v[j]
                    for j in range(n):
                        v[j] -= d * Q[j, a]
            nv = 0.0
            for j in range(n):
                nv += v[j] * v[j]
            if nv > best:
                best = nv
                bj = e
                bv = v
        if bj < 0 or best < 1e-20:
            break
        used[bj] = True
        nv = np.sqrt(best)
        for j in range(n):
            Q[j, nq] = bv[j] / nv
            Z[j, nb] = bv[j] / nv
        nq += 1
        nb += 1
    return Z[:, :nb].copy()


def _dual_free(pk, isray, rays):
    """``V`` (3k, nz): each contact's free force directions (the axes for a pyramid, the ray for a sliding
    contact, none for an unloaded one), ``F = V z``."""
    k = pk.shape[0]
    nz = 0
    for i in range(k):
        if pk[i] != 0:
            nz += 3
        elif isray[i]:
            nz += 1
    V = np.zeros((3 * k, nz))
    c0 = 0
    for i in range(k):
        if pk[i] != 0:
            for a in range(3):
                V[3 * i + a, c0 + a] = 1.0
            c0 += 3
        elif isray[i]:
            for a in range(3):
                V[3 * i + a, c0] = rays[i, a]
            c0 += 1
    return V


def _dual_rows(pk, isray, Nin, Nout, CV, l, u):
    """The inequality rows ``A z >= b`` over ``z``: the facets of each pyramid, each ray's normal force,
    each finite side of a force bound (``CV = C V``); and the rows' norms."""
    k = pk.shape[0]
    nz, mi = CV.shape[1], CV.shape[0]
    nrow = 0
    for i in range(k):
        nrow += Nin.shape[0] if pk[i] == 1 else Nout.shape[0] if pk[i] == 2 else 1 if isray[i] else 0
    for r in range(mi):
        nrow += (1 if l[r] > -_BIG else 0) + (1 if u[r] < _BIG else 0)
    A = np.zeros((nrow, nz))
    b = np.zeros(nrow)
    j = 0
    c0 = 0
    for i in range(k):
        if pk[i] != 0:
            Nn = Nin if pk[i] == 1 else Nout
            for f in range(Nn.shape[0]):
                for a in range(3):
                    A[j, c0 + a] = Nn[f, a]
                j += 1
            c0 += 3
        elif isray[i]:
            A[j, c0] = 1.0
            j += 1
            c0 += 1
    for r in range(mi):
        for side in range(2):
            if (side == 0 and l[r] > -_BIG) or (side == 1 and u[r] < _BIG):
                sg = 1.0 if side == 0 else -1.0
                for a in range(nz):
                    A[j, a] = sg * CV[r, a]
                b[j] = l[r] if side == 0 else -u[r]
                j += 1
    norms = np.zeros(nrow)
    for j in range(nrow):
        norms[j] = max(_norm(A[j]), 1e-300)
    return A, b, norms


def _dual_step(Cr, HC, act, q, p):
    """The Goldfarb-Idnani step directions for adding row ``p`` to the active rows ``act[:q]``: the primal
    ``z = H^{-1} (c_p - N^T r)`` and the dual ``r = (N H^{-1} N^T)^{-1} N H^{-1} c_p`` (``HC = H^{-1} Cr^T``);
    ``ok`` false when the active rows' matrix is singular."""
    m = HC.shape[0]
    r = np.zeros(q)
    z = HC[:, p].copy()
    if q == 0:
        return z, r, True
    Mq = np.zeros((q, q))
    rhs = np.zeros(q)
    for a in range(q):
        ja = act[a]
        acc = 0.0
        for c in range(m):
            acc += Cr[ja, c] * HC[c, p]
        rhs[a] = acc
        for b in range(q):
            acc = 0.0
            for c in range(m):
                acc += Cr[ja, c] * HC[c, act[b]]
            Mq[a, b] = acc
    LU, perm, ok = _lu_factor(Mq)
    if not ok:
        return z, r, False
    r = _lu_apply(LU, perm, rhs)
    for b in range(q):
        for c in range(m):
            z[c] -= HC[c, act[b]] * r[b]
    return z, r, True


def _dual_iterate(Cr, dr, norms, HC, uu, act, lam, tol):
    """The dual active-set iteration (Goldfarb and Idnani, 1983) of ``min 1/2 u^T H u + g^T u`` s.t.
    ``Cr u >= dr`` from the unconstrained minimum ``uu`` (updated in place with ``act``, ``lam``):
    ``(status, active rows, iterations)``, VERIFIED at a point meeting every row (to ``tol`` times its
    norm), INFEASIBLE on a checked dual ray, UNVERIFIED when it stops otherwise."""
    m, nrow = HC.shape
    inact = np.ones(nrow, dtype=np.bool_)
    q = np.int64(0)  # (np.int64: a literal would compile _dual_step a second time)
    for its in range(1, 4 * nrow + 21):
        p = np.int64(-1)  # the most violated row, by its norm
        worst = 0.1 * tol
        for j in range(nrow):
            if inact[j]:
                s = dr[j] - _dot(Cr[j], uu)
                if s / norms[j] > worst:
                    worst = s / norms[j]
                    p = j
        if p < 0:
            return VERIFIED, q, its
        lam_p = 0.0
        added = False
        for _inner in range(m + 2):
            z, r, ok = _dual_step(Cr, HC, act, q, p)
            if not ok:
                return UNVERIFIED, q, its
            zc, ref, sp = _dot(z, Cr[p]), _dot(HC[:, p], Cr[p]), _dot(Cr[p], uu) - dr[p]
            t1, lidx = np.inf, -1  # the partial step: the first active row whose multiplier reaches zero
            for a in range(q):
                if r[a] > 1e-12 and lam[a] / r[a] < t1:
                    t1, lidx = lam[a] / r[a], a
            t2 = -sp / zc if zc > 1e-12 * max(ref, 1e-300) else np.inf  # the full step: row p met
            if not np.isfinite(t1) and not np.isfinite(t2):
                # a dual ray: row p = sum r_a (active rows), r <= 0, and p still violated: infeasible if checked
                gap = dr[p]
                for a in range(q):
                    gap -= r[a] * dr[act[a]]
                return (INFEASIBLE if gap > tol * norms[p] else UNVERIFIED), q, its
            t = min(t1, t2)
            if np.isfinite(t2):
                _axpy(uu, t, z)
            for a in range(q):
                lam[a] -= t * r[a]
            lam_p += t
            if t2 <= t1:
                act[q], lam[q], inact[p] = p, lam_p, False
                q += 1
                added = True
                break
            inact[act[lidx]] = True  # the blocking row leaves; the same violated row again
            for a in range(lidx, q - 1):
                act[a], lam[a] = act[a + 1], lam[a + 1]
            q -= 1
        if not added:
            return UNVERIFIED, q, its
    return UNVERIFIED, q, 4 * nrow + 20


def _dual_polish(Hr, gr, Cr, dr, act, q, uu, lam):
    """The final active rows' KKT system solved once more, directly (the iteration's running multipliers
    carry its rounding) by :func:`_kkt_rows`: ``[H N^T; N 0] [u; -lam] = [-g; d_N]``, ``uu`` and ``lam``
    replaced when the solve passes its backward-error test."""
    m = Hr.shape[0]
    if q == 0:
        return
    s, ok = _kkt_rows(Hr, gr, Cr, dr, act[:q].copy())
    if not ok:
        return
    for a in range(m):
        uu[a] = s[a]
    for a in range(q):
        lam[a] = -s[m + a]


def _dual_faces(F, pk, isray, Nin, Nout, C, l, u, fk, fj, wc):
    """The faces of the forces ``F`` (as :func:`handplan.step.force_qp.classify`) and the active force
    bounds, written into the working sets ``fk, fj, wc`` (where the face iteration starts next time)."""
    for i in range(pk.shape[0]):
        if pk[i] != 0:
            fk[i], fj[i] = _face_of(F[3 * i], F[3 * i + 1], F[3 * i + 2], Nin if pk[i] == 1 else Nout, 1e-7)
        else:
            fk[i] = (_ON if F[3 * i + 2] > 1e-9 else _OFF) if isray[i] else _APEX
            fj[i] = 0
    CF = _mv(C, F)
    for r in range(C.shape[0]):
        wc[r] = 0
        if l[r] > -_BIG and CF[r] - l[r] <= 1e-7:
            wc[r] = -1
        elif u[r] < _BIG and u[r] - CF[r] <= 1e-7:
            wc[r] = 1


def _force_dual(Hf, gf, W, w, pk, Nin, Nout, rays, isray, C, l, u, fk, fj, wc, primal_tol, dual_tol):
    r"""The force QP by the dual active-set method of Goldfarb and Idnani, on the equilibrium's null space,
    for the cases the face iteration does not decide.

    ``F = V z`` (:func:`_dual_free`); ``z = z_0 + Z u`` with ``z_0`` the least-norm solution of
    :math:`WVz = w` and ``Z`` its null space (:func:`_range_null`: rank by singular values); in ``u`` the
    QP is strictly convex (``H_F`` is) with inequality rows only (:func:`_dual_rows`), which the dual
    method solves from the unconstrained minimum (:func:`_dual_iterate`), its last active set's KKT
    system then solved directly (:func:`_dual_polish`). Returns ``(status, F, y, iterations)``:
    VERIFIED when the KKT conditions hold (every row met, the equilibrium to ``primal_tol``, the rows'
    multipliers non-negative and the Lagrangian stationary over ``z`` to ``dual_tol``; ``y`` the
    equilibrium's multipliers, :math:`(WV)^T y = -\nabla_z L`), with ``fk, fj, wc`` set to the solution's
    faces; INFEASIBLE when :math:`w` is off the range of :math:`WV` or on a checked dual ray; UNVERIFIED
    otherwise (the Python fallbacks then decide).
    """
    n3 = 3 * pk.shape[0]
    F, y = np.zeros(n3), np.zeros(6)
    wscale = max(1.0, np.max(np.abs(w)))
    V = _dual_free(pk, isray, rays)
    nz = V.shape[1]
    if nz == 0:  # no contact carries force: only a zero wrench balances, at F = 0 within the bounds
        if np.max(np.abs(w)) > primal_tol * wscale:
            return INFEASIBLE, F, y, 0
        for r in range(C.shape[0]):
            if l[r] > primal_tol or u[r] < -primal_tol:
                return INFEASIBLE, F, y, 0
        _dual_faces(F, pk, isray, Nin, Nout, C, l, u, fk, fj, wc)
        return VERIFIED, F, y, 0
    WV = _mm(W, V)
    R, sv, Ur, Z, rank = _range_null(WV, 1e-11)
    m = Z.shape[1]
    tmp = _mtv(Ur, w)
    for a in range(rank):
        tmp[a] /= sv[a]
    z0 = _mv(R, tmp)
    if np.max(np.abs(_sub(_mv(WV, z0), w))) > primal_tol * wscale:
        return INFEASIBLE, F, y, 0  # w off the range of W V: no force on these sets balances it
    Az, bz, norms = _dual_rows(pk, isray, Nin, Nout, _mm(C, V), l, u)
    Hz, gz = _mtm(V, _mm(Hf, V)), _mtv(V, gf)
    zscale = max(1.0, np.max(np.abs(z0)))
    Cr, dr = _mm(Az, Z), _sub(bz, _mv(Az, z0))  # min 1/2 u^T Hr u + gr^T u  s.t.  Cr u >= dr
    Hr, gr = _mtm(Z, _mm(Hz, Z)), _mtv(Z, _add(_mv(Hz, z0), gz))
    uu, HC = np.zeros(m), np.zeros((m, Az.shape[0]))  # HC = Hr^-1 Cr^T
    if m > 0:
        LU, perm, ok = _lu_factor(Hr)
        if not ok:
            return UNVERIFIED, F, y, 0
        uu = -_lu_apply(LU, perm, gr)
        for j in range(Az.shape[0]):
            HC[:, j] = _lu_apply(LU, perm, Cr[j].copy())
    act, lam = np.zeros(m + 1, dtype=np.int64), np.zeros(m + 1)
    status, q, its = _dual_iterate(Cr, dr, norms, HC, uu, act, lam, primal_tol * zscale)
    if status != VERIFIED:
        return status, F, y, its
    _dual_polish(Hr, gr, Cr, dr, act, q, uu, lam)
    zf = _add(z0, _mv(Z, uu))
    F = _mv(V, zf)
    lz = np.zeros(Az.shape[0])
    for a in range(q):
        lz[act[a]] = lam[a]
    qv = _sub(_add(_mv(Hz, zf), gz), _mtv(Az, lz))  # the Lagrangian's gradient over z but for W V
    tmp = _mtv(R, qv)  # (W V)^T y = -qv: y = -Ur diag(1/s) R^T qv
    for a in range(rank):
        tmp[a] = -tmp[a] / sv[a]
    y = _mv(Ur, tmp)
    hscale = max(1.0, np.max(np.abs(gz)), np.max(np.abs(qv)))
    fscale = max(1.0, np.max(np.abs(F)))
    signs = q == 0 or np.min(lam[:q]) >= -dual_tol * hscale
    rows = Az.shape[0] == 0 or np.min(_sub(_mv(Az, zf), bz) / norms) >= -primal_tol * fscale
    if not signs or not rows or np.max(np.abs(_add(qv, _mtv(WV, y)))) > dual_tol * hscale \
            or np.max(np.abs(_sub(_mv(W, F), w))) > primal_tol * wscale:
        return UNVERIFIED, F, y, its
    _dual_faces(F, pk, isray, Nin, Nout, C, l, u, fk, fj, wc)
    return VERIFIED, F, y, its


def _dot(a, b):
    """``a . b`` (1-D)."""
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * b[i]
    return acc


def _add(a, b):
    """``a + b`` (1-D)."""
    out = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        out[i] = a[i] + b[i]
    return out


def _force_part(Hf, gf, W, w, pk, Gin, Nin, Gout, Nout, rays, isray, C, l, u, fk, fj, wc, restarted,
                max_changes, primal_tol, dual_tol, cert, has_cert, dual):
    """The force part's shortcut in one call: the cached Farkas vector ``cert`` re-checked first
    (:data:`CACHED`), then :func:`_force_faces`; a guess it cannot verify is tested for a new Farkas
    vector by NNLS on the edge form (:data:`FARKAS`, the vector in ``y``) before the Python fallbacks."""
    if has_cert and _wrench_cert(cert, W, w, pk, Gin, Gout, rays, isray):
        return CACHED, np.zeros(W.shape[1]), np.zeros(6), 0
    status, F, y, its = _force_faces(Hf, gf, W, w, pk, Gin, Nin, Gout, Nout, rays, isray, C, l, u, fk, fj, wc,
                                     restarted, max_changes, primal_tol, dual_tol)
    if status == UNVERIFIED:
        found, yf = _edge_farkas(W, w, pk, Gin, Gout, rays, isray)
        if found:
            return FARKAS, F, yf, its
    if dual and (status == UNVERIFIED or status == BAIL):
        # a case the face iteration does not decide: the dual active-set method decides it
        ds, Fd, yd, dits = _force_dual(Hf, gf, W, w, pk, Nin, Nout, rays, isray, C, l, u, fk, fj, wc, primal_tol,
                                       dual_tol)
        if ds == VERIFIED:
            return DUAL, Fd, yd, its + dits
        if ds == INFEASIBLE:
            return DUAL_INFEASIBLE, Fd, yd, its + dits
    return status, F, y, its


#: A force part proved infeasible by sign alone (:meth:`handplan.step.split_force.ForcePart._sign_certificate`).
SIGN = 6


def _sign_cert(rays, pk, isray, Cr, ext_hi, ext_lo, need_pos, need_neg, scale):
    """:meth:`handplan.step.split_force.ForcePart._sign_certificate` past its cached data (``ext_hi``,
    ``ext_lo`` (k, 3, rows): each pyramid kind's extreme coefficients over its edges)."""
    nr = Cr.shape[0]
    if nr == 0:
        return False
    hi = np.zeros(nr)
    lo = np.zeros(nr)
    for i in range(pk.shape[0]):
        if pk[i] != 0:
            for r in range(nr):
                hi[r] = max(hi[r], ext_hi[i, pk[i], r])
                lo[r] = min(lo[r], ext_lo[i, pk[i], r])
        elif isray[i]:
            for r in range(nr):
                v = Cr[r, 3 * i] * rays[i, 0] + Cr[r, 3 * i + 1] * rays[i, 1] + Cr[r, 3 * i + 2] * rays[i, 2]
                hi[r] = max(hi[r], v)
                lo[r] = min(lo[r], v)
    for r in range(nr):
        if (hi[r] <= scale and need_pos[r]) or (lo[r] >= -scale and need_neg[r]):
            return True
    return False


def _eval_point(fd, kd, sw, th, offset, counts, with_kin, kin_floor, cutoff):
    """One evaluation of a loaded-sliding assignment at the slip angles ``th`` (k,) (as
    :meth:`handplan.step.split.SplitStep.solve` through its parts' shortcuts): ``(code, objective, F, force
    value, force gradient, x, kinematic value, kinematic gradient)``, code 1 solved, 0 infeasible, -1 a
    case for the Python parts. ``fd``, ``kd``: the force and kinematic data (the step's, then the
    assignment's: :mod:`handplan.step.split_search`); ``sw``: its working sets and Farkas vector, committed
    when a part verifies. Without ``with_kin`` the kinematic part is not solved (the caller has it): a
    verified force part is then code 1 with an empty ``x``. With it, a point whose force value plus
    ``kin_floor`` (a lower bound of the kinematic part's value at every angle: the relaxation's) and the
    offset reaches ``cutoff`` cannot beat the caller's best, and its kinematic part is not solved either:
    code 2 (``inf`` to solve every point)."""
    (Hf_unit, gf_unit, W, w, Gin, Nin, Gout, Nout, Cf, lf, uf, mu, Hf, gf, hf_scale, Cr, ext_hi, ext_lo, need_pos,
     need_neg, sscale, dual, pk, isray, ray_idx, slide_idx, faces0) = fd
    n, Hs, gs, hs, Hq, gq, cq, reg, Ck, lk, uk, lb, ub, Su, bu, Sp, rhs, ridx, loose, sl, srow = kd
    ffk, ffj, wcf, fhas, cert, chas, wck, wbk, khas = sw
    k = pk.shape[0]
    none = np.zeros(0)
    zk = np.zeros(k)
    counts[0] += 1
    dirs = np.zeros((k, 2))
    rays = np.zeros((k, 3))
    for i in ray_idx:
        rays[i, 2] = 1.0
    for i in slide_idx:
        c, s_ = np.cos(th[i]), np.sin(th[i])
        nd = np.sqrt(c * c + s_ * s_)
        dirs[i, 0] = c / nd
        dirs[i, 1] = s_ / nd
        rays[i, 0] = -mu * dirs[i, 0]
        rays[i, 1] = -mu * dirs[i, 1]
    if Cf.shape[0] and _sign_cert(rays, pk, isray, Cr, ext_hi, ext_lo, need_pos, need_neg, sscale):
        counts[2] += 1
        return 0, np.inf, none, 0.0, zk, none, 0.0, zk
    if fhas[0]:
        fk_, fj_, wc_ = ffk.copy(), ffj.copy(), wcf.copy()
    else:
        fk_, fj_, wc_ = faces0.copy(), np.zeros(k, dtype=np.int64), np.zeros(Cf.shape[0], dtype=np.int64)
    fs, F, y, _ = _force_part(Hf_unit, gf_unit, W, w, pk, Gin, Nin, Gout, Nout, rays, isray, Cf, lf, uf, fk_, fj_,
                              wc_, not fhas[0], np.int64(12), 1e-9, 1e-9, cert, chas[0], dual)
    if fs == FARKAS:
        for a in range(6):
            cert[a] = y[a]
        chas[0] = True
    if fs == INFEASIBLE or fs == FARKAS or fs == CACHED:
        counts[2] += 1
        return 0, np.inf, none, 0.0, zk, none, 0.0, zk
    if fs == DUAL_INFEASIBLE:
        counts[4] += 1
        return 0, np.inf, none, 0.0, zk, none, 0.0, zk
    if fs != VERIFIED and fs != DUAL:
        return -1, np.inf, none, 0.0, zk, none, 0.0, zk
    ffk[:] = fk_
    ffj[:] = fj_
    wcf[:] = wc_
    fhas[0] = True
    counts[1 if fs == VERIFIED else 3] += 1
    for a in range(6):
        y[a] *= hf_scale
    HF = _mv(Hf, F)
    fval = 0.0
    for a in range(3 * k):
        fval += 0.5 * F[a] * HF[a] + gf[a] * F[a]
    fgrad = np.zeros(k)
    Wy = _mtv(W, y)
    for i in slide_idx:
        fn = F[3 * i + 2]
        g0 = HF[3 * i] + gf[3 * i] + Wy[3 * i]
        g1 = HF[3 * i + 1] + gf[3 * i + 1] + Wy[3 * i + 1]
        fgrad[i] = fn * mu * (g0 * dirs[i, 1] - g1 * dirs[i, 0])
    if not with_kin:
        return 1, fval + offset, F, fval, fgrad, none, 0.0, zk
    if fval + kin_floor + offset >= cutoff:
        return 2, np.inf, none, fval, fgrad, none, 0.0, zk
    if khas[0]:
        wc2, wb2 = wck.copy(), wbk.copy()
    else:
        wc2, wb2 = np.zeros(Ck.shape[0], dtype=np.int64), np.zeros(Hs.shape[0], dtype=np.int64)
    A0, b0 = _gather_rows(Su, bu, Sp, rhs, ridx, loose)
    ks, x, _, kval, kgrad, _ = _kin_shortcut(A0, b0, sl, srow, dirs, n, Hs, gs, hs, Hq, gq, cq, reg, Ck, lk, uk, lb,
                                             ub, wc2, wb2, not khas[0])
    if ks != VERIFIED:
        return -1, np.inf, none, 0.0, zk, none, 0.0, zk
    wck[:] = wc2
    wbk[:] = wb2
    khas[0] = True
    counts[1] += 1
    return 1, kval + fval + offset, F, fval, fgrad, x, kval, kgrad


def _gather_rows(Su, bu, Sp, rhs, ridx, loose):
    """An assignment's kinematic rows from the step's candidate rows (:meth:`handplan.step.split_kinematic.
    KinematicPart._kin_rows`): row ``r`` is candidate ``ridx[r]``, unit-scaled, or unscaled where ``loose[r]``
    (a slip row, scaled per direction): ``(A0, b0)``."""
    m = ridx.shape[0]
    nx = Su.shape[1]
    A0 = np.empty((m, nx))
    b0 = np.empty(m)
    for r in range(m):
        src = ridx[r]
        if loose[r]:
            for j in range(nx):
                A0[r, j] = Sp[src, j]
            b0[r] = rhs[src]
        else:
            for j in range(nx):
                A0[r, j] = Su[src, j]
            b0[r] = bu[src]
    return A0, b0


def _projector(Wst, held, w):
    r""":meth:`handplan.step.split.SplitStep._projector`: ``(P, P w, rank)``, :math:`P = U_\perp U_\perp^T`
    off the columns of the contacts ``held`` (their rank by singular values above 1e-12 of the largest)."""
    h = held.shape[0]
    if h == 0:
        P = np.eye(6)
        return P, w.copy(), 0
    M = np.empty((6, 3 * h))
    for j in range(h):
        for a in range(3):
            for r in range(6):
                M[r, 3 * j + a] = Wst[r, 3 * held[j] + a]
    if 3 * h <= 6:
        # P = I - U_r U_r^T over the rank's left singular vectors (a thin SVD suffices)
        U, sv, _ = _svd_thin(M)
        rank = 0
        for a in range(sv.shape[0]):
            if sv[a] > 1e-12 * max(sv[0], 1e-300):
                rank += 1
        P = np.eye(6)
        for r in range(6):
            for c in range(6):
                acc = 0.0
                for a in range(rank):
                    acc += U[r, a] * U[c, a]
                P[r, c] -= acc
        return P, _mv(P, w), rank
    U, sv, _ = np.linalg.svd(M, full_matrices=True)
    rank = 0
    for a in range(sv.shape[0]):
        if sv[a] > 1e-12 * max(sv[0], 1e-300):
            rank += 1
    P = np.zeros((6, 6))
    for r in range(6):
        for c in range(6):
            acc = 0.0
            for a in range(rank, 6):
                acc += U[r, a] * U[c, a]
            P[r, c] = acc
    return P, _mv(P, w), rank


def _eval_batch(count, fc, fas, kc, kas, sws, with_kin, offset, codes, objs, Fs, fvals, xs, kvals, counts, Bt, Dz,
                at, cz, slips, spins):
    r""":func:`_eval_point` for the first ``count`` assignments with no loaded sliding contact (all-rolling,
    the sliding sets' relaxations and variant bounds, the unloaded variants: their parts depend on no
    angle), each with its own data (``fas[i]``, ``kas[i]``), working sets (``sws[i]``) and ``with_kin[i]``
    over the step's (``fc``, ``kc``): their codes, objectives, forces, force values, joint velocities and
    kinematic values, in place; and for a solved one with its kinematic part the slip
    :math:`a_t - B_t\dot q` and spin :math:`c_z - D_z\dot q` of each contact (eq. 10; ``Bt`` (k, 2, n),
    ``Dz`` (k, n)). The tuples have a fixed length whatever the hand (padded past ``count``: Numba types a
    tuple by its length, so one length is one compilation)."""
    for i in range(count):
        code, obj, F, fv, _, x, kv, _ = _eval_point(fc + fas[i], kc + kas[i], sws[i], np.zeros(fas[i][0].shape[0]),
                                                    offset, counts, with_kin[i], 0.0, np.inf)
        codes[i] = code
        objs[i] = obj
        if code == 1:
            Fs[i] = F
            fvals[i] = fv
            if with_kin[i]:
                xs[i] = x
                kvals[i] = kv
                k = Bt.shape[0]
                n = Bt.shape[2]
                for j in range(k):
                    for t in range(2):
                        acc = 0.0
                        for q in range(n):
                            acc += Bt[j, t, q] * x[q]
                        slips[i, j, t] = at[j, t] - acc
                    acc = 0.0
                    for q in range(n):
                        acc += Dz[j, q] * x[q]
                    spins[i, j] = cz[j] - acc


def _begin_data(Yq, y0, gy, kin, fstart, Hkk, Ck0, ly_k, uy_k, hf_scale, B, a, D, c, gap, gap_gain, dt, Wmap,
                qlo, qhi):
    r"""What :meth:`handplan.step.split.SplitStep.begin` makes each step, in one call: the kinematic objective
    over :math:`\dot q` (:math:`y_K = Y_K\dot q + y_{0K}` substituted: :math:`H_q = Y_K^T H_{KK} Y_K`,
    :math:`g_q = Y_K^T (H_{KK} y_{0K} + g_K)`, :math:`c_q = \tfrac12 y_{0K}^T H_{KK} y_{0K} + g_K^T y_{0K}`), the
    kinematic rows :math:`C_{K0} Y_K` with their bounds shifted by :math:`C_{K0} y_{0K}` (``-INF``/``INF`` kept),
    the force objective's linear term and at unit curvature, the slip and spin maps of eq. 10
    (:math:`B_t, a_t, D_z, c_z`), the maintenance rows :math:`-B_z` and right-hand sides
    :math:`\kappa\,gap/dt - a_z`, the wrench map stacked ``(6, 3k)`` and whether some joint's bounds cross:
    ``(Hq, gq, cq, Ck, lk, uk, gf, gf_unit, Bt, at, Dz, cz, maint, maint_rhs, Wstack, bad_bounds)``."""
    n = Yq.shape[1]
    nk = kin.shape[0]
    k = B.shape[0]
    Yk = np.empty((nk, n))
    y0k = np.empty(nk)
    gk = np.empty(nk)
    for r in range(nk):
        for j in range(n):
            Yk[r, j] = Yq[kin[r], j]
        y0k[r] = y0[kin[r]]
        gk[r] = gy[kin[r]]
    HY = _mm(Hkk, Yk)
    Hq = _mtm(Yk, HY)
    Hy0 = _mv(Hkk, y0k)
    t = np.empty(nk)
    cq = 0.0
    for r in range(nk):
        t[r] = Hy0[r] + gk[r]
        cq += 0.5 * y0k[r] * Hy0[r] + gk[r] * y0k[r]
    gq = _mtv(Yk, t)
    m = Ck0.shape[0]
    Ck = _mm(Ck0, Yk) if m else np.zeros((0, n))
    lk = np.empty(m)
    uk = np.empty(m)
    for r in range(m):
        shift = 0.0
        for j in range(nk):
            shift += Ck0[r, j] * y0k[j]
        lk[r] = ly_k[r] - shift if ly_k[r] > -_BIG else -_INF
        uk[r] = uy_k[r] - shift if uy_k[r] < _BIG else _INF
    gf = np.empty(3 * k)
    gf_unit = np.empty(3 * k)
    for j in range(3 * k):
        gf[j] = gy[fstart + j]
        gf_unit[j] = gf[j] / hf_scale
    Bt = np.empty((k, 2, n))
    at = np.empty((k, 2))
    Dz = np.empty((k, n))
    cz = np.empty(k)
    maint = np.empty((k, n))
    maint_rhs = np.empty(k)
    Wstack = np.empty((6, 3 * k))
    for i in range(k):
        for j in range(n):
            Bt[i, 0, j] = B[i, 0, j]
            Bt[i, 1, j] = B[i, 1, j]
            Dz[i, j] = D[i, 2, j]
            maint[i, j] = -B[i, 2, j]
        at[i, 0] = a[i, 0]
        at[i, 1] = a[i, 1]
        cz[i] = c[i, 2]
        maint_rhs[i] = gap_gain * gap[i] / dt - a[i, 2]
        for r in range(6):
            for j in range(3):
                Wstack[r, 3 * i + j] = Wmap[i, r, j]
    bad = False
    for j in range(qlo.shape[0]):
        if qlo[j] > qhi[j] + 1e-12:
            bad = True
    return Hq, gq, cq, Ck, lk, uk, gf, gf_unit, Bt, at, Dz, cz, maint, maint_rhs, Wstack, bad


def _kin_rows_common(maint, maint_rhs, B, D, a, c, ns):
    """The kinematic QPs' candidate rows of a step (:meth:`handplan.step.split_kinematic.KinematicPart.
    _kin_common`): maintenance ``maint``, the tangential pairs ``-B_t``, the spin rows ``-D_z`` with ``ns``
    zero slip columns, and their right-hand sides, unscaled and unit-scaled: ``(Su, bu, Sp, rhs)``."""
    k = B.shape[0]
    n = B.shape[2]
    Sp = np.zeros((4 * k, n + ns))
    rhs = np.empty(4 * k)
    for i in range(k):
        for j in range(n):
            Sp[i, j] = maint[i, j]
            Sp[k + 2 * i, j] = -B[i, 0, j]
            Sp[k + 2 * i + 1, j] = -B[i, 1, j]
            Sp[3 * k + i, j] = -D[i, 2, j]
        rhs[i] = maint_rhs[i]
        rhs[k + 2 * i] = -a[i, 0]
        rhs[k + 2 * i + 1] = -a[i, 1]
        rhs[3 * k + i] = -c[i, 2]
    Su = np.empty_like(Sp)
    bu = np.empty(4 * k)
    for r in range(4 * k):
        acc = 0.0
        for j in range(n):
            acc += Sp[r, j] * Sp[r, j]
        nr = np.sqrt(acc)
        if nr < 1e-12:
            nr = 1.0
        for j in range(n + ns):
            Su[r, j] = Sp[r, j] / nr
        bu[r] = rhs[r] / nr if abs(rhs[r]) < _BIG else rhs[r]
    return Su, bu, Sp, rhs


def _kin_common(maint, maint_rhs, B, D, a, c, ns, Hq, gq, reg, qlo, qhi):
    """What the kinematic QPs with ``ns`` slip columns share in a step (:meth:`handplan.step.split_kinematic.
    KinematicPart._kin_common`, but for the limit rows): the candidate rows of :func:`_kin_rows_common`,
    the objective ``H = diag(Hq, 2 reg I)``, ``g = (gq, 0)``, the bounds ``(qlo, 0)`` to ``(qhi, INF)``, and
    the objective at unit curvature ``(H / hs, g / hs, hs)``, ``hs = max |H|`` (1 when zero):
    ``(Su, bu, Sp, rhs, H, g, lb, ub, Hs, gs, hs)``."""
    Su, bu, Sp, rhs = _kin_rows_common(maint, maint_rhs, B, D, a, c, ns)
    n = Hq.shape[0]
    nx = n + ns
    H = np.zeros((nx, nx))
    g = np.zeros(nx)
    lb = np.zeros(nx)
    ub = np.empty(nx)
    for i in range(n):
        for j in range(n):
            H[i, j] = Hq[i, j]
        g[i] = gq[i]
        lb[i] = qlo[i]
        ub[i] = qhi[i]
    for j in range(ns):
        H[n + j, n + j] = 2.0 * reg
        ub[n + j] = _INF
    hs = 0.0
    for i in range(nx):
        for j in range(nx):
            if abs(H[i, j]) > hs:
                hs = abs(H[i, j])
    if not hs > 0:
        hs = 1.0
    Hs = np.empty((nx, nx))
    gs = np.empty(nx)
    for i in range(nx):
        for j in range(nx):
            Hs[i, j] = H[i, j] / hs
        gs[i] = g[i] / hs
    return Su, bu, Sp, rhs, H, g, lb, ub, Hs, gs, hs


def _eval_memo(fd, kd, sw, th, offset, counts, memo, abort_th, kin_floor, best, found):
    """:func:`_eval_point` in the search, first looking ``th`` up in ``memo`` (the points the Python parts
    evaluated for an earlier, stopped run: ``(angles, codes, objectives, F, force values, force
    gradients, x, kinematic values, kinematic gradients, count)``); a point for the Python parts leaves
    its angles in ``abort_th``. Once a point is ``found``, one whose bound (force value plus ``kin_floor``
    and the offset) reaches ``best`` plus 1e-9 of the largest of ``|best|``, ``|offset|`` and
    ``|kin_floor|`` is not finished (code 2: it would not be taken, nor would it lower the smallest
    objective evaluated, which is at most ``best``)."""
    mth, mcode, mobj, mF, mfv, mfg, mx, mkv, mkg, nm = memo
    for r in range(nm[0]):
        same = True
        for a in range(th.shape[0]):
            if mth[r, a] != th[a]:
                same = False
                break
        if same:
            counts[0] += 1
            if mcode[r] == 1:
                return 1, mobj[r], mF[r].copy(), mfv[r], mfg[r].copy(), mx[r].copy(), mkv[r], mkg[r].copy()
            k = th.shape[0]
            return 0, np.inf, np.zeros(0), 0.0, np.zeros(k), np.zeros(0), 0.0, np.zeros(k)
    # the slack covers the rounding of the sums it compares (of the objective, its offset and the floor)
    cutoff = best + 1e-9 * max(abs(best), abs(offset), abs(kin_floor)) if found else np.inf
    out = _eval_point(fd, kd, sw, th, offset, counts, np.bool_(True), kin_floor, cutoff)
    if out[0] < 0:
        for a in range(th.shape[0]):
            abort_th[a] = th[a]
    return out


def _wrapped_max(a, b, idx):
    """``max |angle(exp(i (a - b)))|`` over the angles ``idx``: the largest difference modulo a turn."""
    out = 0.0
    for i in idx:
        d = abs((a[i] - b[i] + np.pi) % (2 * np.pi) - np.pi)
        if d > out:
            out = d
    return out


def _tangent_of(md, th, idx):
    """:meth:`handplan.step.selection.ModeSelector._tangent`: an orthonormal basis (|L|, d) of the
    equilibrium manifold's tangent space at ``th``."""
    P, wp, Wst, mu, sl, scale = md
    _, _, J = _eq_residual(P, wp, Wst, mu, sl, th, idx, np.bool_(True))
    _, sv, Vt = _svd_thin(J)
    top = sv[0] if sv.shape[0] else 0.0
    rank = 0
    for a in range(sv.shape[0]):
        if sv[a] > 1e-6 * max(top, 1e-300):
            rank += 1
    m = idx.shape[0]
    T = np.empty((m, m - rank))
    for c in range(m - rank):
        for a in range(m):
            T[a, c] = Vt[rank + c, a]
    return T


def _search(fd, kd, md, sw, starts, th_slip, idx, rank, scan, newton_iterations, offset, counts, memo, abort_th,
            kin_floor):
    """:meth:`handplan.step.selection.ModeSelector._directions` for a split step, compiled: the deficit of
    the equilibrium (``rank``: the rolling contacts' columns'), the starts (projected onto the
    equilibrium's manifold when the deficit is positive), the coarse scan, then Newton
    (:meth:`~handplan.step.selection.ModeSelector._newton`, or along the manifold,
    :meth:`~handplan.step.selection.ModeSelector._newton_manifold`), every evaluation by
    :func:`_eval_point`. ``(code, angles, objective, F, force value, force gradient, x, kinematic value,
    kinematic gradient, the smallest objective evaluated)``: code 1 found, 0 none feasible, -1 a point for
    the Python parts (its angles in ``abort_th``; :func:`_eval_memo` then takes their answer from ``memo``
    when the search runs again). ``kin_floor``: a lower bound of the kinematic part's value at every angle
    (the relaxation's, ``-inf`` for none), with which :func:`_eval_memo` leaves a point that cannot beat
    the best found so far unfinished."""
    P, wp, Wst, mu, sl, scale = md
    k = th_slip.shape[0]
    none = np.zeros(0)
    zk = np.zeros(k)
    fail = (-1, th_slip, np.inf, none, 0.0, zk, none, 0.0, zk, np.inf)
    # the equilibrium's deficit (SplitStep.equilibrium_residual): more than the angles, nothing balances
    _, rB, _ = _eq_residual(P, wp, Wst, mu, sl, th_slip, idx[:0], np.bool_(False))
    deficit = 6 - rank - rB
    if deficit > idx.shape[0]:
        return 0, th_slip, np.inf, none, 0.0, zk, none, 0.0, zk, np.inf
    manifold = deficit > 0
    pts = starts.copy()
    if manifold:
        proj = np.empty((starts.shape[0], k))
        npj = 0
        for s in range(starts.shape[0] - 1, -1, -1):  # the previous step's optimum first
            ok, p = _project(P, wp, Wst, mu, sl, starts[s], idx, scale, np.int64(12))
            if not ok:
                continue
            dup = False
            for q in range(npj):
                if _wrapped_max(p, proj[q], np.arange(k)) < 1e-6:
                    dup = True
                    break
            if not dup:
                proj[npj] = p
                npj += 1
        pts = proj[:npj].copy()
    found = False
    best_obj = np.inf
    best_th = th_slip.copy()
    bF, bfv, bfg, bx, bkv, bkg = none, 0.0, zk, none, 0.0, zk
    cand_min = np.inf
    for s in range(pts.shape[0]):
        code, obj, F, fv, fg, x, kv, kg = _eval_memo(fd, kd, sw, pts[s], offset, counts, memo, abort_th,
                                                      kin_floor, best_obj, found)
        if code < 0:
            return fail
        if code == 1:
            cand_min = min(cand_min, obj)
            if not found or obj < best_obj:
                found, best_obj, best_th = True, obj, pts[s].copy()
                bF, bfv, bfg, bx, bkv, bkg = F, fv, fg, x, kv, kg
    if scan > 0 and (idx.shape[0] == 1 or not found) and not manifold:
        for i in idx:
            base = best_th.copy() if found else th_slip.copy()
            for j in range(1, scan):
                th = base.copy()
                th[i] = base[i] + 2 * np.pi * j / scan
                code, obj, F, fv, fg, x, kv, kg = _eval_memo(fd, kd, sw, th, offset, counts, memo, abort_th,
                                                              kin_floor, best_obj, found)
                if code < 0:
                    return fail
                if code == 1:
                    cand_min = min(cand_min, obj)
                    if not found or obj < best_obj:
                        found, best_obj, best_th = True, obj, th.copy()
                        bF, bfv, bfg, bx, bkv, bkg = F, fv, fg, x, kv, kg
    if not found:
        return 0, best_th, np.inf, none, 0.0, zk, none, 0.0, zk, cand_min
    m = idx.shape[0]
    th = best_th
    g = np.empty(m)
    for a in range(m):
        g[a] = bkg[idx[a]] + bfg[idx[a]]
    tiny = max(abs(best_obj), 1e-300)
    if not manifold:
        h = np.full(m, np.nan)
        step_max = 2 * np.pi / max(scan, 4)
        for _ in range(newton_iterations):
            finite = True
            gmax = 0.0
            for a in range(m):
                if not np.isfinite(g[a]):
                    finite = False
                gmax = max(gmax, abs(g[a]))
            if not finite or gmax <= 1e-14 * tiny:
                break
            step = np.empty(m)
            for a in range(m):
                if np.isfinite(h[a]) and h[a] > 0:
                    step[a] = -g[a] / h[a]
                else:
                    step[a] = -np.sign(g[a]) * step_max / 8
                step[a] = min(max(step[a], -step_max), step_max)
            pred = 0.0
            for a in range(m):
                pred += g[a] * step[a]
            if abs(pred) <= 1e-10 * tiny:
                break
            improved = False
            for bt in range(3):
                th2 = th.copy()
                for a in range(m):
                    th2[idx[a]] = th[idx[a]] + step[a]
                code, obj, F, fv, fg, x, kv, kg = _eval_memo(fd, kd, sw, th2, offset, counts, memo, abort_th,
                                                              kin_floor, best_obj, found)
                if code < 0:
                    return fail
                if code == 1:
                    cand_min = min(cand_min, obj)
                if code == 1 and obj < best_obj - 1e-12 * abs(best_obj):
                    g2 = np.empty(m)
                    for a in range(m):
                        g2[a] = kg[idx[a]] + fg[idx[a]]
                    for a in range(m):
                        h[a] = (g2[a] - g[a]) / step[a] if abs(step[a]) > 1e-14 else np.nan
                    best_obj, th, g = obj, th2, g2
                    bF, bfv, bfg, bx, bkv, bkg = F, fv, fg, x, kv, kg
                    tiny = max(abs(best_obj), 1e-300)
                    improved = True
                    break
                for a in range(m):
                    step[a] = step[a] / 2
                if bt == 0:
                    h[:] = np.nan
            if not improved:
                break
        return 1, th, best_obj, bF, bfv, bfg, bx, bkv, bkg, cand_min
    T = _tangent_of(md, th, idx)
    if T.shape[1] == 0:
        return 1, th, best_obj, bF, bfv, bfg, bx, bkv, bkg, cand_min
    d = T.shape[1]
    gt = _mtv(T, g)
    curv = -1.0  # none
    step_max = np.pi / 8
    for _ in range(newton_iterations):
        gmax = 0.0
        for a in range(d):
            gmax = max(gmax, abs(gt[a]))
        if gmax <= 1e-14 * tiny:
            break
        step = np.empty(d)
        for a in range(d):
            step[a] = -gt[a] / curv if curv > 0 else -np.sign(gt[a]) * step_max / 8
            step[a] = min(max(step[a], -step_max), step_max)
        pred = 0.0
        for a in range(d):
            pred += gt[a] * step[a]
        if abs(pred) <= 1e-10 * tiny:
            break
        improved = False
        for _bt in range(3):
            th2 = th.copy()
            Ts = _mv(T, step)
            for a in range(m):
                th2[idx[a]] = th[idx[a]] + Ts[a]
            ok, th2 = _project(P, wp, Wst, mu, sl, th2, idx, scale, np.int64(12))
            if ok:
                code, obj, F, fv, fg, x, kv, kg = _eval_memo(fd, kd, sw, th2, offset, counts, memo, abort_th,
                                                              kin_floor, best_obj, found)
                if code < 0:
                    return fail
                if code == 1:
                    cand_min = min(cand_min, obj)
                if code == 1 and obj < best_obj - 1e-12 * abs(best_obj):
                    T2 = _tangent_of(md, th2, idx)
                    if T2.shape[1] != d:
                        return 1, th2, obj, F, fv, fg, x, kv, kg, cand_min
                    for c in range(d):
                        dot = 0.0
                        for a in range(m):
                            dot += T2[a, c] * T[a, c]
                        sg = np.sign(dot)
                        for a in range(m):
                            T2[a, c] *= sg
                    g2 = np.empty(m)
                    for a in range(m):
                        g2[a] = kg[idx[a]] + fg[idx[a]]
                    gt2 = _mtv(T2, g2)
                    dth = np.empty(m)
                    for a in range(m):
                        dth[a] = th2[idx[a]] - th[idx[a]]
                    tds = _mtv(T, dth)
                    ds = _norm(tds)
                    dg = _sub(gt2, gt)
                    curv = _norm(dg) / ds if ds > 1e-14 else -1.0
                    if curv > 0:
                        dd = 0.0
                        for a in range(d):
                            dd += dg[a] * tds[a]
                        if dd < 0:
                            curv = -1.0
                    best_obj, th, T, gt = obj, th2, T2, gt2
                    bF, bfv, bfg, bx, bkv, bkg = F, fv, fg, x, kv, kg
                    tiny = max(abs(best_obj), 1e-300)
                    improved = True
                    break
            for a in range(d):
                step[a] = step[a] / 2
        if not improved:
            break
    return 1, th, best_obj, bF, bfv, bfg, bx, bkv, bkg, cand_min


def _bound_cert(W, Y, y, w, wscale, total):
    r"""Does the wrench-space vector ``y`` prove a contact bound's QP infeasible
    (:meth:`handplan.step.split_force.ForcePart._certified`): :math:`y^T w < -m`, :math:`m = 10^{-9} |y|`
    ``wscale``, and, with :math:`s \le 0` the smallest value of :math:`y^T W g` over the edges ``g`` (the
    columns of ``Y``) or zero, :math:`s = 0` or :math:`-y^T w - |s|` ``total`` :math:`> m` (``total``: the
    normal-force ceilings' sum)? ``W`` is the equilibrium (6, 3k). A NaN value rejects the vector."""
    yw = 0.0
    yy = 0.0
    for q in range(y.shape[0]):
        yw += y[q] * w[q]
        yy += y[q] * y[q]
    margin = 1e-9 * np.sqrt(yy) * wscale
    if not yw < -margin:
        return False
    n3 = W.shape[1]
    M = np.zeros(n3)
    for r in range(n3):
        acc = 0.0
        for q in range(W.shape[0]):
            acc += W[q, r] * y[q]
        M[r] = acc
    low = 0.0
    for c in range(Y.shape[1]):
        acc = 0.0
        for r in range(n3):
            acc += Y[r, c] * M[r]
        if not acc >= low:  # NaN included
            low = acc
    if not np.isfinite(low):
        return False
    if low == 0.0:
        return True
    return np.isfinite(total) and -yw + low * total > margin


def _bound_certs(W, Ys, offs, ys, w, wscale, totals):
    """:func:`_bound_cert` of several vectors in one call (a contact's sectors,
    :meth:`handplan.step.split_force.ForcePart.surface_certified`): vector ``ys[s]`` against the edges
    ``Ys[:, offs[s]:offs[s + 1]]`` with ceilings ``totals[s]``; each answer as :func:`_bound_cert` gives it."""
    out = np.zeros(ys.shape[0], dtype=np.bool_)
    for s in range(ys.shape[0]):
        out[s] = _bound_cert(W, Ys[:, offs[s]:offs[s + 1]], ys[s], w, wscale, totals[s])
    return out


def _centred(A, x, y, w):
    """:func:`handplan.step.split_force._centred_farkas` compiled (the least-norm solution of
    :math:`A_a^T z = 1` by the normal equations :math:`z = A_a (A_a^T A_a)^{-1} 1`, the used columns being
    independent): the moved vector, or an empty array when there is no move."""
    m, n = A.shape
    na = 0
    for j in range(n):
        if x[j] > 0:
            na += 1
    if na == 0 or na > m:
        return np.zeros(0)
    Aa = np.empty((m, na))
    q = 0
    for j in range(n):
        if x[j] > 0:
            for i in range(m):
                Aa[i, q] = A[i, j]
            q += 1
    LU, perm, good = _lu_factor(_mtm(Aa, Aa))
    if not good:
        return np.zeros(0)
    z = _mv(Aa, _lu_apply(LU, perm, np.ones(na)))
    nz = _norm(z)
    if not (np.isfinite(nz) and nz > 0):
        return np.zeros(0)
    v = _mtv(A, y)
    u = _mtv(A, z)
    t = _norm(y) / nz
    for j in range(n):
        if u[j] < 0:
            t = min(t, max(v[j], 0.0) / -u[j])
    zw = _dot(z, w)
    if zw > 0:
        t = min(t, -_dot(y, w) / (2 * zw))
    if not (np.isfinite(t) and t > 0):
        return np.zeros(0)
    out = y.copy()
    _axpy(out, 0.5 * t, z)
    return out


def _bound_fresh(W, Y, w, wscale, total, maxiter):
    """A new Farkas vector for a contact bound's QP in edge form
    (:meth:`handplan.step.split_force.ForcePart._certified` with ``fresh``): non-negative least squares of
    the wrench on the edges' wrenches :math:`A = W Y` (:func:`_nnls`), :math:`y = A x - w`, moved off the
    edges it touches (:func:`_centred`): the moved vector when it passes the test, else ``y`` when that
    one does: ``(holds, y)``, ``holds`` by :func:`_bound_cert` (false when the least squares do not
    converge or reach the wrench)."""
    A = _mm(W, Y)
    x, converged = _nnls(A, w, maxiter)
    y = _sub(_mv(A, x), w)
    if not converged or not _norm(y) > 1e-9 * wscale:
        return False, y
    yc = _centred(A, x, y, w)
    if yc.shape[0] and _bound_cert(W, Y, yc, w, wscale, total):
        return True, yc
    return _bound_cert(W, Y, y, w, wscale, total), y


_compiled: dict = {}

#: Helpers compiled into their callers (Numba IR inlining) instead of as functions of their own.
_INLINED = frozenset(("_eval_memo",))

_announced = False


def _announce(name: str, fn: Any) -> None:  # fn: a Numba dispatcher
    global _announced
    if _announced:
        return
    try:  # Numba's cache layout (private): the kernel's index file
        cached = os.path.exists(fn._cache._cache_file._index_path)
    except AttributeError:
        return
    if cached:
        return
    _announced = True
    from handplan.progress import on_compile

    if on_compile is not None:
        on_compile(name)
    else:
        import logging

        logging.getLogger("handplan").info("compiling the step core's kernels (once; cached on disk afterwards)")


def _numba_wanted() -> bool:
    return os.environ.get("HANDPLAN_NO_NUMBA", "") in ("", "0")


def get(name: str) -> Callable | None:
    """The compiled kernel ``name`` (``"force_faces"``, ``"force_part"``, ``"wrench_cert"``, ``"active_set"``,
    ``"kin_shortcut"``, ``"eq_residual"``, ``"project"``, ``"projector"``, ``"search"``, ``"eval_batch"``,
    ``"kin_common"``, ``"begin_data"``, ``"bound_cert"``, ``"bound_certs"``, ``"bound_fresh"``), or ``None``
    without Numba."""
    if name in _compiled:
        return _compiled[name]
    fn = None
    if _numba_wanted():
        numba: Any  # the module, or None without it (Numba ships no types)
        try:
            import numba
        except ImportError:
            numba = None
        if numba is not None:
            jit = numba.njit(cache=True, nogil=True)
            inline = numba.njit(cache=True, nogil=True, inline="always")
            g = globals()
            # helpers first: the kernels call them by their global names
            for helper in ("_mv", "_mtv", "_mm", "_mtm", "_norm", "_sub", "_axpy", "_lu_factor", "_lu_apply",
                           "_kkt_ok", "_kkt", "_independent_rows", "_kkt_rows",
                           "_kkt_eliminating", "_dual_shift", "_default_face", "_face_size", "_most_violated",
                           "_active_set", "_svd_thin", "_eq_residual", "_nnls", "_edge_farkas", "_wrench_cert",
                           "_force_faces", "_sector", "_onto", "_release", "_add", "_dot", "_face_of", "_complement",
                           "_range_null",
                           "_dual_free", "_dual_rows", "_dual_step", "_dual_iterate", "_dual_polish",
                           "_dual_faces", "_force_dual", "_force_part",
                           "_kin_shortcut", "_sign_cert", "_gather_rows", "_eval_point", "_eval_memo", "_eval_batch",
                           "_kin_rows_common", "_wrapped_max", "_project", "_tangent_of", "_bound_cert", "_centred"):
                if not hasattr(g[helper], "py_func"):
                    g[helper] = inline(g[helper]) if helper in _INLINED else jit(g[helper])
            f = g["_" + name]
            fn = f if hasattr(f, "py_func") else jit(f)
            _announce(name, fn)
    _compiled[name] = fn
    return fn
