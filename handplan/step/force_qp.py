# Size, a deliberate exception (issue 13: no function over 60 lines of code): solve_force_qp stays one
# function. The compiled kernel handplan.step._kernels._force_faces mirrors it line for line (the same
# updates, tests and tolerances in the same order); split, the two would no longer read side by side,
# and this solver is the kernel's reference and its fallback.
r"""The force QP of the split step, solved on the faces of the friction pyramids.

Variables: the contact forces :math:`F_i = (F_x, F_y, F_n)` in the object's contact frames [N].

.. math::
    \min_F \tfrac12 F^T H_F F + g_F^T F \quad\text{s.t.}\quad \sum_i W_i F_i = w,\quad
    F_i \in P_i,\quad l \le C F \le u,

where :math:`P_i` is the contact's friction set: the inscribed pyramid :math:`\mathrm{cone}(g_{i,0},
\dots, g_{i,N-1})` of a rolling contact (the circumscribed one for the relaxation), the ray
:math:`F_n\,(-\mu d_i, 1)`, :math:`F_n \ge 0`, of a sliding contact, and :math:`\{0\}` for an unloaded
one; ``C`` holds the normal-force bounds (eq. 31).

**Why not the edge weights.** Writing :math:`F_i = G_i\lambda_i` with :math:`\lambda_i \ge 0` (as the
joint QP does for ProxSuite) needs a tiny regularisation of :math:`\lambda` (its split is not unique),
which makes the KKT systems ill-conditioned (about :math:`10^9`). Here the forces themselves are the
variables, and an active set is a *face of each pyramid*: the interior (``F_i`` free), a facet
(:math:`F_i \in \mathrm{span}(g_j, g_{j+1})`), an edge (:math:`F_i = t\,g_j`) or the apex
(:math:`F_i = 0`). On a face, :math:`F_i = V_i z_i` with :math:`V_i` the face's edges, and the
equality-constrained QP in ``z`` is one well-conditioned KKT solve.

**Verification** (the KKT conditions of the QP above, which is convex): every :math:`F_i` in its
pyramid (:math:`n_j^T F_i \ge -\epsilon` for the inward facet normals :math:`n_j = g_j \times
g_{j+1}`), the inactive force bounds met, and the Lagrangian's gradient :math:`r_i = (H_F F + g_F +
W^T y + C^T z)_i` in the dual cone of the face: :math:`g_j^T r_i \ge -\epsilon` for every edge ``j``
(stationarity on the face makes it zero along the face). For a sliding contact at :math:`F_n = 0`,
:math:`(-\mu d_i, 1)^T r_i \ge -\epsilon`.

A wrong face is updated one contact at a time: a violated facet moves the force onto it (interior ->
facet -> edge -> apex), a negative :math:`g_j^T r_i` releases it towards edge ``j`` (apex -> edge ->
facet -> interior).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from handplan.exceptions import HandplanError
from handplan.step.active_set import INF, _kkt_eliminating, most_violated

_BIG = INF / 2

#: Face kinds of a rolling contact's pyramid, and of a sliding contact's ray.
INTERIOR, FACET, EDGE, APEX = 0, 1, 2, 3
ON, OFF = 4, 5


class ForceResult(NamedTuple):
    """Outcome of :func:`solve_force_qp`.

    Attributes:
        F: Contact forces (3k,) (``None`` when not verified).
        verified: Whether the KKT conditions hold.
        faces: Per contact ``(kind, index)``; the working set to start from next time.
        rows: Working set of the force-bound rows.
        y: Multipliers of the six equilibrium rows (``H F + g + W^T y + C^T z = r``, ``r`` in the dual cones).
        iterations: Linear solves done; negative when the equilibrium is inconsistent on the largest faces
            (then the QP is infeasible).
    """

    F: np.ndarray | None
    verified: bool
    faces: list | tuple  # a list of (kind, index) per contact; the compiled kernel's (kinds, indices) arrays
    rows: np.ndarray
    y: np.ndarray | None
    iterations: int


def facet_normals(G: np.ndarray) -> np.ndarray:
    """Inward normals ``n_j = g_j x g_{j+1}`` of a pyramid with edges ``G`` (3, N), unit rows (N, 3)."""
    Nn = np.cross(G.T, np.roll(G, -1, axis=1).T)
    return Nn / np.linalg.norm(Nn, axis=1)[:, None]


def _basis(kind: int, j: int, G: np.ndarray | None, ray: np.ndarray | None) -> np.ndarray:
    if kind == INTERIOR:
        return np.eye(3)
    if kind == FACET:
        if not (G is not None):  # a facet's pyramid is given
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(a facet's pyramid is given)")
        N = G.shape[1]
        return np.column_stack((G[:, j], G[:, (j + 1) % N]))
    if kind == EDGE:
        if not (G is not None):  # an edge's pyramid is given
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(an edge's pyramid is given)")
        return G[:, j:j + 1]
    if kind == ON:
        if not (ray is not None):  # a ray contact's ray is given
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(a ray contact's ray is given)")
        return ray[:, None]
    return np.zeros((3, 0))


def classify(F: np.ndarray, G: np.ndarray, normals: np.ndarray, tol: float = 1e-7) -> tuple[int, int]:
    """The face of a pyramid that holds ``F`` (e.g. another solver's solution)."""
    scale = max(float(np.linalg.norm(F)), 1e-300)
    if scale < 1e-9:
        return APEX, 0
    act = np.flatnonzero(normals @ F <= tol * scale)
    N = G.shape[1]
    if len(act) == 0:
        return INTERIOR, 0
    if len(act) == 1:
        return FACET, int(act[0])
    if len(act) == 2:
        a, b = int(act[0]), int(act[1])
        if (a + 1) % N == b:
            return EDGE, b
        if (b + 1) % N == a:
            return EDGE, a
    return APEX, 0


def solve_force_qp(Hf: np.ndarray, gf: np.ndarray, W: np.ndarray, w: np.ndarray, pyramids: list, rays: list,
                   C: np.ndarray, l: np.ndarray, u: np.ndarray, faces: list | None = None,
                   rows: np.ndarray | None = None, max_changes: int = 12, primal_tol: float = 1e-9,
                   dual_tol: float = 1e-9) -> ForceResult:
    """Solve the force QP from a guess of the faces (see the module docstring).

    Args:
        Hf, gf: Objective over the forces (3k, 3k), (3k,).
        W, w: Equilibrium ``W F = w`` (6, 3k), (6,).
        pyramids: Per contact ``(G, normals)`` of its pyramid, or ``None`` for a sliding or unloaded contact.
        rays: Per contact the unit-normal-force direction ``(-mu d, 1)`` of a sliding contact, else ``None``.
        C, l, u: Force-bound rows over ``F``.
        faces: Per contact ``(kind, index)`` guess; default the interior (rolling) / on (sliding).
        rows: Working-set guess of the rows (``-1``, ``0``, ``+1``).
    """
    k = len(pyramids)
    mi = C.shape[0]
    hs = float(np.max(np.abs(Hf), initial=0.0))
    if hs > 0 and hs != 1.0:  # unit curvature (see handplan.step.active_set); multipliers scaled back
        res = solve_force_qp(Hf / hs, gf / hs, W, w, pyramids, rays, C, l, u, faces, rows, max_changes,
                             primal_tol, dual_tol)
        return res._replace(y=res.y * hs) if res.y is not None else res
    default = [(INTERIOR, 0) if pyramids[i] is not None else (ON, 0) if rays[i] is not None else (APEX, 0)
               for i in range(k)]
    fast = _compiled_faces(Hf, gf, W, w, pyramids, rays, C, l, u, default if faces is None else faces, rows,
                           faces is None, max_changes, primal_tol, dual_tol)
    if fast is not None:
        return fast
    restarted = faces is None
    faces = list(default if faces is None else faces)
    wc = np.zeros(mi, dtype=np.int8) if rows is None else np.array(rows, dtype=np.int8)
    wc[(wc < 0) & (l <= -_BIG)] = 0
    wc[(wc > 0) & (u >= _BIG)] = 0
    gscale = max(1.0, float(np.max(np.abs(gf), initial=0.0)), float(np.max(np.abs(w), initial=0.0)))
    its = 0
    alternative = None
    for _ in range(max_changes + 1):
        its += 1
        blocks = [_basis(faces[i][0], faces[i][1], pyramids[i][0] if pyramids[i] is not None else None, rays[i])
                  for i in range(k)]
        sizes = [b.shape[1] for b in blocks]
        nz = sum(sizes)
        V = np.zeros((3 * k, nz))
        c0 = 0
        for i, b in enumerate(blocks):
            V[3 * i:3 * i + 3, c0:c0 + sizes[i]] = b
            c0 += sizes[i]
        act = np.flatnonzero(wc)
        Cz = C @ V
        if len(act):
            live = np.any(np.abs(Cz[act]) > 0, axis=1)
            wc[act[~live]] = 0
            act = act[live]
        E = np.vstack((W @ V, Cz[act])) if len(act) else W @ V
        e = np.concatenate((w, np.where(wc[act] < 0, l[act], u[act]))) if len(act) else w
        # dependent rows eliminated when needed, then checked (handplan.step.active_set)
        # more rows than unknowns: dependent when consistent, so eliminated at once (their multipliers are
        # then found by the dual shift below)
        s, keep = _kkt_eliminating(V.T @ Hf @ V, V.T @ gf, E, e, 1e-10, always=E.shape[0] > nz)
        if s is not None and np.max(np.abs(E @ s[:nz] - e)) > 1e-10 * gscale:
            s = None  # the equilibrium is not met to the audit's accuracy (inconsistent rows)
        if s is None and alternative is not None:
            # the smaller face over-constrains the equilibrium: take the neighbouring face instead
            i_alt, face_alt = alternative
            faces[i_alt], alternative = face_alt, None
            continue
        alternative = None
        if s is None:
            if restarted:
                if all(f == d for f, d in zip(faces, default)) and not wc.any():
                    # even the largest faces cannot balance the object: the equilibrium rows are
                    # inconsistent whatever the signs (certificate: the least-squares residual)
                    return ForceResult(None, False, faces, wc, None, -its)
                break
            # the guess over-constrains the equilibrium: start again from the largest faces
            faces, restarted = list(default), True
            wc[:] = 0
            continue
        F = V @ s[:nz]
        lam = s[nz:]
        y = lam[:6]
        zr = np.zeros(mi)
        zr[act] = lam[6:]
        r = Hf @ F + gf + W.T @ y + (C.T @ zr if mi else 0.0)
        fscale = max(1.0, float(np.max(np.abs(F))))
        # primal: each force in its set, the inactive bounds met
        worst, what = primal_tol * fscale, None
        for i in range(k):
            kind, j = faces[i]
            if pyramids[i] is not None and kind != APEX:
                v = -(pyramids[i][1] @ F[3 * i:3 * i + 3])
                jj = int(np.argmax(v))
                if v[jj] > worst:
                    worst, what = v[jj], ("facet", i, jj)
            elif kind == ON:
                fn = F[3 * i + 2]
                if -fn > worst:
                    worst, what = -fn, ("off", i, 0)
        if mi:
            CF = C @ F
            v, j, side = most_violated(CF, l, u, wc == 0)
            if v > worst:
                worst, what = v, ("row", j, side)
        if what is not None:
            tag, i, j = what
            if tag == "row":
                if not np.any(Cz[i] != 0):
                    break
                wc[i] = j
            elif tag == "off":
                faces[i] = (OFF, 0)
            elif faces[i][0] == INTERIOR:
                N = pyramids[i][0].shape[1]
                faces[i] = _sector(F[3 * i:3 * i + 3], N)
                if faces[i][0] == APEX:
                    alternative = (i, (FACET, j))
            else:
                N = pyramids[i][0].shape[1]
                if faces[i][0] == FACET and j in ((faces[i][1] + 1) % N, (faces[i][1] - 1) % N):
                    alternative = (i, (FACET, j))
                faces[i] = _onto(faces[i], j, N)
            continue
        # dual: the gradient in the dual cone of each face, the active bounds' multipliers of the right sign
        dtol = dual_tol * max(gscale, float(np.max(np.abs(r), initial=0.0)), float(np.max(np.abs(Hf @ F), initial=0.0)))
        if len(keep) < E.shape[0]:
            # dependent rows (e.g. a symmetric grasp): the multipliers are not unique, lambda + N t for N
            # the left null space of the rows; look for a t that meets every dual condition
            shifted = _dual_shift(E, W, C, act, faces, pyramids, rays, r, zr, wc, dtol)
            if shifted is not None:
                dy, dz, dr = shifted
                y, zr, r = y + dy, zr + dz, r + dr
        worst, what = dtol, None
        for i in range(k):
            kind, j = faces[i]
            ri = r[3 * i:3 * i + 3]
            if pyramids[i] is not None:
                v = -(pyramids[i][0].T @ ri)
                jj = int(np.argmax(v))
                if v[jj] > worst:
                    worst, what = v[jj], ("release", i, jj)
            elif kind == OFF:
                v = -float(rays[i] @ ri)
                if v > worst:
                    worst, what = v, ("on", i, 0)
        wrong = -zr * wc
        if mi:
            j = int(np.argmax(wrong))
            if wrong[j] > worst:
                worst, what = wrong[j], ("drop", j, 0)
        if what is not None:
            tag, i, j = what
            if tag == "drop":
                wc[i] = 0
            elif tag == "on":
                faces[i] = (ON, 0)
            else:
                faces[i] = _release(faces[i], j, pyramids[i][0].shape[1])
            continue
        return ForceResult(F, True, faces, wc, y, its)
    return ForceResult(None, False, faces, wc, None, its)


def _compiled_faces(Hf: np.ndarray, gf: np.ndarray, W: np.ndarray, w: np.ndarray, pyramids: list, rays: list,
                    C: np.ndarray, l: np.ndarray, u: np.ndarray, faces: list, rows: np.ndarray | None, restarted: bool,
                    max_changes: int, primal_tol: float, dual_tol: float) -> ForceResult | None:
    """The face iteration compiled (:func:`handplan.step._kernels.force_faces`): its result, or ``None`` when
    Numba is absent or the iteration meets a case that the Python code below handles (the kernel bails;
    this function then changes nothing)."""
    from handplan.step import _kernels

    kern = _kernels.get("force_faces")
    if kern is None:
        return None
    k = len(pyramids)
    shapes: list = []
    pk = np.zeros(k, dtype=np.int64)
    for i, p in enumerate(pyramids):
        if p is None:
            continue
        for s_, q in enumerate(shapes):
            if q is p:
                pk[i] = s_ + 1
                break
        else:
            if len(shapes) == 2:
                return None  # more than two pyramid shapes: the Python code
            shapes.append(p)
            pk[i] = len(shapes)
    if not shapes:
        shapes = [(np.zeros((3, 1)), np.zeros((1, 3)))]
    if len(shapes) == 1:
        shapes.append(shapes[0])
    ray_arr = np.zeros((k, 3))
    isray = np.zeros(k, dtype=np.bool_)
    for i, r in enumerate(rays):
        if r is not None:
            ray_arr[i] = r
            isray[i] = True
    fk = np.array([f[0] for f in faces], dtype=np.int64)
    fj = np.array([f[1] for f in faces], dtype=np.int64)
    mi = C.shape[0]
    wc = np.zeros(mi, dtype=np.int64) if rows is None else np.array(rows, dtype=np.int64)
    wc[(wc < 0) & (l <= -_BIG)] = 0
    wc[(wc > 0) & (u >= _BIG)] = 0
    f = np.ascontiguousarray
    status, F, y, its = kern(f(Hf, dtype=float), f(gf, dtype=float), f(W, dtype=float), f(w, dtype=float), pk,
                             f(shapes[0][0], dtype=float), f(shapes[0][1], dtype=float),
                             f(shapes[1][0], dtype=float), f(shapes[1][1], dtype=float), ray_arr, isray,
                             f(C, dtype=float).reshape(mi, 3 * k), f(l, dtype=float), f(u, dtype=float),
                             fk, fj, wc, restarted, max_changes, primal_tol, dual_tol)
    if status == _kernels.BAIL:
        return None
    out_faces = [(int(a), int(b)) for a, b in zip(fk, fj)]
    if status == _kernels.INFEASIBLE:
        return ForceResult(None, False, out_faces, wc.astype(np.int8), None, -int(its))
    if status == _kernels.VERIFIED:
        return ForceResult(F, True, out_faces, wc.astype(np.int8), y, int(its))
    return ForceResult(None, False, out_faces, wc.astype(np.int8), None, int(its))


def _dual_shift(E: np.ndarray, W: np.ndarray, C: np.ndarray, act: np.ndarray, faces: list, pyramids: list, rays: list,
                r: np.ndarray, zr: np.ndarray, wc: np.ndarray,
                dtol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """A shift of the multipliers along the left null space of the dependent rows ``E`` that meets the
    dual conditions (feasibility LP), as ``(dy, dz, dr)``; ``None`` when there is none."""
    U, sv, _ = np.linalg.svd(E)
    rank = int(np.sum(sv > 1e-9 * max(float(sv[0]) if len(sv) else 0.0, 1e-300)))
    Nl = U[:, rank:]  # (m, d)
    if Nl.shape[1] == 0:
        return None
    dW = W.T @ Nl[:6]
    dC = C[act].T @ Nl[6:] if len(act) else np.zeros_like(dW)
    M = dW + dC  # dr = M t
    rows: list[np.ndarray] = []  # rows t >= rhs
    rhs: list[np.ndarray] = []
    for i, (p, ray) in enumerate(zip(pyramids, rays)):
        Mi, ri = M[3 * i:3 * i + 3], r[3 * i:3 * i + 3]
        if p is not None:
            rows.append(p[0].T @ Mi)
            rhs.append(-(p[0].T @ ri) - dtol)
        elif faces[i][0] == OFF:
            rows.append((ray @ Mi)[None, :])
            rhs.append(np.array([-(ray @ ri) - dtol]))
    dz = np.zeros((len(zr), Nl.shape[1]))
    if len(act):
        dz[act] = Nl[6:]
        sgn = wc[act].astype(float)[:, None]
        rows.append(sgn * Nl[6:])
        rhs.append(-sgn[:, 0] * zr[act] - dtol)
    if not rows:
        return None
    G, h = np.vstack(rows), np.concatenate(rhs)
    d = Nl.shape[1]
    if d == 1:  # an interval: G t >= h row by row
        a, c = G[:, 0], h
        scale = max(1e-300, float(np.max(np.abs(a))))
        pos, neg, zero = a > 1e-12 * scale, a < -1e-12 * scale, np.abs(a) <= 1e-12 * scale
        if np.any(c[zero] > 0):
            return None
        lo = float(np.max(c[pos] / a[pos])) if pos.any() else -np.inf
        hi = float(np.min(c[neg] / a[neg])) if neg.any() else np.inf
        if lo > hi:
            return None
        t = np.array([0.0 if lo <= 0.0 <= hi else lo if np.isfinite(lo) else hi])
    else:
        from scipy.optimize import linprog

        res = linprog(np.zeros(d), A_ub=-G, b_ub=-h, bounds=[(None, None)] * d, method="highs")
        if res.status != 0:
            return None
        t = res.x
    return Nl[:6] @ t, dz @ t, M @ t


def _sector(F: np.ndarray, N: int) -> tuple:
    """The facet whose angular sector holds the tangential part of ``F`` (outside the pyramid), or the
    apex when ``F`` points away from the cone."""
    if F[2] <= 0:
        return APEX, 0
    phi = np.arctan2(F[1], F[0]) % (2 * np.pi)
    return FACET, int(phi // (2 * np.pi / N)) % N


def _onto(face: tuple, j: int, N: int) -> tuple:
    """The smaller face reached when facet ``j`` is violated from ``face``."""
    kind, f = face
    if kind == INTERIOR:
        return FACET, j
    if kind == FACET:
        if j == (f + 1) % N:
            return EDGE, (f + 1) % N
        if j == (f - 1) % N:
            return EDGE, f
        return EDGE, (f + 1) % N if (j - f) % N <= N // 2 else f
    return APEX, 0


def _release(face: tuple, j: int, N: int) -> tuple:
    """The larger face reached when the gradient pulls the force towards edge ``j``."""
    kind, f = face
    if kind == APEX:
        return EDGE, j
    if kind == EDGE:
        return (FACET, f) if (j - f) % N <= N // 2 else (FACET, (f - 1) % N)
    return INTERIOR, 0
