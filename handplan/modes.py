r"""Mode selection: choose roll or slide at every contact so that the complementarity (paper eq. 32)
holds exactly, with the lowest objective.

For a fixed assignment the step is a QP (:mod:`handplan.step_qp`) in which complementarity holds by
construction: a rolling contact has zero slip and its force inside the cone; a sliding contact has its
force on the cone's edge, opposite to its slip. The selector searches the assignments:

- ``modes = "rolling"`` / ``"pure-rolling"``: one assignment (every contact ``roll`` / ``pure-roll``);
- ``modes = "general"``, ``k <= enumerate_max`` contacts: every one of the :math:`2^k` assignments, by
  best-first branch and bound. All-rolling is solved first. For each assignment with a sliding set
  :math:`S`, the *relaxed* QP (contacts of :math:`S` with free slip and force in the circumscribed
  pyramid) is a lower bound of every slip direction; assignments are visited in increasing bound, and
  one whose bound cannot beat the best found is skipped, so the result is the same as full
  enumeration;
- ``general`` beyond ``enumerate_max`` contacts: a local search that does not grow as :math:`2^k`:
  from all-rolling, flip the one contact whose flip lowers the objective most, until no flip does
  (:math:`O(k^2)` assignments).

**Slip directions.** For a sliding set :math:`S`, in this order, stopping as soon as one reaches the
relaxed bound (it is then optimal for :math:`S`):

1. *unloaded sliding*: every contact of :math:`S` carries no force and slips freely, a convex QP in
   which complementarity holds for any slip (the slip direction is the one the objective prefers);
   this is how sliding pays on opposed grasps (``paper-task.md``);
2. *loaded sliding* with the direction :math:`d_i` fixed: from the relaxed QP's slip, from the opposite
   of its tangential force, and the previous step's optimum for this assignment;
3. while the assignment can still win (within ``refine_margin`` of the best found), golden-section
   refinement of each direction angle in turn over :math:`\pm` ``refine_width``, once round the
   sliding contacts (stopped early when no direction near the start is feasible).

**Ties** (objectives within ``tie_tol`` relative) go to fewer sliding contacts, then to the
lexicographically smallest assignment (contact 0 first), so results are deterministic.
"""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple

import numpy as np

from .exceptions import ScenarioError
from .step_qp import PURE_ROLL, RELAXED, ROLL, SLIDE, UNLOADED, Prepared, StepQP, StepSolution

MODE_SETS = ("general", "rolling", "pure-rolling")


class Selection(NamedTuple):
    """The chosen step and what the search did.

    Attributes:
        best: The winning :class:`StepSolution` (``status != "solved"`` when none is feasible).
        evaluated: Number of QPs solved.
        candidates: ``{assignment: objective}`` of the exact QPs solved (for inspection).
        infeasible: The all-rolling (or only) assignment's solution when nothing was feasible.
    """

    best: StepSolution
    evaluated: int
    candidates: dict
    infeasible: StepSolution | None = None


def _better(a: StepSolution, b: StepSolution | None, tol: float) -> bool:
    """Is ``a`` strictly preferred to ``b`` (objective, then fewer slides, then lexicographic)?"""
    if a.status != "solved":
        return False
    if b is None or b.status != "solved":
        return True
    scale = tol * (1.0 + abs(b.objective))
    if a.objective < b.objective - scale:
        return True
    if a.objective > b.objective + scale:
        return False
    if a.n_sliding != b.n_sliding:
        return a.n_sliding < b.n_sliding
    return a.modes < b.modes


class ModeSelector:
    """Chooses the contact modes of each step.

    Args:
        step_qp: The :class:`StepQP`.
        modes: ``"general"`` (roll or slide, spin free), ``"rolling"`` (no slip, spin free) or
            ``"pure-rolling"`` (no slip, no spin).
        enumerate_max: Largest number of contacts for exhaustive (branch-and-bound) enumeration.
        refine_margin: A loaded sliding assignment is refined only while its objective is within this
            relative margin of the best found.
        refine_width: Half-width of the refinement interval of a direction angle [rad].
        refine_iterations: Golden-section iterations per angle.
        tie_tol: Relative tolerance under which objectives are equal.
        bound_tol: Relative gap under which an exact slide QP is taken to reach its relaxed bound.
    """

    def __init__(self, step_qp: StepQP, modes: str = "general", enumerate_max: int = 4, tie_tol: float = 1e-6,
                 bound_tol: float = 1e-6, refine_margin: float = 0.0, refine_width: float = math.pi / 4,
                 refine_iterations: int = 6):
        if modes not in MODE_SETS:
            raise ScenarioError(f"unknown mode set '{modes}'; choose one of {', '.join(MODE_SETS)}",
                                field="planner.modes", value=modes)
        if int(enumerate_max) != enumerate_max or enumerate_max < 0:
            raise ScenarioError("must be an integer >= 0", field="planner.enumerate_max", value=enumerate_max)
        self.qp = step_qp
        self.modes = modes
        self.enumerate_max = int(enumerate_max)
        self.refine_margin = refine_margin
        self.refine_width = refine_width
        self.refine_iterations = int(refine_iterations)
        self.tie_tol = tie_tol
        self.bound_tol = bound_tol
        self._last_dirs: dict = {}

    def reset(self) -> None:
        self._last_dirs.clear()

    # ------------------------------------------------------------------------------------------------
    def select(self, prep: Prepared) -> Selection:
        """Choose the modes (and slip directions) of the step described by ``prep``."""
        k = prep.state.k
        if self.modes != "general":
            m = ROLL if self.modes == "rolling" else PURE_ROLL
            sol = self.qp.solve(prep, (m,) * k)
            return Selection(sol, 1, {sol.modes: sol.objective}, None if sol.status == "solved" else sol)
        self._count = 0
        self._cands = {}
        roll = self._exact(prep, (ROLL,) * k, None)
        best = roll if roll.status == "solved" else None
        if k <= self.enumerate_max:
            best = self._enumerate(prep, best)
        else:
            best = self._local_search(prep, best)
        if best is None:
            return Selection(roll, self._count, self._cands, roll)
        return Selection(best, self._count, self._cands)

    def _exact(self, prep, modes, directions) -> StepSolution:
        self._count += 1
        sol = self.qp.solve(prep, modes, directions)
        if sol.status == "solved":
            self._cands[modes] = sol.objective
        return sol

    def _relaxed(self, prep, sliding: tuple) -> StepSolution:
        k = prep.state.k
        modes = tuple(RELAXED if i in sliding else ROLL for i in range(k))
        self._count += 1
        return self.qp.solve(prep, modes)

    def _enumerate(self, prep, best):
        k = prep.state.k
        bounds = []
        for r in range(1, k + 1):
            for S in itertools.combinations(range(k), r):
                rel = self._relaxed(prep, S)
                if rel.status == "solved":
                    bounds.append((rel.objective, S, rel))
        bounds.sort(key=lambda b: (b[0], len(b[1]), b[1]))
        for lb, S, rel in bounds:
            if best is not None and lb >= best.objective - self.tie_tol * (1.0 + abs(best.objective)):
                break
            cand = self._slide(prep, S, rel, best)
            if cand is not None and _better(cand, best, self.tie_tol):
                best = cand
        return best

    def _local_search(self, prep, best):
        k = prep.state.k
        current: frozenset = frozenset()
        while True:
            improved = None
            for i in range(k):
                S = tuple(sorted(current ^ {i}))
                if not S:
                    cand = self._exact(prep, (ROLL,) * k, None)
                else:
                    rel = self._relaxed(prep, S)
                    if rel.status != "solved":
                        continue
                    ref = improved if improved is not None else best
                    if ref is not None and rel.objective >= ref.objective - self.tie_tol * (1.0 + abs(ref.objective)):
                        continue
                    cand = self._slide(prep, S, rel, ref)
                if cand is not None and _better(cand, improved if improved is not None else best, self.tie_tol):
                    improved = cand
            if improved is None:
                return best
            best = improved
            current = frozenset(i for i, m in enumerate(best.modes) if m == SLIDE)

    # ------------------------------------------------------------------------------------------------
    def _slide(self, prep, S: tuple, rel: StepSolution, incumbent: StepSolution | None) -> StepSolution | None:
        """Best exact assignment with sliding set ``S`` (see the module docstring)."""
        k = prep.state.k
        lb = rel.objective

        def reached(sol):
            return sol.status == "solved" and sol.objective <= lb + self.bound_tol * (1.0 + abs(lb))

        # 1. every sliding contact unloaded: a convex QP, exact for any slip direction
        best = self._exact(prep, tuple(UNLOADED if i in S else ROLL for i in range(k)), None)
        if reached(best):
            return best
        # 2. loaded sliding, directions from the relaxed QP and from the previous step
        modes = tuple(SLIDE if i in S else ROLL for i in range(k))
        starts = []
        th_slip, th_force = np.zeros(k), np.zeros(k)
        for i in S:
            vt, ft = rel.slip[i], rel.force[i, :2]
            th_slip[i] = math.atan2(vt[1], vt[0]) if np.linalg.norm(vt) > 1e-12 else math.atan2(-ft[1], -ft[0])
            th_force[i] = math.atan2(-ft[1], -ft[0]) if np.linalg.norm(ft) > 1e-12 else th_slip[i]
        starts.append(th_slip)
        if np.max(np.abs(np.angle(np.exp(1j * (th_force - th_slip))))) > 1e-6:
            starts.append(th_force)
        if modes in self._last_dirs:
            starts.append(self._last_dirs[modes])

        def dirs(th):
            return np.column_stack((np.cos(th), np.sin(th)))

        best_theta = None
        for th in starts:
            cand = self._exact(prep, modes, dirs(th))
            if _better(cand, best, self.tie_tol) or (cand.status == "solved" and best.status != "solved"):
                best, best_theta = cand, th.copy()
            if reached(cand):
                break
        if best_theta is not None and not reached(best):
            # 3. local refinement of each direction angle, while the assignment can still win
            for _sweep in range(1):
                for i in S:
                    if incumbent is not None and incumbent.status == "solved" and \
                            best.objective > incumbent.objective * (1 + self.refine_margin) + self.tie_tol:
                        break
                    best, best_theta = self._golden(prep, modes, best, best_theta, i, dirs)
        if best_theta is not None:
            self._last_dirs[modes] = best_theta.copy()
        return best if best.status == "solved" else None

    def _golden(self, prep, modes, best, theta, i, dirs):
        """Golden-section search of contact ``i``'s angle in ``theta[i] +- refine_width``."""
        def f(a):
            th = theta.copy()
            th[i] = a
            return self._exact(prep, modes, dirs(th))

        def val(sol):
            return sol.objective if sol.status == "solved" else math.inf

        lo, hi = theta[i] - self.refine_width, theta[i] + self.refine_width
        gr = (math.sqrt(5) - 1) / 2
        x1, x2 = hi - gr * (hi - lo), lo + gr * (hi - lo)
        s1, s2 = f(x1), f(x2)
        for _ in range(self.refine_iterations):
            if s1.status != "solved" and s2.status != "solved":
                break  # no feasible direction near the start: nothing to refine
            if val(s1) <= val(s2):
                hi, x2, s2 = x2, x1, s1
                x1 = hi - gr * (hi - lo)
                s1 = f(x1)
            else:
                lo, x1, s1 = x1, x2, s2
                x2 = lo + gr * (hi - lo)
                s2 = f(x2)
        theta = theta.copy()
        for sol, a in ((s1, x1), (s2, x2)):
            if _better(sol, best, self.tie_tol):
                best, theta[i] = sol, a
        return best, theta
