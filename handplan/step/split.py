r"""The step QP split into a kinematic QP and a force QP (the fast step core).

With the contact modes and slip directions fixed, the step QP of :mod:`handplan.step.joint_qp` separates
exactly: no built-in objective term or limit couples the joint velocities with the contact forces, and
the only link between them, the slip direction ``d_i`` of a sliding contact, is fixed. So

.. math:: \Phi^\star(\text{modes}, d) = \Phi_{kin}^\star(\text{modes}, d) + \Phi_{force}^\star(\text{modes}, d)

with two small QPs:

- **kinematic QP**, variables :math:`x_k = (\dot q, s_i)`: contact maintenance (eq. 20 with gap
  feedback) :math:`-B_{z,i}\dot q = \kappa\,\mathrm{gap}_i/\Delta t - a_{z,i}`; rolling
  :math:`v_{t,i} = a_{t,i} - B_{t,i}\dot q = 0`; sliding :math:`v_{t,i} = s_i d_i`, :math:`s_i \ge 0`;
  pure rolling also :math:`\omega_{z,i} = 0`; free slip (relaxed and unloaded contacts) no slip row;
  joint bounds; the objective terms on :math:`\dot q`, slip and spin, which are all quadratic in
  :math:`\dot q` through :math:`v_i = a_i - B_i\dot q`, :math:`\omega_i = c_i - D_i\dot q` (eq. 10);
- **force QP**, variables: edge weights :math:`\lambda_i \ge 0` of the friction pyramid (rolling; the
  circumscribed pyramid for the relaxation), the normal force :math:`F_{n,i} \ge 0` of a sliding contact
  with :math:`F_{t,i} = -\mu F_{n,i} d_i` (eq. 23 with the sign of ``docs/method.md``), nothing for an
  unloaded contact (:math:`F_i = 0`); dynamic equilibrium :math:`\sum_i W_i F_i = w` (eqs. 15-17 with
  inertia); the force bounds (eq. 31); the objective terms on the forces.

A user objective term or limit that couples the two (a non-zero block of ``H`` between :math:`\dot q`,
slip or spin and the forces, or a limit row that touches both) makes :meth:`SplitStep.separable` false
and the planner uses the joint QP instead.

Each part is solved by a verified active-set shortcut, started from the working set that the same part
and assignment had last time (this step or the previous one), and accepted only when the KKT conditions
of the whole part hold:

- kinematic QP (:func:`handplan.step.active_set.solve_active_set`): the shortcut; else ProxSuite (one
  warm-started QP object per assignment) and then DAQP, each answer's working set verified the same way;
  else the phase-1 least-squares QP decides infeasibility; when it finds the rows consistent only to
  within the primal tolerance (nearly dependent rows whose right-hand sides disagree by ~1e-9), the
  nearest consistent problem (the equalities shifted by the phase-1 slacks) is solved and verified
  (path ``"nearest"``);
- force QP (:func:`handplan.step.force_qp.solve_force_qp`, on the pyramids' faces): the shortcut; else a Farkas
  certificate (the cached one of the assignment, then non-negative least squares on the equilibrium in
  edge form: its residual ``r`` has :math:`A^T r \ge 0`, :math:`b^T r < 0`); else DAQP on the facet form
  (then the edge form), its faces verified; else the phase-1 QP.

The share of parts each path solved is counted in :attr:`SplitStep.stats`.

**Slip-direction derivatives.** With :math:`\theta_i` the angle of :math:`d_i`, the derivative of an
assignment's optimal value follows from the parts' multipliers (envelope theorem):
:math:`\partial\Phi^\star/\partial\theta_i = \lambda^T (\partial E/\partial\theta_i)\,x` over the rows
and objective entries that hold :math:`d_i` (the slip row pair of the kinematic QP, the force map of the
force QP).
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple, Sequence

import numpy as np

from handplan.step import _kernels
from handplan.step.active_set import INF, ActiveSetResult, solve_active_set, working_set_of
from handplan.step.force_qp import APEX, INTERIOR, OFF, ON, ForceResult, classify, facet_normals, solve_force_qp
from handplan.step.backends import QPProblem
from handplan.step.joint_qp import PURE_ROLL, RELAXED, ROLL, SLIDE, UNLOADED, Prepared, StepQP, StepSolution, pyramid_edges

#: Facets of the circumscribed pyramid of the relaxation (the bound of a sliding contact).
RELAXED_FACETS = 64

_BIG = INF / 2

#: Kinematic role of each mode: rolling, pure rolling, sliding along ``d``, free slip.
K_ROLL, K_PURE, K_SLIDE, K_FREE = 0, 1, 2, 3
#: Force role of each mode: inscribed pyramid, sliding on the cone's edge, circumscribed pyramid, none.
F_IN, F_SLIDE, F_OUT, F_ZERO = 0, 1, 2, 3

_KIN_ROLE = {ROLL: K_ROLL, PURE_ROLL: K_PURE, SLIDE: K_SLIDE, RELAXED: K_FREE, UNLOADED: K_FREE}
_FORCE_ROLE = {ROLL: F_IN, PURE_ROLL: F_IN, SLIDE: F_SLIDE, RELAXED: F_OUT, UNLOADED: F_ZERO}


class PartSolution(NamedTuple):
    """One part (kinematic or force QP) of an assignment.

    Attributes:
        status: ``"solved"``, ``"infeasible"`` or ``"failed"``.
        value: Its optimal value (``inf`` unless solved).
        x: Its solution.
        grad: ``d value / d theta_i`` for each contact (zero where the part has no direction).
        path: Which path solved it (``"shortcut"``, ``"proxsuite"``, ``"daqp"``, ``"certificate"``,
            ``"phase1"``, ``"failed"``).
    """

    status: str
    value: float
    x: np.ndarray | None
    grad: np.ndarray | None
    path: str


def _unit_rows(M: np.ndarray, *vecs: np.ndarray):
    """Rows of ``M`` scaled to unit norm (``vecs`` scaled with them); returns the norms too."""
    nr = np.sqrt(np.einsum("ij,ij->i", M, M))
    nr[nr < 1e-12] = 1.0
    return (M / nr[:, None], *[np.where(np.abs(v) < _BIG, v / nr, v) for v in vecs], nr)


class SplitStep:
    """Evaluates mode assignments of a step through the split QPs (see the module docstring).

    Args:
        step_qp: The joint :class:`StepQP` (objectives, limits, friction, pyramid, gap gain, regularisation).
        use_proxsuite: Whether ProxSuite is the first fallback of the shortcut (the default solver); when
            false, DAQP is.
    """

    def __init__(self, step_qp: StepQP, use_proxsuite: bool = True):
        self.sq = step_qp
        self.use_proxsuite = use_proxsuite
        self._ws: dict = {}  # (part, key) -> (rows, bounds) working set
        self._prox: dict = {}  # (part, key, dims) -> proxqp object
        self._farkas: dict = {}  # force key -> Farkas vector
        self._force_static: dict = {}  # force roles -> (pyramid kinds, ray flags, sliding flags)
        self._static_last = None  # (objective and rows, what begin() takes from them alone)
        self.stats = {"shortcut": 0, "proxsuite": 0, "daqp": 0, "nearest": 0, "certificate": 0, "phase1": 0,
                      "failed": 0}
        self.prep: Prepared | None = None
        #: ``on_part(record)`` after each part QP solved (benchmarks): ``kind``, ``roles``, ``qp``
        #: (:class:`handplan.step.backends.QPProblem`; the force QP in :meth:`force_problem` form), ``x``, ``status``,
        #: ``path``, ``seconds``. ``None`` (the default) costs nothing.
        self.on_part = None

    def reset(self) -> None:
        self._ws.clear()
        self._prox.clear()
        self._farkas.clear()

    # ------------------------------------------------------------------------------------------------
    @staticmethod
    def separable(prep: Prepared) -> bool:
        """Whether no objective term or limit couples :math:`\\dot q`, slip or spin with the forces."""
        st = prep.state
        f = st.force_slice
        # the kinematic variables are q' (before the forces) and slip and spin (after them): two slices
        Hy = prep.Hy
        if Hy[:f.start, f].any() or Hy[f.stop:, f].any():
            return False
        Cy = prep.Cy
        if Cy.shape[0]:
            touches_k = Cy[:, :f.start].any(axis=1) | Cy[:, f.stop:].any(axis=1)
            touches_f = Cy[:, f].any(axis=1)
            if np.any(touches_k & touches_f):
                return False
        return True

    def begin(self, prep: Prepared) -> None:
        r"""The step's data shared by every assignment: the kinematic objective over :math:`\dot q`
        (:math:`y_K = Y_K\dot q + y_{0K}` substituted), the force objective, the rows of each part."""
        st = prep.state
        n, k = st.n, st.k
        self.prep = prep
        f = st.force_slice
        static = self._static_step(prep)
        kin, Hkk, Hf, hf_scale, Hf_unit, Ck0, ly_k, uy_k, Cf, lf, uf = static
        Yk = prep.Yq[kin]
        y0k = prep.y0[kin]
        gk = prep.gy[kin]
        self.Hq = np.ascontiguousarray(Yk.T @ Hkk @ Yk)
        self.gq = np.ascontiguousarray(Yk.T @ (Hkk @ y0k + gk))
        self.cq = float(0.5 * y0k @ Hkk @ y0k + gk @ y0k)
        self.Hf = Hf
        self.gf = prep.gy[f]
        self.cf = 0.0
        if Ck0 is not None:
            shift = Ck0 @ y0k
            self.Ck = Ck0 @ Yk
            self.lk = np.where(ly_k > -_BIG, ly_k - shift, -INF)
            self.uk = np.where(uy_k < _BIG, uy_k - shift, INF)
        else:
            self.Ck = np.zeros((0, n))
            self.lk = self.uk = np.zeros(0)
        self.Cf, self.lf, self.uf = Cf, lf, uf
        # the force objective at unit curvature (as solve_force_qp scales it), for the compiled kernel
        self._hf_scale = hf_scale
        self._Hf_unit = Hf_unit
        self._gf_unit = np.ascontiguousarray(self.gf / hf_scale)
        sq = self.sq
        self.maint = -st.B[:, 2, :]
        self.maint_rhs = sq.gap_gain * st.gap / st.dt - st.a[:, 2]
        self.Wstack = np.concatenate(list(st.wrench_map), axis=1)  # (6, 3k)
        self.qlo, self.qhi = prep.qdot_lower, prep.qdot_upper
        self.bad_bounds = bool(np.any(self.qlo > self.qhi + 1e-12))
        self._pyramids(sq)
        self._perp: dict = {}
        self.cache_kin: dict = {}
        self.cache_force: dict = {}
        self._fstep: dict = {}  # force roles -> (pyramid kinds, ray flags, sliding flags, floorless)
        self._kin_data: dict = {}
        self._sign_data = None
        self._no_rays = np.zeros((k, 3))
        self._no_cert = np.zeros(6)
        self.Wstack = np.ascontiguousarray(self.Wstack)

    def _static_step(self, prep: Prepared) -> tuple:
        """What ``begin`` takes from the objective and rows alone: kept while the step QP hands out the same
        read-only ``Hy``, ``Cy``, ``ly``, ``uy`` (``StepQP.prepare`` keeps them while no term or limit can
        change them), else made anew."""
        objs = (prep.Hy, prep.Cy, prep.ly, prep.uy)
        last = self._static_last
        if last is not None and all(a is b for a, b in zip(last[0], objs)) and \
                not any(a.flags.writeable for a in objs):
            return last[1]
        st = prep.state
        n, k = st.n, st.k
        f = st.force_slice
        kin = np.r_[0:n, n + 3 * k:st.ny]
        Hkk = prep.Hy[np.ix_(kin, kin)]
        Hf = prep.Hy[f, f]
        hs = float(np.max(np.abs(Hf), initial=0.0))
        hs = hs if hs > 0 else 1.0
        if prep.Cy.shape[0]:
            touches_f = np.any(prep.Cy[:, f] != 0, axis=1)
            Ck0 = prep.Cy[~touches_f][:, kin]
            ly_k, uy_k = prep.ly[~touches_f], prep.uy[~touches_f]
            Cf = prep.Cy[touches_f][:, f]
            lf, uf = prep.ly[touches_f], prep.uy[touches_f]
        else:
            Ck0 = ly_k = uy_k = None
            Cf, lf, uf = np.zeros((0, 3 * k)), np.zeros(0), np.zeros(0)
        Cf = np.ascontiguousarray(Cf, dtype=float).reshape(-1, 3 * k)
        static = (kin, Hkk, Hf, hs, np.ascontiguousarray(Hf / hs), Ck0, ly_k, uy_k, Cf, lf, uf)
        self._static_last = (objs, static)
        return static

    def _pyramids(self, sq) -> None:
        """The rolling (inscribed) and relaxation (circumscribed) pyramids with their facet normals, made
        once for the step QP's friction and facets (they do not change from step to step)."""
        key = (sq.mu, sq.facets, id(sq.E_in))
        if getattr(self, "_pyr_key", None) == key:
            return
        self._pyr_key = key
        self.pyr_in = (sq.E_in, facet_normals(sq.E_in)) if sq.mu > 0 else None
        # the relaxation's circumscribed pyramid: finer than the rolling one (a tighter bound costs nothing
        # here, the forces are the variables and only the facet checks grow)
        E_out = pyramid_edges(sq.mu, max(sq.facets, RELAXED_FACETS), outer=True)
        self.pyr_out = (E_out, facet_normals(E_out)) if sq.mu > 0 else None
        dummy = (np.zeros((3, 1)), np.zeros((1, 3)))
        pin, pout = self.pyr_in or dummy, self.pyr_out or dummy
        self._G = (None, np.ascontiguousarray(pin[0]), np.ascontiguousarray(pout[0]))
        self._Nn = (None, np.ascontiguousarray(pin[1]), np.ascontiguousarray(pout[1]))

    # ------------------------------------------------------------------------------------------------
    def kinematic(self, roles: tuple, dirs: np.ndarray) -> PartSolution:
        """The kinematic QP of per-contact kinematic roles (``K_*``) and slip directions ``dirs`` (k, 2)."""
        key = roles if K_SLIDE not in roles else None
        if key is not None and key in self.cache_kin:
            return self.cache_kin[key]
        st = self.prep.state
        n = st.n
        if self.bad_bounds:
            return PartSolution("infeasible", math.inf, None, None, "certificate")
        data = self._kin_data.get(roles)
        if data is None:
            data = self._kin_data[roles] = self._kin_rows(roles)
        A0, b0, sl, slip_rows, H, g, C, l, u, lb, ub, scaled = data
        ns = len(sl)
        kern = _kernels.get("kin_shortcut") if self.on_part is None else None
        if kern is not None:
            # the compiled shortcut of the whole part; a guess it cannot verify goes the full way below
            wkey = ("kin", roles)
            ws = self._ws.get(wkey)
            wc = np.zeros(C.shape[0], dtype=np.int64) if ws is None else ws[0].astype(np.int64)
            wb = np.zeros(H.shape[0], dtype=np.int64) if ws is None else ws[1].astype(np.int64)
            Hs, gs, hs = scaled
            status, x, _, val, grad, _ = kern(A0, b0, self._sl_arr(sl), self._sl_arr([slip_rows[i] for i in sl]),
                                              np.ascontiguousarray(dirs, dtype=float), n, Hs, gs, hs, self.Hq,
                                              self.gq, self.cq, self.sq.lambda_reg, C, l, u, lb, ub, wc, wb,
                                              ws is None)
            if status == _kernels.VERIFIED:
                self._ws[wkey] = (wc.astype(np.int8), wb.astype(np.int8))
                self.stats["shortcut"] += 1
                out = PartSolution("solved", float(val), x, grad, "shortcut")
                if key is not None:
                    self.cache_kin[key] = out
                return out
        if ns:
            # the slip columns: row pair r of contact i is [-B_t, -d_i s_i] = -a_t, unit-scaled
            A = A0.copy()
            b = b0.copy()
            na = np.ones(A.shape[0])
            for j, i in enumerate(sl):
                r = slip_rows[i]
                for t in (0, 1):
                    A[r + t, n + j] = -dirs[i, t]
                    nr = math.sqrt(float(A[r + t] @ A[r + t]))
                    na[r + t] = nr if nr >= 1e-12 else 1.0
            A /= na[:, None]
            b /= na
        else:
            A, b, na = A0, b0, None
        t0 = time.perf_counter() if self.on_part is not None else 0.0
        sol = self._solve(("kin", roles), H, g, A, b, C, l, u, lb, ub, scaled)
        if self.on_part is not None:
            self.on_part({"kind": "kinematic", "roles": roles, "seconds": time.perf_counter() - t0,
                          "status": sol[0], "path": sol[4], "x": sol[1],
                          "qp": QPProblem(H, g, A, b, C, l, u, lb, ub)})
        if sol[0] != "solved":
            out = PartSolution(sol[0], math.inf, None, None, sol[4])
        else:
            x, y = sol[1], sol[2]
            reg = self.sq.lambda_reg
            xq = x[:n]
            val = float(0.5 * xq @ self.Hq @ xq + self.gq @ xq + self.cq + reg * x[n:] @ x[n:])
            grad = np.zeros(st.k)
            for j, i in enumerate(sl):
                # row pair (unit-scaled) r: [-B_t, -d] x = -a_t ; d/dtheta of the unscaled rows: -s d'
                r = slip_rows[i]
                s_ = x[n + j]
                grad[i] = float(y[r] / na[r] * (s_ * dirs[i, 1]) + y[r + 1] / na[r + 1] * (-s_ * dirs[i, 0]))
            out = PartSolution("solved", val, x, grad, sol[4])
        if key is not None:
            self.cache_kin[key] = out
        return out

    @staticmethod
    def _sl_arr(values) -> np.ndarray:
        return np.asarray(values, dtype=np.int64).reshape(-1)

    def _kin_rows(self, roles: tuple):
        """The kinematic QP's data of a role assignment, but for the slip columns (which hold ``d_i``):
        rows unit-scaled where they do not depend on ``d``; the slip rows unscaled, with zero slip columns."""
        st = self.prep.state
        n, k = st.n, st.k
        sl = [i for i in range(k) if roles[i] == K_SLIDE]
        ns = len(sl)
        nx = n + ns
        rows = [np.hstack((self.maint, np.zeros((k, ns))))]
        rhs = [self.maint_rhs]
        slip_rows = {}
        r0 = k
        for i in range(k):
            ro = roles[i]
            if ro == K_FREE:
                continue
            R = np.zeros((2, nx))
            R[:, :n] = -st.B[i, :2]
            if ro == K_SLIDE:
                slip_rows[i] = r0
            rows.append(R)
            rhs.append(-st.a[i, :2])
            r0 += 2
            if ro == K_PURE:
                R = np.zeros((1, nx))
                R[0, :n] = -st.D[i, 2]
                rows.append(R)
                rhs.append([-st.c[i, 2]])
                r0 += 1
        A = np.vstack(rows)
        b = np.concatenate([np.atleast_1d(v) for v in rhs])
        if ns:
            # unit-scale the rows that hold no slip column now; the slip rows are scaled per direction
            fixed = np.ones(A.shape[0], dtype=bool)
            for i in sl:
                fixed[slip_rows[i]:slip_rows[i] + 2] = False
            Af, bf, _ = _unit_rows(A[fixed], b[fixed])
            A[fixed], b[fixed] = Af, bf
        else:
            A, b, _ = _unit_rows(A, b)
        H = np.zeros((nx, nx))
        H[:n, :n] = self.Hq
        H[n:, n:] = 2 * self.sq.lambda_reg * np.eye(ns)
        g = np.zeros(nx)
        g[:n] = self.gq
        if self.Ck.shape[0]:
            C = np.hstack((self.Ck, np.zeros((self.Ck.shape[0], ns))))
            C, l, u, _ = _unit_rows(C, self.lk, self.uk)
        else:
            C, l, u = np.zeros((0, nx)), np.zeros(0), np.zeros(0)
        lb = np.concatenate((self.qlo, np.zeros(ns)))
        ub = np.concatenate((self.qhi, np.full(ns, INF)))
        hs = float(np.max(np.abs(H), initial=0.0))
        hs = hs if hs > 0 else 1.0
        c = np.ascontiguousarray
        scaled = (c(H / hs), c(g / hs), hs)  # unit curvature, as solve_active_set scales it
        return c(A), c(b), sl, slip_rows, H, g, c(C), c(l), c(u), c(lb), c(ub), scaled

    def force(self, roles: tuple, dirs: np.ndarray) -> PartSolution:
        """The force QP of per-contact force roles (``F_*``) and slip directions ``dirs`` (k, 2), on the
        pyramids' faces (:mod:`handplan.step.force_qp`)."""
        key = roles if F_SLIDE not in roles else None
        if key is not None and key in self.cache_force:
            return self.cache_force[key]
        t0 = time.perf_counter() if self.on_part is not None else 0.0
        out = self._force(roles, dirs)
        if self.on_part is not None:
            self.on_part({"kind": "force", "roles": roles, "seconds": time.perf_counter() - t0,
                          "status": out.status, "path": out.path, "x": out.x,
                          "qp": self.force_problem(roles, dirs)})
        if key is not None:
            self.cache_force[key] = out
        return out

    def _force(self, roles: tuple, dirs: np.ndarray) -> PartSolution:
        st = self.prep.state
        k = st.k
        mu = self.sq.mu
        step = self._fstep.get(roles)
        if step is None:
            static = self._force_static.get(roles)
            if static is None:
                static = self._force_static[roles] = self._static_of(roles)
            step = self._fstep[roles] = (*static, self._floorless_of(roles))
        pk, isray, slide, floorless = step
        if floorless:
            # a force floor on a contact that carries no force: infeasible, whatever the rest
            return PartSolution("infeasible", math.inf, None, None, "certificate")
        if isray.any():
            rays = np.zeros((k, 3))
            for i in range(k):
                if isray[i]:
                    if slide[i]:
                        rays[i] = (-mu * dirs[i, 0], -mu * dirs[i, 1], 1.0)
                    else:  # no friction: the pyramid is its axis, a force along the normal only
                        rays[i, 2] = 1.0
        else:
            rays = self._no_rays
        if self.Cf.shape[0] and self._sign_certificate(pk, isray, rays):
            self.stats["certificate"] += 1
            return PartSolution("infeasible", math.inf, None, None, "certificate")
        fk = self._farkas.get(roles)
        wkey = ("force", roles)
        ws = self._ws.get(wkey)
        res = None
        kern = _kernels.get("force_part")
        if kern is not None:
            # the cached certificate, the faces and a new certificate (NNLS) in one compiled call
            if ws is None:
                ffk = np.where(pk > 0, INTERIOR, np.where(isray, ON, APEX)).astype(np.int64)
                ffj = np.zeros(k, dtype=np.int64)
                wc = np.zeros(self.Cf.shape[0], dtype=np.int64)
            else:
                ffk, ffj, wc = ws[0][0].copy(), ws[0][1].copy(), ws[1].copy()
            status, F, y, its = kern(self._Hf_unit, self._gf_unit, self.Wstack, st.wrench, pk, self._G[1],
                                     self._Nn[1], self._G[2], self._Nn[2], rays, isray, self.Cf, self.lf, self.uf,
                                     ffk, ffj, wc, ws is None, 12, 1e-9, 1e-9,
                                     self._no_cert if fk is None else fk, fk is not None)
            if status == _kernels.FARKAS:
                self._farkas[roles] = y
            if status in (_kernels.INFEASIBLE, _kernels.FARKAS, _kernels.CACHED):
                self.stats["certificate"] += 1
                return PartSolution("infeasible", math.inf, None, None, "certificate")
            if status == _kernels.VERIFIED:
                res = ForceResult(F, True, (ffk, ffj), wc, y * self._hf_scale, its)
            elif status == _kernels.UNVERIFIED:
                res = ForceResult(None, False, (ffk, ffj), wc, None, its)
        elif fk is not None and _wrench_certificate(fk, self.Wstack, st.wrench, pk, self._G, rays, isray):
            self.stats["certificate"] += 1
            return PartSolution("infeasible", math.inf, None, None, "certificate")
        pyr = ray_list = None
        if res is None or not res.verified:
            pyr = [self.pyr_in if pk[i] == 1 else self.pyr_out if pk[i] == 2 else None for i in range(k)]
            ray_list = [rays[i] if isray[i] else None for i in range(k)]
        if res is None:  # no Numba, or the kernel met a case for the Python solver
            faces = None if ws is None else [(int(a), int(b)) for a, b in zip(ws[0][0], ws[0][1])]
            res = solve_force_qp(self.Hf, self.gf, self.Wstack, st.wrench, pyr, ray_list, self.Cf, self.lf,
                                 self.uf, faces, ws[1] if ws else None)
            if res.iterations < 0:
                self.stats["certificate"] += 1
                return PartSolution("infeasible", math.inf, None, None, "certificate")
        path = "shortcut"
        if not res.verified:
            A_e, b_e, Y_e = self._edge_form(roles, dirs)
            res, path = self._force_fallback(roles, dirs, pyr, ray_list, A_e, b_e, Y_e)
            if res is None:  # path: "certificate" or "phase1" (infeasible), or "failed"
                return PartSolution("failed" if path == "failed" else "infeasible", math.inf, None, None, path)
        self.stats[path] += 1
        faces = res.faces
        if not isinstance(faces, tuple):
            faces = (np.array([f[0] for f in faces], dtype=np.int64), np.array([f[1] for f in faces], dtype=np.int64))
        self._ws[wkey] = (faces, np.asarray(res.rows, dtype=np.int64))
        F = res.F
        HF = self.Hf @ F
        val = float(0.5 * F @ HF + self.gf @ F + self.cf)
        grad = np.zeros(k)
        if F_SLIDE in roles:
            gradF = HF + self.gf + self.Wstack.T @ res.y
            for i in range(k):
                if roles[i] == F_SLIDE:
                    fn = F[3 * i + 2]
                    grad[i] = float(fn * mu * (gradF[3 * i] * dirs[i, 1] - gradF[3 * i + 1] * dirs[i, 0]))
        return PartSolution("solved", val, F, grad, path)

    def _static_of(self, roles: tuple):
        """Per force-role assignment: each contact's pyramid (1 inscribed, 2 circumscribed, 0 none), whether
        its force is a ray, and whether it slides (the same every step: they depend on the roles and ``mu``
        only)."""
        k, mu = len(roles), self.sq.mu
        pk = np.zeros(k, dtype=np.int64)
        isray = np.zeros(k, dtype=np.bool_)
        for i, ro in enumerate(roles):
            if mu == 0 and ro in (F_IN, F_OUT) or ro == F_SLIDE:
                isray[i] = True
            elif ro == F_IN:
                pk[i] = 1
            elif ro == F_OUT:
                pk[i] = 2
        return pk, isray, np.array([ro == F_SLIDE for ro in roles])

    def _sign_certificate(self, pk: np.ndarray, isray: np.ndarray, rays: np.ndarray) -> bool:
        r"""Is a force-bound row unreachable by sign alone? Every force is a non-negative combination of its
        set's generators (the pyramid's edges, the sliding ray, nothing when unloaded), so a row
        :math:`l \le c^T F` whose coefficients :math:`c^T g` over every generator are :math:`\le 0` cannot
        reach a bound :math:`l > 0` (and :math:`c^T g \ge 0` everywhere cannot reach :math:`u < 0`): e.g. a
        grip margin on a sliding contact, whose force lies on the cone's edge. Only the rows with such a
        bound are looked at; the pyramids' coefficients are made once a step."""
        sign = self._sign_data
        if sign is None:
            C, l, u = self.Cf, self.lf, self.uf
            rows = np.flatnonzero((l > 1e-12) | (u < -1e-12))
            Cr = C[rows]
            k = C.shape[1] // 3
            ext = {}
            for i in range(k):
                Ci = Cr[:, 3 * i:3 * i + 3]
                for kind in (1, 2):
                    cg = Ci @ self._G[kind]
                    ext[i, kind] = (cg.max(axis=1), cg.min(axis=1))
            scale = 1e-12 * max(1.0, float(np.max(np.abs(C), initial=0.0)))
            sign = self._sign_data = (rows, Cr, ext, l[rows] > 1e-12, u[rows] < -1e-12, scale)
        rows, Cr, ext, need_pos, need_neg, scale = sign
        if not len(rows):
            return False
        hi = np.zeros(len(rows))
        lo = np.zeros(len(rows))
        for i in range(len(pk)):
            if pk[i]:
                mx, mn = ext[i, int(pk[i])]
            elif isray[i]:
                mx = mn = Cr[:, 3 * i:3 * i + 3] @ rays[i]
            else:
                continue
            np.maximum(hi, mx, out=hi)
            np.minimum(lo, mn, out=lo)
        return bool(np.any((hi <= scale) & need_pos) or np.any((lo >= -scale) & need_neg))

    def _floorless_of(self, roles: tuple) -> bool:
        """Whether a force bound of this step that excludes zero falls on contacts that all carry no force."""
        C, l, u = self.Cf, self.lf, self.uf
        if not C.shape[0]:
            return False
        rows = np.flatnonzero((l > 1e-12) | (u < -1e-12))
        if not len(rows):
            return False
        k = len(roles)
        zero = np.array([ro == F_ZERO for ro in roles])
        carries = np.any(C[rows].reshape(len(rows), k, 3)[:, ~zero, :] != 0, axis=(1, 2))
        return bool(not np.all(carries))

    def force_problem(self, roles: tuple, dirs: np.ndarray) -> QPProblem:
        r"""The force QP in the solver-neutral form of :class:`handplan.step.backends.QPProblem` (for benchmarks and
        tests): variables ``F`` (3k); :math:`WF = w`; a sliding contact's force on its ray
        (:math:`F_i \times`-free rows :math:`t_1^TF_i = t_2^TF_i = 0` with :math:`t_{1,2} \perp (-\mu d_i, 1)`,
        and :math:`F_{n,i} \ge 0`), an unloaded contact's force zero; facet rows :math:`n_j^TF_i \ge 0`
        of each pyramid; the force-bound rows."""
        st = self.prep.state
        k, mu = st.k, self.sq.mu
        A_rows, b_rows, C_rows, l_rows, u_rows = [self.Wstack], [st.wrench], [], [], []
        for i in range(k):
            ro = roles[i]
            sel = np.zeros((3, 3 * k))
            sel[:, 3 * i:3 * i + 3] = np.eye(3)
            if ro == F_ZERO:
                A_rows.append(sel)
                b_rows.append(np.zeros(3))
            elif ro == F_SLIDE or mu == 0:
                ray = np.array([-mu * dirs[i, 0], -mu * dirs[i, 1], 1.0]) if ro == F_SLIDE else np.array([0, 0, 1.0])
                U = np.linalg.svd(ray[None, :])[2][1:]  # two unit vectors orthogonal to the ray
                A_rows.append(U @ sel)
                b_rows.append(np.zeros(2))
                C_rows.append(sel[2:3])
                l_rows.append([0.0])
                u_rows.append([INF])
            else:
                Nn = (self.pyr_in if ro == F_IN else self.pyr_out)[1]
                C_rows.append(Nn @ sel)
                l_rows.append(np.zeros(Nn.shape[0]))
                u_rows.append(np.full(Nn.shape[0], INF))
        if self.Cf.shape[0]:
            C_rows.append(self.Cf)
            l_rows.append(self.lf)
            u_rows.append(self.uf)
        n = 3 * k
        C = np.vstack(C_rows) if C_rows else np.zeros((0, n))
        l = np.concatenate(l_rows) if l_rows else np.zeros(0)
        u = np.concatenate(u_rows) if u_rows else np.zeros(0)
        return QPProblem(self.Hf.copy(), self.gf.copy(), np.vstack(A_rows), np.concatenate(b_rows), C,
                         np.asarray(l, dtype=float), np.asarray(u, dtype=float), np.full(n, -INF), np.full(n, INF))

    def _edge_form(self, roles, dirs):
        """The equilibrium in edge form ``A x = b``, ``x >= 0`` (edge weights, normal forces) and ``F = Y x``."""
        st = self.prep.state
        k, sq = st.k, self.sq
        blocks = []
        for i in range(k):
            ro = roles[i]
            if ro == F_IN:
                blocks.append(sq.E_in)
            elif ro == F_OUT:
                blocks.append(self.pyr_out[0])
            elif ro == F_SLIDE:
                blocks.append(np.array([[-sq.mu * dirs[i, 0]], [-sq.mu * dirs[i, 1]], [1.0]]))
            else:
                blocks.append(np.zeros((3, 0)))
        nx = sum(b.shape[1] for b in blocks)
        Y = np.zeros((3 * k, nx))
        c0 = 0
        for i, b in enumerate(blocks):
            Y[3 * i:3 * i + 3, c0:c0 + b.shape[1]] = b
            c0 += b.shape[1]
        A = self.Wstack @ Y
        b = st.wrench.copy()
        A, b, self._edge_norms = _unit_rows(A, b)
        return A, b, Y

    def _force_fallback(self, roles, dirs, pyr, rays, A, b, Y):
        """A Farkas certificate (non-negative least squares, cheap) first; else DAQP on the facet form (then
        the edge form), its faces verified; else the phase-1 QP's verdict."""
        from handplan.step.backends import QPProblem, _solve_qpsolvers

        fk = _farkas_vector(A, b)
        if fk is not None:
            self._farkas[roles] = fk / self._edge_norms  # in wrench space: y = r / row norms
            self.stats["certificate"] += 1
            return None, "certificate"
        st = self.prep.state
        k = st.k
        reg = self.sq.lambda_reg
        nx = Y.shape[1]
        H = Y.T @ self.Hf @ Y + 2 * reg * np.eye(nx)
        g = Y.T @ self.gf
        C = self.Cf @ Y if self.Cf.shape[0] else np.zeros((0, nx))
        l, u = self.lf, self.uf
        if C.shape[0]:
            # rows of non-negative weights with a lower bound <= 0 are implied by x >= 0 (and degenerate)
            l = np.where(np.all(C >= 0, axis=1) & (l <= 0), -INF, l)
            C, l, u, _ = _unit_rows(C, l, u)
        p = QPProblem(H, g, A, b, C, l, u, np.zeros(nx), np.full(nx, INF))
        # DAQP on the facet form over the forces (well conditioned), then on the edge form
        F = _solve_qpsolvers(self.force_problem(roles, dirs), "daqp")
        if F is None:
            x = _solve_qpsolvers(p, "daqp")
            F = Y @ x if x is not None else None
        if F is not None:
            faces = []
            for i in range(k):
                Fi = F[3 * i:3 * i + 3]
                if pyr[i] is not None:
                    faces.append(classify(Fi, pyr[i][0], pyr[i][1]))
                elif rays[i] is not None:
                    faces.append((ON, 0) if Fi[2] > 1e-9 else (OFF, 0))
                else:
                    faces.append((APEX, 0))
            rows = np.zeros(self.Cf.shape[0], dtype=np.int8)
            if self.Cf.shape[0]:
                CF = self.Cf @ F
                rows[(self.lf > -_BIG) & (CF - self.lf <= 1e-7)] = -1
                rows[(self.uf < _BIG) & (self.uf - CF <= 1e-7)] = 1
            res = solve_force_qp(self.Hf, self.gf, self.Wstack, st.wrench, pyr, rays, self.Cf, self.lf, self.uf,
                                 faces, rows, max_changes=24)
            if res.verified:
                return res, "daqp"
        verdict = self._phase1(p)
        return None, verdict

    # ------------------------------------------------------------------------------------------------
    def _solve(self, key, H, g, A, b, C, l, u, lb, ub, scaled=None):
        """``(status, x, y, z, path)`` of the kinematic QP: shortcut, ProxSuite, DAQP, phase 1."""
        ws = self._ws.get(key)
        rows, bounds = (ws if ws is not None and len(ws[0]) == C.shape[0] and len(ws[1]) == H.shape[0]
                        else (None, None))
        res = None
        kern = _kernels.get("active_set") if scaled is not None else None
        if kern is not None:
            # the compiled shortcut straight from the cached unit-curvature objective (what
            # solve_active_set does, without its conversions)
            Hs, gs, hs = scaled
            wc = np.zeros(C.shape[0], dtype=np.int64) if rows is None else rows.astype(np.int64)
            wb = np.zeros(H.shape[0], dtype=np.int64) if bounds is None else bounds.astype(np.int64)
            status, x, y, z, zb, its = kern(Hs, gs, A, b, C, l, u, lb, ub, wc, wb, rows is None, 8, 1e-9, 1e-9)
            if status == _kernels.VERIFIED:
                res = ActiveSetResult(x, True, wc, wb, y * hs, z * hs, zb * hs, its)
            elif status == _kernels.UNVERIFIED:
                res = ActiveSetResult(None, False, wc, wb, None, None, None, its)
        if res is None:
            res = solve_active_set(H, g, A, b, C, l, u, lb, ub, rows, bounds)
        if res.verified:
            self._ws[key] = (res.rows, res.bounds)
            self.stats["shortcut"] += 1
            return "solved", res.x, res.y, res.z, "shortcut"
        x = None
        path = None
        if self.use_proxsuite:
            x = self._proxsuite(key, H, g, A, b, C, l, u, lb, ub)
            path = "proxsuite"
        if x is not None:
            wc, wb = working_set_of(x, C, l, u, lb, ub)
            res = solve_active_set(H, g, A, b, C, l, u, lb, ub, wc, wb, max_changes=16)
            if res.verified:
                self._ws[key] = (res.rows, res.bounds)
                self.stats[path] += 1
                return "solved", res.x, res.y, res.z, path
        from handplan.step.backends import QPProblem, _solve_qpsolvers

        p = QPProblem(H, g, A, b, C, l, u, lb, ub)
        x = _solve_qpsolvers(p, "daqp")
        if x is not None:
            wc, wb = working_set_of(x, C, l, u, lb, ub)
            res = solve_active_set(H, g, A, b, C, l, u, lb, ub, wc, wb, max_changes=16)
            if res.verified:
                self._ws[key] = (res.rows, res.bounds)
                self.stats["daqp"] += 1
                return "solved", res.x, res.y, res.z, "daqp"
        verdict, z, sl = self._phase1(p, count=False)
        if verdict == "failed" and z is not None:
            # feasible only to within the primal tolerance (nearly dependent rows whose right-hand sides
            # disagree by ~1e-9, e.g. pure rolling with a gap feedback): solve the nearest consistent
            # problem, the equalities shifted by the phase-1 slacks (at most 1e-9 each)
            e = z[sl["e"]]
            if float(np.max(np.abs(z[sl["tin"]]), initial=0.0)) == 0.0 and \
                    float(np.max(np.abs(z[sl["tbox"]]), initial=0.0)) == 0.0:
                res = solve_active_set(H, g, A, b - e, C, l, u, lb, ub, max_changes=16)
                if res.verified:
                    self._ws[key] = (res.rows, res.bounds)
                    self.stats["nearest"] += 1
                    return "solved", res.x, res.y, res.z, "nearest"
        self.stats[verdict] += 1
        return "infeasible" if verdict == "phase1" else "failed", None, None, None, verdict

    def _phase1(self, p, count: bool = True):
        """``"phase1"`` when the least-squares feasibility QP (DAQP) proves ``p`` infeasible beyond the
        shortcut's primal tolerance (the same verdict either way), else ``"failed"`` (counted unless
        ``count`` is false; then ``(verdict, phase-1 point or None, its slices)`` is returned)."""
        from handplan.step.backends import _solve_qpsolvers, phase1_problem

        pp, sl = phase1_problem(p)
        z = _solve_qpsolvers(pp, "daqp")
        verdict = "failed"
        if z is not None:
            # slacks of at most 1e-16 are rounding of the phase-1 solve itself
            for key in ("e", "tin", "tbox"):
                z[sl[key]] = np.where(np.abs(z[sl[key]]) <= 1e-16, 0.0, z[sl[key]])
            worst = max(float(np.max(np.abs(z[sl[key]]), initial=0.0)) for key in ("e", "tin", "tbox"))
            if worst > 1e-9:
                verdict = "phase1"
        if not count:
            return verdict, z, sl
        self.stats[verdict] += 1
        return verdict

    def _proxsuite(self, key, H, g, A, b, C, l, u, lb, ub):
        from proxsuite import proxqp

        from handplan.step.backends import proxsuite_dense

        n, me, mi = H.shape[0], A.shape[0], C.shape[0]
        pk = (key, n, me, mi)
        qp = self._prox.get(pk)
        try:
            if qp is None:
                rows = (C, l, u) if mi else (None, None, None)
                qp = proxsuite_dense(QPProblem(H, g, A, b, *rows, lb, ub), eps_abs=1e-10, eps_rel=0.0,
                                     eps_primal_inf=1e-6, max_iter=300, initial_guess="NO_INITIAL_GUESS")
            else:
                qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                qp.settings.max_iter = 100
                qp.update(H, g, A, b, C if mi else None, l if mi else None, u if mi else None, lb, ub,
                          update_preconditioner=True)
            qp.solve()
        except Exception:  # ProxSuite refused the data: the next fallback takes it
            self._prox.pop(pk, None)
            return None
        if qp.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            self._prox.pop(pk, None)  # never warm-start from a failed solve
            return None
        self._prox[pk] = qp
        x = np.array(qp.results.x)
        return x if np.all(np.isfinite(x)) else None

    # ------------------------------------------------------------------------------------------------
    def solve(self, modes: Sequence[int], directions=None) -> StepSolution:
        """An assignment's step (the same as :meth:`StepQP.solve` on the joint QP)."""
        st = self.prep.state
        k, n = st.k, st.n
        modes = tuple(int(m) for m in modes)
        dirs = np.zeros((k, 2))
        if directions is not None:
            for i, m in enumerate(modes):
                if m == SLIDE:
                    d = np.asarray(directions[i], dtype=float)
                    dirs[i] = d / np.linalg.norm(d)
        kr = tuple(_KIN_ROLE[m] for m in modes)
        fr = tuple(_FORCE_ROLE[m] for m in modes)
        fs = self.force(fr, dirs)
        if fs.status != "solved":
            return StepSolution(modes, dirs, fs.status, math.inf, None, None, None, None, None, None)
        ks = self.kinematic(kr, dirs)
        if ks.status != "solved":
            return StepSolution(modes, dirs, ks.status, math.inf, None, None, None, None, None, None)
        qdot = ks.x[:n]
        slip = (st.a[:, :2] - np.einsum("kij,j->ki", st.B[:, :2, :], qdot))
        spin = st.c[:, 2] - st.D[:, 2, :] @ qdot
        force = fs.x.reshape(k, 3)
        obj = ks.value + fs.value + self.prep.offset
        for i, m in enumerate(modes):
            if m == UNLOADED:
                nv = np.linalg.norm(slip[i])
                dirs[i] = slip[i] / nv if nv > 1e-15 else (1.0, 0.0)
        sol = StepSolution(modes, dirs, "solved", obj, qdot.copy(), force, slip, spin, None, (ks, fs))
        return sol

    def variant_bound(self, modes: Sequence[int]) -> float:
        """A lower bound of every slip direction of an assignment with loaded (``SLIDE``) and unloaded
        contacts: free slip on both, the loaded contacts' forces in the circumscribed pyramid, none on the
        unloaded ones (``inf`` when even that is infeasible)."""
        kr = tuple(K_FREE if m in (SLIDE, UNLOADED, RELAXED) else _KIN_ROLE[m] for m in modes)
        fr = tuple(F_OUT if m == SLIDE else _FORCE_ROLE[m] for m in modes)
        z = np.zeros((len(modes), 2))
        fs = self.force(fr, z)
        if fs.status != "solved":
            return math.inf
        ks = self.kinematic(kr, z)
        return ks.value + fs.value + self.prep.offset if ks.status == "solved" else math.inf

    def equilibrium_residual(self, modes: Sequence[int], thetas: np.ndarray,
                             jacobian: Sequence[int] | None = None):
        r"""The equilibrium's least-squares residual on the largest faces, and its deficit.

        With every rolling force free in :math:`\mathbb R^3`, every loaded sliding force on its ray
        :math:`F_{n,i}\,a_i(\theta_i)`, :math:`a_i = W_i(-\mu\cos\theta_i, -\mu\sin\theta_i, 1)`, and no
        force on unloaded contacts, the equilibrium has :math:`m` unknowns for 6 rows. When they have rank
        below 6 (the *deficit*; e.g. two loaded sliding contacts and one rolling: 5 unknowns) it holds
        only where the residual :math:`r(\theta)` vanishes, a manifold of the angles (a curve for two
        loaded contacts): the direction search must stay on it.

        With :math:`P_\perp` the projector off the rolling contacts' columns (fixed over the step),
        :math:`B = P_\perp [a_i]`, :math:`c = B^+ P_\perp w`: :math:`r = P_\perp w - Bc` and
        :math:`\partial r/\partial\theta_i = -(I - BB^+)\,b_i' c_i - (B^+)^T e_i\,(b_i'^T r)` with
        :math:`b_i' = P_\perp\,\partial a_i/\partial\theta_i`.

        Args:
            jacobian: The contacts whose angles the Jacobian is wanted for (``None``: no Jacobian).

        Returns:
            ``(r, deficit)``, or ``(r, deficit, J)`` with ``J`` (6, len(jacobian)) when asked.
        """
        st = self.prep.state
        mu = self.sq.mu
        key = tuple(int(m) for m in modes)
        proj = self._perp.get(key)
        if proj is None:
            cols = [self.Wstack[:, 3 * i:3 * i + 3] for i, m in enumerate(modes) if m in (ROLL, PURE_ROLL, RELAXED)]
            if cols:
                U, sv, _ = np.linalg.svd(np.hstack(cols), full_matrices=True)
                rank = int(np.sum(sv > 1e-12 * max(float(sv[0]), 1e-300)))
                P = U[:, rank:] @ U[:, rank:].T
            else:
                rank, P = 0, np.eye(6)
            proj = (P, P @ st.wrench, rank)
            self._perp[key] = proj
        P, wp, rank = proj
        sl = [i for i, m in enumerate(modes) if m == SLIDE]
        if not sl:
            r = wp.copy()
            return (r, 6 - rank, np.zeros((6, 0))) if jacobian is not None else (r, 6 - rank)
        kern = _kernels.get("eq_residual")
        if kern is not None:
            jac = np.asarray(jacobian if jacobian is not None else (), dtype=np.int64)
            r, rB, J = kern(P, wp, self.Wstack, float(mu), np.asarray(sl, dtype=np.int64),
                            np.asarray(thetas, dtype=float), jac, jacobian is not None)
            return (r, 6 - rank - rB, J) if jacobian is not None else (r, 6 - rank - rB)
        c, s_ = np.cos(thetas[sl]), np.sin(thetas[sl])
        B = np.empty((6, len(sl)))
        for j, i in enumerate(sl):
            B[:, j] = self.Wstack[:, 3 * i:3 * i + 3] @ np.array([-mu * c[j], -mu * s_[j], 1.0])
        B = P @ B
        U, sv, Vt = np.linalg.svd(B, full_matrices=False)
        rB = int(np.sum(sv > 1e-12 * max(1.0, float(sv[0]) if len(sv) else 0.0)))
        Bp = (Vt[:rB].T / sv[:rB]) @ U[:, :rB].T
        coef = Bp @ wp
        r = wp - B @ coef
        deficit = 6 - rank - rB
        if jacobian is None:
            return r, deficit
        J = np.zeros((6, len(jacobian)))
        PB = B @ Bp
        for col, i in enumerate(jacobian):
            if i not in sl:
                continue
            j = sl.index(i)
            db = P @ (self.Wstack[:, 3 * i:3 * i + 3] @ np.array([mu * s_[j], -mu * c[j], 0.0]))
            J[:, col] = -(db - PB @ db) * coef[j] - Bp[j] * float(db @ r)
        return r, deficit, J

    def project(self, modes: Sequence[int], L: Sequence[int], thetas: np.ndarray, iterations: int = 12):
        r"""Gauss-Newton projection of the angles of the contacts ``L`` onto the manifold where the
        equilibrium holds (:math:`r(\theta) = 0`, :meth:`equilibrium_residual` with its analytic
        Jacobian; steps of at most 0.5 rad, ``lstsq`` with ``rcond`` 1e-10): the projected angles, or
        ``None`` when :math:`|r|` does not fall below :math:`10^{-13}\max(1, |w|)`."""
        idx = list(L)
        th = np.array(thetas, dtype=float)
        scale = max(1.0, float(np.linalg.norm(self.prep.state.wrench)))
        kern = _kernels.get("project")
        if kern is not None:
            self.equilibrium_residual(modes, th)  # the projector, cached per modes
            P, wp, _ = self._perp[tuple(int(m) for m in modes)]
            sl = np.array([i for i, m in enumerate(modes) if m == SLIDE], dtype=np.int64)
            ok, th = kern(P, wp, self.Wstack, float(self.sq.mu), sl, th, np.asarray(idx, dtype=np.int64), scale,
                          iterations)
            return th if ok else None
        for _ in range(iterations):
            r, _, J = self.equilibrium_residual(modes, th, idx)
            if np.linalg.norm(r) <= 1e-14 * scale:
                return th
            step = np.linalg.lstsq(J, -r, rcond=1e-10)[0]
            n = float(np.max(np.abs(step)))
            if n > 0.5:
                step *= 0.5 / n
            th[idx] = th[idx] + step
        r, _ = self.equilibrium_residual(modes, th)
        return th if np.linalg.norm(r) <= 1e-13 * scale else None

    def gradient(self, sol: StepSolution) -> np.ndarray:
        """``d objective / d theta_i`` of a solved loaded-sliding assignment (k,)."""
        ks, fs = sol.solution
        return ks.grad + fs.grad


def _wrench_certificate(y: np.ndarray, W: np.ndarray, w: np.ndarray, pk: np.ndarray, G: tuple, rays: np.ndarray,
                        isray: np.ndarray) -> bool:
    r"""Does the wrench-space vector ``y`` prove the equilibrium infeasible: :math:`y^T W_i g \ge 0` for
    every edge ``g`` of every contact's friction set (pyramid ``G[pk_i]``, or the ray ``rays_i``) and
    :math:`y^T w < 0`?"""
    scale = float(np.linalg.norm(y)) * max(1.0, float(np.linalg.norm(w)))
    if scale == 0 or not y @ w < -1e-7 * scale:
        return False
    M = (W.T @ y).reshape(-1, 3)
    for i in range(len(pk)):
        if pk[i]:
            if np.min(M[i] @ G[pk[i]]) < -1e-12 * scale:
                return False
        elif isray[i] and M[i] @ rays[i] < -1e-12 * scale:
            return False
    return True


def _farkas_holds(r: np.ndarray, A: np.ndarray, b: np.ndarray) -> bool:
    """Does ``r`` prove ``{x >= 0 : Ax = b}`` empty (``A^T r >= 0`` and ``b^T r < 0``)?"""
    scale = float(np.linalg.norm(r))
    if scale == 0:
        return False
    return bool(np.min(A.T @ r, initial=0.0) >= -1e-12 * scale and b @ r < -1e-7 * scale)


def _farkas_vector(A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """A Farkas vector of ``{x >= 0 : Ax = b}`` by non-negative least squares, or ``None``.

    At the NNLS optimum :math:`x^*` the residual :math:`r = Ax^* - b` satisfies :math:`A^Tr \\ge 0` and
    :math:`b^Tr = -|r|^2`; a residual that is not zero is therefore a certificate of infeasibility (of the
    equilibrium with non-negative edge weights and normal forces, a relaxation of the force QP)."""
    from scipy.optimize import nnls

    if A.shape[1] == 0:  # no force at all: feasible only when nothing needs balancing
        r = -b
        return r if _farkas_holds(r, A, b) else None
    try:
        x, rnorm = nnls(A, b, maxiter=50 * A.shape[1])
    except Exception:
        return None
    if rnorm <= 1e-6:
        return None
    r = A @ x - b
    return r if _farkas_holds(r, A, b) else None
