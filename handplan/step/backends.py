r"""QP solvers for the step: ProxSuite (default) and any solver of ``qpsolvers``.

Every QP has the form (ProxSuite's)

.. math::
    \min_x \tfrac12 x^T H x + g^T x \quad \text{s.t.}\quad Ax = b,\quad l \le Cx \le u,\quad
    l_b \le x \le u_b,

with ``+-1e20`` standing for an absent bound.

ProxSuite misjudges feasibility on small, badly scaled or degenerate QPs (``docs/solver-notes.md``: a
feasible QP reported PRIMAL_INFEASIBLE at the default ``eps_primal_inf``; a warm start from an
infeasible solve running to ``max_iter``). :class:`ProxSuiteSolver` handles it deliberately:

1. rows arrive scaled to unit norm (the step QP does it) and the friction pyramid is in edge form;
2. a solve is accepted only when its status is SOLVED *and* its primal residual, recomputed here, is
   below ``feasibility_tol``;
3. otherwise (or on a QP's first solve) it is solved from scratch (no warm start: a warm start from an
   infeasible solve can run to ``max_iter``);
4. if that fails too, a *phase-1* QP, solved by the active-set solver DAQP (exact on such small
   problems; ProxSuite's own verdict is what is in doubt), decides feasibility: the least-squares violation
   :math:`\min \tfrac12|e|^2 + \tfrac12|t|^2` with :math:`Ax + e = b`, :math:`l \le Cx + t \le u` (and the
   two-sided variable bounds softened the same way), always feasible and well conditioned. A violation
   above ``infeasible_tol`` means the QP is infeasible (and says which rows cannot be met);
5. a feasible QP that ProxSuite refused is solved by DAQP; failing that, in its always-feasible
   *elastic* form: every constraint with a non-negative slack under an exact (L1) penalty ``rho``,
   whose solution is the QP's when the slacks vanish.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from handplan.exceptions import HandplanError, SolverError
from handplan.step.qp_problem import (  # noqa: F401  (importable from here, as before)
    INF,
    QPProblem,
    QPSolution,
    elastic_problem,
    objective_value,
    phase1_problem,
    polish,
    primal_residual,
)


def proxsuite_dense(p: QPProblem, **settings: Any) -> Any:
    """A ProxSuite dense QP object for ``p`` (variable bounds as ProxSuite's box), initialised, not solved.

    The object is created, ``verbose`` turned off, each of ``settings`` set on ``qp.settings``
    (``initial_guess`` may be given by its ``proxqp.InitialGuess`` name, e.g. ``"NO_INITIAL_GUESS"``),
    then ``qp.init`` called with ``p``'s arrays as they are (``p.C``, ``p.l``, ``p.u`` may be ``None``
    for no inequality rows). The one setup of every ProxSuite QP of handplan and its benchmarks.
    """
    from proxsuite import proxqp

    n, me = p.H.shape[0], p.A.shape[0]
    mi = 0 if p.C is None else p.C.shape[0]
    qp = proxqp.dense.QP(n, me, mi, True)
    s = qp.settings
    s.verbose = False
    for name, value in settings.items():
        if name == "initial_guess" and isinstance(value, str):
            value = getattr(proxqp.InitialGuess, value)
        setattr(s, name, value)
    qp.init(p.H, p.g, p.A, p.b, p.C, p.l, p.u, p.lb, p.ub)
    return qp


class QPSolverBase:
    """Interface of the step's QP solvers."""

    name = "base"

    def solve(self, p: QPProblem, key: Hashable | None = None) -> QPSolution:  # pragma: no cover - interface
        raise NotImplementedError

    def reset(self) -> None:
        """Forget warm-start data."""


@dataclass
class ProxSuiteSolver(QPSolverBase):
    """ProxSuite dense QPs, one object per problem ``key`` (e.g. a mode assignment), warm-started from
    their previous solution and reused across steps, with the safeguards of the module docstring.

    Attributes:
        eps_abs: Absolute accuracy.
        feasibility_tol: Largest accepted primal residual (rows are unit-norm).
        eps_primal_inf: Infeasibility threshold of the first attempt.
        max_iter: Iteration cap per attempt (a feasible step QP converges in 10-50).
        elastic_max_iter: Iteration cap of ProxSuite on the elastic QP before DAQP takes it.
        polish: Re-solve the active set's KKT system with NumPy (:func:`polish`), which makes plans
            bit-reproducible.
        rho: Exact penalty of the elastic QP.
        infeasible_tol: Elastic slack above which a QP is declared infeasible.
    """

    eps_abs: float = 1e-10
    feasibility_tol: float = 1e-7
    eps_primal_inf: float = 1e-6
    max_iter: int = 300
    elastic_max_iter: int = 100
    polish: bool = True
    rho: float = 1e5
    infeasible_tol: float = 1e-7
    name: str = "proxsuite"
    _cache: dict = field(default_factory=dict, repr=False)
    stats: dict = field(default_factory=lambda: {"warm": 0, "cold": 0, "phase1": 0, "elastic": 0}, repr=False)

    def __post_init__(self) -> None:
        from proxsuite import proxqp  # noqa: F401  (import error here is a clear SolverError below)

    def reset(self) -> None:
        self._cache.clear()

    def _new(self, p: QPProblem, eps_inf: float) -> Any:
        return proxsuite_dense(p, eps_abs=self.eps_abs, eps_rel=0.0, eps_primal_inf=eps_inf, max_iter=self.max_iter,
                               initial_guess="NO_INITIAL_GUESS")

    def _accept(self, qp: Any, p: QPProblem) -> np.ndarray | None:
        from proxsuite import proxqp

        if qp.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            return None
        x = np.array(qp.results.x)
        if not np.all(np.isfinite(x)) or primal_residual(p, x) > self.feasibility_tol:
            return None
        return polish(p, x, feasibility_tol=self.feasibility_tol) if self.polish else x

    def _attempt(self, qp: Any, p: QPProblem, label: str, attempts: list) -> tuple[int, np.ndarray | None]:
        """Solve the ProxSuite QP ``qp`` of ``p`` (a ``"warm"`` or ``"cold"`` attempt): its iterations and
        the accepted solution (or ``None``)."""
        qp.solve()
        attempts.append(label)
        self.stats[label] += 1
        return qp.results.info.iter, self._accept(qp, p)

    def solve(self, p: QPProblem, key: Hashable | None = None) -> QPSolution:
        from proxsuite import proxqp

        attempts: list[str] = []
        iters = 0
        dims = (p.H.shape[0], p.A.shape[0], p.C.shape[0])
        entry = self._cache.get(key) if key is not None else None
        qp = None
        if entry is not None and entry[0] == dims and entry[2]:
            qp = entry[1]
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.update(p.H, p.g, p.A, p.b, p.C, p.l, p.u, p.lb, p.ub, update_preconditioner=False)
            it, x = self._attempt(qp, p, "warm", attempts)
            iters += it
            if x is not None:
                return QPSolution(x, "solved", objective_value(p, x), iters, tuple(attempts))
        # cold start (first solve of this key, or the warm start failed)
        qp = self._new(p, self.eps_primal_inf)
        it, x = self._attempt(qp, p, "cold", attempts)
        iters += it
        if x is not None:
            if key is not None:
                self._cache[key] = (dims, qp, True)
            return QPSolution(x, "solved", objective_value(p, x), iters, tuple(attempts))
        if key is not None:
            self._cache[key] = (dims, qp, False)  # never warm-start from a failed solve
        feasible, viol, iters = self._phase1(p, attempts, iters)
        if not feasible:
            if not (viol is not None):  # an infeasible verdict comes with its violations
                raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                    "(an infeasible verdict comes with its violations)")
            eqv, inv, boxv = viol
            return QPSolution(None, "infeasible", np.inf, iters, tuple(attempts), eqv, inv, boxv)
        # Feasible, yet ProxSuite refused it: an active-set solver arbitrates.
        x = _solve_qpsolvers(p, "daqp")
        attempts.append("daqp")
        self.stats["daqp"] = self.stats.get("daqp", 0) + 1
        if x is not None and primal_residual(p, x) <= self.feasibility_tol:
            return QPSolution(x, "solved", objective_value(p, x), iters, tuple(attempts))
        return self._elastic(p, attempts, iters)

    def _phase1(self, p: QPProblem, attempts: list, iters: int
                ) -> tuple[bool, tuple[np.ndarray, np.ndarray, np.ndarray] | None, int]:
        from proxsuite import proxqp

        pp, sl = phase1_problem(p)
        attempts.append("phase1")
        self.stats["phase1"] = self.stats.get("phase1", 0) + 1
        # An active-set solver decides feasibility exactly; ProxSuite's own verdict is what is in doubt.
        z = _solve_qpsolvers(pp, "daqp")
        if z is None:
            qp = proxsuite_dense(pp, eps_abs=1e-11, eps_rel=0.0, max_iter=self.max_iter)
            qp.solve()
            attempts.append("phase1-proxsuite")
            iters += qp.results.info.iter
            z = np.array(qp.results.x)
            if qp.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED or not np.all(np.isfinite(z)):
                return True, None, iters  # undecided: let the elastic QP decide
        eqv = np.abs(z[sl["e"]])
        inv = np.abs(z[sl["tin"]])
        boxv = np.zeros(p.H.shape[0])
        boxv[sl["box_idx"]] = np.abs(z[sl["tbox"]])
        worst = max(float(np.max(eqv, initial=0.0)), float(np.max(inv, initial=0.0)), float(np.max(boxv, initial=0.0)))
        return worst <= self.infeasible_tol, (eqv, inv, boxv), iters

    def _elastic(self, p: QPProblem, attempts: list, iters: int) -> QPSolution:
        from proxsuite import proxqp

        ep, sl = elastic_problem(p, self.rho)
        qp = proxsuite_dense(ep, eps_abs=1e-9, eps_rel=0.0, max_iter=self.elastic_max_iter, eps_primal_inf=1e-14)
        qp.solve()
        attempts.append("elastic")
        self.stats["elastic"] += 1
        iters += qp.results.info.iter
        z = np.array(qp.results.x)
        if qp.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED or not np.all(np.isfinite(z)):
            # The elastic QP is always feasible; ProxSuite's ill-conditioning on its exact penalty is
            # handed to an active-set solver.
            z_daqp = _solve_qpsolvers(ep, "daqp")
            attempts.append("elastic-daqp")
            if z_daqp is None:
                return QPSolution(None, "failed", np.inf, iters, tuple(attempts))
            z = z_daqp
        return _elastic_outcome(p, z, sl, self.infeasible_tol, self.feasibility_tol, iters, attempts)


def _elastic_outcome(p: QPProblem, z: np.ndarray, sl: dict, infeasible_tol: float, feasibility_tol: float, iters: int,
                     attempts: list[str]) -> QPSolution:
    x = z[sl["x"]]
    eqv = z[sl["ep"]] + z[sl["em"]]
    inv = z[sl["tin"]]
    boxv = np.zeros(p.H.shape[0])
    boxv[sl["box_idx"]] = z[sl["tbox"]]
    worst = max(float(np.max(eqv, initial=0.0)), float(np.max(inv, initial=0.0)), float(np.max(boxv, initial=0.0)))
    if worst <= infeasible_tol and primal_residual(p, x) <= 10 * feasibility_tol:
        return QPSolution(x, "solved", objective_value(p, x), iters, tuple(attempts), eqv, inv, boxv)
    return QPSolution(None, "infeasible", np.inf, iters, tuple(attempts), eqv, inv, boxv)


#: Tolerances that make each backend as accurate as the step needs (equilibrium to 1e-8).
_ACCURACY: dict[str, dict[str, Any]] = {
    "daqp": {"primal_tol": 1e-12, "dual_tol": 1e-12},
    "osqp": {"eps_abs": 1e-10, "eps_rel": 0.0, "polish": True, "max_iter": 100000},
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "piqp": {"eps_abs": 1e-10, "eps_rel": 1e-10},
    "proxqp": {"eps_abs": 1e-10, "eps_rel": 0.0},
}


def to_qpsolvers(p: QPProblem, drop_free_bounds: bool = False, solver: str | None = None
                 ) -> tuple[Any, np.ndarray, np.ndarray]:
    """``(qpsolvers.Problem, fin_u, fin_l)`` of ``p``: ``G = [C[fin_u]; -C[fin_l]]``, ``h = [u[fin_u];
    -l[fin_l]]`` over the rows with a finite upper (``fin_u``) or lower (``fin_l``) bound; absent variable
    bounds (``+-1e20``) as ``+-inf``. ``drop_free_bounds``: no ``lb`` (``ub``) vector at all when none of its
    entries is finite (what the benchmark gives each backend, so that none meets bounds it would make rows of).
    ``solver``: a backend that takes only sparse matrices (``qpsolvers.sparse_solvers`` and not
    ``dense_solvers``: Clarabel, OSQP, SCS...) gets them as CSC, the conversion qpsolvers would otherwise do
    itself with a warning on every QP.
    The one conversion of handplan's QPs to qpsolvers, also the benchmark's."""
    import qpsolvers

    fin_l = p.l > -INF / 2
    fin_u = p.u < INF / 2
    G = np.vstack((p.C[fin_u], -p.C[fin_l]))
    h = np.concatenate((p.u[fin_u], -p.l[fin_l]))
    lb_all = np.where(p.lb > -INF / 2, p.lb, -np.inf)
    ub_all = np.where(p.ub < INF / 2, p.ub, np.inf)
    lb: np.ndarray | None = lb_all
    ub: np.ndarray | None = ub_all
    if drop_free_bounds:
        lb = lb_all if np.any(np.isfinite(lb_all)) else None
        ub = ub_all if np.any(np.isfinite(ub_all)) else None
    H, A = p.H, p.A
    if solver in qpsolvers.sparse_solvers and solver not in qpsolvers.dense_solvers:
        from scipy import sparse

        H, G, A = sparse.csc_matrix(H), sparse.csc_matrix(G), sparse.csc_matrix(A)
    prob = qpsolvers.Problem(H, p.g, G if len(h) else None, h if len(h) else None,
                             A if len(p.b) else None, p.b if len(p.b) else None, lb, ub)
    return prob, fin_u, fin_l


def _solve_qpsolvers(p: QPProblem, solver: str) -> np.ndarray | None:
    import qpsolvers

    prob, _, _ = to_qpsolvers(p, solver=solver)
    try:
        with warnings.catch_warnings():
            # a backend's status warnings ("terminated with status PrimalInfeasible"...) on every QP: the
            # status is handled here (no solution, the caller's fallback), so they say nothing to the user
            warnings.simplefilter("ignore")
            sol = qpsolvers.solve_problem(prob, solver=solver, **_ACCURACY.get(solver, {}))
    except Exception:
        return None
    if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
        return None
    return np.asarray(sol.x)


@dataclass
class QpsolversSolver(QPSolverBase):
    """Any solver of ``qpsolvers`` (``daqp``, ``quadprog``, ``osqp``, ``clarabel``, ``piqp``, ``highs``,
    ``proxqp``...), cold each time. A solution is polished on its active set (:func:`polish`) and
    accepted when its primal residual is below ``feasibility_tol``; when the solver finds none, the elastic QP
    (solved by the same solver) decides
    between infeasible and failed.
    """

    solver: str = "daqp"
    feasibility_tol: float = 1e-7
    rho: float = 1e5
    infeasible_tol: float = 1e-7

    def __post_init__(self) -> None:
        import qpsolvers

        if self.solver not in qpsolvers.available_solvers:
            raise SolverError(f"QP solver '{self.solver}' is not available; installed: "
                              f"{', '.join(sorted(qpsolvers.available_solvers))} (or 'proxsuite')")
        self.name = self.solver
        if self.solver == "highs":
            _silence_highs_banner()

    def solve(self, p: QPProblem, key: Hashable | None = None) -> QPSolution:
        x = _solve_qpsolvers(p, self.solver)
        if x is not None and primal_residual(p, x) <= 1e3 * self.feasibility_tol:
            # active-set and interior-point solvers stop at their own tolerances: polish on the active set
            x = polish(p, x, active_tol=1e-6, feasibility_tol=self.feasibility_tol)
        if x is not None and primal_residual(p, x) <= self.feasibility_tol:
            return QPSolution(x, "solved", objective_value(p, x), 0, ("cold",))
        ep, sl = elastic_problem(p, self.rho)
        z = _solve_qpsolvers(ep, self.solver)
        if z is None:
            return QPSolution(None, "failed", np.inf, 0, ("cold", "elastic"))
        return _elastic_outcome(p, z, sl, self.infeasible_tol, self.feasibility_tol, 0, ["cold", "elastic"])


def _silence_highs_banner() -> None:
    """HiGHS prints its banner once per process, from C++ straight to file descriptor 1 (Python's
    ``sys.stdout`` redirection does not reach it): create the first instance with fd 1 on /dev/null."""
    import os
    import sys

    try:
        import highspy
    except ImportError:
        return
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)


_T = TypeVar("_T")


def make_solver(name: str = "proxsuite") -> QPSolverBase:
    """A solver by name: ``"proxsuite"`` (default), or any ``qpsolvers`` solver name.

    Raises:
        SolverError: If the solver is unknown or not installed.
    """
    if name in ("proxsuite", "proxsuite-dense"):
        try:
            return ProxSuiteSolver()
        except ImportError as err:
            raise SolverError(f"ProxSuite is not installed ({err}); pip install proxsuite") from None
    return QpsolversSolver(name)


def timed(fn: Callable[..., _T], *args: Any, **kwargs: Any) -> tuple[_T, float]:
    """Call ``fn`` and return ``(result, seconds)``."""
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0
