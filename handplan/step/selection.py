r"""Mode selection: choose roll or slide at every contact so that the complementarity (paper eq. 32)
holds exactly, with the lowest objective.

For a fixed assignment the step is a QP (:mod:`handplan.step.joint_qp`, solved split into a kinematic and a
force QP by :mod:`handplan.step.split` when no objective term or limit couples them) in which
complementarity holds by construction: a rolling contact has zero slip and its force inside the cone; a
sliding contact has its force on the cone's edge, opposite to its slip. The selector searches the
assignments:

- ``modes = "rolling"`` / ``"pure-rolling"``: one assignment (every contact ``roll`` / ``pure-roll``);
- ``modes = "general"``, ``k <= enumerate_max`` contacts: every one of the :math:`2^k` roll/slide
  assignments, by best-first branch and bound. All-rolling is solved first. For each sliding set
  :math:`S` the *relaxed* QP (contacts of :math:`S` with free slip and force in the circumscribed
  pyramid) is a lower bound of every slip direction; sets are visited in increasing bound, and a set is
  skipped only when its bound proves it cannot win (it cannot beat the best found by more than the tie
  tolerance, and the tie-break would not prefer it), so the result is the one of full enumeration;
- ``general`` beyond ``enumerate_max`` contacts: a local search that does not grow as :math:`2^k`:
  from all-rolling, flip the contact whose flip lowers the objective most, until no flip does (each
  round's neighbours bounded first and visited in increasing bound; a set met again keeps its answer).

**A sliding set** :math:`S` is solved in its variants: each contact of :math:`S` either *unloaded*
(:math:`F_i = 0`, slip free: complementarity holds for any slip, and the slip direction is the one the
objective prefers) or *loaded* (force on the cone's edge against a slip direction :math:`d_i`). The
all-unloaded variant is one convex QP; a variant with loaded contacts needs their directions. Variants
are tried from the most unloaded; the search of :math:`S` stops as soon as one reaches the relaxed bound
(it is then optimal for :math:`S`).

**Bounds that prune** (split step only), each a lower bound of every slip direction, so that pruning by
them keeps the result of full enumeration:

- the relaxation of :math:`S` (above), for the whole set;
- a variant's own bound: free slip, the unloaded contacts' forces zero, the loaded ones in the
  circumscribed pyramid (:meth:`SplitStep.variant_bound`);
- per-contact bounds, once a step each: the relaxation's kinematic part plus the force part's bound of a
  loaded contact whose force is on its cone's surface (:meth:`SplitStep.surface_above`) or of an unloaded
  contact carrying no force (:meth:`SplitStep.zero_above`), infinite when a Farkas vector proves it
  infeasible. The relaxation forgets both; for a finger that carries much of the load they are far above
  it. A set holding such a contact is skipped whole
  (each variant loads or unloads it, and zero force lies in every sector of the surface bound). A bound
  that pruned nothing in a step rests for a few steps; within a step only the time depends on that;
- a contact with a force floor (a force row excluding zero on it alone) makes every variant that unloads
  it infeasible, without a QP;
- a contact whose surface bound is infinite by Farkas vectors (those kept from earlier steps, a few found
  again by least squares; no QP) can neither slide nor unload: every set holding it is skipped before its relaxation
  (:meth:`ModeSelector._doomed_contacts`); from :data:`SCREEN_CONTACTS` contacts, all-rolling and the
  relaxation of every contact are solved first, and a contact whose surface bound on top of that
  relaxation's kinematic part cannot beat all-rolling rules out its sets the same way
  (:meth:`ModeSelector._heavy_contacts`).

**Slip directions** of the loaded contacts (angles :math:`\theta_i`):

1. starts: the relaxed QP's slip direction, the opposite of its tangential force, and the previous
   step's optimum of the same variant;
2. a coarse scan: each angle over ``scan`` equally spaced values around the circle, the others fixed
   at the best point so far;
3. Newton refinement from the best point, with the exact gradient from the QPs' multipliers
   (:meth:`handplan.step.split.SplitStep.gradient`) and a secant estimate of the curvature, safeguarded
   by backtracking; stopped when a step no longer lowers the objective by more than ``1e-12``
   relative.

With the joint QP (coupled user terms) no multiplier gradient is available and a golden-section search
of each angle over :math:`\pm` ``refine_width`` replaces step 3.

**Ties**: objectives ``a`` and ``b`` are equal when :math:`|a - b| \le` ``tie_tol`` :math:`\max(|a|, |b|)`
(relative, so independent of the objective's units); ties go to fewer sliding contacts, then to the
lexicographically smallest saved assignment (contact 0 first), so results are deterministic.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from handplan.exceptions import HandplanError, ParameterError
from handplan.step.contact_modes import PURE_ROLL, RELAXED, ROLL, SLIDE, SLIDING, UNLOADED, saved_modes
from handplan.step.joint_qp import Prepared, StepQP, StepSolution
from handplan.step.split import SplitStep
from handplan.step.split_parts import PartSolution

#: Steps for which a contact bound (:meth:`ModeSelector._contact_prunes`) is not asked after a step in which
#: it was asked and pruned nothing (doubled at each such step in a row, up to ``SURFACE_REST_MAX``).
SURFACE_REST = 8
SURFACE_REST_MAX = 64

#: Contacts from which the enumeration first solves all-rolling and the relaxation of every contact alone, to
#: rule out the sets of heavy contacts before their relaxations (:meth:`ModeSelector._heavy_contacts`; with
#: fewer, one compiled call for all of them costs less than two).
SCREEN_CONTACTS = 4

#: The mode sets (``planner.modes``): roll or slide, spin free; no slip, spin free; no slip, no spin.
MODE_SETS = ("general", "rolling", "pure-rolling")


class Selection(NamedTuple):
    """The chosen step and what the search did.

    Attributes:
        best: The winning :class:`StepSolution` (``status != "solved"`` when none is feasible).
        evaluated: Number of assignments evaluated (each one QP, or one kinematic and one force QP).
        candidates: ``{assignment: objective}`` of the exact assignments solved (for inspection).
        infeasible: The all-rolling (or only) assignment's solution when nothing was feasible.
    """

    best: StepSolution
    evaluated: int
    candidates: dict
    infeasible: StepSolution | None = None


def _tie(a: float, b: float, tol: float) -> float:
    return tol * max(abs(a), abs(b))


def _better(a: StepSolution, b: StepSolution | None, tol: float) -> bool:
    """Is ``a`` strictly preferred to ``b`` (objective, then fewer slides, then lexicographic)?"""
    if a.status != "solved":
        return False
    if b is None or b.status != "solved":
        return True
    scale = _tie(a.objective, b.objective, tol)
    if a.objective < b.objective - scale:
        return True
    if a.objective > b.objective + scale:
        return False
    if a.n_sliding != b.n_sliding:
        return a.n_sliding < b.n_sliding
    return saved_modes(a.modes) < saved_modes(b.modes)


#: The paths of a kinematic part that solve its QP as posed (``"nearest"`` solves a shifted one).
_EXACT_KIN_PATHS = frozenset(("shortcut", "proxsuite", "daqp"))


def _kinematic_value(sol: StepSolution) -> float | None:
    """The kinematic part's value of a split step's solution, as a lower bound of the assignments it relaxes
    (the contact bounds, the search's floor): ``None`` for the joint QP's, and for a part the fallback solved
    as a shifted problem (not the QP as posed, so not a bound)."""
    parts = sol.solution
    if isinstance(parts, tuple) and len(parts) == 2 and isinstance(parts[0], PartSolution) \
            and parts[0].path in _EXACT_KIN_PATHS:
        return parts[0].value
    return None


def _may_win(bound: float, S: tuple, k: int, best: StepSolution | None, tol: float) -> bool:
    """Can a sliding set whose objective is at least ``bound`` still beat ``best`` (objective or tie-break)?"""
    if best is None or best.status != "solved" or bound == -math.inf:
        return True
    if bound == math.inf:
        return False  # nothing feasible under the bound
    scale = _tie(bound, best.objective, tol)
    if bound < best.objective - scale:
        return True
    if bound > best.objective + scale:
        return False
    saved = tuple(SLIDE if i in S else ROLL for i in range(k))
    return len(S) < best.n_sliding or (len(S) == best.n_sliding and saved < saved_modes(best.modes))


class ModeSelector:
    """Chooses the contact modes of each step.

    Args:
        step_qp: The :class:`StepQP`.
        modes: ``"general"`` (roll or slide, spin free), ``"rolling"`` (no slip, spin free) or
            ``"pure-rolling"`` (no slip, no spin).
        enumerate_max: Largest number of contacts for exhaustive (branch-and-bound) enumeration.
        tie_tol: Relative tolerance under which objectives are equal.
        bound_tol: Relative gap under which a sliding set's variant is taken to reach its relaxed bound.
        scan: Angles per loaded contact in the coarse scan of slip directions.
        newton_iterations: Largest number of Newton steps of the direction refinement.
        refine_width: Half-width of the golden-section interval of a direction angle [rad] (joint QP).
        refine_iterations: Golden-section iterations per angle (joint QP).
        split: Use the split kinematic/force QPs when the objective and limits allow it.

    Raises:
        ParameterError: For a mode set not in :data:`MODE_SETS` or ``enumerate_max`` not an integer >= 0.
    """

    def __init__(self, step_qp: StepQP, modes: str = "general", enumerate_max: int = 5, tie_tol: float = 1e-6,
                 bound_tol: float = 1e-9, scan: int = 8, newton_iterations: int = 12,
                 refine_width: float = math.pi / 4, refine_iterations: int = 6, split: bool = True):
        if modes not in MODE_SETS:
            raise ParameterError(f"unknown mode set '{modes}'; choose one of {', '.join(MODE_SETS)}", "modes",
                                 "ModeSelector", modes)
        if int(enumerate_max) != enumerate_max or enumerate_max < 0:
            raise ParameterError(f"must be an integer >= 0, got {enumerate_max}", "enumerate_max", "ModeSelector",
                                 enumerate_max)
        self.qp = step_qp
        self.modes = modes
        self.enumerate_max = int(enumerate_max)
        self.tie_tol = float(tie_tol)
        self.bound_tol = float(bound_tol)
        self.scan = int(scan)
        self.newton_iterations = int(newton_iterations)
        self.refine_width = refine_width
        self.refine_iterations = int(refine_iterations)
        self.use_split = split
        self.split = SplitStep(step_qp, use_proxsuite=getattr(step_qp.solver, "name", "") == "proxsuite")
        self._last_dirs: dict = {}
        self._split_now = False
        self._pre: dict = {}  # assignments solved ahead in one call: (kind, assignment) -> solution
        self._sep_last: tuple[np.ndarray, np.ndarray, bool] | None = None
        # the contact bounds' schedule (_surface_schedule): ("surface" or "zero", contact) -> steps left
        # unasked; this step's asked bounds, and those that pruned
        self._surface_wait: dict[tuple, int] = {}
        self._surface_asked: set[tuple] = set()
        self._surface_used: set[tuple] = set()
        self._resting: frozenset = frozenset()  # contacts whose two bounds both rest this step
        self._doomed: frozenset = frozenset()  # contacts that can neither slide nor unload (_doomed_contacts)
        self._surface_rest: dict[tuple, int] = {}  # a bound -> its last rest (steps)

    def reset(self) -> None:
        self._last_dirs.clear()
        self._surface_wait.clear()
        self._surface_rest.clear()
        self._resting = frozenset()
        self._surface_asked, self._surface_used = set(), set()
        self.split.reset()

    # ------------------------------------------------------------------------------------------------
    def _solve(self, modes: Sequence[int], directions: np.ndarray | None = None) -> StepSolution:
        self._count += 1
        if self._split_now:
            return self.split.solve(modes, directions)
        return self.qp.solve(self._prep, modes, directions)

    def select(self, prep: Prepared) -> Selection:
        """Choose the modes (and slip directions) of the step described by ``prep``."""
        k = prep.state.k
        self._prep = prep
        self._count = 0
        self._cands: dict = {}
        self._pre = {}
        proxsuite = getattr(self.qp.solver, "name", "") == "proxsuite"
        self._split_now = self.use_split and proxsuite and self.qp.elastic_rho >= 0 and self._separable(prep)
        if self._split_now:
            self.split.begin(prep)
        if self.modes != "general":
            m = ROLL if self.modes == "rolling" else PURE_ROLL
            sol = self._exact((m,) * k, None)
            return Selection(sol, self._count, self._cands, None if sol.status == "solved" else sol)
        self._doomed = frozenset()
        if self._split_now:
            self._surface_schedule()
            self._doomed = self._doomed_contacts()
        if self._split_now and k <= self.enumerate_max:
            # all-rolling and every sliding set's relaxation depend on no slip angle: one compiled call
            sets = [S for r in range(1, k + 1) for S in itertools.combinations(range(k), r)
                    if self._doomed.isdisjoint(S)]
            head: list = [(ROLL,) * k]
            full = tuple(range(k))
            if k >= SCREEN_CONTACTS and sets and sets[-1] == full:
                # all-rolling and the relaxation of every contact first: with them, a contact whose surface
                # bound cannot beat all-rolling (_heavy_contacts) rules out every set holding it before its
                # relaxation is solved
                first = self.split.solve_many([(ROLL,) * k, self._relaxed_modes(full)])
                if first is not None:
                    self._pre = {("exact", (ROLL,) * k): first[0], ("relaxed", full): first[1]}
                    self._doomed = self._doomed | self._heavy_contacts(first[0], first[1])
                    sets = [S for S in sets if S != full and self._doomed.isdisjoint(S)]
                    head = []
            sols = self.split.solve_many(head + [self._relaxed_modes(S) for S in sets]) if head or sets else None
            if sols is not None:
                if head:
                    self._pre[("exact", (ROLL,) * k)] = sols[0]
                self._pre.update({("relaxed", S): s for S, s in zip(sets, sols[len(head):])})
        roll = self._exact((ROLL,) * k, None)
        best = roll if roll.status == "solved" else None
        if k <= self.enumerate_max:
            best = self._enumerate(best)
        else:
            best = self._local_search(best)
        if best is None:
            return Selection(roll, self._count, self._cands, roll)
        return Selection(best, self._count, self._cands)

    def _separable(self, prep: Prepared) -> bool:
        """:meth:`SplitStep.separable`, remembered while the step QP hands out the same read-only objective
        and rows (``StepQP.prepare`` keeps them while no term or limit can change them)."""
        Hy, Cy = prep.Hy, prep.Cy
        last = self._sep_last
        if last is not None and last[0] is Hy and last[1] is Cy and not Hy.flags.writeable \
                and not Cy.flags.writeable:
            return last[2]
        answer = SplitStep.separable(prep)
        self._sep_last = (Hy, Cy, answer)
        return answer

    def _exact(self, modes: tuple[int, ...], directions: np.ndarray | None) -> StepSolution:
        pre = self._pre.pop(("exact", modes), None) if directions is None else None
        if pre is not None:
            self._count += 1
        sol = pre if pre is not None else self._solve(modes, directions)
        if sol.status == "solved":
            key = saved_modes(modes)
            self._cands[key] = min(sol.objective, self._cands.get(key, math.inf))
        return sol

    def _relaxed_modes(self, sliding: tuple) -> tuple:
        return tuple(RELAXED if i in sliding else ROLL for i in range(self._prep.state.k))

    def _relaxed(self, sliding: tuple) -> StepSolution:
        pre = self._pre.pop(("relaxed", sliding), None)
        if pre is not None:  # solved by the step's first compiled call (select)
            self._count += 1
            return pre
        return self._solve(self._relaxed_modes(sliding))

    def _enumerate(self, best: StepSolution | None) -> StepSolution | None:
        k = self._prep.state.k
        bounds = []
        for r in range(1, k + 1):
            for S in itertools.combinations(range(k), r):
                if not self._doomed.isdisjoint(S):
                    continue  # every variant infeasible (_doomed_contacts)
                rel = self._relaxed(S)
                if rel.status == "solved":
                    bounds.append((rel.objective, S, rel))
        bounds.sort(key=lambda b: (b[0], len(b[1]), b[1]))
        for lb, S, rel in bounds:
            if not _may_win(lb, S, k, best, self.tie_tol):
                continue
            cand = self._sliding_set(S, rel, best)
            if cand is not None and _better(cand, best, self.tie_tol):
                best = cand
        return best

    def _local_search(self, best: StepSolution | None) -> StepSolution | None:
        """From all-rolling, flip the contact whose flip gives the best step, until no flip improves it.

        Each round's neighbours (the current sliding set with one contact flipped) are bounded first, their
        relaxations solved in one compiled call, and then visited in increasing bound, so that the best
        neighbour found so far skips every neighbour whose bound cannot beat it. The winner does not depend
        on the order (:func:`_better` orders objectives, then fewer slides, then the assignment) up to ties
        within ``tie_tol``, which are not transitive (three objectives within 1.6e-6 of each other can rank
        differently in another order). A neighbour met again in a later round keeps its earlier answer
        (the incumbent only improves, so what it skipped then it would skip now, ties aside) rather than
        being searched again from the directions found since."""
        k = self._prep.state.k
        roll = (ROLL,) * k
        relaxed: dict = {}  # sliding set -> its relaxation (this step)
        answers: dict = {}  # sliding set -> its best exact assignment found (or None)
        if best is not None:
            answers[()] = best
        current: frozenset = frozenset()
        while True:
            sets = [S for S in (tuple(sorted(current ^ {i})) for i in range(k)) if self._doomed.isdisjoint(S)]
            todo = [S for S in sets if S and S not in relaxed]
            if self._split_now and len(todo) > 1:
                sols = self.split.solve_many([self._relaxed_modes(S) for S in todo])
                if sols is not None:
                    for S, sol in zip(todo, sols):
                        self._count += 1
                        relaxed[S] = sol
            for S in todo:
                if S not in relaxed:
                    relaxed[S] = self._relaxed(S)
            ref = best
            improved = None
            order = sorted(sets, key=lambda S: (relaxed[S].objective if S else -math.inf, len(S), S))
            for S in order:
                cand: StepSolution | None
                if S in answers:
                    cand = answers[S]
                elif not S:
                    cand = answers[S] = self._exact(roll, None)
                else:
                    rel = relaxed[S]
                    if rel.status != "solved" or not _may_win(rel.objective, S, k, ref, self.tie_tol):
                        continue
                    cand = answers[S] = self._sliding_set(S, rel, ref)
                if cand is not None and _better(cand, ref, self.tie_tol):
                    improved = ref = cand
            if improved is None:
                return best
            best = improved
            current = frozenset(i for i, m in enumerate(best.modes) if m in SLIDING)

    # ------------------------------------------------------------------------------------------------
    def _sliding_set(self, S: tuple, rel: StepSolution, incumbent: StepSolution | None) -> StepSolution | None:
        """Best exact assignment with sliding set ``S`` (see the module docstring)."""
        k = self._prep.state.k
        lb = rel.objective

        def reached(sol: StepSolution | None) -> bool:
            return (sol is not None and sol.status == "solved"
                    and sol.objective <= lb + self.bound_tol * max(abs(lb), 1e-300))

        top = None
        # contacts of S with a force floor: a variant that unloads one is infeasible (no QP needed)
        floored = self.split.floored() if self._split_now else frozenset()
        bounded = self._split_now and not self._resting.issuperset(S)  # a contact bound of S is asked
        if bounded and self._set_prunes(S, rel, incumbent):
            return None
        for nl in range(len(S) + 1):
            for L in itertools.combinations(S, nl):
                if floored and any(i in floored for i in S if i not in L):
                    continue
                modes = tuple(SLIDE if i in L else UNLOADED if i in S else ROLL for i in range(k))
                if self._split_now:
                    ref = top if top is not None and _better(top, incumbent, self.tie_tol) else incumbent
                    # per-contact bounds (a loaded contact's force on its cone's surface, an unloaded one's
                    # zero), then the variant's own bound: free slip, no force on the unloaded contacts, the
                    # loaded ones in the circumscribed pyramid (the relaxation's, when all of S is loaded)
                    if bounded and self._contact_prunes(L, tuple(i for i in S if i not in L), S, rel, ref):
                        continue
                    if L and nl < len(S) and not _may_win(self.split.variant_bound(modes), S, k, ref,
                                                          self.tie_tol):
                        continue
                cand: StepSolution | None
                if not L:
                    cand = self._exact(modes, None)
                else:
                    cand = self._directions(modes, L, rel)
                if cand is not None and cand.status == "solved" and (top is None or _better(cand, top, self.tie_tol)):
                    top = cand
                if reached(top):
                    return top
        return top

    def _pruner(self, kin: float, S: tuple, ref: StepSolution) -> Callable[[float], bool]:
        """The test a contact bound's value ``v`` must pass to prune: kinematic value ``kin`` plus ``v``
        cannot beat ``ref`` (objective or tie-break, :func:`_may_win`) for the sliding set ``S``."""
        k = self._prep.state.k
        base = kin + self._prep.offset
        return lambda v: not _may_win(base + v, S, k, ref, self.tie_tol)

    def _ask_surface(self, c: int, prunes: Callable[[float], bool], rel: StepSolution) -> bool:
        """:meth:`SplitStep.surface_above` of contact ``c``, its sectors from the direction of ``c``'s
        tangential force in ``rel``, the ask and a pruning answer recorded for :meth:`_surface_schedule`."""
        ft = rel.force[c, :2] if rel.force is not None else np.zeros(2)
        self._surface_asked.add(("surface", c))
        if self.split.surface_above(c, prunes, math.atan2(ft[1], ft[0])):
            self._surface_used.add(("surface", c))
            return True
        return False

    def _contact_prunes(self, L: tuple, U: tuple, S: tuple, rel: StepSolution, ref: StepSolution | None) -> bool:
        """Whether per-contact bounds prove that the variant of ``S`` with loaded contacts ``L`` and
        unloaded ``U`` cannot beat ``ref``: its kinematic part is at least the relaxation's (free slip), its
        force part at least the bound of each loaded contact's force on its cone's surface
        (:meth:`SplitStep.surface_above`) and of each unloaded contact's zero force
        (:meth:`SplitStep.zero_above`). A bound that pruned nothing in the last step it was asked rests
        (:meth:`_surface_schedule`)."""
        asks = [("surface", i) for i in L if ("surface", i) not in self._surface_wait] + \
            [("zero", j) for j in U if ("zero", j) not in self._surface_wait]
        kin = _kinematic_value(rel)  # the relaxation's kinematic part: free slip on S
        if not asks or ref is None or ref.status != "solved" or kin is None:
            return False
        prunes = self._pruner(kin, S, ref)
        for kind, i in asks:
            if kind == "surface":
                if self._ask_surface(i, prunes, rel):
                    return True
                continue
            self._surface_asked.add((kind, i))
            if self.split.zero_above(i, prunes):
                self._surface_used.add((kind, i))
                return True
        return False

    def _set_prunes(self, S: tuple, rel: StepSolution, ref: StepSolution | None) -> bool:
        """Whether the surface bound of :meth:`_contact_prunes` proves that no variant of ``S`` can beat
        ``ref``: each variant loads or unloads each contact ``c`` of ``S``, and an unloaded ``c``'s zero
        force is in every sector's set of :meth:`SplitStep.surface_above`, so the relaxation's kinematic
        part plus ``c``'s surface bound bounds every variant, for any ``c``."""
        kin = _kinematic_value(rel)
        if ref is None or ref.status != "solved" or kin is None:
            return False
        cs = [c for c in S if ("surface", c) not in self._surface_wait]
        if not cs:
            return False
        prunes = self._pruner(kin, S, ref)
        return any(self._ask_surface(c, prunes, rel) for c in cs)

    def _heavy_contacts(self, roll: StepSolution, rel_all: StepSolution) -> frozenset:
        """The contacts whose surface bound (:meth:`SplitStep.surface_above`) proves that no set holding them
        can beat all-rolling ``roll``: every variant of such a set loads or unloads the contact, and its
        kinematic part is at least that of ``rel_all``, the relaxation of every contact (free slip
        everywhere: the fewest rows), so each is bounded by that value plus the contact's surface bound
        (the zero bound is never below it). The incumbent only improves, so they stay ruled out."""
        kin = _kinematic_value(rel_all)
        if roll.status != "solved" or kin is None:
            return frozenset()
        prunes = self._pruner(kin, (0,), roll)  # all-rolling slides nothing: no tie-break favours a set
        return frozenset(c for c in range(self._prep.state.k)
                         if ("surface", c) not in self._surface_wait and c not in self._doomed
                         and self._ask_surface(c, prunes, rel_all))

    def _doomed_contacts(self) -> frozenset:
        """The contacts that can neither slide loaded nor carry no force this step, so that every sliding
        set holding one is infeasible and skipped before its relaxation: those whose surface bound
        (:meth:`SplitStep.surface_above`) is infinite by Farkas vectors, one for each sector: those kept
        from earlier steps, each re-checked, a few that no longer hold found again by least squares
        (:meth:`SplitStep.surface_certified`; the zero bound is never below the surface bound). A contact
        without a kept vector for every sector costs nothing here."""
        out = []
        for c in range(self._prep.state.k):
            if ("surface", c) in self._surface_wait or not self.split.surface_certified(c):
                continue
            self._surface_asked.add(("surface", c))
            self._surface_used.add(("surface", c))
            out.append(c)
        return frozenset(out)

    def _surface_schedule(self) -> None:
        """At a step's start: a contact bound (:meth:`_contact_prunes`) asked in the last step that pruned
        nothing is not asked for the next :data:`SURFACE_REST` steps, twice as many each time it is asked
        again in vain, up to :data:`SURFACE_REST_MAX` (its QPs would cost without pruning: a contact that
        slides at the optimum is on its cone's surface already); a bound that prunes starts again from
        :data:`SURFACE_REST`. Only the time depends on this: a bound that is not asked prunes nothing."""
        for i in self._surface_used:
            self._surface_rest.pop(i, None)
        for i in self._surface_asked - self._surface_used:
            rest = self._surface_rest[i] = min(2 * self._surface_rest.get(i, SURFACE_REST // 2), SURFACE_REST_MAX)
            self._surface_wait[i] = rest + 1
        for i in list(self._surface_wait):
            self._surface_wait[i] -= 1
            if self._surface_wait[i] <= 0:
                del self._surface_wait[i]
        wait = self._surface_wait
        self._resting = frozenset(i for i in range(self._prep.state.k)
                                  if ("surface", i) in wait and ("zero", i) in wait)
        self._surface_asked, self._surface_used = set(), set()

    def _directions(self, modes: tuple, L: tuple, rel: StepSolution) -> StepSolution | None:
        """Best slip directions of the loaded contacts ``L`` of ``modes`` (see the module docstring)."""
        k = self._prep.state.k
        th_slip, th_force = np.zeros(k), np.zeros(k)
        if not (rel.slip is not None and rel.force is not None):  # a solved relaxation's arrays are set
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(a solved relaxation's arrays are set)")
        for i in L:
            vt, ft = rel.slip[i], rel.force[i, :2]
            # |v| by numpy.linalg.norm's formula, without its checks
            th_slip[i] = math.atan2(vt[1], vt[0]) if math.sqrt(vt.dot(vt)) > 1e-12 else math.atan2(-ft[1], -ft[0])
            th_force[i] = math.atan2(-ft[1], -ft[0]) if math.sqrt(ft.dot(ft)) > 1e-12 else th_slip[i]
        starts = [th_slip, th_force]
        if modes in self._last_dirs:
            starts.append(self._last_dirs[modes])

        def dirs(th: np.ndarray) -> np.ndarray:
            out = np.empty((k, 2))  # np.column_stack((cos, sin)), without its conversions
            out[:, 0] = np.cos(th)
            out[:, 1] = np.sin(th)
            return out

        manifold = False
        if self._split_now:
            held = sum(1 for m in modes if m in (ROLL, PURE_ROLL, RELAXED))
            if 6 - min(6, 3 * held) - len(L) > len(L):
                return None  # as below, by counting alone: the deficit is at least this
            # the relaxation's kinematic part bounds every variant's at every angle (free slip on S)
            kin = _kinematic_value(rel)
            fast = self.split.search(modes, L, starts, th_slip, self.scan, self.newton_iterations,
                                     -math.inf if kin is None else kin)
            if fast is not None:  # this search compiled, deficit included (handplan.step.split_search)
                found, found_th, evaluations, smallest = fast
                self._count += evaluations
                if math.isfinite(smallest):
                    key = saved_modes(modes)
                    self._cands[key] = min(smallest, self._cands.get(key, math.inf))
                if found is not None:
                    self._last_dirs[modes] = found_th.copy()
                return found
            _, deficit = self.split.equilibrium_residual(modes, th_slip)
            if deficit > len(L):
                return None  # fewer angles than missing force directions: the object cannot be balanced
            manifold = deficit > 0
            if manifold:
                # the equilibrium holds only on a manifold of the angles: start from the starts' projections
                # (the previous step's optimum first: when it projects, the others are distinct starts only
                # if they project elsewhere, which Newton along the manifold then decides)
                projected: list[np.ndarray] = []
                for th in reversed(starts):
                    p = self._project(modes, L, th)
                    if p is not None and not any(np.max(np.abs(np.angle(np.exp(1j * (p - q))))) < 1e-6
                                                 for q in projected):
                        projected.append(p)
                starts = projected
        best, best_th = None, None
        for th in starts:
            cand = self._exact(modes, dirs(th))
            if cand.status == "solved" and (best is None or cand.objective < best.objective):
                best, best_th = cand, th.copy()
        # coarse scan of each angle, the others at the best point so far
        if self.scan > 0 and (len(L) == 1 or best is None) and not manifold:
            for i in L:
                base = best_th.copy() if best_th is not None else th_slip.copy()
                for j in range(1, self.scan):
                    th = base.copy()
                    th[i] = base[i] + 2 * math.pi * j / self.scan
                    cand = self._exact(modes, dirs(th))
                    if cand.status == "solved" and (best is None or cand.objective < best.objective):
                        best, best_th = cand, th.copy()
        if best is None:
            return None
        if not (best_th is not None):  # set with best
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(set with best)")
        if self._split_now:
            best, best_th = self._newton(modes, L, best, best_th, dirs, manifold)
        else:
            for i in L:
                best, best_th = self._golden(modes, best, best_th, i, dirs)
        self._last_dirs[modes] = best_th.copy()
        return best

    def _project(self, modes: tuple[int, ...], L: tuple, th: np.ndarray,
                 iterations: int = 12) -> np.ndarray | None:
        """Gauss-Newton projection of the angles ``L`` onto the manifold where the equilibrium holds
        (:meth:`SplitStep.project`), or ``None`` when it does not converge."""
        return self.split.project(modes, L, th, iterations)

    def _tangent(self, modes: tuple[int, ...], L: tuple, th: np.ndarray) -> np.ndarray:
        """An orthonormal basis (|L|, d) of the manifold's tangent space at ``th``."""
        _, _, J = self.split.equilibrium_residual(modes, th, list(L))
        _, sv, Vt = np.linalg.svd(J)
        rank = int(np.sum(sv > 1e-6 * max(float(sv[0]) if len(sv) else 0.0, 1e-300)))
        return Vt[rank:].T

    def _newton(self, modes: tuple[int, ...], L: tuple, best: StepSolution, th: np.ndarray,
                dirs: Callable[[np.ndarray], np.ndarray], manifold: bool = False) -> tuple[StepSolution, np.ndarray]:
        """Newton refinement of the angles ``L`` with the multiplier gradient and secant curvature (on the
        equilibrium's manifold when there is one: tangent steps, then projection)."""
        idx = list(L)
        if manifold:
            return self._newton_manifold(modes, L, best, th, dirs)
        g = self.split.gradient(best)[idx]
        h = np.full(len(idx), np.nan)
        step_max = 2 * math.pi / max(self.scan, 4)
        for _ in range(self.newton_iterations):
            if not np.all(np.isfinite(g)) or np.max(np.abs(g)) <= 1e-14 * max(abs(best.objective), 1e-300):
                break
            curv = np.where(np.isfinite(h) & (h > 0), h, np.nan)
            step = np.where(np.isfinite(curv), -g / np.where(np.isfinite(curv), curv, 1.0),
                            -np.sign(g) * step_max / 8)
            step = np.clip(step, -step_max, step_max)
            if abs(float(g @ step)) <= 1e-10 * max(abs(best.objective), 1e-300):
                break  # the predicted decrease is below what the tie tolerance can see
            improved = False
            for _bt in range(3):
                th2 = th.copy()
                th2[idx] = th[idx] + step
                cand = self._exact(modes, dirs(th2))
                if cand.status == "solved" and cand.objective < best.objective - 1e-12 * abs(best.objective):
                    g2 = self.split.gradient(cand)[idx]
                    dg, ds = g2 - g, step
                    with np.errstate(divide="ignore", invalid="ignore"):
                        h = np.where(np.abs(ds) > 1e-14, dg / ds, np.nan)
                    best, th, g = cand, th2, g2
                    improved = True
                    break
                step = step / 2
                h = np.full(len(idx), np.nan) if _bt == 0 else h
            if not improved:
                break
        return best, th

    def _newton_manifold(self, modes: tuple[int, ...], L: tuple, best: StepSolution, th: np.ndarray,
                         dirs: Callable[[np.ndarray], np.ndarray]) -> tuple[StepSolution, np.ndarray]:
        """Newton along the equilibrium's manifold: the gradient projected on its tangent space, a secant
        curvature, each trial point projected back onto the manifold."""
        idx = list(L)
        T = self._tangent(modes, L, th)
        if T.shape[1] == 0:
            return best, th  # isolated points: nothing to refine
        gt = T.T @ self.split.gradient(best)[idx]
        curv = None
        step_max = math.pi / 8
        for _ in range(self.newton_iterations):
            if np.max(np.abs(gt)) <= 1e-14 * max(abs(best.objective), 1e-300):
                break
            step = -gt / curv if curv is not None and curv > 0 else -np.sign(gt) * step_max / 8
            step = np.clip(step, -step_max, step_max)
            if abs(float(gt @ step)) <= 1e-10 * max(abs(best.objective), 1e-300):
                break
            improved = False
            for _bt in range(3):
                th2 = th.copy()
                th2[idx] = th[idx] + T @ step
                th2 = self._project(modes, L, th2)
                if th2 is not None:
                    cand = self._exact(modes, dirs(th2))
                    if cand.status == "solved" and cand.objective < best.objective - 1e-12 * abs(best.objective):
                        T2 = self._tangent(modes, L, th2)
                        if T2.shape[1] != T.shape[1]:
                            best, th = cand, th2
                            return best, th
                        T2 = T2 * np.sign(np.sum(T2 * T, axis=0))  # keep the orientation
                        gt2 = T2.T @ self.split.gradient(cand)[idx]
                        ds = float(np.linalg.norm(T.T @ (th2[idx] - th[idx])))
                        curv = float(np.linalg.norm(gt2 - gt)) / ds if ds > 1e-14 else None
                        if curv is not None and float((gt2 - gt) @ (T.T @ (th2[idx] - th[idx]))) < 0:
                            curv = None
                        best, th, T, gt = cand, th2, T2, gt2
                        improved = True
                        break
                step = step / 2
            if not improved:
                break
        return best, th

    def _golden(self, modes: tuple[int, ...], best: StepSolution, theta: np.ndarray, i: int,
                dirs: Callable[[np.ndarray], np.ndarray]) -> tuple[StepSolution, np.ndarray]:
        """Golden-section search of contact ``i``'s angle in ``theta[i] +- refine_width`` (joint QP)."""
        def f(a: float) -> StepSolution:
            th = theta.copy()
            th[i] = a
            return self._exact(modes, dirs(th))

        def val(sol: StepSolution) -> float:
            return sol.objective if sol.status == "solved" else math.inf

        lo, hi = theta[i] - self.refine_width, theta[i] + self.refine_width
        gr = (math.sqrt(5) - 1) / 2
        x1, x2 = hi - gr * (hi - lo), lo + gr * (hi - lo)
        s1, s2 = f(x1), f(x2)
        for _ in range(self.refine_iterations):
            if s1.status != "solved" and s2.status != "solved":
                break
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
            if sol.status == "solved" and sol.objective < best.objective:
                best, theta[i] = sol, a
        return best, theta
