r"""The step QP (Problem I, paper eqs. 24-31) for one assignment of contact modes.

Decision variables ``x``: the joint velocities :math:`\dot q`, then per contact

- ``roll`` / ``pure-roll``: the weights :math:`\lambda \ge 0` of the friction pyramid's edges,
  :math:`F = E\lambda`, edges :math:`g_j = (\mu\cos\theta_j, \mu\sin\theta_j, 1)`,
  :math:`\theta_j = 2\pi j/N` on the true cone (so the pyramid is inside it, eq. 26);
- ``slide`` (slip direction ``d`` fixed): the normal force :math:`F_n \ge 0` and slip speed
  :math:`s \ge 0`, with :math:`F_t = -\mu F_n d` (friction opposes the slip, on the cone's edge) and
  :math:`v_t = s\,d`;
- ``unloaded`` (internal, a sliding contact that carries no load): :math:`F = 0` and the slip free;
  complementarity holds for any slip (friction :math:`\mu F_n = 0` is on the cone's edge), and the slip
  direction is the one the objective prefers;
- ``relaxed`` (internal, for bounds): edge weights of the *circumscribed* pyramid (edges at
  :math:`\mu/\cos(\pi/N)`) and no slip constraint: a relaxation of both ``roll`` and ``slide``.

Constraints:

- dynamic equilibrium (eqs. 15-17 with inertia): :math:`\sum_i W_i F_i = w` (see
  :class:`handplan.step.state.StepState`);
- contact maintenance (eq. 20) with gap feedback: :math:`v_{z,i} = \kappa\, \mathrm{gap}_i/\Delta t`;
- modes: ``roll`` :math:`v_{x,i} = v_{y,i} = 0`; ``pure-roll`` also :math:`\omega_{z,i} = 0`; ``slide``
  :math:`v_{t,i} = s_i d_i`;
- limits (eqs. 28-31) from :mod:`handplan.step.limits`.

The objective is the stack of :mod:`handplan.step.objectives` terms, mapped through the affine map
:math:`y = Yx + y_0` from decision variables to physical quantities. Rows of the equality and
inequality constraints are scaled to unit norm (``docs/solver-notes.md``: mixed row scales break
ProxSuite's infeasibility detection).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from handplan.exceptions import HandplanError, ParameterError
from handplan.step.backends import INF, QPProblem, QPSolution, QPSolverBase, make_solver
from handplan.step.contact_modes import (
    MODE_NAMES,
    MODES,
    PURE_ROLL,
    RELAXED,
    ROLL,
    SLIDE,
    SLIDING,
    UNLOADED,
    pyramid_edges,
)
from handplan.step.limits import (
    BoundGroups,
    GripMarginLimit,
    JointAccelerationLimit,
    JointPositionLimit,
    JointVelocityLimit,
    Limit,
    NormalForceLimit,
    broadcast_joints,
)
from handplan.step.objectives import (
    ContactForceCost,
    JointAccelerationCost,
    JointVelocityCost,
    Objective,
    SlipCost,
    SpinCost,
)
from handplan.step.qp_problem import elastic_equilibrium
from handplan.step.state import StepState

if TYPE_CHECKING:
    from handplan.step.split_parts import PartSolution

#: Built-in objective terms whose Hessian depends only on the weight, the sizes and ``dt`` (exact types:
#: a subclass may override ``cost``).
_CONSTANT_HESSIAN = frozenset({JointVelocityCost, ContactForceCost, SlipCost, SpinCost, JointAccelerationCost})
#: Built-in limits whose ``qdot_bounds`` are new arrays at every call (kept as they are by
#: :class:`handplan.step.limits.BoundGroups`).
_FRESH_BOUNDS = frozenset({JointPositionLimit, JointVelocityLimit, JointAccelerationLimit})
#: Built-in limits whose rows ``(C, l, u)`` depend only on these parameters, the sizes and ``mu`` (exact types);
#: limits with no rows map to ``()``.
_CONSTANT_ROWS = {
    JointPositionLimit: lambda lim: (), JointVelocityLimit: lambda lim: (), JointAccelerationLimit: lambda lim: (),
    NormalForceLimit: lambda lim: (lim.minimum, lim.maximum),
    GripMarginLimit: lambda lim: (lim.margin, lim.facets),
}


class Prepared(NamedTuple):
    """Per-step data shared by every mode assignment."""

    state: StepState
    Hy: np.ndarray
    gy: np.ndarray
    offset: float
    Yq: np.ndarray
    y0: np.ndarray
    qdot_lower: np.ndarray
    qdot_upper: np.ndarray
    qdot_groups: Sequence[list]
    Cy: np.ndarray
    ly: np.ndarray
    uy: np.ndarray
    row_groups: list


class StepSolution(NamedTuple):
    """The outcome of the step QP for one mode assignment.

    Attributes:
        modes: Mode of each contact.
        directions: Slip direction ``d`` of each sliding contact in its contact frame (k, 2) (zeros
            for other contacts).
        status: ``"solved"``, ``"infeasible"`` or ``"failed"``.
        objective: Value of the objective (regularisations included) [-], ``inf`` if not solved.
        qdot: Joint velocities [rad/s] (n,).
        force: Contact forces ``(Fx, Fy, Fn)`` in the object's contact frames [N] (k, 3).
        slip: Slip ``(vx, vy)`` [m/s] (k, 2).
        spin: Spin ``wz`` [rad/s] (k,).
        qp: The joint QP solved (``None`` when the split core solved the assignment).
        solution: The solver's output (joint QP), or the ``(kinematic, force)`` pair of
            :class:`handplan.step.split.PartSolution` (split core).
    """

    modes: tuple
    directions: np.ndarray
    status: str
    objective: float
    qdot: np.ndarray | None
    force: np.ndarray | None
    slip: np.ndarray | None
    spin: np.ndarray | None
    qp: QPProblem | None
    solution: QPSolution | tuple[PartSolution, PartSolution] | None

    @property
    def n_sliding(self) -> int:
        return sum(1 for m in self.modes if m in SLIDING)


class StepQP:
    """Builds and solves the step QP for a mode assignment.

    Args:
        objectives: Objective terms.
        limits: Limits.
        mu: Friction coefficient.
        facets: Number of facets of the friction pyramid (>= 3; default 8).
        gap_gain: :math:`\\kappa`, the share of the measured gap closed per step (0 to 1).
        solver: A :class:`handplan.step.backends.QPSolverBase` (default ProxSuite).
        lambda_reg: Weight of the :math:`|\\lambda|^2` regularisation.
        elastic_rho: Exact (L1) penalty on the equilibrium slacks, relative to the largest entry of the
            QP's ``H`` and ``g`` (0 disables the elastic form).
        elastic_tol: Largest equilibrium slack (unit-norm rows) of a feasible assignment.
        elastic_recheck: A slack between ``elastic_tol`` and this is re-decided with the equilibrium
            rows hard (the slack may be the solver's inaccuracy); a larger one means infeasible.

    Raises:
        ParameterError: For ``facets`` not an integer >= 3 or ``mu`` not a finite number >= 0 (named
            ``StepQP(facets)``, ``StepQP(mu)``).
    """

    def __init__(self, objectives: Sequence[Objective], limits: Sequence[Limit], mu: float, facets: int = 8,
                 gap_gain: float = 1.0, solver: QPSolverBase | None = None, lambda_reg: float = 1e-9,
                 elastic_rho: float = 1e3, elastic_tol: float = 1e-8, elastic_recheck: float = 1e-4) -> None:
        if int(facets) != facets or facets < 3:
            raise ParameterError(f"must be an integer >= 3, got {facets}", "facets", "StepQP", facets)
        if not (math.isfinite(mu) and mu >= 0):
            raise ParameterError(f"must be a finite number >= 0, got {mu}", "mu", "StepQP", mu)
        self.objectives = list(objectives)
        self.limits = list(limits)
        self.mu = float(mu)
        self.facets = int(facets)
        self.gap_gain = float(gap_gain)
        self.solver = solver if solver is not None else make_solver("proxsuite")
        self.lambda_reg = float(lambda_reg)
        self.elastic_rho = float(elastic_rho)
        self.elastic_tol = float(elastic_tol)
        self.elastic_recheck = float(elastic_recheck)
        self.E_in = pyramid_edges(self.mu, self.facets)
        self.E_out = pyramid_edges(self.mu, self.facets, outer=True)
        self._objective_cache: dict = {}
        self._rows_cache: dict = {}
        self._yq: np.ndarray | None = None
        self._lo_inf: np.ndarray | None = None

    # ------------------------------------------------------------------------------------------------
    def prepare(self, state: StepState) -> Prepared:
        """Everything that does not depend on the mode assignment.

        What cannot change from step to step is made once and kept, read-only, while its inputs stay
        the same: the objective's ``Hy`` when every term is one of the built-in terms (exact types), whose
        Hessians depend only on their weights, the sizes and ``dt``; the limit rows ``(Cy, ly, uy)`` when
        every limit is one of the built-in limits, whose rows depend only on their parameters, the sizes
        and ``mu``. With a user term or limit, every term or limit is asked every step. The values are
        those of asking every term and limit every step.
        """
        n, k = state.q.shape[0], state.gap.shape[0]
        ny = n + 6 * k  # StepState's sizes and slices, without its properties' calls
        Hy, gy, offset = self._objective(state)
        Yq = self._yq_template(n, ny).copy()  # zeros, with the identity on the joint rows
        y0 = np.zeros(ny)
        s0, w0 = n + 3 * k, n + 5 * k
        # rows s0 + 2i, s0 + 2i + 1: -B[i, :2]; row w0 + i: -D[i, 2]
        np.negative(state.B[:, :2].reshape(2 * k, n), out=Yq[s0:s0 + 2 * k])
        y0[s0:s0 + 2 * k] = state.a[:, :2].reshape(2 * k)
        np.negative(state.D[:, 2], out=Yq[w0:w0 + k])
        y0[w0:w0 + k] = state.c[:, 2]
        lo = lo0 = self._no_bounds(n)
        hi = hi0 = -lo0
        bounds = []  # (group, lower, upper) of each bounding limit, in order
        for lim in self.limits:
            b = lim.qdot_bounds(state)
            if b is not None:
                bl, bu = broadcast_joints(b[0], n), broadcast_joints(b[1], n)
                if type(lim) not in _FRESH_BOUNDS:  # a user limit may reuse its arrays: keep this step's
                    bl, bu = np.array(bl), np.array(bu)
                bounds.append((lim.group, bl, bu))
                lo = np.maximum(lo, bl)
                hi = np.minimum(hi, bu)
        if lo is lo0:  # no limit bounds the joint velocities
            lo, hi = lo0.copy(), hi0.copy()
        Cy, ly, uy, rgroups = self._rows(state)
        return Prepared(state, Hy, gy, offset, Yq, y0, lo, hi, BoundGroups(n, bounds), Cy, ly, uy, list(rgroups))

    def _no_bounds(self, n: int) -> np.ndarray:
        """``n`` times ``-INF`` (kept per size, read-only; ``prepare`` hands out copies or new arrays)."""
        t = self._lo_inf
        if t is None or t.shape != (n,):
            t = np.full(n, -INF)
            t.setflags(write=False)
            self._lo_inf = t
        return t

    def _yq_template(self, n: int, ny: int) -> np.ndarray:
        """``(ny, n)`` zeros with the identity on the first ``n`` rows (kept per size, read-only)."""
        t = self._yq
        if t is None or t.shape != (ny, n):
            t = np.zeros((ny, n))
            t[:n] = np.eye(n)
            t.setflags(write=False)
            self._yq = t
        return t

    def _objective(self, state: StepState) -> tuple[np.ndarray, np.ndarray, float]:
        """``(Hy, gy, offset)``: the sum of the terms' ``cost`` and ``offset`` (see :meth:`prepare`)."""
        ny = state.ny
        key = None
        if all(type(t) in _CONSTANT_HESSIAN for t in self.objectives):
            key = (tuple((type(t), t.weight) for t in self.objectives), state.n, state.k, state.dt)
            cached = self._objective_cache.get(key)
            if cached is not None:
                gy = np.zeros(ny)
                offset = 0.0
                qs = state.qdot_slice
                for term in self.objectives:
                    if type(term) is JointAccelerationCost:  # g = -2 w qdot_prev / dt^2 on qdot
                        gy[qs] += -(2.0 * term.weight / state.dt**2) * state.qdot_prev
                    offset += term.offset(state)
                return cached, gy, offset
        Hy = np.zeros((ny, ny))
        gy = np.zeros(ny)
        offset = 0.0
        for term in self.objectives:
            H, g = term.cost(state)
            Hy += H
            gy += g
            offset += term.offset(state)
        if key is not None:
            Hy.setflags(write=False)
            self._objective_cache = {key: Hy}
        return Hy, gy, offset

    def _rows(self, state: StepState) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
        """``(Cy, ly, uy, groups)``: the limits' rows stacked (see :meth:`prepare`)."""
        key = None
        if all(type(lim) in _CONSTANT_ROWS for lim in self.limits):
            key = (tuple((type(lim), lim.group, _CONSTANT_ROWS[type(lim)](lim)) for lim in self.limits), state.n,
                   state.k, state.mu)
            cached = self._rows_cache.get(key)
            if cached is not None:
                return cached
        rows: list[np.ndarray] = []
        ls: list[np.ndarray] = []
        us: list[np.ndarray] = []
        rgroups: list[str] = []
        for lim in self.limits:
            c = lim.constraint(state)
            if c is not None:
                C, l, u = c
                rows.append(np.atleast_2d(C))
                ls.append(np.atleast_1d(l))
                us.append(np.atleast_1d(u))
                rgroups += [lim.group] * np.atleast_2d(C).shape[0]
        Cy = np.vstack(rows) if rows else np.zeros((0, state.ny))
        ly = np.concatenate(ls) if ls else np.zeros(0)
        uy = np.concatenate(us) if us else np.zeros(0)
        out = (Cy, ly, uy, tuple(rgroups))
        if key is not None:
            for a in out[:3]:
                a.setflags(write=False)
            self._rows_cache = {key: out}
        return out

    def _block_size(self, mode: int) -> int:
        return MODES[mode].block_size(self.facets)

    def build(self, prep: Prepared, modes: Sequence[int], directions: np.ndarray | Sequence | None = None
              ) -> tuple[QPProblem, np.ndarray, list[int], list[str]]:
        """The QP of a mode assignment.

        Args:
            prep: From :meth:`prepare`.
            modes: One of ``ROLL, SLIDE, PURE_ROLL, RELAXED`` per contact.
            directions: Slip direction per contact (k, 2), used for ``SLIDE`` contacts (normalised here).

        Returns:
            ``(qp, Y, columns, eq_groups)``: the :class:`QPProblem` (rows scaled to unit norm), the map
            ``Y`` with ``y = Y x + y0``, the first column of each contact's block, and the group of
            each equality row (for diagnosis).
        """
        st = prep.state
        n = st.n
        Y, cols, dirs, eqW = self._force_map(prep, modes, directions)
        nx = Y.shape[1]
        A, b, groups = self._equality_rows(st, modes, cols, dirs, eqW)
        C = prep.Cy @ Y
        Cy0 = prep.Cy @ prep.y0
        l = prep.ly - Cy0
        u = prep.uy - Cy0
        # unit-norm rows
        na = np.linalg.norm(A, axis=1)
        na[na < 1e-12] = 1.0
        A /= na[:, None]
        b /= na
        if C.shape[0]:
            nc = np.linalg.norm(C, axis=1)
            nc[nc < 1e-12] = 1.0
            C /= nc[:, None]
            l = np.where(l > -INF / 2, l / nc, -INF)
            u = np.where(u < INF / 2, u / nc, INF)
        H, g = self._assignment_objective(prep, Y, modes, cols)
        lb = np.zeros(nx)
        ub = np.full(nx, INF)
        lb[:n] = prep.qdot_lower
        ub[:n] = prep.qdot_upper
        if self.elastic_rho > 0:
            H, g, A, C, lb, ub, Y = elastic_equilibrium(H, g, A, C, lb, ub, Y, self.elastic_rho)
        return QPProblem(H, g, A, b, C, l, u, lb, ub), Y, cols, groups

    def _force_map(self, prep: Prepared, modes: Sequence[int], directions: np.ndarray | Sequence | None
                   ) -> tuple[np.ndarray, list[int], np.ndarray, np.ndarray]:
        """The map ``Y`` of the variables onto ``y`` (the joint velocities, each contact's force block), the
        first column of each block, the unit slip directions and the equilibrium row block ``W Y``."""
        st = prep.state
        n, k = st.n, st.k
        cols = []
        nx = n
        for m in modes:
            cols.append(nx)
            nx += self._block_size(m)
        Y = np.zeros((st.ny, nx))
        Y[:, :n] = prep.Yq
        f0 = st.force_slice.start
        eqW = np.zeros((6, nx))
        dirs = np.zeros((k, 2))
        for i, m in enumerate(modes):
            c0 = cols[i]
            mode = MODES[m]
            if mode.directed:
                if not (directions is not None):  # a directed mode comes with its direction
                    raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                        "(a directed mode comes with its direction)")
                d = np.asarray(directions[i], dtype=float)
                d = d / np.linalg.norm(d)
                dirs[i] = d
            block = mode.force_columns(self.E_in, self.E_out, self.mu, dirs[i])
            if block is not None:
                Y[f0 + 3 * i:f0 + 3 * i + 3, c0:c0 + block.shape[1]] = block
            eqW += st.wrench_map[i] @ Y[f0 + 3 * i:f0 + 3 * i + 3]
        return Y, cols, dirs, eqW

    def _equality_rows(self, st: StepState, modes: Sequence[int], cols: list, dirs: np.ndarray, eqW: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """The equality rows (equilibrium, contact maintenance, rolling or sliding, no spin), unscaled, with
        each row's group."""
        n, nx = st.n, eqW.shape[1]
        A_rows: list[np.ndarray] = []
        b_vals: list[ArrayLike] = []
        groups: list[str] = []
        A_rows.append(eqW)
        b_vals.append(st.wrench)
        groups += ["equilibrium"] * 6
        for i, m in enumerate(modes):
            row = np.zeros((1, nx))
            row[0, :n] = -st.B[i, 2]
            A_rows.append(row)
            b_vals.append([self.gap_gain * st.gap[i] / st.dt - st.a[i, 2]])
            groups.append("contact maintenance")
            for rows, rhs, gr in MODES[m].tangential_rows(st.B[i], st.a[i], st.D[i], st.c[i], n, nx, cols[i], dirs[i]):
                A_rows.append(rows)
                b_vals.append(rhs)
                groups += gr
        A = np.vstack(A_rows)
        b = np.concatenate([np.atleast_1d(v) for v in b_vals]).astype(float)
        return A, b, groups

    def _assignment_objective(self, prep: Prepared, Y: np.ndarray, modes: Sequence[int], cols: list
                              ) -> tuple[np.ndarray, np.ndarray]:
        """``H, g`` over the variables, the force blocks regularised, scaled to unit curvature."""
        H = Y.T @ prep.Hy @ Y
        g = Y.T @ (prep.Hy @ prep.y0 + prep.gy)
        for i, m in enumerate(modes):
            # every force variable (edge weights; a sliding contact's normal force and slip speed) is
            # regularised, so that H is positive definite for solvers that need it (quadprog)
            size = self._block_size(m)
            if size:
                idx = np.arange(cols[i], cols[i] + size)
                H[idx, idx] += 2 * self.lambda_reg
        # Objective scaled to unit curvature: the solution is unchanged, the solvers' tolerances and the
        # elastic penalty below become independent of the objective's units (|qddot|^2 carries 1/dt^2).
        scale = max(1.0, float(np.max(np.abs(H))))
        H /= scale
        g /= scale
        return H, g

    def solve(self, prep: Prepared, modes: Sequence[int], directions: np.ndarray | Sequence | None = None,
              key: Hashable | None = None) -> StepSolution:
        """Solve the QP of a mode assignment (see :meth:`build`)."""
        st = prep.state
        modes = tuple(int(m) for m in modes)
        dirs = np.zeros((st.k, 2))
        if directions is not None:
            for i, m in enumerate(modes):
                if MODES[m].directed:
                    d = np.asarray(directions[i], dtype=float)
                    dirs[i] = d / np.linalg.norm(d)
        if np.any(prep.qdot_lower > prep.qdot_upper + 1e-12):
            return StepSolution(modes, dirs, "infeasible", math.inf, None, None, None, None, None, None)
        qp, Y, cols, _ = self.build(prep, modes, dirs)
        if qp.C.shape[0]:
            # a row that no variable enters (e.g. a force floor on an unloaded contact) decides alone
            empty = ~np.any(qp.C != 0, axis=1)
            if np.any(empty & ((qp.l > 1e-12) | (qp.u < -1e-12))):
                return StepSolution(modes, dirs, "infeasible", math.inf, None, None, None, None, qp, None)
        sol = self.solver.solve(qp, key=modes if key is None else key)
        if sol.status == "solved" and sol.x is not None and self.elastic_rho > 0 and \
                np.max(sol.x[-12:]) > self.elastic_tol:  # (a solved QP has its x)
            if np.max(sol.x[-12:]) < self.elastic_recheck:
                # a small slack may be the solver's inaccuracy or an inexact penalty: decide with the
                # equilibrium rows hard (slacks fixed at zero)
                ub = qp.ub.copy()
                ub[-12:] = 0.0
                qp = qp._replace(ub=ub)
                sol = self.solver.solve(qp, key=(modes if key is None else key, "hard"))
            else:
                sol = sol._replace(status="infeasible")  # the forces cannot balance the object
        if sol.status != "solved":
            return StepSolution(modes, dirs, sol.status, math.inf, None, None, None, None, qp, sol)
        if not (sol.x is not None):  # a solved QP has its x
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(a solved QP has its x)")
        y = Y @ sol.x + prep.y0
        obj = float(0.5 * y @ prep.Hy @ y + prep.gy @ y + prep.offset)
        for i, m in enumerate(modes):
            size = self._block_size(m)
            if size:
                lam = sol.x[cols[i]:cols[i] + size]
                obj += float(self.lambda_reg * lam @ lam)
        n, k = st.n, st.k
        slip = y[st.slip_slice].reshape(k, 2)
        for i, m in enumerate(modes):
            if m == UNLOADED:  # the slip the objective chose is its direction
                nv = np.linalg.norm(slip[i])
                dirs[i] = slip[i] / nv if nv > 1e-15 else (1.0, 0.0)
        return StepSolution(modes, dirs, "solved", obj, y[:n].copy(), y[st.force_slice].reshape(k, 3),
                            y[st.slip_slice].reshape(k, 2), y[st.spin_slice].copy(), qp, sol)


# The mode codes, saved names and pyramids are handplan.step.contact_modes'; re-exported for the step's modules.
__all__ = ["MODE_NAMES", "PURE_ROLL", "RELAXED", "ROLL", "SLIDE", "UNLOADED", "Prepared", "StepQP", "StepSolution",
           "pyramid_edges"]
