"""The kinematic QP of the split step (:mod:`handplan.step.split`, the module docstring): its rows for a role
assignment, the compiled shortcut, and the fallbacks (ProxSuite, DAQP, the phase-1 verdict, the nearest
consistent problem)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np

from handplan.exceptions import HandplanError
from handplan.step import _kernels
from handplan.step.active_set import INF, ActiveSetResult, solve_active_set, working_set_of
from handplan.step.backends import QPProblem
from handplan.step.contact_modes import K_FREE, K_PURE, K_SLIDE
from handplan.step.split_parts import PartSolution, _unit_rows
from handplan.step.state import StepState

if TYPE_CHECKING:
    from handplan.step.joint_qp import Prepared, StepQP


class KinematicPart:
    """The kinematic part of :class:`handplan.step.split.SplitStep` (a mixin: the state is the split step's)."""

    # the split step's state this part reads (set by SplitStep.__init__ and begin), declared for the types
    sq: StepQP
    prep: Prepared
    use_proxsuite: bool
    stats: dict[str, int]
    on_part: Callable[[dict], None] | None
    Hq: np.ndarray
    gq: np.ndarray
    cq: float
    Ck: np.ndarray
    lk: np.ndarray
    uk: np.ndarray
    maint: np.ndarray
    maint_rhs: np.ndarray
    qlo: np.ndarray
    qhi: np.ndarray
    bad_bounds: bool
    cache_kin: dict
    _ws: dict
    _prox: dict
    _kin_data: dict
    _kin_tmpl: dict  # roles -> the rows' template, kept across steps (made in SplitStep.__init__)
    _kin_last: tuple[Prepared, dict]

    def kinematic(self, roles: tuple, dirs: np.ndarray) -> PartSolution:
        """The kinematic QP of per-contact kinematic roles (``K_*``) and slip directions ``dirs`` (k, 2)."""
        key = roles if K_SLIDE not in roles else None
        if key is not None and key in self.cache_kin:
            return self.cache_kin[key]
        if self.bad_bounds:
            return PartSolution("infeasible", math.inf, None, None, "certificate")
        data = self._kin_data.get(roles)
        if data is None:
            data = self._kin_data[roles] = self._kin_rows(roles)
        A0, b0, sl, slip_rows, H, g, C, l, u, lb, ub, scaled = data[:12]
        kern = _kernels.get("kin_shortcut") if self.on_part is None else None
        if kern is not None:
            out = self._kin_compiled(kern, roles, dirs, data)
            if out is not None:
                if key is not None:
                    self.cache_kin[key] = out
                return out
        A, b, na = self._slip_columns(A0, b0, sl, slip_rows, dirs) if len(sl) else (A0, b0, None)
        t0 = time.perf_counter() if self.on_part is not None else 0.0
        sol = self._solve(("kin", roles), H, g, A, b, C, l, u, lb, ub, scaled)
        if self.on_part is not None:
            self.on_part({"kind": "kinematic", "roles": roles, "seconds": time.perf_counter() - t0,
                          "status": sol[0], "path": sol[4], "x": sol[1],
                          "qp": QPProblem(H, g, A, b, C, l, u, lb, ub)})
        if sol[0] != "solved":
            out = PartSolution(sol[0], math.inf, None, None, sol[4])
        else:
            out = self._kin_solution(sol, sl, slip_rows, na, dirs)
        if key is not None:
            self.cache_kin[key] = out
        return out

    def _kin_compiled(self, kern: Callable, roles: tuple, dirs: np.ndarray, data: tuple) -> PartSolution | None:
        """The compiled shortcut of the whole part, or ``None``: a guess it cannot verify goes the full way."""
        A0, b0, sl, slip_rows, H, g, C, l, u, lb, ub, scaled, sl_a, srow_a = data
        n = self.prep.state.n
        wkey = ("kin", roles)
        ws = self._ws.get(wkey)
        wc = np.zeros(C.shape[0], dtype=np.int64) if ws is None else ws[0].astype(np.int64)
        wb = np.zeros(H.shape[0], dtype=np.int64) if ws is None else ws[1].astype(np.int64)
        Hs, gs, hs = scaled
        status, x, _, val, grad, _ = kern(A0, b0, sl_a, srow_a, np.ascontiguousarray(dirs, dtype=float), n, Hs,
                                          gs, hs, self.Hq, self.gq, self.cq, self.sq.lambda_reg, C, l, u, lb, ub,
                                          wc, wb, ws is None)
        if status != _kernels.VERIFIED:
            return None
        self._ws[wkey] = (wc, wb)  # the kernel's copies (int64; the Python solvers read any integer type)
        self.stats["shortcut"] += 1
        return PartSolution("solved", float(val), x, grad, "shortcut")

    def _slip_columns(self, A0: np.ndarray, b0: np.ndarray, sl: list, slip_rows: dict,
                      dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The rows with the slip columns: row pair r of contact i is [-B_t, -d_i s_i] = -a_t, unit-scaled;
        ``(A, b, row norms)``."""
        n = self.prep.state.n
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
        return A, b, na

    def _kin_solution(self, sol: tuple, sl: list, slip_rows: dict, na: np.ndarray | None,
                      dirs: np.ndarray) -> PartSolution:
        """A solved kinematic part: its value and its slip-direction derivatives from the multipliers."""
        st = self.prep.state
        n = st.n
        x, y = sol[1], sol[2]
        reg = self.sq.lambda_reg
        xq = x[:n]
        val = float(0.5 * xq @ self.Hq @ xq + self.gq @ xq + self.cq + reg * x[n:] @ x[n:])
        grad = np.zeros(st.k)
        for j, i in enumerate(sl):
            if not (na is not None):  # sliding contacts come with their row norms
                raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                    "(sliding contacts come with their row norms)")
            # row pair (unit-scaled) r: [-B_t, -d] x = -a_t ; d/dtheta of the unscaled rows: -s d'
            r = slip_rows[i]
            s_ = x[n + j]
            grad[i] = float(y[r] / na[r] * (s_ * dirs[i, 1]) + y[r + 1] / na[r + 1] * (-s_ * dirs[i, 0]))
        return PartSolution("solved", val, x, grad, sol[4])

    @staticmethod
    def _sl_arr(values: list) -> np.ndarray:
        return np.asarray(values, dtype=np.int64).reshape(-1)

    def _kin_rows(self, roles: tuple) -> tuple:
        """The kinematic QP's data of a role assignment, but for the slip columns (which hold ``d_i``):
        rows unit-scaled where they do not depend on ``d``; the slip rows unscaled, with zero slip columns.

        The rows are gathered from the step's candidate rows (:meth:`_kin_common`, made once a step for each
        number of sliding contacts with the objective, limit rows and bounds) by a per-role template kept
        across steps."""
        tmpl = self._kin_tmpl.get(roles)
        if tmpl is None:
            tmpl = self._kin_tmpl[roles] = self._kin_template(roles)
        idx, sl, slip_rows, loose, sl_a, srow_a, _ = tmpl
        ns = len(sl)
        common = self._kin_step()
        rows = common.get(ns)
        if rows is None:
            rows = common[ns] = self._kin_common(ns)
        Su, bu, Sp, rhs, rest = rows
        A = Su[idx]
        b = bu[idx]
        if ns:
            # the slip rows unscaled (they are scaled per direction)
            A[loose] = Sp[idx[loose]]
            b[loose] = rhs[idx[loose]]
        return (A, b, sl, slip_rows, *rest, sl_a, srow_a)

    @staticmethod
    def _kin_template(roles: tuple) -> tuple:
        """Which candidate rows of :meth:`_kin_step` make a role assignment's rows, in order: maintenance
        (every contact), the tangential pair of each contact that is not free, the spin row of a purely
        rolling one; the sliding contacts, their first rows, and the rows that hold a slip column (their
        positions, and as a mask over the rows)."""
        k = len(roles)
        idx = list(range(k))
        sl = [i for i in range(k) if roles[i] == K_SLIDE]
        slip_rows: dict[int, int] = {}
        for i in range(k):
            ro = roles[i]
            if ro == K_FREE:
                continue
            if ro == K_SLIDE:
                slip_rows[i] = len(idx)
            idx += [k + 2 * i, k + 2 * i + 1]
            if ro == K_PURE:
                idx.append(3 * k + i)
        loose = np.array([slip_rows[i] + t for i in sl for t in (0, 1)], dtype=np.int64)
        srow = [slip_rows[i] for i in sl]
        mask = np.zeros(len(idx), dtype=np.bool_)
        mask[loose] = True
        return (np.array(idx, dtype=np.int64), sl, slip_rows, loose, KinematicPart._sl_arr(sl),
                KinematicPart._sl_arr(srow), mask)

    def _kin_step(self) -> dict:
        """``{ns: what depends on the number of sliding contacts only}`` of this step (:meth:`_kin_common`)."""
        prep = self.prep
        last = getattr(self, "_kin_last", None)
        if last is not None and last[0] is prep:
            return last[1]
        out: dict = {}
        self._kin_last = (prep, out)
        return out

    def _kin_common(self, ns: int) -> tuple:
        """What the kinematic QPs with ``ns`` slip columns share this step: every candidate row (maintenance
        ``-B_z``, the tangential pairs ``-B_t`` of every contact, the spin rows ``-D_z``; (4k, n + ns), the
        slip columns zero) unit-scaled and unscaled, their right-hand sides, and ``(H, g, C, l, u, lb, ub,
        scaled)``. A row's unit scaling is the same in every assignment (its norm over the same columns),
        so gathering the scaled rows equals scaling the gathered ones."""
        st = self.prep.state
        k, n = st.k, st.n
        nx = n + ns
        kern = _kernels.get("kin_common")
        if kern is not None:  # the same values as below in one call (but for the limit rows)
            Su, bu, Sp, rhs, H, g, lb, ub, Hs, gs, hs = kern(self.maint, self.maint_rhs, st.B, st.D, st.a, st.c, ns,
                                                             self.Hq, self.gq, float(self.sq.lambda_reg), self.qlo,
                                                             self.qhi)
            C, l, u = self._kin_limit_rows(ns)
            return Su, bu, Sp, rhs, (H, g, C, l, u, lb, ub, (Hs, gs, float(hs)))
        # without Numba
        if ns == 0:
            return self._kin_common_rolling(st, k, n)
        Sp = np.zeros((4 * k, nx))
        Sp[:k, :n] = self.maint
        Sp[k:3 * k, :n] = -st.B[:, :2, :].reshape(2 * k, n)
        Sp[3 * k:, :n] = -st.D[:, 2, :]
        rhs = np.concatenate((self.maint_rhs, -st.a[:, :2].reshape(2 * k), -st.c[:, 2]))
        Su, bu, _ = _unit_rows(Sp, rhs)
        H = np.zeros((nx, nx))
        H[:n, :n] = self.Hq
        H[n:, n:] = 2 * self.sq.lambda_reg * np.eye(ns)
        g = np.zeros(nx)
        g[:n] = self.gq
        C, l, u = self._kin_limit_rows(ns)
        lb = np.concatenate((self.qlo, np.zeros(ns)))
        ub = np.concatenate((self.qhi, np.full(ns, INF)))
        hs = float(np.max(np.abs(H), initial=0.0))
        hs = hs if hs > 0 else 1.0
        c = np.ascontiguousarray
        scaled = (c(H / hs), c(g / hs), hs)  # unit curvature, as solve_active_set scales it
        return Su, bu, Sp, rhs, (H, g, C, l, u, c(lb), c(ub), scaled)

    def _kin_limit_rows(self, ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The limit rows of the kinematic QPs with ``ns`` slip columns (zero there), unit-scaled and
        C-contiguous: ``(C, l, u)``."""
        n = self.Ck.shape[1]
        if not self.Ck.shape[0]:
            return np.zeros((0, n + ns)), np.zeros(0), np.zeros(0)
        C = np.hstack((self.Ck, np.zeros((self.Ck.shape[0], ns)))) if ns else self.Ck.copy()
        C, l, u, _ = _unit_rows(C, self.lk, self.uk)
        c = np.ascontiguousarray
        return c(C), c(l), c(u)

    def _kin_common_rolling(self, st: StepState, k: int, n: int) -> tuple:
        """:meth:`_kin_common` with no slip column (rolling and pure rolling) and no Numba: the same rows and
        data, built without the slip columns' zero padding and concatenations (the same values)."""
        Sp = np.empty((4 * k, n))
        Sp[:k] = self.maint
        np.negative(st.B[:, :2, :].reshape(2 * k, n), out=Sp[k:3 * k])
        np.negative(st.D[:, 2, :], out=Sp[3 * k:])
        rhs = np.empty(4 * k)
        rhs[:k] = self.maint_rhs
        np.negative(st.a[:, :2].reshape(2 * k), out=rhs[k:3 * k])
        np.negative(st.c[:, 2], out=rhs[3 * k:])
        Su, bu, _ = _unit_rows(Sp, rhs)
        H = self.Hq.copy()
        g = self.gq.copy()
        C, l, u = self._kin_limit_rows(0)
        hs = float(np.abs(H).max(initial=0.0))
        hs = hs if hs > 0 else 1.0
        return Su, bu, Sp, rhs, (H, g, C, l, u, self.qlo.copy(), self.qhi.copy(), (H / hs, g / hs, hs))

    def _solve(self, key: tuple, H: np.ndarray, g: np.ndarray, A: np.ndarray, b: np.ndarray, C: np.ndarray,
               l: np.ndarray, u: np.ndarray, lb: np.ndarray, ub: np.ndarray,
               scaled: tuple | None = None) -> tuple:
        """``(status, x, y, z, path)`` of the kinematic QP: shortcut, ProxSuite, DAQP, phase 1."""
        ws = self._ws.get(key)
        rows, bounds = (ws if ws is not None and len(ws[0]) == C.shape[0] and len(ws[1]) == H.shape[0]
                        else (None, None))
        res = None
        kern = _kernels.get("active_set") if scaled is not None else None
        if kern is not None and scaled is not None:  # (kern is None without scaled)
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
        path = "proxsuite"  # read only when ProxSuite set x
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

    @overload
    def _phase1(self, p: QPProblem, count: Literal[True] = ...) -> str: ...
    @overload
    def _phase1(self, p: QPProblem, count: Literal[False]) -> tuple[str, np.ndarray | None, dict]: ...

    def _phase1(self, p: QPProblem, count: bool = True) -> str | tuple[str, np.ndarray | None, dict]:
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

    def _proxsuite(self, key: tuple, H: np.ndarray, g: np.ndarray, A: np.ndarray, b: np.ndarray, C: np.ndarray,
                   l: np.ndarray, u: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray | None:
        from proxsuite import proxqp

        from handplan.step.backends import proxsuite_dense

        n, me, mi = H.shape[0], A.shape[0], C.shape[0]
        pk = (key, n, me, mi)
        qp = self._prox.get(pk)
        try:
            if qp is None:
                rows: tuple[Any, Any, Any] = (C, l, u) if mi else (None, None, None)  # None: no rows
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
