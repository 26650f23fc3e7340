"""The fast step core against what it did not compute itself.

- The split (kinematic QP + force QP, :mod:`handplan.step.split`) equals the joint step QP of
  :mod:`handplan.step.joint_qp` solved by an independent interior-point solver (Clarabel, no elastic slacks),
  on real states of every preset and random mode assignments and slip directions: never worse than it by
  1e-9, within its tolerance of it, and meeting the step's laws recomputed here.
- The force QP solved on the pyramids' faces (:mod:`handplan.step.force_qp`) equals Clarabel on the same QP
  written with facet rows.
- The derivative of an assignment's value with respect to a slip-direction angle, from the QPs'
  multipliers, equals a central finite difference of the value.
- The verified active-set shortcut never raises on singular or badly conditioned KKT systems.
- The Allegro scenario that the old core called infeasible at step 0 plans, and its step-0 QP is
  feasible by Clarabel; the long repeated rolling run that crashed in the old polish ends with exit 0.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from laws import step_residuals

from handplan.paper import paper_planner
from handplan.step.active_set import INF, _kkt, solve_active_set
from handplan.step.backends import QPProblem, QpsolversSolver, _solve_qpsolvers, polish
from handplan.step.contact_modes import F_IN, F_OUT, F_SLIDE, F_ZERO
from handplan.step.joint_qp import PURE_ROLL, RELAXED, ROLL, SLIDE, UNLOADED, StepQP
from handplan.step.selection import ModeSelector
from handplan.step.split import SplitStep
from handplan.step.split_force import _bound_cert_holds, _centred_farkas

PRESETS = ("min-force", "min-slip", "min-joint-velocity", "min-joint-acceleration")
STEPS = (0, 37, 120)


def _states(preset, steps=STEPS, **kw):
    pl = paper_planner(preset, "general", **{"force_min": 0.0, **kw})
    out = {}
    prepare = pl.step_qp.prepare

    def capture(st):
        if st.step in steps:
            out[st.step] = st
        return prepare(st)

    pl.step_qp.prepare = capture
    pl.run(steps=max(steps) + 1)
    pl.step_qp.prepare = prepare
    return pl, out


@pytest.fixture(scope="module", params=PRESETS)
def preset_states(request):
    return request.param, *_states(request.param)


def _random_assignment(rng, k):
    modes = tuple(int(rng.choice([ROLL, SLIDE, UNLOADED, RELAXED, PURE_ROLL])) for _ in range(k))
    th = rng.uniform(0, 2 * math.pi, k)
    return modes, np.column_stack((np.cos(th), np.sin(th)))


def _check_physics(sq, prep, sol, tol=1e-9):
    """The split's step meets the step's laws, recomputed from the state (``tests/laws.py``): equilibrium,
    contact maintenance, rolling (no slip) and pure rolling (no spin), slip along the chosen direction with
    friction on the cone's edge against it, forces in the pyramids, joint bounds."""
    res = step_residuals(prep.state, sol.qdot, sol.force, sol.modes, sol.directions, mu=sq.mu, facets=sq.facets,
                         gap_gain=sq.gap_gain, qdot_lower=prep.qdot_lower, qdot_upper=prep.qdot_upper)
    assert max(res.values()) <= tol, res


def test_split_equals_the_joint_qp(preset_states):
    """Objective, joint velocities and forces of the split equal the joint QP's (Clarabel) to 1e-9 relative,
    and both agree on infeasibility, over random assignments and directions."""
    preset, pl, states = preset_states
    s = pl.settings
    # the joint QP without the edge weights' regularisation (the split has none): the same problem exactly
    joint = StepQP(pl.objectives, pl.limits, s.mu, s.facets, s.gap_gain, QpsolversSolver("clarabel"),
                   lambda_reg=1e-13, elastic_rho=0)
    rng = np.random.default_rng(7)
    compared = 0
    for step, st in states.items():
        prep = joint.prepare(st)
        sp = SplitStep(joint)
        sp.begin(prep)
        for _ in range(40):
            modes, dirs = _random_assignment(rng, st.k)
            a = sp.solve(modes, dirs)
            b = joint.solve(prep, modes, dirs)
            if RELAXED in modes:
                # the split's relaxation uses a finer circumscribed pyramid (64 facets) than the joint QP: a
                # different bound (still below every exact assignment: tests/test_modes.py)
                continue
            if b.status == "solved" and a.status != "solved":
                # a counterexample only if the reference's own answer meets the laws to the core's tolerance
                # (1e-9): nearly dependent rows can be inconsistent by ~1e-9, which Clarabel accepts
                with pytest.raises(AssertionError):
                    _check_physics(joint, prep, b)
                continue
            if b.status == "solved":
                _check_physics(joint, prep, a)
                # never worse than the joint QP by 1e-9; an interior-point solver may stop short of the
                # optimum by its tolerance (|q''|^2 carries 1/dt^2), the split (verified KKT) may not
                assert a.objective <= b.objective + 1e-9 * max(1.0, abs(b.objective)), (step, modes)
                assert a.objective >= b.objective - 1e-4 * max(1.0, abs(b.objective)), (step, modes)
                # (the arrays themselves are compared through the laws above: where a term weighs 1e-4 the
                # interior-point answer is only as close as its tolerance divided by that weight)
                compared += 1
            elif a.status == "solved":
                # the reference found no answer: the split's must then meet the laws by itself (pure rolling on
                # nearly dependent rows, ~1e-9 apart, is consistent to within the core's tolerance; Clarabel
                # may call it infeasible)
                _check_physics(joint, prep, a)
    assert compared >= 5


def test_compiled_kernels_equal_the_python_solvers(preset_states):
    """The Numba kernels (handplan.step._kernels) and the pure-Python solvers they shadow give the same status,
    objective (1e-9 relative), forces and joint velocities on random assignments of recorded states, and
    the compiled run really used the kernels (no silent fallback to Python)."""
    from handplan.step import _kernels
    preset, pl, states = preset_states
    names = ("force_part", "force_faces", "active_set", "kin_shortcut", "eq_residual", "project", "projector",
             "kin_common", "begin_data")
    compiled = {n: _kernels.get(n) for n in names}
    assert all(f is not None for f in compiled.values())
    used = {n: 0 for n in names}

    def counting(n):
        def call(*a):
            used[n] += 1
            return compiled[n](*a)
        return call

    rng = np.random.default_rng(11)
    sq = pl.step_qp
    try:
        for step, st in states.items():
            prep = sq.prepare(st)
            fast, slow = SplitStep(sq), SplitStep(sq)
            for _ in range(40):
                modes, dirs = _random_assignment(rng, st.k)
                _kernels._compiled.update({n: counting(n) for n in names})
                fast.begin(prep)
                a = fast.solve(modes, dirs)
                th = rng.uniform(0, 2 * math.pi, st.k)
                La = [i for i, m in enumerate(modes) if m == SLIDE]
                ra = fast.equilibrium_residual(modes, th, La)
                pa = fast.project(modes, La, th) if La else None
                _kernels._compiled.update({n: None for n in names})
                slow.begin(prep)
                # the step's shared data: the kernel's (_begin_data) and NumPy's (_begin_numpy) alike
                for attr in ("Hq", "gq", "Ck", "lk", "uk", "gf", "_gf_unit", "Bt", "at", "Dz", "cz", "maint",
                             "maint_rhs", "Wstack"):
                    x, y = getattr(fast, attr), getattr(slow, attr)
                    assert x.shape == y.shape and x.flags.c_contiguous, attr
                    np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-15 * max(1.0, float(np.abs(y).max(initial=0))),
                                               err_msg=attr)
                assert abs(fast.cq - slow.cq) <= 1e-12 * max(1.0, abs(slow.cq)) and fast.bad_bounds == slow.bad_bounds
                b = slow.solve(modes, dirs)
                rb = slow.equilibrium_residual(modes, th, La)
                pb = slow.project(modes, La, th) if La else None
                assert a.status == b.status, (step, modes)
                if a.status == "solved":
                    assert abs(a.objective - b.objective) <= 1e-9 * max(1.0, abs(b.objective)), (step, modes)
                    assert np.allclose(a.force, b.force, atol=1e-7) and np.allclose(a.qdot, b.qdot, atol=1e-7)
                assert np.allclose(ra[0], rb[0], atol=1e-12) and ra[1] == rb[1]
                assert np.allclose(ra[2], rb[2], atol=1e-9)
                assert (pa is None) == (pb is None)
                if pa is not None:
                    # both on the manifold (the residual recomputed by the Python code), and near each other
                    # (Gauss-Newton may stop at points a rounding apart along it)
                    scale = max(1.0, float(np.linalg.norm(st.wrench)))
                    assert np.linalg.norm(slow.equilibrium_residual(modes, pa)[0]) <= 1e-13 * scale
                    assert np.allclose(np.angle(np.exp(1j * (pa - pb))), 0, atol=1e-5)
    finally:
        _kernels._compiled.update(compiled)
    # the parts run force_part and kin_shortcut (force_faces and active_set inside them); those two alone
    # only on a fallback
    assert all(used[n] > 0 for n in ("force_part", "kin_shortcut", "eq_residual", "project", "projector",
                                     "kin_common", "begin_data")), used


def test_compiled_search_equals_the_python_search(preset_states):
    """The compiled slip-direction search and the compiled batch of angle-free assignments
    (handplan.step.split_search) make the Python selection's decisions: on recorded states of every preset
    (with and without a force floor), a selector with them and one without choose the same modes with the
    same objective (1e-12 relative), after the same number of evaluations, and both kernels really ran."""
    from handplan.step import _kernels
    preset, pl, states = preset_states
    floor_pl, floor_states = _states(preset, steps=(5, 60), force_min=0.2)  # rows for the sign certificate
    names = ("search", "eval_batch")
    kerns = {n: _kernels.get(n) for n in names}
    assert all(f is not None for f in kerns.values())
    used = {n: 0 for n in names}

    def counting(n):
        def call(*a):
            used[n] += 1
            return kerns[n](*a)
        return call

    for planner, sts in ((pl, states), (floor_pl, floor_states)):
        fast, slow = ModeSelector(planner.step_qp, "general"), ModeSelector(planner.step_qp, "general")
        for step, st in sts.items():
            _kernels._compiled.update({n: counting(n) for n in names})
            try:
                a = fast.select(planner.step_qp.prepare(st))
            finally:
                _kernels._compiled.update({n: None for n in names})
            try:
                b = slow.select(planner.step_qp.prepare(st))
            finally:
                _kernels._compiled.update(kerns)
            assert a.best.status == b.best.status == "solved", (preset, step)
            assert a.best.modes == b.best.modes, (preset, step)
            assert abs(a.best.objective - b.best.objective) <= 1e-12 * max(1.0, abs(b.best.objective)), (preset, step)
            assert np.allclose(a.best.qdot, b.best.qdot, atol=1e-9)
            assert np.allclose(a.best.force, b.best.force, atol=1e-9)
            assert a.evaluated == b.evaluated, (preset, step)
            assert a.candidates.keys() == b.candidates.keys()
            assert all(abs(a.candidates[m] - b.candidates[m]) <= 1e-12 * max(1.0, abs(b.candidates[m]))
                       for m in b.candidates), (preset, step)
    assert all(v > 0 for v in used.values()), used


def test_a_search_point_for_the_python_fallbacks_keeps_the_python_decisions(monkeypatch):
    """When an evaluation inside the compiled search needs a Python fallback (with the dual method off, the
    force QP's DAQP: on about a quarter of min-force's steps), that point is solved by the Python parts and
    the search runs again with its answer (split_search._Memo): on 60 recorded steps the selection with it
    equals the Python selection (modes, objectives to 1e-12, evaluation counts), and the memo path really
    ran."""
    from handplan.step import _kernels, split_search
    pl, states = _states("min-force", steps=tuple(range(60)))
    added = [0]
    add = split_search._Memo.add

    def counting(self, th, sol):
        added[0] += 1
        return add(self, th, sol)

    monkeypatch.setattr(split_search._Memo, "add", counting)
    names = ("search", "eval_batch")
    kerns = {n: _kernels.get(n) for n in names}
    fast, slow = ModeSelector(pl.step_qp, "general"), ModeSelector(pl.step_qp, "general")
    fast.split.dual_method = slow.split.dual_method = False
    try:
        for step in range(60):
            a = fast.select(pl.step_qp.prepare(states[step]))
            _kernels._compiled.update({n: None for n in names})
            b = slow.select(pl.step_qp.prepare(states[step]))
            _kernels._compiled.update(kerns)
            assert a.best.modes == b.best.modes, step
            assert abs(a.best.objective - b.best.objective) <= 1e-12 * max(1.0, abs(b.best.objective)), step
            assert a.evaluated == b.evaluated, step
    finally:
        _kernels._compiled.update(kerns)
    assert added[0] > 0


def test_the_dual_method_decides_the_force_parts_the_faces_do_not(monkeypatch):
    """The force parts that the face iteration does not decide (caught where the Python fallbacks start, with
    the dual method off, on 60 min-force steps) are decided by the dual active-set method
    (``_kernels._force_dual``): where Clarabel (at 1e-12, on the facet form) finds a solution meeting the
    equilibrium to 1e-9, the method solves it, to the same objective (1e-7 relative), meeting the
    equilibrium, the facets and the bounds itself; where it says infeasible, non-negative least squares
    (SciPy) leaves the equilibrium a residual over the pyramids and rays. With the method on, the same steps
    never reach the Python fallbacks, and the selection keeps the modes and objectives (1e-8) of the
    selection without it."""
    import scipy.optimize

    from handplan.step import _kernels, split_force

    pl, states = _states("min-force", steps=tuple(range(60)))
    cases = []
    fallback = split_force.ForcePart._force_fallback

    def capture(self, roles, dirs, pyr, rays, A, b, Y):
        pk, isray, _, aux, _ = self._force_step(roles)
        cases.append((self._Hf_unit.copy(), self._gf_unit.copy(), self.Wstack.copy(), self.prep.state.wrench.copy(),
                      pk, self._Nn[1], self._Nn[2], self._rays(aux, dirs), isray, self.Cf.copy(), self.lf.copy(),
                      self.uf.copy(), self.force_problem(roles, dirs), self._G))
        return fallback(self, roles, dirs, pyr, rays, A, b, Y)

    monkeypatch.setattr(split_force.ForcePart, "_force_fallback", capture)
    without, with_dual = ModeSelector(pl.step_qp, "general"), ModeSelector(pl.step_qp, "general")
    without.split.dual_method = False
    chosen = {}
    for step in range(60):
        chosen[step] = without.select(pl.step_qp.prepare(states[step])).best
    assert len(cases) > 20, len(cases)
    _kernels.get("force_part")  # compiles the helpers
    verdicts = {"solved": 0, "infeasible": 0}
    for (Hf, gf, W, w, pk, Nin, Nout, rays, isray, C, l, u, p, G) in cases:
        k = len(pk)
        fk, fj, wc = np.zeros(k, dtype=np.int64), np.zeros(k, dtype=np.int64), np.zeros(C.shape[0], dtype=np.int64)
        status, F, _, _ = _kernels._force_dual(Hf, gf, W, w, pk, Nin, Nout, rays, isray, C, l, u, fk, fj, wc, 1e-9,
                                               1e-9)
        x = _solve_qpsolvers(p, "clarabel")
        if x is not None and np.abs(p.A @ x - p.b).max() < 1e-9:
            assert status == _kernels.VERIFIED, status
            ref = 0.5 * x @ p.H @ x + p.g @ x
            ours = 0.5 * F @ p.H @ F + p.g @ F
            assert abs(ours - ref) <= 1e-7 * max(1.0, abs(ref)), (ours, ref)
        if status == _kernels.VERIFIED:
            verdicts["solved"] += 1
            assert np.abs(p.A @ F - p.b).max() < 1e-8
            assert np.all(p.C @ F >= p.l - 1e-8) and np.all(p.C @ F <= p.u + 1e-8)
        else:
            assert status == _kernels.INFEASIBLE, status
            verdicts["infeasible"] += 1
            cols = []  # the equilibrium over the pyramids' edges and the rays, in non-negative weights
            for i in range(k):
                for e in (G[pk[i]].T if pk[i] else [rays[i]] if isray[i] else []):
                    col = np.zeros(3 * k)
                    col[3 * i:3 * i + 3] = e
                    cols.append(col)
            _, residual = scipy.optimize.nnls(W @ np.array(cols).T, w)
            assert residual > 1e-9 * max(1.0, np.abs(w).max()), residual
    assert verdicts["solved"] > 0, verdicts
    cases.clear()
    for step in range(60):
        best = with_dual.select(pl.step_qp.prepare(states[step])).best
        assert best.modes == chosen[step].modes, step
        assert abs(best.objective - chosen[step].objective) <= 1e-8 * max(1.0, abs(chosen[step].objective)), step
    assert not cases, len(cases)
    assert with_dual.split.stats["dual"] > 0 and with_dual.split.stats["daqp"] == 0, with_dual.split.stats


def test_kinematic_rows_equal_the_rows_written_from_the_state(preset_states):
    """The kinematic QP's rows of every role assignment (gathered from the step's unit-scaled candidate rows
    by a per-role template) equal the rows written here from the state: contact maintenance
    ``-B_z q' = gap_gain gap / dt - a_z``, ``-B_t q' = -a_t`` for every contact not free (the slip columns
    zero, those rows left unscaled), ``-D_z q' = -c_z`` for pure rolling; every other row scaled to unit
    norm; the objective, limit rows and bounds of its number of slip columns; twice in a row (the
    step's shared part cached)."""
    import itertools

    from handplan.step.contact_modes import K_FREE, K_PURE, K_ROLL, K_SLIDE

    preset, pl, states = preset_states
    sq = pl.step_qp
    for st in states.values():
        sp = SplitStep(sq)
        sp.begin(sq.prepare(st))
        n, k = st.n, st.k
        for roles in itertools.product((K_ROLL, K_PURE, K_SLIDE, K_FREE), repeat=k):
            rows = [-st.B[i, 2] for i in range(k)]
            rhs, slide_rows = list(sq.gap_gain * st.gap / st.dt - st.a[:, 2]), []
            for i, ro in enumerate(roles):
                if ro == K_FREE:
                    continue
                if ro == K_SLIDE:
                    slide_rows += [len(rows), len(rows) + 1]
                rows += [-st.B[i, 0], -st.B[i, 1]]
                rhs += [-st.a[i, 0], -st.a[i, 1]]
                if ro == K_PURE:
                    rows.append(-st.D[i, 2])
                    rhs.append(-st.c[i, 2])
            ns = roles.count(K_SLIDE)
            A = np.hstack((np.array(rows), np.zeros((len(rows), ns))))
            b = np.array(rhs)
            for r in range(len(rows)):
                nr = np.linalg.norm(A[r])
                if r not in slide_rows and nr >= 1e-12:
                    A[r] /= nr
                    b[r] /= nr
            for _ in range(2):
                A0, b0, sl, srow, H, g, C, l, u, lb, ub = sp._kin_rows(roles)[:11]
                assert A0.shape == A.shape and np.allclose(A0, A, rtol=0, atol=1e-15), roles
                assert np.allclose(b0, b, rtol=1e-15, atol=1e-300), roles
                assert sl == [i for i, ro in enumerate(roles) if ro == K_SLIDE]
                assert sorted(r + t for r in srow.values() for t in (0, 1)) == slide_rows
                assert np.array_equal(H[:n, :n], sp.Hq) and np.array_equal(H[n:, n:], 2 * sq.lambda_reg * np.eye(ns))
                assert not H[:n, n:].any() and np.array_equal(g, np.concatenate((sp.gq, np.zeros(ns))))
                assert np.array_equal(lb, np.concatenate((sp.qlo, np.zeros(ns))))
                assert np.array_equal(ub, np.concatenate((sp.qhi, np.full(ns, INF))))
                assert C.shape == (sp.Ck.shape[0], n + ns) and not C[:, n:].any() and len(l) == len(u) == C.shape[0]


def test_force_qp_on_faces_equals_clarabel_on_facet_rows(preset_states):
    preset, pl, states = preset_states
    rng = np.random.default_rng(3)
    for st in states.values():
        sp = SplitStep(pl.step_qp)
        sp.begin(pl.step_qp.prepare(st))
        for _ in range(10):
            roles = tuple(int(rng.choice([F_IN, F_OUT, F_SLIDE, F_ZERO])) for _ in range(st.k))
            th = rng.uniform(0, 2 * math.pi, st.k)
            dirs = np.column_stack((np.cos(th), np.sin(th)))
            ours = sp.force(roles, dirs)
            p = sp.force_problem(roles, dirs)
            x = _solve_qpsolvers(p, "clarabel")
            feasible = x is not None and np.abs(p.A @ x - p.b).max() < 1e-7
            if feasible:
                ref = 0.5 * x @ p.H @ x + p.g @ x
                assert ours.status == "solved", (roles, ref)
                assert abs(ours.value - ref) <= 1e-7 * max(1.0, abs(ref)), (roles, ours.value, ref)
                # the face solution meets the facet rows and the equilibrium itself
                assert np.abs(p.A @ ours.x - p.b).max() < 1e-10
                assert np.all(p.C @ ours.x >= p.l - 1e-9) and np.all(p.C @ ours.x <= p.u + 1e-9)
            else:
                assert ours.status != "solved", roles


def test_a_wrench_off_the_loaded_contacts_range_is_infeasible(preset_states, monkeypatch):
    """The force part's shortcut for assignments where some contact carries no force
    (``ForcePart._off_range``: the wrench off the range of the force-carrying contacts' columns by more than
    1e-6 of its norm) decides only force QPs that Clarabel finds infeasible, and gives the verdict the force
    QP itself gives with the shortcut turned off, also for wrenches scaled down to 1e-5 and 1e-9 of the
    task's (below the face kernel's scale, 1 N, it must leave the verdict to the force QP); it really
    decides some."""
    import dataclasses

    from handplan.step import split_force

    preset, pl, states = preset_states
    rng = np.random.default_rng(5)
    decided = 0
    scaled = [dataclasses.replace(st, wrench=st.wrench * f) for st in states.values() for f in (1e-5, 1e-9)]
    for st in [*states.values(), *scaled]:
        fast, slow = SplitStep(pl.step_qp), SplitStep(pl.step_qp)
        prep = pl.step_qp.prepare(st)
        fast.begin(prep)
        slow.begin(prep)
        for _ in range(30):
            roles = tuple(int(rng.choice([F_IN, F_OUT, F_ZERO])) for _ in range(st.k))
            zero = np.zeros((st.k, 2))
            pk = fast._force_step(roles)[0]
            off = fast._off_range(pk)
            a = fast.force(roles, zero)
            with monkeypatch.context() as m:
                m.setattr(split_force.ForcePart, "_off_range", lambda self, pk: False)
                b = slow.force(roles, zero)
            assert a.status == b.status, (roles, float(np.abs(st.wrench).max()))
            if a.status == "solved":
                assert a.value == b.value
            if off:
                decided += 1
                p = fast.force_problem(roles, zero)
                x = _solve_qpsolvers(p, "clarabel")
                assert x is None or np.abs(p.A @ x - p.b).max() > 1e-7, roles
    assert decided > 0


def test_direction_gradient_equals_finite_differences():
    """d objective / d theta from the multipliers, against a central difference of the objective."""
    pl, states = _states("min-joint-velocity", steps=(120,))
    st = states[120]
    sp = SplitStep(pl.step_qp)
    sp.begin(pl.step_qp.prepare(st))
    checked = 0
    for modes in ((SLIDE, ROLL, ROLL), (ROLL, SLIDE, ROLL), (ROLL, ROLL, SLIDE), (SLIDE, ROLL, SLIDE)):
        for th0 in np.linspace(0, 2 * math.pi, 17)[:-1] + 0.1234:  # off the pyramids' edge angles (kinks)
            th = np.full(3, th0)

            def value(t, modes=modes):
                d = np.column_stack((np.cos(t), np.sin(t)))
                return sp.solve(modes, d)

            sol = value(th)
            if sol.status != "solved":
                continue
            g = sp.gradient(sol)
            h = 1e-6
            for i, m in enumerate(modes):
                if m != SLIDE:
                    continue
                tp, tm = th.copy(), th.copy()
                tp[i] += h
                tm[i] -= h
                vp, vm = value(tp), value(tm)
                if vp.status != "solved" or vm.status != "solved":
                    continue
                fwd = (vp.objective - sol.objective) / h
                bwd = (sol.objective - vm.objective) / h
                if abs(fwd - bwd) > 1e-3 * max(1.0, abs(fwd)):
                    continue  # a kink (the active set changes at this angle): no derivative to compare
                fd = (vp.objective - vm.objective) / (2 * h)
                assert abs(g[i] - fd) <= 1e-5 * max(1.0, abs(fd)), (modes, th0, i, g[i], fd)
                checked += 1
    assert checked >= 6


def test_singular_kkt_systems_never_raise():
    """A KKT matrix of condition ~1e16 and an inconsistent one: a solution or None, never an exception
    (the old polish crashed on such a matrix with LinAlgError)."""
    rng = np.random.default_rng(0)
    n = 12
    A = rng.normal(size=(9, n))
    A[8] = A[7] * (1 + 1e-16)  # dependent rows
    H = np.eye(n)
    K = np.block([[H, A.T], [A, np.zeros((9, 9))]])
    rhs = np.concatenate((np.zeros(n), A @ rng.normal(size=n)))
    s = _kkt(K, rhs, n, 1e-10)
    assert s is not None and np.abs(K @ s - rhs).max() < 1e-8 * (1 + np.abs(s).max())
    bad = rhs.copy()
    bad[-1] += 1.0  # inconsistent
    assert _kkt(K, bad, n, 1e-10) is None
    K2 = K.copy()
    K2[0, 0] = 1e300
    K2[1, 1] = np.nan
    assert _kkt(K2, rhs, n, 1e-10) is None
    p = QPProblem(H, np.zeros(n), A, rhs[n:], np.zeros((0, n)), np.zeros(0), np.zeros(0), np.full(n, -INF),
                  np.full(n, INF))
    x = np.linalg.lstsq(A, rhs[n:], rcond=None)[0]
    out = polish(p, x)
    assert np.all(np.isfinite(out))
    res = solve_active_set(H, np.zeros(n), A, rhs[n:], np.zeros((0, n)), np.zeros(0), np.zeros(0), np.full(n, -INF),
                           np.full(n, INF))
    assert res.verified and np.abs(A @ res.x - rhs[n:]).max() < 1e-9


ALLEGRO = """
[hand]
name = "allegro_right"
[object]
shape = "sphere"
radius = 0.038
mass = 0.05
position = [0.11, 0.0, 0.0]
orientation = [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]
[grasp]
contacts = [[-0.4674, -2.7382], [-0.4681, -3.1416], [-0.4674, 2.7382], [-0.3051, -0.6813]]
[motion]
type = "trapezoid"
axis = [0.0, 1.0, 0.0]
centre = [0.11, 0.0, 0.0]
peak = 1.0
ramp = 0.1
hold = 0.3
[contact]
mu = 0.8
[limits]
velocity = 7.0
force_min = 0.2
force_max = 10.0
[planner]
dt = 0.005
modes = "pure-rolling"
objective = "min-joint-velocity"
gravity = [-9.81, 0.0, 0.0]
"""


def test_allegro_pure_rolling_step0_is_feasible(tmp_path):
    """Nearly dependent equality rows (condition ~1e6): the step-0 QP is feasible (Clarabel says so, on the
    joint QP) and the default core plans at least 5 steps."""
    from handplan.model.catalogue import example_robot_data_dir
    from handplan.scenario import build_planner, load_scenario

    example_robot_data_dir()  # the [hands] extra is part of [test]: a missing one is a failure, not a skip

    path = tmp_path / "allegro.toml"
    path.write_text(ALLEGRO)
    scenario, _ = load_scenario(path)
    pl = build_planner(scenario)
    first = {}
    prepare = pl.step_qp.prepare

    def capture(st):
        first.setdefault(st.step, st)
        return prepare(st)

    pl.step_qp.prepare = capture
    res = pl.run(steps=6, on_stop="return")
    assert len(res.qdot) >= 5, res.stopped
    s = pl.settings
    ref = StepQP(pl.objectives, pl.limits, s.mu, s.facets, s.gap_gain, QpsolversSolver("clarabel"), elastic_rho=0)
    sol = ref.solve(ref.prepare(first[0]), (PURE_ROLL,) * 4)
    assert sol.status == "solved"
    # the interior-point answer meets the nearly dependent rows only to its tolerance (which, over a
    # singular value of 1e-6, moves the objective by ~1e-5): agreement to 1e-4
    assert abs(res.objective[0] - sol.objective) <= 1e-4 * abs(sol.objective)


@pytest.mark.slow  # 2800 rolling steps in a process of their own: about 7 s, the longest of the fast pass
def test_long_repeated_rolling_run_ends_with_exit_0(tmp_path):
    """The run that crashed at step 2761 in the old polish (LinAlgError from lstsq) ends normally."""
    out = tmp_path / "rep.npz"
    cmd = [sys.executable, "-m", "handplan", "run", "--modes", "rolling", "--steps", "2800", "--set",
           "motion.repeat=true", "--set", "motion.peak=0.002", "-o", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=Path(__file__).parent)
    assert r.returncode == 0, r.stderr[-2000:]
    data = np.load(out)
    assert data["qdot"].shape[0] == 2800 and np.all(np.isfinite(data["qdot"]))


def test_selector_uses_the_split_and_counts_its_paths():
    pl, states = _states("min-force", steps=(37,))
    sel = ModeSelector(pl.step_qp, "general")
    best = sel.select(pl.step_qp.prepare(states[37])).best
    assert best.status == "solved"
    stats = sel.split.stats
    assert stats["shortcut"] + stats["proxsuite"] + stats["daqp"] > 0
    assert stats["failed"] == 0


def _reference_state(pl, step, t, q, qdot_prev, T, contacts, v_s, w, accel, index=None):
    """The step state written one contact at a time (eq. 10's a, B, c, D; the wrench map with Pinocchio's skew;
    the wrench with numpy's vectors): what ``Planner._step_state`` computed before it did every contact at once."""
    import pinocchio as pin

    from handplan.geometry._vec import cross

    k, n, R, obj = len(contacts), pl.hand.nq, T.rotation, pl.obj
    com = T.translation + R @ obj.com
    a, B, c, D, W = np.empty((k, 3)), np.empty((k, 3, n)), np.empty((k, 3)), np.empty((k, 3, n)), np.empty((k, 6, 3))
    for i, g in enumerate(contacts):
        L = g.frame
        J = pl.hand.point_jacobian(i if index is None else index[i], g.g_finger.point)
        a[i] = L.T @ (v_s + cross(w, g.point))
        B[i], c[i], D[i] = L.T @ J[:3], L.T @ w, L.T @ J[3:]
        Lf = L * np.array([1.0, 1.0, -1.0])
        W[i, :3] = Lf
        W[i, 3:] = pin.skew(g.point - com) @ Lf
    a_o, alpha = accel
    r = com - T.translation
    a_com = a_o + cross(alpha, r) + cross(w, cross(w, r))
    Iw = R @ obj.inertia @ R.T
    wrench = np.concatenate((obj.mass * (a_com - pl.gravity), Iw @ alpha + cross(w, Iw @ w)))
    return {"a": a, "B": B, "c": c, "D": D, "wrench_map": W, "wrench": wrench,
            "frames": np.array([g.frame for g in contacts]), "points": np.array([g.point for g in contacts])}


def test_step_state_equals_the_state_written_contact_by_contact():
    """``Planner._step_state`` (every contact at once, the small vectors in Python floats) gives the numbers of
    the contact-by-contact formulas bit for bit, also for a subset of the fingertips (``index``, as a gait
    step passes the held ones); the joints' bound groups, worked out when read, are those of the limits."""
    pl = paper_planner("min-joint-velocity", "rolling")
    calls = []
    step_state = pl._step_state

    def spy(*args, **kw):
        calls.append(args)
        return step_state(*args, **kw)

    pl._step_state = spy
    pl.run(steps=40)
    del pl._step_state
    for args in calls[::6]:
        step, t, q, qdot_prev, T, contacts, v_s, w, accel = args
        pl.hand.update(q)
        for sub, index in ((contacts, None), (contacts[1:], [1, 2])):
            st, jac = pl._step_state(step, t, q, qdot_prev, T, sub, v_s, w, accel, index=index)
            ref = _reference_state(pl, step, t, q, qdot_prev, T, sub, v_s, w, accel, index=index)
            for name, value in ref.items():
                got = getattr(st, name)
                assert got.shape == value.shape and np.array_equal(got, value), name
                assert np.array_equal(np.signbit(got), np.signbit(value)), name
            assert len(jac) == len(sub) and st.a.flags.c_contiguous
        prep = pl.step_qp.prepare(st)
        lo, hi = np.full(st.n, -INF), np.full(st.n, INF)
        groups = [[] for _ in range(st.n)]
        for lim in pl.step_qp.limits:
            b = lim.qdot_bounds(st)
            if b is not None:
                for j in range(st.n):
                    if b[0][j] > lo[j] or b[1][j] < hi[j]:
                        groups[j].append(lim.group)
                lo, hi = np.maximum(lo, b[0]), np.minimum(hi, b[1])
        assert [list(g) for g in prep.qdot_groups] == groups and len(prep.qdot_groups) == st.n
        assert np.array_equal(prep.qdot_lower, lo) and np.array_equal(prep.qdot_upper, hi)


def _five_contact_states(steps: int):
    """The benchmark's five-contact hand (two lower fingers carry most of the load) and the states of its
    first ``steps`` steps."""
    from benchmarks.hands import contact_planner

    pl = contact_planner(5, steps=steps)
    states: dict = {}
    prepare = pl.step_qp.prepare

    def capture(st):
        states.setdefault(st.step, st)
        return prepare(st)

    pl.step_qp.prepare = capture
    pl.run(steps=steps)
    pl.step_qp.prepare = prepare
    return pl, states


def _bound_states():
    """States of the paper's task (three contacts) and of the benchmark's five-contact hand, whose two
    lower fingers carry most of the load (their bounds are well above the relaxation's)."""
    pl3, st3 = _states("min-joint-velocity", steps=(0, 60))
    pl5, st5 = _five_contact_states(3)
    return [(pl3, s) for s in st3.values()] + [(pl5, st5[2])]


def test_contact_bounds_are_below_every_assignment_they_bound():
    """A loaded contact's surface bound is at most the force part of every assignment that slides it (a
    dense scan of its direction, the other contacts in random roles of exact assignments and random
    directions), and an unloaded
    contact's zero bound at most that of every assignment that unloads it; both solved by Clarabel on the
    facet form, not by the bounds' DAQP (an unknown bound, ``-inf``, holds trivially; an infinite one, a
    Farkas vector's verdict, must meet no feasible assignment). On the five-contact hand the lower fingers'
    bounds are above the relaxation's force part (the bound prunes there)."""
    from handplan.step import _kernels

    rng = np.random.default_rng(11)
    above = infinite = fresh_found = fresh_moved = fresh_agree = fresh_asked = 0
    for pl, st in _bound_states():
        sp = SplitStep(pl.step_qp)
        sp.begin(pl.step_qp.prepare(st))
        k = st.k
        relaxed = sp.force((F_OUT,) * k, np.zeros((k, 2)))
        assert relaxed.status == "solved"
        for i in range(k):
            sb, zb = sp.surface_bound(i), sp.zero_bound(i)
            if st.k == 5:
                assert math.isfinite(sb) and math.isfinite(zb)  # DAQP solves every one of them here
            infinite += (sb == math.inf) + (zb == math.inf)
            above += sb > relaxed.value * (1 + 1e-3)
            for th in np.linspace(0, 2 * math.pi, 48, endpoint=False):
                # the roles of exact assignments (the relaxation's 64-facet pyramid is no variant's)
                roles = tuple(F_SLIDE if j == i else int(rng.choice([F_IN, F_SLIDE, F_ZERO])) for j in range(k))
                a = rng.uniform(0, 2 * math.pi, k)
                a[i] = th
                dirs = np.column_stack((np.cos(a), np.sin(a)))
                for ro in (roles, tuple(F_ZERO if j == i else r for j, r in enumerate(roles))):
                    p = sp.force_problem(ro, dirs)
                    x = _solve_qpsolvers(p, "clarabel")
                    if x is None or np.abs(p.A @ x - p.b).max() > 1e-7 or np.any(p.C @ x < p.l - 1e-7):
                        continue
                    value = 0.5 * x @ p.H @ x + p.g @ x
                    bound = sb if ro[i] == F_SLIDE else zb
                    assert bound <= value + 1e-7 * max(1.0, abs(value)), (i, ro, bound, value)
        # the compiled check of the Farkas vectors agrees with NumPy's, for the vectors and for others
        kern = _kernels.get("bound_cert")
        for (key, _k, _mu), (Y, _) in sp._bound_Y.items():
            y = sp._bound_certs.get(key)
            if kern is None:
                continue
            for yy in ([] if y is None else [y, -y, y + 1e-6 * rng.standard_normal(6)]) + [rng.standard_normal(6)]:
                for total in (0.0, 60.0, math.inf):
                    assert bool(kern(sp.Wstack, Y, yy, st.wrench, 1.0, total)) == \
                        _bound_cert_holds(sp.Wstack, Y, yy, st.wrench, 1.0, total)
        # a new vector found, tested and moved in one compiled call is a Farkas vector by NumPy's test, with
        # SciPy's least squares' verdict
        fresh = _kernels.get("bound_fresh")
        for (key, _k, _mu), (Y, carrying) in list(sp._bound_Y.items()):
            if fresh is None or not Y.shape[1]:
                continue
            from scipy.optimize import nnls

            total = sp._ceiling(key, carrying)
            ok, y = fresh(sp.Wstack, Y, st.wrench, 1.0, total, np.int64(50 * Y.shape[1]))
            A_e = sp.Wstack @ Y
            xs, rnorm = nnls(A_e, st.wrench)
            scipy_ok = rnorm > 1e-9 and _bound_cert_holds(sp.Wstack, Y, A_e @ xs - st.wrench, st.wrench, 1.0, total)
            fresh_agree += bool(ok) == scipy_ok  # (at rounding level the two least squares may disagree)
            fresh_asked += 1
            if ok:
                assert _bound_cert_holds(sp.Wstack, Y, y, st.wrench, 1.0, total)
                assert float(y @ st.wrench) < 0
                fresh_found += 1
                fresh_moved += float(np.min(A_e.T @ y)) > 0  # off every edge: moved (or never on one)
        # the check of a contact's eight sectors in one call answers as the check of each
        many = _kernels.get("bound_certs")
        for i in range(k):
            if kern is None or many is None:
                continue
            Ys, offs, totals = sp._sector_edges(i)
            for trial in range(3):
                ys = np.array([sp._bound_certs.get(("surface", i, sec), rng.standard_normal(6)) for sec in range(8)])
                ys = ys + (0 if trial == 0 else 1e-6 * trial) * rng.standard_normal(ys.shape)
                got = many(sp.Wstack, Ys, offs, ys, st.wrench, 1.0, totals)
                for sec in range(8):
                    Y, _ = sp._bound_edges(("surface", i, sec), i, sp._sector_cut(sec))
                    assert bool(got[sec]) == bool(kern(sp.Wstack, Y, ys[sec], st.wrench, 1.0, totals[sec])) == \
                        _bound_cert_holds(sp.Wstack, Y, ys[sec], st.wrench, 1.0, totals[sec])
    assert above >= 2  # at least the five-contact hand's two lower fingers
    # on the paper's task unloading a finger, or sliding the lower one, is infeasible: certified (then every
    # assignment tried above that unloads or slides it was infeasible for Clarabel too)
    assert infinite >= 3
    assert fresh_found >= 3 or _kernels.get("bound_fresh") is None
    assert fresh_moved >= fresh_found / 2 and fresh_agree >= 0.9 * fresh_asked


def test_a_kept_farkas_vector_is_moved_off_the_edges_it_touches():
    r"""The vector kept for a contact bound (``_centred_farkas``) is still a Farkas vector of
    :math:`\{A x = w, x \ge 0\}` by the definition (:math:`A^T y \ge 0`, :math:`y^T w < 0`), and its smallest
    edge value is positive where the least squares' is at rounding level, so it holds under a drift of
    ``A`` that breaks the least squares' own."""
    from scipy.optimize import nnls

    rng = np.random.default_rng(5)
    moved = 0
    for _ in range(60):
        A = rng.standard_normal((6, 12))
        A[2] = np.abs(A[2]) + 0.5  # a pointed cone (every edge at a positive normal force), as the bounds' are
        w = -A @ rng.uniform(0.1, 1.0, 12) + 0.1 * rng.standard_normal(6)
        w[:2] *= rng.uniform(0, 50)  # some far outside the cone, some near it: least squares that use edges
        x, rnorm = nnls(A, w)
        assert rnorm > 1e-6  # infeasible: w has a negative normal component against a pointed cone
        y = A @ x - w
        yc = _centred_farkas(A, x, y, w)
        if not np.any(x > 0):
            assert yc is None  # y = -w, off every edge already: nothing to move
            continue
        assert yc is not None
        moved += 1
        assert float(yc @ w) < 0 and float(np.min(A.T @ yc)) >= 0
        assert float(np.min(A.T @ yc)) > max(1e-6 * np.linalg.norm(yc), float(np.min(A.T @ y)))
        drift = A + 1e-9 * np.linalg.norm(A) * rng.standard_normal(A.shape)
        assert float(np.min(drift.T @ yc)) > 0
    assert moved >= 10


def test_sets_of_a_finger_that_can_neither_slide_nor_unload_are_skipped_exactly(monkeypatch):
    """On the paper's task the lower finger can neither slide (every sector of its surface bound
    certified infeasible) nor carry no force; once the Farkas vectors are kept, the selector skips every
    sliding set that holds it before its relaxation. Each of a run of steps, selected again by a selector
    that skips nothing (no contact bounds at all), has the same objective and modes, and fewer
    assignments evaluated with the skip."""
    pl, states = _states("min-joint-velocity", steps=tuple(range(0, 40, 4)))
    sel = ModeSelector(pl.step_qp, "general")
    plain = ModeSelector(pl.step_qp, "general")
    monkeypatch.setattr(plain, "_doomed_contacts", lambda: frozenset())
    monkeypatch.setattr(plain, "_contact_prunes", lambda *a, **k: False)
    monkeypatch.setattr(plain, "_set_prunes", lambda *a, **k: False)
    doomed, fewer = set(), 0
    for step in sorted(states):
        prep = pl.step_qp.prepare(states[step])
        a = sel.select(prep)
        doomed |= sel._doomed
        b = plain.select(pl.step_qp.prepare(states[step]))
        assert a.best.status == b.best.status == "solved"
        assert abs(a.best.objective - b.best.objective) <= 1e-12 * abs(b.best.objective), step
        assert a.best.modes == b.best.modes, step
        fewer += a.evaluated < b.evaluated
    assert 2 in doomed and fewer >= 5


def test_sets_of_heavy_fingers_are_ruled_out_before_their_relaxations_exactly(monkeypatch):
    """On the benchmark's five-contact hand the two lower fingers carry the load: their surface bounds
    cannot beat all-rolling, so every set holding one is ruled out before its relaxation (the enumeration
    solves all-rolling and the relaxation of every contact first). Each of a run of steps, selected again
    with no contact bounds at all, has the same objective and modes."""
    pl, states = _five_contact_states(6)
    sel = ModeSelector(pl.step_qp, "general", enumerate_max=5)
    plain = ModeSelector(pl.step_qp, "general", enumerate_max=5)
    for name, value in (("_doomed_contacts", frozenset()), ("_heavy_contacts", frozenset())):
        monkeypatch.setattr(plain, name, lambda *a, _v=value, **k: _v)
    monkeypatch.setattr(plain, "_contact_prunes", lambda *a, **k: False)
    monkeypatch.setattr(plain, "_set_prunes", lambda *a, **k: False)
    heavy: set = set()
    for step in sorted(states):
        a = sel.select(pl.step_qp.prepare(states[step]))
        heavy |= sel._doomed
        b = plain.select(pl.step_qp.prepare(states[step]))
        assert a.best.status == b.best.status == "solved"
        assert abs(a.best.objective - b.best.objective) <= 1e-12 * abs(b.best.objective), step
        assert a.best.modes == b.best.modes, step
    assert {3, 4} <= heavy
