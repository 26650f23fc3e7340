"""The benchmark suite: its metrics on problems with known answers, and a run on a tiny test set.

Speed targets are measured by the suite (``python -m benchmarks``), never asserted here.
"""

import csv
import math

import numpy as np
import pytest

from benchmarks import metrics, nlp, qpbench
from benchmarks import steps as S
from benchmarks.record import RecordedQP, key_contacts, key_kind, load_testset, load_testsets, save_testset
from handplan.step.backends import INF, QPProblem


# --- shifted geometric mean ---------------------------------------------------------------------------
def test_shifted_geometric_mean_on_given_numbers():
    assert metrics.shgeom([6.0, 30.0], 10.0) == pytest.approx(math.sqrt(16.0 * 40.0) - 10.0, rel=1e-14)
    assert metrics.shgeom([0.0, 0.0, 0.0], 10.0) == pytest.approx(0.0, abs=1e-14)
    assert metrics.shgeom([4.0] * 7, 10.0) == pytest.approx(4.0, rel=1e-14)
    # (1 + 1)(4 + 1)(13 + 1) = 140 -> cube root - 1
    assert metrics.shgeom([1.0, 4.0, 13.0], 1.0) == pytest.approx(140.0 ** (1 / 3) - 1.0, rel=1e-14)
    with pytest.raises(ValueError):
        metrics.shgeom([-1.0], 10.0)
    with pytest.raises(ValueError):
        metrics.shgeom([1.0], 0.5)


def test_summary_is_relative_to_the_best_and_counts_failures_at_the_limit():
    tol = qpbench.TOLERANCES["default"]
    rows = []
    for solver, times, found in (("a", [1e-3, 1e-3], [True, True]), ("b", [3e-3, 3e-3], [True, True]),
                                 ("c", [1e-3, 1e-3], [True, False])):
        for i, (t, f) in enumerate(zip(times, found)):
            rows.append({"problem": f"p{i}", "solver": solver, "settings": "default", "reference": "feasible",
                         "found": f, "success": f, "runtime": t, "primal_residual": 0.0, "dual_residual": 0.0,
                         "duality_gap": 0.0, "cost_error": 0.0})
    summ = {d["solver"]: d for d in qpbench.summarize(rows, "default")}
    best = metrics.shgeom([1e-3, 1e-3], 10.0)
    assert best == pytest.approx(1e-3, rel=1e-12)
    assert summ["a"]["rel_runtime"] == pytest.approx(1.0)
    assert summ["b"]["rel_runtime"] == pytest.approx(metrics.shgeom([3e-3, 3e-3], 10.0) / best)
    # c's failure counts at the time limit, whatever the time it took
    assert summ["c"]["rel_runtime"] == pytest.approx(metrics.shgeom([1e-3, tol.runtime], 10.0) / best)
    assert summ["c"]["success_rate"] == pytest.approx(50.0)
    # and its residuals at the tolerance
    assert summ["c"]["shm_primal_residual"] == pytest.approx(metrics.shgeom([0.0, tol.primal], 10.0))
    assert summ["a"]["shm_primal_residual"] == 0.0


# --- QP metrics on a 2-variable QP whose answer is known ----------------------------------------------
def _two_variable_qp(kind):
    r"""min 1/2 |x|^2 - x1 - x2  s.t.  x1 + x2 = 1  and  x1 <= 1/4 (as a row of C, its negation, or a bound).

    Optimum x = (1/4, 3/4), cost -1/2 (1/16 + 9/16) ... = 5/16 - 1; multipliers y = 1/4 and 1/2 on the
    active bound (its sign follows the convention: + for an upper bound, - for a lower one).
    """
    H, g, A, b = np.eye(2), -np.ones(2), np.ones((1, 2)), np.ones(1)
    free = np.full(2, INF)
    if kind == "row-upper":
        return QPProblem(H, g, A, b, np.array([[1.0, 0.0]]), np.array([-INF]), np.array([0.25]), -free, free)
    if kind == "row-lower":
        return QPProblem(H, g, A, b, np.array([[-1.0, 0.0]]), np.array([-0.25]), np.array([INF]), -free, free)
    return QPProblem(H, g, A, b, np.zeros((0, 2)), np.zeros(0), np.zeros(0), -free, np.array([0.25, INF]))


def test_the_benchmark_measures_with_handplans_residual_and_conversion():
    """No copies: the primal residual and cost are handplan's, and the benchmark gives the backends handplan's
    conversion, without the bound vectors that have no finite entry (rows of infinite bounds otherwise)."""
    from handplan.step import backends as qp
    assert metrics.primal_residual is qp.primal_residual and metrics.cost is qp.objective_value
    assert qpbench.to_qpsolvers is qp.to_qpsolvers
    p = _two_variable_qp("row-upper")
    prob, fin_u, fin_l = qp.to_qpsolvers(p, drop_free_bounds=True)
    assert prob.lb is None and prob.ub is None and fin_u.tolist() == [True] and fin_l.tolist() == [False]
    prob = qp.to_qpsolvers(p)[0]
    assert np.all(np.isinf(prob.lb)) and np.all(np.isinf(prob.ub))
    np.testing.assert_array_equal(prob.G, [[1.0, 0.0]])
    np.testing.assert_array_equal(prob.h, [0.25])


X_STAR = np.array([0.25, 0.75])
COST_STAR = 0.5 * (0.25 ** 2 + 0.75 ** 2) - 1.0


@pytest.mark.parametrize("kind", ["row-upper", "row-lower", "box"])
def test_metrics_at_the_known_optimum_and_off_it(kind):
    p = _two_variable_qp(kind)
    y = np.array([0.25])
    z = {"row-upper": np.array([0.5]), "row-lower": np.array([-0.5]), "box": np.zeros(0)}[kind]
    zb = np.array([0.5, 0.0]) if kind == "box" else None
    m = metrics.qp_metrics(p, X_STAR, y, z, zb, ref_cost=COST_STAR)
    assert m["primal_residual"] == pytest.approx(0.0, abs=1e-15)
    assert m["dual_residual"] == pytest.approx(0.0, abs=1e-15)
    assert m["duality_gap"] == pytest.approx(0.0, abs=1e-15)
    assert m["cost_error"] == pytest.approx(0.0, abs=1e-15)
    # x1 moved by 0.05 past the bound: equality and bound both off by 0.05; stationarity off by 0.05 in x1;
    # gap |x'Hx + g'x + b'y + 1/4 * 1/2| = |0.6525 - 1.05 + 0.25 + 0.125| = 0.0225
    x = np.array([0.30, 0.75])
    m = metrics.qp_metrics(p, x, y, z, zb, ref_cost=COST_STAR)
    assert m["primal_residual"] == pytest.approx(0.05, rel=1e-12)
    assert m["dual_residual"] == pytest.approx(0.05, rel=1e-12)
    assert m["duality_gap"] == pytest.approx(0.0225, rel=1e-12)
    cost = 0.5 * (0.09 + 0.5625) - 1.05
    assert m["cost_error"] == pytest.approx(abs(cost - COST_STAR) / 1.0, rel=1e-12)


@pytest.mark.parametrize("kind", ["row-upper", "row-lower", "box"])
def test_solvers_and_their_multiplier_conventions_on_the_known_qp(kind):
    """ProxSuite directly and qpsolvers backends give the known optimum, and their multipliers, mapped to
    the benchmark's convention, make the dual residual and the duality gap vanish."""
    p = _two_variable_qp(kind)
    x, y, z, zb, _, found, _ = qpbench.solve_proxsuite(p, "high_accuracy")
    assert found
    np.testing.assert_allclose(x, X_STAR, atol=1e-7)
    m = metrics.qp_metrics(p, x, y, z, zb, COST_STAR)
    assert m["dual_residual"] < 1e-7 and m["duality_gap"] < 1e-7
    for solver in ("clarabel", "piqp", "daqp"):
        kw = qpbench.solver_settings(solver, "high_accuracy")
        x, y, z, zb, _, found = qpbench.solve_qpsolvers(p, solver, kw)
        assert found, solver
        np.testing.assert_allclose(x, X_STAR, atol=1e-7, err_msg=solver)
        m = metrics.qp_metrics(p, x, y, z, zb, COST_STAR)
        assert m["dual_residual"] < 1e-7 and m["duality_gap"] < 1e-7, (solver, m)
    status, xr, cost, _ = qpbench.reference(p)
    assert status == "feasible" and cost == pytest.approx(COST_STAR, abs=1e-9)


def test_reference_flags_an_infeasible_qp():
    H, g = np.eye(2), np.zeros(2)
    free = np.full(2, INF)
    p = QPProblem(H, g, np.ones((1, 2)), np.ones(1), np.ones((1, 2)), np.array([-INF]), np.array([0.5]), -free, free)
    assert qpbench.reference(p)[0] == "infeasible"


# --- the NLP's conditions -------------------------------------------------------------------------------
def _one_contact_nlp():
    """n = 2 joints whose velocities are the slip itself, one contact, mu = 0.5, no other constraint."""
    n, k, nz = 2, 1, 5
    S = np.zeros((2, nz))
    S[0, 0] = S[1, 1] = 1.0
    M = np.zeros((n + 6 * k, nz))
    M[:n, :n] = np.eye(n)
    M[n:n + 3, n:] = np.eye(3)
    M[n + 3:n + 5] = S
    return nlp.StepNLP(n, k, 0.5, np.eye(nz), np.zeros(nz), 0.0, np.zeros((0, nz)), np.zeros(0), 0,
                       np.zeros((0, nz)), np.zeros(0), np.zeros(0), np.full(nz, -INF), np.full(nz, INF), S,
                       np.zeros(2), np.zeros((0, n + 6)), np.zeros(0), np.zeros(0), M, np.zeros(n + 6))


def test_violations_of_the_paper_conditions_on_known_contacts():
    p = _one_contact_nlp()
    v = np.array([0.3, 0.4])  # |v| = 0.5; Fn = 2 so mu Fn = 1
    cases = {  # F_t: (cone, complementarity |delta||v|, alignment |F_t|v| + |F_t| v|)
        "sliding, opposed to the slip": ((-0.6, -0.8), (0.0, 0.0, 0.0)),
        "inside the cone while slipping": ((0.0, 0.0), (0.0, 0.5, 0.0)),
        "on the cone, along the slip": ((0.6, 0.8), (0.0, 0.0, 1.0)),
        "outside the cone": ((-1.2, -1.6), (1.0, 0.5, 0.0)),
    }
    for name, (ft, (cone, comp, align)) in cases.items():
        viol = nlp.violations(p, v, np.array([ft[0], ft[1], 2.0]))
        assert viol["cone"] == pytest.approx(cone, abs=1e-12), name
        assert viol["complementarity"] == pytest.approx(comp, abs=1e-12), name
        assert viol["alignment"] == pytest.approx(align, abs=1e-12), name
    # rolling (no slip): any force inside the cone is consistent
    viol = nlp.violations(p, np.zeros(2), np.array([0.3, -0.2, 2.0]))
    assert viol["complementarity"] == 0.0 and viol["alignment"] == 0.0 and viol["cone"] == 0.0


def test_objectives_are_compared_between_answers_that_meet_the_constraints_exactly():
    """An answer feasible only to the NLP's tolerance (a rolling contact slipping by 1e-8 m/s, as IPOPT's
    smoothing allows) is not what handplan's objective is held to: the comparison takes the best answer
    that meets every constraint to ``EXACT_TOL``, and still reports the loose one."""
    p = _one_contact_nlp()
    rolling = np.array([0.0, 0.0, 0.3, -0.2, 2.0])  # inside the cone, no slip
    slipping = rolling + np.array([1e-8, 0.0, 0.0, 0.0, 0.0])  # the same force, slipping by 1e-8 m/s
    answers = {}
    for name, z in (("rolling", rolling), ("slipping", slipping)):
        viol = nlp.violations(p, *p.split(z))
        assert nlp.feasible(viol, S.FEASIBILITY_TOL), name
        answers[name] = S.exact_answer(p, z, viol, True, None)
    assert answers["rolling"]["exact"] and answers["rolling"]["objective_exact"] == p.objective(rolling)
    assert not answers["slipping"]["exact"] and answers["slipping"]["objective_exact"] == math.inf
    assert not S.exact_answer(p, rolling, nlp.violations(p, *p.split(rolling)), False, None)["exact"]

    class Again:  # a second solve (IPOPT's, in the suite) that returns a given answer
        def __init__(self, z, converged=True):
            self.z, self.converged = z, converged

        def solve(self, nl, z0):
            return nlp.NLPResult(self.z, self.converged, "", 1, 1e-3)

    viol = nlp.violations(p, *p.split(slipping))
    # the inexact answer solved again to an exact one: that one is compared, and said to be the second
    out = S.exact_answer(p, slipping, viol, True, Again(rolling))
    assert out["exact"] and out["refined"] and out["objective_exact"] == p.objective(rolling)
    assert out["refine_seconds"] == 1e-3
    # a second answer that is not exact, or did not converge, is not taken
    assert not S.exact_answer(p, slipping, viol, True, Again(slipping))["exact"]
    assert not S.exact_answer(p, slipping, viol, True, Again(rolling, converged=False))["exact"]
    # an exact first answer stays unless the second is exact and better
    worse = rolling + np.array([0.0, 0.0, 0.1, 0.0, 0.0])  # inside the cone still, a larger force
    out = S.exact_answer(p, rolling, nlp.violations(p, *p.split(rolling)), True, Again(worse))
    assert out["exact"] and not out["refined"] and out["objective_exact"] == p.objective(rolling)

    def row(method, objective, exact, success=True):
        return {"run": "r", "step": 0, "method": method, "form": "combined", "objective": objective,
                "success": success, "exact": exact, "objective_exact": objective if exact else math.inf,
                "converged": True, "time": 1e-3, "time_problem1": 1e-3, "iterations": 1,
                **{"viol_" + key: 0.0 for key in nlp.VIOLATION_KEYS}}

    hp = row("handplan", 1.0, True)
    loose = row("ipopt", 1.0 - 3e-5, False)  # better, but only within the NLP's tolerance
    exact = row("slsqp", 1.0 - 5e-7, True)  # better by less than the threshold
    S.compare([hp, loose, exact])
    assert hp["best_nlp_method"] == "slsqp/combined" and hp["rel_excess"] == pytest.approx(5e-7, rel=1e-3)
    assert hp["best_nlp_loose_method"] == "ipopt/combined" and hp["rel_excess_loose"] == pytest.approx(3e-5, rel=1e-3)
    assert math.isnan(loose["rel_excess"]) and loose["rel_excess_loose"] == pytest.approx(-3e-5, rel=1e-3)
    d = {x["method"]: x for x in S.summary([hp, loose, exact]) if x["run"] == "r"}
    assert d["handplan"]["worse_steps"] == 0 and d["handplan"]["worse_steps_loose"] == 1
    assert d["ipopt"]["exact_rate"] == 0.0 and d["ipopt"]["better_than_handplan_steps_loose"] == 1
    # handplan is held to the same tolerance: a step of its own that misses it counts as worse
    hp2, exact2 = row("handplan", 1.0, False), row("slsqp", 1.0, True)
    S.compare([hp2, exact2])
    assert hp2["rel_excess"] == math.inf and hp2["rel_excess_loose"] == 0.0


@pytest.mark.parametrize("form", nlp.FORMS)
def test_nlp_rows_vanish_exactly_on_consistent_contacts_and_their_jacobians(form):
    p = _one_contact_nlp()
    good = [np.array([0.3, 0.4, -0.6, -0.8, 2.0]), np.array([0.0, 0.0, 0.3, -0.2, 2.0]),
            np.array([0.3, 0.4, 0.0, 0.0, 0.0])]
    for z in good:
        eq, _, ineq, _ = nlp._nonlinear(p, z, form)
        assert np.max(np.abs(eq)) < 1e-12, (form, z)
        assert np.min(ineq) >= -1e-12, (form, z)
    bad = np.array([0.3, 0.4, 0.6, 0.8, 2.0])  # friction along the slip
    eq, _, ineq, _ = nlp._nonlinear(p, bad, form)
    assert np.max(np.abs(eq)) > 1e-3 or np.min(ineq) < -1e-3
    rng = np.random.default_rng(1)
    z = rng.normal(size=5)
    eq, J, ineq, Ji = nlp._nonlinear(p, z, form, eps=1e-3)
    h = 1e-6
    Jn, Jin = np.zeros_like(J), np.zeros_like(Ji)
    for j in range(5):
        dz = np.zeros(5)
        dz[j] = h
        e2, _, i2, _ = nlp._nonlinear(p, z + dz, form, eps=1e-3)
        e1, _, i1, _ = nlp._nonlinear(p, z - dz, form, eps=1e-3)
        Jn[:, j], Jin[:, j] = (e2 - e1) / (2 * h), (i2 - i1) / (2 * h)
    np.testing.assert_allclose(J, Jn, atol=1e-6 * max(1.0, np.abs(J).max()))
    np.testing.assert_allclose(Ji, Jin, atol=1e-6 * max(1.0, np.abs(Ji).max()))


# --- test-set files ---------------------------------------------------------------------------------------
def test_testset_files_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    qps = []
    for i in range(3):
        n, me, mi = 4 + i, 2, 1 + i
        H = np.diag(rng.uniform(1, 2, n))
        H[0, 1] = H[1, 0] = 0.1
        C = rng.normal(size=(mi, n))
        C[:, 0] = 0.0
        p = QPProblem(H, rng.normal(size=n), rng.normal(size=(me, n)), rng.normal(size=me), C, np.full(mi, -INF),
                      rng.uniform(size=mi), np.zeros(n), np.full(n, INF))
        meta = {"run": "t", "step": i, "call": 0, "key": "RS", "n": n, "n_eq": me, "n_in": mi}
        qps.append(RecordedQP(p, meta))
    path = save_testset(tmp_path / "t.npz", qps, {"what": "test"})
    back, info = load_testset(path)
    assert info == {"what": "test"} and len(back) == 3
    for r, b in zip(qps, back):
        for a, c in zip(r.qp, b.qp):
            np.testing.assert_array_equal(a, c)
        assert b.name == f"t/s{r.meta['step']:03d}c00-RS"


def test_committed_testset_reloads():
    from benchmarks.__main__ import DATA

    files = sorted(DATA.glob("*.npz"))
    if not files:
        pytest.skip("no committed test set")
    problems = load_testsets(DATA)
    assert problems
    for pr in problems[:50]:
        n = pr.qp.H.shape[0]
        assert pr.qp.H.shape == (n, n) and pr.qp.A.shape[1] == n and pr.qp.C.shape[1] == n
        assert np.allclose(pr.qp.H, pr.qp.H.T)


# --- the suite on a tiny test set -------------------------------------------------------------------------
def test_suite_runs_on_a_tiny_test_set(tmp_path):
    from benchmarks.__main__ import main

    out = tmp_path / "bench"
    rc = main(["-o", str(out), "--quick", "--steps", "3", "--presets", "min-joint-velocity", "--qp-steps", "0,1",
               "--scaling-contacts", "2", "--scaling-steps", "2", "--qp-max-problems", "10",
               "--qp-solvers", "daqp,piqp", "--reference-scan", "12"])
    assert rc == 0
    report = (out / "report.md").read_text()
    for section in ("## Verdict on the targets", "QP solvers on the step QPs", "## The step core's paths",
                    "## handplan against a slow exact reference", "## Rolling and pure-rolling modes"):
        assert section in report, section
    steps = list(csv.DictReader(open(out / "steps.csv")))
    methods = {(r["method"], r["form"]) for r in steps}
    assert {("handplan", "exact modes"), ("slsqp", "combined")} <= methods
    if nlp.have_ipopt():  # CasADi (IPOPT) is optional
        assert ("ipopt", "combined") in methods
    assert len([r for r in steps if r["method"] == "handplan"]) == 3
    # handplan's own answers meet the paper's conditions on every step
    for r in steps:
        if r["method"] == "handplan":
            assert r["success"] == "True"
            for key in nlp.VIOLATION_KEYS:
                assert float(r["viol_" + key]) < 1e-6
    qp = list(csv.DictReader(open(out / "qp_results.csv")))
    assert {r["solver"] for r in qp} >= {"proxsuite-cold", "proxsuite-warm", "handplan (in run)", "daqp", "piqp",
                                          "handplan shortcut, cold (replay)", "handplan shortcut, warm (replay)"}
    # the recorded QPs are the split step's part QPs (the presets take no joint QP), with their paths
    problems = load_testsets(out / "testset")
    assert len(problems) > 10
    assert {key_kind(pr.meta["key"]) for pr in problems} == {"kinematic", "force"}
    paths = {"shortcut", "proxsuite", "dual", "daqp", "nearest", "certificate", "phase1", "failed", "infeasible"}
    for pr in problems:
        assert pr.meta["handplan_attempts"] in paths, pr.meta
        n = pr.qp.H.shape[0]
        if key_kind(pr.meta["key"]) == "force":
            assert n == 3 * key_contacts(pr.meta["key"]) and len(pr.meta["dirs"]) == key_contacts(pr.meta["key"])
    # the path counts of the run cover every step
    path_rows = list(csv.DictReader(open(out / "paths.csv")))
    assert [r["run"] for r in path_rows] == ["min-joint-velocity"]
    assert sum(int(path_rows[0][p]) for p in paths if p in path_rows[0]) > 0
    # the reference ran on step 0 and found handplan's step or a better one
    ref = list(csv.DictReader(open(out / "reference.csv")))
    assert [int(r["step"]) for r in ref] == [0]
    assert math.isfinite(float(ref[0]["reference_objective"]))
    modes = list(csv.DictReader(open(out / "modes.csv")))
    assert {r["modes"] for r in modes} == {"rolling", "pure-rolling"}
    scaling = list(csv.DictReader(open(out / "scaling.csv")))
    assert {r["method"] for r in scaling} >= {"full enumeration", "local search", "all rolling"}
    for name in ("steps.png", "scaling.png", "qp_runtimes.png"):
        assert (out / "figures" / name).stat().st_size > 1000


# --- the slow exact reference on one state ------------------------------------------------------------------
def test_reference_on_one_state():
    """On a state where two loaded sliding contacts win (step 20 of min-joint-velocity), the reference's
    optimum is a point the core solves to the same objective; its curve points balance the object; it is
    no worse than handplan's own step (the reference is the more thorough search) and every variant's
    value is a minimum over its scan."""
    from benchmarks import reference as R
    from benchmarks.record import RunRecorder
    from handplan.paper import paper_planner
    from handplan.step.joint_qp import SLIDE, UNLOADED
    from handplan.step.split import SplitStep

    pl = paper_planner("min-joint-velocity", steps=21)
    rec = RunRecorder(pl, "t").run()
    state, chosen = rec.states[20], rec.best[20]
    ref = R.Reference(pl.step_qp, state, scan=36)
    res = ref.run()
    assert math.isfinite(res.objective)
    # no worse than handplan's step (beyond the comparison's tolerance)
    assert res.objective <= chosen["objective"] + R.REL_TOL * abs(chosen["objective"])
    # every assignment and variant: 1 all-rolling + sum over sliding sets S of 2^|S| variants = 1 + 26 for 3 contacts
    assert len(res.variants) == 27
    assert {v.modes for v in res.variants} >= {(SLIDE, SLIDE, 0), (UNLOADED, SLIDE, SLIDE), (SLIDE, SLIDE, SLIDE)}
    # the optimum, re-evaluated by a fresh split step
    sp = SplitStep(pl.step_qp)
    sp.begin(pl.step_qp.prepare(state))
    sol = sp.solve(res.modes, np.column_stack((np.cos(res.thetas), np.sin(res.thetas))))
    assert sol.status == "solved" and sol.objective == pytest.approx(res.objective, rel=1e-9)
    # the closed-form curve of two loaded contacts: its points balance the object
    curve = [v for v in res.variants if v.method.startswith("curve")]
    assert curve
    modes = curve[0].modes
    L = tuple(i for i, m in enumerate(modes) if m == SLIDE)
    setup = ref._curve_setup(modes, L)
    scale = max(1.0, float(np.linalg.norm(state.wrench)))
    checked = 0
    for t1 in np.linspace(0, 2 * math.pi, 13):
        for t2 in ref._on_curve(setup, t1):
            th = np.zeros(state.k)
            th[list(L)] = (t1, t2)
            r, deficit = sp.equilibrium_residual(modes, th)
            assert deficit == 1 and np.linalg.norm(r) <= 1e-10 * scale
            checked += 1
    assert checked > 0
    # each loaded variant's value is no worse than its points on a coarse grid of other directions (to the
    # refinement's accuracy: an optimum at the end of a feasible arc is reached to its last step, about 1e-7 rad)
    one = [v for v in res.variants if v.method.startswith("grid") and math.isfinite(v.objective)]
    for v in one[:2]:
        (i,) = [j for j, m in enumerate(v.modes) if m == SLIDE]
        for t in np.linspace(0.05, 2 * math.pi, 7):
            th = np.zeros(state.k)
            th[i] = t
            s2 = sp.solve(v.modes, np.column_stack((np.cos(th), np.sin(th))))
            if s2.status == "solved":
                assert v.objective <= s2.objective + 1e-9 * abs(s2.objective)  # the refinement stops near 1e-7 rad


def test_bad_arguments_exit_2(tmp_path):
    from benchmarks.__main__ import main

    assert main(["-o", str(tmp_path), "--presets", "no-such-preset"]) == 2
