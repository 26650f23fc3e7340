"""Diagnosis of infeasible steps: which group of constraints cannot be met, and what would fix it.

The step QP of the failing assignment (all contacts rolling, or the only assignment of ``rolling`` /
``pure-rolling``) is solved again with groups of constraints relaxed: friction (the cone widened to
``mu = 1e3``) and each limit group (joint limits, velocity limits, acceleration limits, force bounds:
the group's limits removed).

1. Every group whose relaxation *alone* makes the step feasible is reported, with what it would take:
   the friction coefficient, velocity or acceleration limit, or force bound that suffices (found by
   bisection, to about 5 %), the contacts (friction, force bounds) or joints (joint, velocity and
   acceleration limits) involved.
2. When no group alone does, the smallest combination found by restoring the groups one at a time from
   "all relaxed" is reported (e.g. ``"friction + joint limits"``).
3. When even relaxing every group leaves the step infeasible, the trouble is the **equilibrium** (the
   contact forces cannot balance the object's weight and inertia, whatever the friction and force
   limits) or the **contact kinematics** (no joint velocity keeps the contacts rolling on the surfaces).

An assignment counts as feasible when the plain QP (no slacks) solved by DAQP, an active-set solver that
is exact and quick to reject, or the planner's own elastic-equilibrium QP (``docs/method.md``) solves it:
a *solved* verdict is verified by its residual, an *infeasible* one is not. (The bisections use DAQP
alone.) When the failing step itself turns out feasible, the diagnosis says so (group ``"solver"``): the
planner's QP rejected a feasible step (its elastic penalty was not exact there, or ProxSuite failed).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from handplan.exceptions import HandplanError
from handplan.step.backends import make_solver
from handplan.step.joint_qp import Prepared, StepQP, StepSolution
from handplan.step.limits import (
    JointAccelerationLimit,
    JointPositionLimit,
    JointVelocityLimit,
    Limit,
    NormalForceLimit,
)

#: Friction coefficient of the "friction relaxed" variant.
RELAXED_MU = 1e3

HINTS = {
    "friction": "raise the friction coefficient (contact.mu) or lower the object's speed",
    "joint limits": "widen the joint limits or choose a grasp farther from them",
    "velocity limits": "raise limits.velocity or lower the object's speed",
    "acceleration limits": "raise limits.acceleration or use a smoother velocity profile",
    "force bounds": "raise limits.force_max or lower limits.force_min",
    "equilibrium": "the contact forces cannot balance the object's weight and inertia even with unlimited "
                   "friction and force: choose a grasp whose fingertips surround the object",
    "contact kinematics": "no joint velocity keeps the fingertips rolling on the object as the motion asks "
                          "(a finger at a singular configuration?): change the grasp or the motion",
    "solver": "the step is feasible, but the planner's QP rejected it (its elastic-equilibrium penalty was not "
              "exact here, or the QP solver failed): a limitation of handplan, please report it; meanwhile a "
              "smaller contact-force weight (e.g. planner.weights = {joint-velocity = 1.0, contact-force = 0.01}) "
              "or another planner.solver may get past it",
}

GROUP_ORDER = ("friction", "joint limits", "velocity limits", "acceleration limits", "force bounds")


def _fmt(x: float) -> str:
    return f"{x:.3g}"


class _Diagnoser:
    def __init__(self, step_qp: StepQP, prep: Prepared, modes: Sequence[int], joint_names: Sequence[str] | None = None,
                 contact_names: Sequence[str] | None = None) -> None:
        self.base = step_qp
        self.state = prep.state
        self.modes = tuple(modes)
        n, k = self.state.n, self.state.k
        self.joint_names = list(joint_names) if joint_names is not None else [f"joint {j}" for j in range(n)]
        names = list(contact_names) if contact_names is not None else [""] * k
        self.contact_names = [f"contact {i}" + (f" ({names[i]})" if names[i] else "") for i in range(k)]
        try:
            make_solver(step_qp.solver.name)
            self.solver_name = step_qp.solver.name
        except Exception:  # a user solver object: diagnose with the default solver
            self.solver_name = "proxsuite"
        try:  # the plain QP (no slacks) with an active-set solver: exact, and quick to reject
            make_solver("daqp")
            self.exact_solver = "daqp"
        except Exception:
            self.exact_solver = self.solver_name

    # -- feasibility ---------------------------------------------------------------------------------
    def solve(self, mu: float | None = None, limits: Sequence[Limit] | None = None,
              quick: bool = False) -> StepSolution | None:
        """The solution of the failing assignment under a variant, or ``None`` when infeasible.

        ``quick``: the plain QP by the active-set solver only (for the bisections, where a wrong "no" only
        makes the threshold found a little high)."""
        b = self.base
        mu = b.mu if mu is None else mu
        limits = b.limits if limits is None else limits
        attempts = [(0.0, self.exact_solver)]
        if not quick:
            attempts.append((b.elastic_rho, self.solver_name))
        for rho, solver in dict.fromkeys(attempts):
            qp = StepQP(b.objectives, limits, mu, b.facets, b.gap_gain, make_solver(solver), b.lambda_reg,
                        elastic_rho=rho, elastic_tol=b.elastic_tol)
            try:
                sol = qp.solve(qp.prepare(self.state), self.modes)
            except Exception:  # a numerical failure of one attempt is not a verdict
                continue
            if sol.status == "solved":
                return sol
        return None

    def limits_without(self, groups: Iterable[str]) -> list:
        return [lim for lim in self.base.limits if lim.group not in groups]

    def variant(self, relaxed: set[str]) -> dict:
        return {"mu": RELAXED_MU if "friction" in relaxed else None, "limits": self.limits_without(relaxed)}

    def groups(self) -> list:
        present = {lim.group for lim in self.base.limits}
        return [g for g in GROUP_ORDER if g == "friction" or g in present] + sorted(present - set(GROUP_ORDER))

    # -- the smallest value that suffices ------------------------------------------------------------
    def threshold(self, feasible_at: Callable[[float], StepSolution | None], start: float,
                  stop: float) -> tuple[float, StepSolution] | None:
        """``(x, solution)``: about the smallest ``x`` in ``(start, stop]`` (to 5 %) at which ``feasible_at(x)``
        solves (it does not at ``start``), or ``None`` when it does not at ``stop`` either."""
        if start > 0:
            lo, x = start, start * 10.0
            while True:
                x = min(x, stop)
                sol = feasible_at(x)
                if sol is not None:
                    hi = x
                    break
                if x >= stop:
                    return None
                lo, x = x, x * 10.0
        else:  # from 0: probe down from stop * 1e-6
            hi = stop * 1e-6
            sol = feasible_at(hi)
            if sol is None:
                return self.threshold(feasible_at, hi, stop)
            lo = hi / 10.0
            for _ in range(3):
                s = feasible_at(lo)
                if s is None:
                    break
                hi, sol, lo = lo, s, lo / 10.0
            else:
                return hi, sol
        while hi > 1.05 * lo:
            mid = math.sqrt(lo * hi)
            s = feasible_at(mid)
            if s is not None:
                hi, sol = mid, s
            else:
                lo = mid
        return hi, sol

    # -- details -------------------------------------------------------------------------------------
    def detail(self, group: str, sol: StepSolution | None) -> str:
        """The hint of a group of constraints that alone makes the step infeasible (``sol``: the step
        without that group)."""
        if group == "friction":
            return self._friction_detail()
        if group == "joint limits":
            return self._joint_limits_detail(sol)
        if group in ("velocity limits", "acceleration limits"):
            return self._rate_limit_detail(group)
        if group == "force bounds":
            return self._force_bounds_detail()
        return HINTS.get(group, "")

    def _friction_detail(self) -> str:
        st, b = self.state, self.base
        group = "friction"
        found = self.threshold(lambda m: self.solve(mu=m, quick=True), b.mu, RELAXED_MU)
        if found is None:
            return HINTS[group]
        mu_needed, s = found
        F = s.force
        if not (F is not None):  # a solved step's arrays are set
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(a solved step's arrays are set)")
        ft = np.hypot(F[:, 0], F[:, 1])
        over = [self.contact_names[i] for i in range(st.k) if ft[i] > b.mu * F[i, 2] + 1e-9]
        where = f" at {', '.join(over)}" if over else ""
        return (f"friction{where}: mu >= {_fmt(mu_needed)} would do (contact.mu = {_fmt(b.mu)}): raise "
                "contact.mu or lower the object's speed")

    def _joint_limits_detail(self, sol: StepSolution | None) -> str:
        st, b = self.state, self.base
        group = "joint limits"
        blocked = []
        for lim in b.limits:
            if isinstance(lim, JointPositionLimit) and sol is not None and sol.qdot is not None:
                q1 = st.q + sol.qdot * st.dt
                for j in range(st.n):
                    if q1[j] < lim.lower[j] - 1e-12:
                        blocked.append(f"{self.joint_names[j]} (at its lower limit {_fmt(lim.lower[j])} rad)")
                    elif q1[j] > lim.upper[j] + 1e-12:
                        blocked.append(f"{self.joint_names[j]} (at its upper limit {_fmt(lim.upper[j])} rad)")
        where = f" {', '.join(blocked)} block{'s' if len(blocked) == 1 else ''} the motion" if blocked else ""
        return f"joint limits:{where or ' they block the motion'}: {HINTS[group]}"

    def _rate_limit_detail(self, group: str) -> str:
        st, b = self.state, self.base
        cls, key = ((JointVelocityLimit, "limits.velocity") if group == "velocity limits"
                    else (JointAccelerationLimit, "limits.acceleration"))
        mine = [lim for lim in b.limits if isinstance(lim, cls)]
        if len(mine) == 1 and np.ndim(mine[0].limit) == 0:
            lim0 = mine[0]
            cur = float(lim0.limit)

            def at(x: float) -> StepSolution | None:
                lim = copy.copy(lim0)
                lim.limit = np.asarray(x, dtype=float)
                return self.solve(limits=[lim if m is lim0 else m for m in b.limits], quick=True)

            found = self.threshold(at, cur, cur * 1e6)
            if found is not None:
                need, s = found
                if not (s.qdot is not None):  # a solved step's arrays are set
                    raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                        "(a solved step's arrays are set)")
                rate = s.qdot if cls is JointVelocityLimit else (s.qdot - st.qdot_prev) / st.dt
                over = [self.joint_names[j] for j in range(st.n) if abs(rate[j]) > cur * (1 + 1e-9)]
                unit = "rad/s" if cls is JointVelocityLimit else "rad/s^2"
                where = f" ({', '.join(over)})" if over else ""
                return (f"{group}: this step needs {key} >= {_fmt(need)} {unit}{where}, it is {_fmt(cur)}: "
                        f"{HINTS[group]}")
        return f"{group}: {HINTS[group]}"

    def _force_bounds_detail(self) -> str:
        st, b = self.state, self.base
        group = "force bounds"
        mine = [lim for lim in b.limits if isinstance(lim, NormalForceLimit)]
        if len(mine) == 1:
            lim0 = mine[0]

            def at(x: float) -> StepSolution | None:
                lim = copy.copy(lim0)
                lim.maximum = float(x)
                return self.solve(limits=[lim if m is lim0 else m for m in b.limits], quick=True)

            found = self.threshold(at, lim0.maximum, lim0.maximum * 1e6)
            if found is not None:
                need, s = found
                if not (s.force is not None):  # a solved step's arrays are set
                    raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                        "(a solved step's arrays are set)")
                over = [self.contact_names[i] for i in range(st.k) if s.force[i, 2] > lim0.maximum * (1 + 1e-9)]
                where = f" at {', '.join(over)}" if over else ""
                return (f"force bounds: the grip needs normal forces up to {_fmt(need)} N{where}, "
                        f"limits.force_max is {_fmt(lim0.maximum)} N: raise limits.force_max")
            if lim0.minimum > 0:
                return (f"force bounds: the minimum grip limits.force_min = {_fmt(lim0.minimum)} N cannot be "
                        "met: lower limits.force_min")
        return f"force bounds: {HINTS[group]}"

    # -- the diagnosis -------------------------------------------------------------------------------
    def run(self) -> tuple[list, str]:
        if self.solve() is not None:
            return ["solver"], HINTS["solver"]
        groups = self.groups()
        found = []
        for g in groups:
            sol = self.solve(**self.variant({g}))
            if sol is not None:
                found.append((g, sol))
        if found:
            return [g for g, _ in found], "; ".join(self.detail(g, s) for g, s in found)
        everything = set(groups)
        if self.solve(**self.variant(everything)) is not None:
            relaxed = list(groups)
            for g in groups:
                trial = [x for x in relaxed if x != g]
                if self.solve(**self.variant(set(trial))) is not None:
                    relaxed = trial
            name = " + ".join(relaxed)
            return [name], f"{name} together: " + "; ".join(HINTS[g] for g in relaxed if g in HINTS)
        # even with every group relaxed: equilibrium, or the contact kinematics?
        b = self.base
        free_eq = StepQP(b.objectives, self.limits_without(everything), RELAXED_MU, b.facets, b.gap_gain,
                         make_solver(self.solver_name), b.lambda_reg, elastic_rho=1e-6, elastic_tol=math.inf)
        try:
            kin_ok = free_eq.solve(free_eq.prepare(self.state), self.modes).status == "solved"
        except Exception:
            kin_ok = False
        group = "equilibrium" if kin_ok else "contact kinematics"
        return [group], HINTS[group]


def diagnose_infeasible(step_qp: StepQP, prep: Prepared, modes: Sequence[int], joint_names: Sequence[str] | None = None,
                        contact_names: Sequence[str] | None = None) -> tuple[list, str]:
    """Groups that make the step of ``prep`` with ``modes`` infeasible, and what to do.

    Args:
        step_qp: The planner's step QP.
        prep: The failing step's :meth:`StepQP.prepare` output.
        modes: The assignment to diagnose (the all-rolling one).
        joint_names, contact_names: Names used in the suggestion (default: indices).

    Returns:
        ``(groups, hint)``: e.g. ``(["friction"], "friction at contact 0 (finger I) needs mu >= 0.031 ...")``.
        ``groups`` are from ``friction``, ``joint limits``, ``velocity limits``, ``acceleration limits``,
        ``force bounds``, a combination ``"a + b"``, ``equilibrium``, ``contact kinematics``, or
        ``solver`` (the step is feasible: see the module docstring).
    """
    return _Diagnoser(step_qp, prep, modes, joint_names, contact_names).run()
