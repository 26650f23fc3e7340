r"""The paper's Problem I as a nonlinear program (section 5.6, eqs. 24-33), one per step.

Variables ``z = (qdot, F_1, ..., F_k)``: joint velocities [rad/s] and contact forces
``F_i = (Fx, Fy, Fn)`` in the object's contact frame [N] (``Fn >= 0`` pushes along ``-z_o``). The slip
``v_t,i = a_t,i - B_t,i qdot`` (velocity of the object relative to the fingertip, ``docs/conventions.md``)
and the spin follow from ``qdot``. Everything is built from the same :class:`handplan.step.state.StepState`
and the same objective terms and limits as handplan's step QP (:meth:`handplan.step.joint_qp.StepQP.prepare`),
so the two solve the same step:

- objective (24): handplan's objective, :math:`\tfrac12 y^T H_y y + g_y^T y` with ``y = M z + y0``;
- equilibrium (25) with inertia: :math:`\sum_i W_i F_i = w`;
- friction cone (26), the *true* cone: :math:`\mu^2 F_n^2 - |F_t|^2 \ge 0`, ``Fn >= 0``;
- contact maintenance (27) with handplan's gap feedback: :math:`v_{z,i} = \kappa\,gap_i/\Delta t`;
- limits (28-31): handplan's (joint position, velocity, acceleration as bounds on ``qdot``; normal
  force bounds as linear rows);
- complementarity (32), :math:`\delta_i v_{t,i} = 0` component-wise, with :math:`\delta_i = \mu F_n -
  |F_t|`. It is written with the smooth :math:`\tilde\delta_i = \mu^2F_n^2 - |F_t|^2 = \delta_i(\mu F_n +
  |F_t|)`, which vanishes exactly when :math:`\delta_i` does (``Fn >= 0``);
- alignment (33) in the physical sign convention (friction opposes the slip):
  :math:`F_t|v_t| = -|F_t|v_t`, written smoothly as :math:`F_x v_y - F_y v_x = 0` and
  :math:`F_t\cdot v_t \le 0` (the same set: antiparallel, or one of them zero).

The complementarity, alignment and dot rows are multiplied by ``VELOCITY_SCALE`` (slips are 1e-2 m/s),
and the objective by ``1/max(1, max diag Q)`` for the solvers; violations are reported in physical
units on the unscaled conditions (:func:`violations`), the paper's forms: ``|delta| |v_t|`` and
``|F_t |v_t| + |F_t| v_t|``.

Solvers: SciPy SLSQP with analytic Jacobians (:func:`solve_slsqp`) and IPOPT through CasADi
(:class:`IpoptNLP`, exact Hessian by CasADi's AD), both started from a given point (the previous step's
solution when warm-started).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np

from handplan.step.backends import INF

VELOCITY_SCALE = 100.0


def have_ipopt() -> bool:
    """Is CasADi (which ships IPOPT) installed? (``pip install casadi``; not a handplan dependency.)"""
    import importlib.util

    return importlib.util.find_spec("casadi") is not None


@dataclass
class StepNLP:
    """The data of one step's NLP (see the module docstring)."""

    n: int
    k: int
    mu: float
    Q: np.ndarray
    c: np.ndarray
    f0: float
    Aeq: np.ndarray
    beq: np.ndarray
    n_equilibrium: int
    Cin: np.ndarray
    lin: np.ndarray
    uin: np.ndarray
    lbz: np.ndarray
    ubz: np.ndarray
    S: np.ndarray
    s0: np.ndarray
    Cy: np.ndarray
    ly: np.ndarray
    uy: np.ndarray
    M: np.ndarray
    y0: np.ndarray

    @property
    def nz(self) -> int:
        return self.n + 3 * self.k

    @property
    def obj_scale(self) -> float:
        return 1.0 / max(1.0, float(np.max(np.abs(np.diag(self.Q)))))

    def objective(self, z) -> float:
        """Handplan's objective at ``z`` (physical units, offset included)."""
        z = np.asarray(z, dtype=float)
        return float(0.5 * z @ self.Q @ z + self.c @ z + self.f0)

    def split(self, z):
        z = np.asarray(z, dtype=float)
        return z[:self.n], z[self.n:].reshape(self.k, 3)

    def slip(self, z) -> np.ndarray:
        return (self.S @ z + self.s0).reshape(self.k, 2)

    def guess(self, qdot=None) -> np.ndarray:
        """A cold start: ``qdot`` (default 0) and ``F_i = (0, 0, 1 N)``."""
        z = np.zeros(self.nz)
        if qdot is not None:
            z[:self.n] = qdot
        z[self.n + 2::3] = 1.0
        return np.clip(z, np.where(self.lbz > -INF / 2, self.lbz, -np.inf),
                       np.where(self.ubz < INF / 2, self.ubz, np.inf))


def build_nlp(step_qp, state) -> StepNLP:
    """The NLP of a step, from handplan's :class:`StepQP` (objective, limits, ``mu``, gap gain) and a
    :class:`StepState`."""
    prep = step_qp.prepare(state)
    st = state
    n, k = st.n, st.k
    nz = n + 3 * k
    M = np.zeros((st.ny, nz))
    M[:, :n] = prep.Yq
    M[st.force_slice, n:] = np.eye(3 * k)
    y0 = prep.y0
    Q = M.T @ prep.Hy @ M
    Q = 0.5 * (Q + Q.T)
    c = M.T @ (prep.Hy @ y0 + prep.gy)
    f0 = float(0.5 * y0 @ prep.Hy @ y0 + prep.gy @ y0 + prep.offset)
    Aeq = np.zeros((6 + k, nz))
    for i in range(k):
        Aeq[:6, n + 3 * i:n + 3 * i + 3] = st.wrench_map[i]
        Aeq[6 + i, :n] = -st.B[i, 2]
    beq = np.concatenate((st.wrench, step_qp.gap_gain * st.gap / st.dt - st.a[:, 2]))
    Cin = prep.Cy @ M
    off = prep.Cy @ y0
    lin = np.where(prep.ly > -INF / 2, prep.ly - off, -INF)
    uin = np.where(prep.uy < INF / 2, prep.uy - off, INF)
    lbz = np.full(nz, -INF)
    ubz = np.full(nz, INF)
    lbz[:n], ubz[:n] = prep.qdot_lower, prep.qdot_upper
    lbz[n + 2::3] = 0.0
    return StepNLP(n, k, float(step_qp.mu), Q, c, f0, Aeq, beq, 6, Cin, lin, uin, lbz, ubz,
                   M[st.slip_slice].copy(), y0[st.slip_slice].copy(), prep.Cy, prep.ly, prep.uy, M, y0)


# ----------------------------------------------------------------------------------------------------
def violations(nlp: StepNLP, qdot, force) -> dict:
    """Constraint violations of a step's solution ``(qdot, F)`` in physical units.

    Returns a dict: ``equilibrium`` (largest force/moment imbalance [N, N m]), ``maintenance``
    (largest ``|v_z - kappa gap/dt|`` [m/s]), ``cone`` (largest ``|F_t| - mu Fn`` or ``-Fn`` [N]),
    ``complementarity`` (largest ``|delta| |v_t|``, ``delta = mu Fn - |F_t|`` [N m/s]), ``alignment``
    (largest ``|F_t |v_t| + |F_t| v_t|`` [N m/s]), ``limits`` (largest violation of a joint or force
    limit [rad/s or N]).
    """
    z = np.concatenate((np.asarray(qdot, dtype=float), np.asarray(force, dtype=float).reshape(-1)))
    n, k = nlp.n, nlp.k
    F = z[n:].reshape(k, 3)
    v = nlp.slip(z)
    r = nlp.Aeq @ z - nlp.beq
    ft = np.linalg.norm(F[:, :2], axis=1)
    nv = np.linalg.norm(v, axis=1)
    delta = nlp.mu * F[:, 2] - ft
    cone = np.maximum(np.maximum(ft - nlp.mu * F[:, 2], -F[:, 2]), 0.0)
    align = np.linalg.norm(F[:, :2] * nv[:, None] + ft[:, None] * v, axis=1)
    y = nlp.M @ z + nlp.y0
    lim = 0.0
    lo, hi = nlp.lbz[:n], nlp.ubz[:n]
    lim = max(lim, float(np.max(np.where(lo > -INF / 2, lo - z[:n], 0.0), initial=0.0)),
              float(np.max(np.where(hi < INF / 2, z[:n] - hi, 0.0), initial=0.0)))
    if len(nlp.ly):
        cy = nlp.Cy @ y
        lim = max(lim, float(np.max(np.where(nlp.ly > -INF / 2, nlp.ly - cy, 0.0), initial=0.0)),
                  float(np.max(np.where(nlp.uy < INF / 2, cy - nlp.uy, 0.0), initial=0.0)))
    return {"equilibrium": float(np.max(np.abs(r[:nlp.n_equilibrium]), initial=0.0)),
            "maintenance": float(np.max(np.abs(r[nlp.n_equilibrium:]), initial=0.0)),
            "cone": float(np.max(cone, initial=0.0)),
            "complementarity": float(np.max(np.abs(delta) * nv, initial=0.0)),
            "alignment": float(np.max(align, initial=0.0)),
            "limits": lim}


VIOLATION_KEYS = ("equilibrium", "maintenance", "cone", "complementarity", "alignment", "limits")


def feasible(viol: dict, tol: float) -> bool:
    """Every violation of :func:`violations` at most ``tol``."""
    return all(viol[key] <= tol for key in VIOLATION_KEYS)


# ----------------------------------------------------------------------------------------------------
FORMS = ("paper", "split", "combined")


def _nonlinear(nlp: StepNLP, z, form: str = "combined", eps: float = 0.0):
    r"""Values and Jacobians of the nonlinear rows, per contact: ``(eq, J_eq, ineq >= 0, J_ineq)``.

    ``form = "combined"``: (32) and (33) as one vector equation, :math:`\mu F_n v_t + |v_t| F_t = 0`
    (2 rows; for ``Fn >= 0`` it holds iff :math:`v_t = 0` or :math:`F_t = -\mu F_n v_t/|v_t|`, i.e. iff
    (32) and (33) hold), and the cone :math:`\tilde\delta \ge 0`. ``|v_t|`` is
    :math:`\sqrt{|v_t|^2 + \epsilon^2}` (``eps``, scaled units; its derivative at 0 is taken as 0 when
    ``eps = 0``).

    ``form = "paper"``: the paper's rows as written (eqs. 26, 32, 33, in the physical sign convention):
    :math:`\delta = \mu F_n - |F_t| \ge 0`, :math:`\delta |v_t| = 0`, :math:`F_t|v_t| + |F_t| v_t = 0`
    (3 rows), with both norms smoothed by ``eps``.

    ``form = "split"``: :math:`\tilde\delta v_x = \tilde\delta v_y = 0`, :math:`F_x v_y - F_y v_x = 0`
    (3 rows), and :math:`\tilde\delta \ge 0`, :math:`-F_t\cdot v_t \ge 0`.
    """
    n, k, mu, s = nlp.n, nlp.k, nlp.mu, VELOCITY_SCALE
    nz = nlp.nz
    F = z[n:].reshape(k, 3)
    v = (nlp.S @ z + nlp.s0).reshape(k, 2)
    Sx, Sy = nlp.S[0::2], nlp.S[1::2]
    fx, fy, fn = F[:, 0], F[:, 1], F[:, 2]
    vx, vy = v[:, 0], v[:, 1]
    idx = np.arange(k)
    E = [np.zeros((k, nz)) for _ in range(3)]
    for j in range(3):
        E[j][idx, n + 3 * idx + j] = 1.0
    d = mu * mu * fn * fn - fx * fx - fy * fy
    Jd = -2 * fx[:, None] * E[0] - 2 * fy[:, None] * E[1] + 2 * mu * mu * fn[:, None] * E[2]
    if form == "paper":
        sv = s * v
        nv = np.sqrt(np.sum(sv * sv, axis=1) + eps * eps)
        inv = np.where(nv > 0, 1.0 / np.where(nv > 0, nv, 1.0), 0.0)
        Jnv = s * (sv[:, 0:1] * Sx + sv[:, 1:2] * Sy) * inv[:, None]
        ft = np.sqrt(fx * fx + fy * fy + eps * eps)
        ift = np.where(ft > 0, 1.0 / np.where(ft > 0, ft, 1.0), 0.0)
        Jft = (fx * ift)[:, None] * E[0] + (fy * ift)[:, None] * E[1]
        delta = mu * fn - ft
        Jdelta = mu * E[2] - Jft
        comp = delta * nv
        Jcomp = nv[:, None] * Jdelta + delta[:, None] * Jnv
        ax = fx * nv + ft * sv[:, 0]
        ay = fy * nv + ft * sv[:, 1]
        Jax = nv[:, None] * E[0] + fx[:, None] * Jnv + sv[:, 0:1] * Jft + ft[:, None] * s * Sx
        Jay = nv[:, None] * E[1] + fy[:, None] * Jnv + sv[:, 1:2] * Jft + ft[:, None] * s * Sy
        return np.concatenate((comp, ax, ay)), np.vstack((Jcomp, Jax, Jay)), delta, Jdelta
    if form == "combined":
        sv = s * v
        nv = np.sqrt(np.sum(sv * sv, axis=1) + eps * eps)
        inv = np.where(nv > 0, 1.0 / np.where(nv > 0, nv, 1.0), 0.0)
        # d|sv| / dz = (sv . s S) / |sv|
        Jnv = s * (sv[:, 0:1] * Sx + sv[:, 1:2] * Sy) * inv[:, None]
        ex = mu * fn * sv[:, 0] + nv * fx
        ey = mu * fn * sv[:, 1] + nv * fy
        Jex = mu * sv[:, 0:1] * E[2] + mu * fn[:, None] * s * Sx + fx[:, None] * Jnv + nv[:, None] * E[0]
        Jey = mu * sv[:, 1:2] * E[2] + mu * fn[:, None] * s * Sy + fy[:, None] * Jnv + nv[:, None] * E[1]
        return np.concatenate((ex, ey)), np.vstack((Jex, Jey)), d, Jd
    cx = s * d * vx
    cy = s * d * vy
    Jcx = s * (vx[:, None] * Jd + d[:, None] * Sx)
    Jcy = s * (vy[:, None] * Jd + d[:, None] * Sy)
    cr = s * (fx * vy - fy * vx)
    Jcr = s * (vy[:, None] * E[0] - vx[:, None] * E[1] + fx[:, None] * Sy - fy[:, None] * Sx)
    dot = -s * (fx * vx + fy * vy)
    Jdot = -s * (vx[:, None] * E[0] + vy[:, None] * E[1] + fx[:, None] * Sx + fy[:, None] * Sy)
    return np.concatenate((cx, cy, cr)), np.vstack((Jcx, Jcy, Jcr)), np.concatenate((d, dot)), np.vstack((Jd, Jdot))


def _casadi_rows(z, v, n, k, mu, form, eps):
    """The rows of :func:`_nonlinear` as CasADi expressions: ``(eq list, ineq list)``."""
    import casadi as ca

    s = VELOCITY_SCALE
    eq_a, eq_b, eq_c, ineq_a, ineq_b = [], [], [], [], []
    for i in range(k):
        fx, fy, fn = z[n + 3 * i], z[n + 3 * i + 1], z[n + 3 * i + 2]
        vx, vy = v[2 * i], v[2 * i + 1]
        di = mu * mu * fn * fn - fx * fx - fy * fy
        if form != "paper":
            ineq_a.append(di)
        if form == "paper":
            nv = ca.sqrt((s * vx) ** 2 + (s * vy) ** 2 + eps * eps)
            ft = ca.sqrt(fx * fx + fy * fy + eps * eps)
            delta = mu * fn - ft
            eq_a.append(delta * nv)
            eq_b.append(fx * nv + ft * s * vx)
            eq_c.append(fy * nv + ft * s * vy)
            ineq_b.append(delta)
        elif form == "combined":
            nv = ca.sqrt((s * vx) ** 2 + (s * vy) ** 2 + eps * eps)
            eq_a.append(mu * fn * s * vx + nv * fx)
            eq_b.append(mu * fn * s * vy + nv * fy)
        else:
            eq_a.append(s * di * vx)
            eq_b.append(s * di * vy)
            eq_c.append(s * (fx * vy - fy * vx))
            ineq_b.append(-s * (fx * vx + fy * vy))
    return eq_a + eq_b + eq_c, ineq_a + ineq_b


def _linear_equalities(nlp: StepNLP, rtol: float = 1e-9):
    """The linear equalities (equilibrium, contact maintenance) for the solvers: their range, from an SVD
    that drops directions below ``rtol`` times the largest singular value (e.g. the moment about the line
    through two contacts, which no force can make), rows scaled to unit norm. The full rows are what
    :func:`violations` checks."""
    U, sv, Vt = np.linalg.svd(nlp.Aeq, full_matrices=False)
    r = int(np.sum(sv > rtol * sv[0])) if len(sv) else 0
    A = sv[:r, None] * Vt[:r]
    b = U[:, :r].T @ nlp.beq
    return _unit_rows(A, b)


def _unit_rows(A, b, *more):
    nrm = np.linalg.norm(A, axis=1)
    nrm[nrm < 1e-12] = 1.0
    out = [A / nrm[:, None], b / nrm]
    for m in more:
        out.append(np.where(np.abs(m) < INF / 2, m / nrm, m))
    return out


@dataclass
class NLPResult:
    """Outcome of one NLP solve."""

    z: np.ndarray
    converged: bool
    status: str
    iterations: int
    seconds: float


def solve_slsqp(nlp: StepNLP, z0, form: str = "combined", maxiter: int = 300, ftol: float = 1e-10) -> NLPResult:
    """SciPy SLSQP with analytic gradients and Jacobians (rows of :func:`_nonlinear`), from ``z0``."""
    from scipy.optimize import minimize

    sf = nlp.obj_scale
    Q, c = nlp.Q * sf, nlp.c * sf
    Aeq, beq = _linear_equalities(nlp)
    fin_l = nlp.lin > -INF / 2
    fin_u = nlp.uin < INF / 2
    G = np.vstack((nlp.Cin[fin_l], -nlp.Cin[fin_u]))
    h = np.concatenate((nlp.lin[fin_l], -nlp.uin[fin_u]))  # G z - h >= 0
    if len(h):
        G, h = _unit_rows(G, h)
    lo = np.where(nlp.lbz > -INF / 2, nlp.lbz, -np.inf)
    hi = np.where(nlp.ubz < INF / 2, nlp.ubz, np.inf)
    bounds = [(a if np.isfinite(a) else None, b if np.isfinite(b) else None) for a, b in zip(lo, hi)]

    def fun(z):
        Qz = Q @ z
        return 0.5 * z @ Qz + c @ z, Qz + c

    cache = {}

    def nonlin(z):
        key = z.tobytes()
        if cache.get("key") != key:
            cache["key"] = key
            cache["val"] = _nonlinear(nlp, z, form)
        return cache["val"]

    cons = [
        {"type": "eq", "fun": lambda z: np.concatenate((Aeq @ z - beq, nonlin(z)[0])),
         "jac": lambda z: np.vstack((Aeq, nonlin(z)[1]))},
        {"type": "ineq", "fun": lambda z: np.concatenate((G @ z - h, nonlin(z)[2])),
         "jac": lambda z: np.vstack((G, nonlin(z)[3]))},
    ]
    z0 = np.clip(np.asarray(z0, dtype=float), lo, hi)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = minimize(fun, z0, jac=True, method="SLSQP", bounds=bounds, constraints=cons,
                       options={"maxiter": maxiter, "ftol": ftol})
    dt = time.perf_counter() - t0
    return NLPResult(np.asarray(res.x, dtype=float), bool(res.success), str(res.message), int(res.nit), dt)


class IpoptNLP:
    """IPOPT through CasADi: one ``nlpsol`` per problem shape, the step's data as parameters.

    Args:
        form: Rows of the complementarity and alignment (see :func:`_nonlinear`).
        eps: Smoothing of ``|v_t|`` in the combined form (scaled units, i.e. cm/s).
        tol: IPOPT's ``tol``.
        max_iter: IPOPT's ``max_iter``.
        warm_multipliers: Also pass the previous solution's multipliers (``warm_start_init_point``).
        mu_init: Initial barrier parameter (1e-4: the start is the previous step's solution; IPOPT's
            default 0.1 suits a cold start). ``constr_viol_tol`` is 1e-10 so that an "acceptable" stop
            still meets the constraints.
    """

    def __init__(self, form: str = "combined", eps: float = 1e-6, tol: float = 1e-8, max_iter: int = 500,
                 warm_multipliers: bool = False, mu_init: float = 1e-4):
        self.form = form
        self.eps = eps
        self.tol = tol
        self.max_iter = max_iter
        self.mu_init = mu_init
        self.warm_multipliers = warm_multipliers
        self._solvers = {}
        self._last = None

    def options(self) -> dict:
        opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": self.tol,
                "ipopt.max_iter": self.max_iter, "ipopt.constr_viol_tol": 1e-10, "ipopt.mu_init": self.mu_init}
        if self.warm_multipliers:
            opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-9,
                         "ipopt.warm_start_mult_bound_push": 1e-9})
        return opts

    def _solver(self, nlp: StepNLP, mi: int):
        import casadi as ca

        me = _linear_equalities(nlp)[0].shape[0]
        key = (nlp.n, nlp.k, me, mi)
        if key in self._solvers:
            return self._solvers[key]
        n, k, nz = nlp.n, nlp.k, nlp.nz
        z = ca.SX.sym("z", nz)
        Q = ca.SX.sym("Q", nz, nz)
        c = ca.SX.sym("c", nz)
        A = ca.SX.sym("A", me, nz)
        C = ca.SX.sym("C", mi, nz)
        S = ca.SX.sym("S", 2 * k, nz)
        s0 = ca.SX.sym("s0", 2 * k)
        f = 0.5 * ca.dot(z, ca.mtimes(Q, z)) + ca.dot(c, z)
        v = ca.mtimes(S, z) + s0
        eq, ineq = _casadi_rows(z, v, n, k, nlp.mu, self.form, self.eps)
        g = ca.vertcat(ca.mtimes(A, z), ca.mtimes(C, z), *eq, *ineq)
        p = ca.vertcat(ca.vec(Q), c, ca.vec(A), ca.vec(C), ca.vec(S), s0)
        solver = ca.nlpsol("handplan_step_nlp", "ipopt", {"x": z, "p": p, "f": f, "g": g}, self.options())
        self._solvers[key] = (solver, len(eq), len(ineq))
        return self._solvers[key]

    def reset(self):
        self._last = None

    def solve(self, nlp: StepNLP, z0) -> NLPResult:
        sf = nlp.obj_scale
        Aeq, beq = _linear_equalities(nlp)
        fin = (nlp.lin > -INF / 2) | (nlp.uin < INF / 2)
        C, lin, uin = nlp.Cin[fin], nlp.lin[fin], nlp.uin[fin]
        if len(lin):
            C, _, lin, uin = _unit_rows(C, np.zeros(len(lin)), lin, uin)
        solver, neq, nin = self._solver(nlp, C.shape[0])
        p = np.concatenate((nlp.Q.T.reshape(-1) * sf, nlp.c * sf, Aeq.T.reshape(-1), C.T.reshape(-1),
                            nlp.S.T.reshape(-1), nlp.s0))
        inf = np.inf
        lbg = np.concatenate((beq, np.where(lin > -INF / 2, lin, -inf), np.zeros(neq), np.zeros(nin)))
        ubg = np.concatenate((beq, np.where(uin < INF / 2, uin, inf), np.zeros(neq), np.full(nin, inf)))
        lbx = np.where(nlp.lbz > -INF / 2, nlp.lbz, -inf)
        ubx = np.where(nlp.ubz < INF / 2, nlp.ubz, inf)
        args = {"x0": np.clip(z0, lbx, ubx), "p": p, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        if self.warm_multipliers and self._last is not None and self._last[0].shape == (len(lbx),) \
                and self._last[1].shape == (len(lbg),):
            args["lam_x0"], args["lam_g0"] = self._last
        t0 = time.perf_counter()
        out = solver(**args)
        dt = time.perf_counter() - t0
        stats = solver.stats()
        ok = bool(stats.get("success", False))
        if ok:
            self._last = (np.array(out["lam_x"]).reshape(-1), np.array(out["lam_g"]).reshape(-1))
        return NLPResult(np.array(out["x"]).reshape(-1), ok, str(stats.get("return_status", "")),
                         int(stats.get("iter_count", -1)), dt)


def solve_sequence(nlps, method: str, tol: float = 1e-6, z_start=None, ipopt: IpoptNLP | None = None,
                   form: str = "combined", slsqp_maxiter: int = 100):
    """Solve the NLPs of consecutive steps, each warm-started from the previous step's solution (the
    last one that met the constraints; step 0 from :meth:`StepNLP.guess`).

    Returns:
        A list of ``(NLPResult, violations, success)``; ``success`` is convergence *and* every
        violation at most ``tol``.
    """
    out = []
    last = z_start
    if method == "ipopt":
        ipopt = ipopt or IpoptNLP(form=form)
        ipopt.reset()
    for nlp in nlps:
        z0 = last if last is not None and len(last) == nlp.nz else nlp.guess()
        res = solve_slsqp(nlp, z0, form, maxiter=slsqp_maxiter) if method == "slsqp" else ipopt.solve(nlp, z0)
        q, F = nlp.split(res.z)
        viol = violations(nlp, q, F) if np.all(np.isfinite(res.z)) else {k: math.inf for k in VIOLATION_KEYS}
        ok = res.converged and feasible(viol, tol)
        if ok:
            last = res.z
        out.append((res, viol, ok))
    return out
