"""QP solvers on the step QPs of the paper's task.

Regression QPs (``tests/data``, described in ``docs/solver-notes.md``, note 1): the first step of the paper's
task and step 14 (cruise, fingers I and II unloaded), both feasible, both reported PRIMAL_INFEASIBLE by
plain ProxSuite 0.8.0 dense. Form: min 1/2 x'Hx + g'x s.t. Ax = b, l <= Cx <= u (no variable bounds);
x = 12 joint velocities then (Fx, Fy, Fn) per contact.

Also the planner's own step QPs (built by ``StepQP`` from real states of the paper's task) with every
solver handplan offers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from handplan.paper import paper_planner
from handplan.step.backends import (
    INF,
    ProxSuiteSolver,
    QPProblem,
    QpsolversSolver,
    _solve_qpsolvers,
    primal_residual,
    proxsuite_dense,
)
from handplan.step.joint_qp import RELAXED, ROLL, SLIDE, UNLOADED, StepQP

DATA = Path(__file__).parent / "data"
FILES = ["paper-step0-floor0", "paper-step14-floor0"]
QPSOLVERS = ["daqp", "quadprog", "clarabel", "piqp"]
N_JOINTS, N_CONTACTS = 12, 3


def load(name: str) -> QPProblem:
    with np.load(DATA / f"{name}.npz") as z:
        d = {k: np.array(z[k], dtype=float) for k in z.files}
    n = d["H"].shape[0]
    return QPProblem(d["H"], d["g"], d["A"], d["b"], d["C"], d["l"], d["u"], np.full(n, -INF), np.full(n, INF))


def normal_force_rows(p: QPProblem) -> list[int]:
    """Rows of C that bound one contact's Fn alone."""
    rows = []
    for i, row in enumerate(p.C):
        nz = np.flatnonzero(row)
        if len(nz) == 1 and nz[0] >= N_JOINTS and (nz[0] - N_JOINTS) % 3 == 2:
            rows.append(i)
    return rows


def scaled(p: QPProblem) -> QPProblem:
    """Rows of A and C scaled to unit norm (what the step QP does)."""
    na = np.linalg.norm(p.A, axis=1)
    nc = np.linalg.norm(p.C, axis=1)
    return p._replace(A=p.A / na[:, None], b=p.b / na, C=p.C / nc[:, None],
                      l=np.where(p.l > -INF / 2, p.l / nc, -INF), u=np.where(p.u < INF / 2, p.u / nc, INF))


@pytest.fixture(scope="module")
def daqp_reference():
    out = {}
    for name in FILES:
        sol = QpsolversSolver("daqp").solve(load(name))
        assert sol.status == "solved"
        out[name] = sol
    return out


# --------------------------------------------------------------------------------------------------
# The regression files

def test_files_are_what_the_readme_says():
    for name in FILES:
        p = load(name)
        assert p.H.shape == (21, 21) and p.A.shape[1] == 21 and p.C.shape[1] == 21
        assert np.linalg.eigvalsh(p.H).min() > 0  # strictly convex: one optimum to compare
        assert len(normal_force_rows(p)) == N_CONTACTS
    # step 14 is already row-scaled, step 0 is not (mixed scales 0.03-1.7)
    assert np.allclose(np.linalg.norm(load("paper-step14-floor0").A, axis=1), 1.0)
    na = np.linalg.norm(load("paper-step0-floor0").A, axis=1)
    assert na.min() < 0.1 and na.max() > 1.7


@pytest.mark.parametrize("name", FILES)
def test_proxsuite_solves_the_regression_qps(name, daqp_reference):
    p = load(name)
    sol = ProxSuiteSolver().solve(p, key=name)
    ref = daqp_reference[name]
    assert sol.status == "solved", sol.attempts
    assert primal_residual(p, sol.x) < 1e-8
    assert abs(sol.objective - ref.objective) <= 1e-8 * abs(ref.objective)
    assert np.abs(sol.x - ref.x).max() < 1e-6


@pytest.mark.parametrize("name", FILES)
def test_proxsuite_second_solve_of_the_same_key(name, daqp_reference):
    solver = ProxSuiteSolver()
    p = load(name)
    first = solver.solve(p, key="k")
    second = solver.solve(p, key="k")
    assert first.status == second.status == "solved"
    assert abs(second.objective - daqp_reference[name].objective) <= 1e-8 * abs(daqp_reference[name].objective)
    assert primal_residual(p, second.x) < 1e-8


def test_proxsuite_warm_start_is_used_and_agrees():
    """On the row-scaled step-0 QP ProxSuite succeeds cold; the next solves of the key are warm starts,
    with the same data and with a changed cost, and agree with DAQP."""
    p = scaled(load("paper-step0-floor0"))
    solver = ProxSuiteSolver()
    cold = solver.solve(p, key="s")
    assert cold.status == "solved" and cold.attempts == ("cold",)
    warm = solver.solve(p, key="s")
    assert warm.status == "solved" and warm.attempts[0] == "warm"
    assert abs(warm.objective - cold.objective) <= 1e-10 * abs(cold.objective)
    p2 = p._replace(g=p.g + 1e-3 * np.linspace(-1, 1, len(p.g)))
    warm2 = solver.solve(p2, key="s")
    ref = QpsolversSolver("daqp").solve(p2)
    assert warm2.status == "solved" and warm2.attempts[0] == "warm"
    assert abs(warm2.objective - ref.objective) <= 1e-8 * abs(ref.objective)
    assert primal_residual(p2, warm2.x) < 1e-8


def test_proxsuite_is_bit_reproducible():
    """The same QP solved from scratch gives the same bits every time (needed for bit-identical plans).

    Fails with proxsuite 0.8.0 on AVX2/AVX-512 machines: ``proxsuite/__init__.py`` loads the vectorised
    build, whose results depend on the heap addresses of ProxSuite's internal buffers (here ~4e-19 apart;
    the plain ``proxsuite_pywrap`` build is reproducible). Keeping 30 solver objects alive (30 keys) puts
    their buffers at 30 addresses.
    """
    p = scaled(load("paper-step0-floor0"))
    solver = ProxSuiteSolver()
    xs = [solver.solve(p, key=i).x for i in range(30)]
    assert all(sol is not None for sol in xs)
    spread = max(np.abs(x - xs[0]).max() for x in xs)
    assert spread < 1e-15  # the differences are rounding, far below any tolerance ...
    differ = sum(not np.array_equal(x, xs[0]) for x in xs)
    assert differ == 0, f"{differ} of 30 identical solves differ from the first (by up to {spread:.1e})"


def _infeasible(name: str) -> QPProblem:
    """No normal force allowed at any contact: the weight cannot be carried."""
    p = load(name)
    u = p.u.copy()
    u[normal_force_rows(p)] = 0.0
    return p._replace(u=u)


@pytest.mark.parametrize("name", FILES)
def test_infeasible_variant_is_reported_infeasible(name):
    p = _infeasible(name)
    solver = ProxSuiteSolver()
    assert solver.solve(p, key="x").status == "infeasible"
    for s in QPSOLVERS:
        assert QpsolversSolver(s).solve(p).status == "infeasible", s
    # and a failed solve is never a warm start: the feasible QP under the same key solves
    good = solver.solve(load(name), key="x")
    assert good.status == "solved" and primal_residual(load(name), good.x) < 1e-8


@pytest.mark.parametrize("solver", QPSOLVERS)
@pytest.mark.parametrize("name", FILES)
def test_qpsolvers_on_the_regression_qps(solver, name, daqp_reference):
    p = load(name)
    sol = QpsolversSolver(solver).solve(p)
    ref = daqp_reference[name]
    assert sol.status == "solved"
    assert primal_residual(p, sol.x) < 1e-8
    assert abs(sol.objective - ref.objective) <= 1e-8 * abs(ref.objective)


# --------------------------------------------------------------------------------------------------
# The planner's step QPs, from real states of the paper's task

@pytest.fixture(scope="module")
def real_states():
    """Step states of the paper's task (min-joint-velocity, general, zero floor): step 0 (all rolling
    wins) and step 20 (fingers I and II sliding, loaded, win)."""
    pl = paper_planner("min-joint-velocity", "general", force_min=0.0)
    states = {}
    prepare = pl.step_qp.prepare

    def capture(st):
        states[st.step] = st
        return prepare(st)

    pl.step_qp.prepare = capture
    pl.run(steps=21)
    return pl, states


def _step_qp(pl, solver):
    s = pl.settings
    return StepQP(pl.objectives, pl.limits, s.mu, s.facets, s.gap_gain, solver)


def _cases(pl, states):
    """(label, step, modes, directions, status, objective), solved by ProxSuite (the reference)."""
    ref = _step_qp(pl, ProxSuiteSolver())
    prep20 = ref.prepare(states[20])
    rel = ref.solve(prep20, (RELAXED, ROLL, ROLL))
    assert rel.status == "solved"
    d = np.zeros((3, 2))
    d[0] = rel.slip[0] / np.linalg.norm(rel.slip[0])
    cases = [("roll@0", 0, (ROLL, ROLL, ROLL), None, "solved"),
             ("roll@20", 20, (ROLL, ROLL, ROLL), None, "solved"),
             ("relaxed@20", 20, (RELAXED, RELAXED, ROLL), None, "solved"),
             # one loaded sliding contact (two loaded ones balance the object only on a curve of
             # directions: docs/method.md), along the relaxation's slip
             ("slide@20", 20, (SLIDE, ROLL, ROLL), d, "solved"),
             # fingers I and II unloaded: finger III's contact has rolled off the bottom, so its force
             # alone cannot be vertical with zero moment: infeasible
             ("unloaded@20", 20, (UNLOADED, UNLOADED, ROLL), None, "infeasible")]
    out = []
    for label, step, modes, dirs, status in cases:
        sol = ref.solve(ref.prepare(states[step]), modes, dirs)
        assert sol.status == status, label
        out.append((label, step, modes, dirs, status, sol.objective))
    return out


@pytest.mark.parametrize("solver", QPSOLVERS)
def test_every_solver_solves_the_planners_step_qps(real_states, solver):
    """The QPs the planner's step core solves (the kinematic QP and the force QP of each assignment,
    ``handplan.step.split``; the force QP written with facet rows) are solved by every solver to the core's
    objective, and the infeasible ones are infeasible for all.

    (The joint QP with elastic equilibrium, which the planner now uses only for coupled user terms, is
    tested against the default solver above.)"""
    from handplan.step.split import SplitStep

    pl, states = real_states
    parts = []
    for label, step, modes, dirs, status, ref in _cases(pl, states):
        sp = SplitStep(pl.step_qp)
        sp.on_part = lambda rec, label=label: parts.append((label, rec))
        sp.begin(pl.step_qp.prepare(states[step]))
        sol = sp.solve(modes, dirs)
        assert sol.status == status, label
        if status == "solved" and RELAXED not in modes:  # (the core's relaxation has 64 facets, not 8)
            assert abs(sol.objective - ref) <= 1e-6 * abs(ref), (label, sol.objective, ref)
    assert len(parts) >= 8
    bad = []
    for label, rec in parts:
        p = rec["qp"]
        x = _solve_qpsolvers(p, solver)
        ok = x is not None and primal_residual(p, x) <= 1e-6
        if rec["status"] == "solved":
            mine = 0.5 * rec["x"] @ p.H @ rec["x"] + p.g @ rec["x"] if rec["kind"] == "force" else None
            if not ok:
                bad.append((label, rec["kind"], "not solved"))
            elif mine is not None and 0.5 * x @ p.H @ x + p.g @ x < mine - 1e-7 * max(1.0, abs(mine)):
                bad.append((label, rec["kind"], "better than the core", mine))
        elif ok and primal_residual(p, x) <= 1e-9:
            bad.append((label, rec["kind"], "feasible for the solver"))
    assert not bad, bad


@pytest.mark.parametrize("solver", [pytest.param("piqp", marks=pytest.mark.slow), "quadprog",
                                    pytest.param("daqp", marks=pytest.mark.slow)])
def test_plan_does_not_depend_on_the_solver(solver):
    """The first 40 steps with another QP solver all plan. While every contact rolls (the first steps)
    the plans agree; once loaded sliding competes, the slip-direction search may settle on a different
    (local) optimum with another solver, and the trajectories part: compare the rolling prefix only."""
    ref = paper_planner("min-joint-velocity", "general", force_min=0.0).run(steps=40)
    r = paper_planner("min-joint-velocity", "general", force_min=0.0, solver=solver).run(steps=40, on_stop="return")
    assert r.stopped is None, r.stopped
    rolling = np.flatnonzero(np.any(ref.mode != 0, axis=1) | np.any(r.mode != 0, axis=1))
    n = int(rolling[0]) if len(rolling) else 40
    assert n >= 5
    assert np.array_equal(r.mode[:n], ref.mode[:n])
    assert np.abs(r.qdot[:n] - ref.qdot[:n]).max() < 1e-6
    assert np.abs(r.contact_force[:n] - ref.contact_force[:n]).max() < 1e-6


def test_the_highs_backend_prints_no_banner():
    """HiGHS writes its banner from C++ to file descriptor 1 once per process: handplan's backend keeps it
    off the user's output (checked in a fresh process, on its real stdout)."""
    import subprocess
    import sys

    code = ("from handplan.step.backends import QpsolversSolver\n"
            "QpsolversSolver('highs')\n"
            "import highspy; highspy.Highs()\n"
            "print('done')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "done", r.stdout


def test_proxsuite_dense_sets_up_the_qp_as_asked():
    """The one ProxSuite setup: the settings given (an initial guess by name), verbose off, the problem's data
    (no inequality rows as ``None``) in; it solves the QP the other backends solve."""
    from proxsuite import proxqp

    H, g = np.diag([2.0, 1.0]), np.array([-2.0, -1.0])
    A, b = np.array([[1.0, 1.0]]), np.array([1.0])
    lb, ub = np.array([0.0, -INF]), np.array([INF, INF])
    qp = proxsuite_dense(QPProblem(H, g, A, b, None, None, None, lb, ub), eps_abs=1e-11, eps_rel=0.0, max_iter=50,
                         initial_guess="NO_INITIAL_GUESS")
    s = qp.settings
    assert (s.eps_abs, s.eps_rel, s.max_iter, s.verbose) == (1e-11, 0.0, 50, False)
    assert s.initial_guess == proxqp.InitialGuess.NO_INITIAL_GUESS
    qp.solve()
    p = QPProblem(H, g, A, b, np.zeros((0, 2)), np.zeros(0), np.zeros(0), lb, ub)
    np.testing.assert_allclose(np.array(qp.results.x), _solve_qpsolvers(p, "daqp"), atol=1e-8)
    with pytest.raises(AttributeError):
        proxsuite_dense(p, no_such_setting=1)
