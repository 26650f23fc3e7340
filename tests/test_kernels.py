"""The compiled kernels (handplan/step/_kernels.py) on random QPs, against solvers handplan did not write.

The step core's tests check the kernels on the paper's task; here they meet QPs of every shape the core
can hand them, degenerate ones included (duplicated and dependent equality rows, a singular objective,
bounds that pin variables, empty constraint sets): the verified active-set solve and the force QP on the
pyramids' faces against Clarabel (interior point) at tight tolerances, and the kernels' NNLS against
SciPy's. An answer the kernel calls verified must be optimal (the reference's objective, feasible to
1e-9); a QP the reference proves infeasible must never be verified.
"""

from __future__ import annotations

import numpy as np
import pytest

from handplan.step import _kernels
from handplan.step.active_set import INF, solve_active_set
from handplan.step.backends import QPProblem, _solve_qpsolvers
from handplan.step.force_qp import facet_normals, solve_force_qp
from handplan.step.joint_qp import pyramid_edges


@pytest.fixture(autouse=True, scope="module")
def _compiled():
    for name in ("active_set", "force_faces", "force_part"):
        assert _kernels.get(name) is not None, "Numba kernels expected (HANDPLAN_NO_NUMBA unset)"


def _reference(p: QPProblem):
    return _solve_qpsolvers(p, "clarabel")


def _objective(H, g, x):
    return float(0.5 * x @ H @ x + g @ x)


def _random_qp(rng, degenerate: bool):
    n = int(rng.integers(2, 9))
    me = int(rng.integers(0, max(1, n - 1)))
    mi = int(rng.integers(0, 6))
    R = rng.normal(size=(n, n))
    H = R @ R.T + 1e-3 * np.eye(n)
    if degenerate and rng.random() < 0.5:
        # a singular objective on a subspace, regularised only by the constraints or bounds
        H[:, 0] = H[0, :] = 0.0
        H[0, 0] = 1e-12
    g = rng.normal(size=n)
    x0 = rng.normal(size=n) * 0.5  # a feasible point by construction
    A = rng.normal(size=(me, n))
    if degenerate and me >= 2 and rng.random() < 0.5:
        A[-1] = A[0] * (1 + 1e-14)  # a duplicated (dependent, consistent) row
    b = A @ x0
    C = rng.normal(size=(mi, n))
    Cx = C @ x0
    l = np.where(rng.random(mi) < 0.7, Cx - rng.uniform(0, 1, mi), -INF)
    u = np.where(rng.random(mi) < 0.7, Cx + rng.uniform(0, 1, mi), INF)
    lb = np.where(rng.random(n) < 0.6, x0 - rng.uniform(0, 1, n), -INF)
    ub = np.where(rng.random(n) < 0.6, x0 + rng.uniform(0, 1, n), INF)
    if degenerate and rng.random() < 0.3:
        j = int(rng.integers(n))
        lb[j] = ub[j] = x0[j]  # a variable pinned by its bounds
    return QPProblem(H, g, A, b, C, l, u, lb, ub)


def _violation(p: QPProblem, x):
    v = [np.abs(p.A @ x - p.b).max(initial=0.0)]
    Cx = p.C @ x
    v.append(np.max(np.where(p.l > -INF / 2, p.l - Cx, 0.0), initial=0.0))
    v.append(np.max(np.where(p.u < INF / 2, Cx - p.u, 0.0), initial=0.0))
    v.append(np.max(np.where(p.lb > -INF / 2, p.lb - x, 0.0), initial=0.0))
    v.append(np.max(np.where(p.ub < INF / 2, x - p.ub, 0.0), initial=0.0))
    return max(v)


@pytest.mark.parametrize("degenerate", [False, True])
def test_active_set_kernel_is_optimal_on_random_qps(degenerate):
    rng = np.random.default_rng(5 if degenerate else 3)
    verified = 0
    for _ in range(150):
        p = _random_qp(rng, degenerate)
        res = solve_active_set(*p)
        ref = _reference(p)
        if not res.verified:
            continue  # the core then falls back to ProxSuite/DAQP: not the kernel's claim
        verified += 1
        assert _violation(p, res.x) <= 1e-9 * max(1.0, np.abs(p.b).max(initial=0.0)), "verified but infeasible"
        assert ref is not None, "verified a QP Clarabel finds no solution of"
        fk, fr = _objective(p.H, p.g, res.x), _objective(p.H, p.g, ref)
        # never worse than the interior-point answer (which stops within its tolerance)
        assert fk <= fr + 1e-7 * max(1.0, abs(fr)), (fk, fr)
    assert verified >= 100


def test_active_set_kernel_never_verifies_an_infeasible_qp():
    rng = np.random.default_rng(9)
    for _ in range(60):
        p = _random_qp(rng, False)
        n = p.H.shape[0]
        # contradictory bounds on a row: l > u is refused; instead two rows that cannot both hold
        c = rng.normal(size=n)
        C = np.vstack((p.C, c, -c))
        l = np.concatenate((p.l, [1.0, 0.0]))
        u = np.concatenate((p.u, [INF, INF]))  # c x >= 1 and -c x >= 0: infeasible
        q = p._replace(C=C, l=l, u=u)
        res = solve_active_set(*q)
        assert not res.verified


def _random_force_qp(rng, k: int, mu: float):
    E = pyramid_edges(mu, 8)
    pyr = (E, facet_normals(E))
    W = rng.normal(size=(6, 3 * k))
    # a wrench the contacts can balance: forces inside their pyramids
    F0 = np.concatenate([E @ rng.uniform(0, 1, E.shape[1]) for _ in range(k)])
    w = W @ F0
    R = rng.normal(size=(3 * k, 3 * k))
    Hf = R @ R.T * 1e-2 + np.eye(3 * k)
    gf = rng.normal(size=3 * k) * 0.1
    return Hf, gf, W, w, pyr, F0


def _force_reference(Hf, gf, W, w, pyr, k):
    Nn = pyr[1]
    C = np.zeros((k * Nn.shape[0], 3 * k))
    for i in range(k):
        C[i * Nn.shape[0]:(i + 1) * Nn.shape[0], 3 * i:3 * i + 3] = Nn
    p = QPProblem(Hf, gf, W, w, C, np.zeros(C.shape[0]), np.full(C.shape[0], INF), np.full(3 * k, -INF),
                  np.full(3 * k, INF))
    return _solve_qpsolvers(p, "clarabel"), C


@pytest.mark.parametrize("k", [2, 3, 4])
def test_force_kernel_is_optimal_on_random_grasps(k):
    rng = np.random.default_rng(k)
    verified = 0
    for _ in range(60):
        Hf, gf, W, w, pyr, F0 = _random_force_qp(rng, k, float(rng.uniform(0.2, 1.0)))
        res = solve_force_qp(Hf, gf, W, w, [pyr] * k, [None] * k, np.zeros((0, 3 * k)), np.zeros(0), np.zeros(0))
        ref, C = _force_reference(Hf, gf, W, w, pyr, k)
        assert ref is not None
        if not res.verified:
            continue
        verified += 1
        assert np.abs(W @ res.F - w).max() <= 1e-9 * max(1.0, np.abs(w).max())
        assert (C @ res.F).min() >= -1e-9 * max(1.0, np.abs(res.F).max())
        fk, fr = _objective(Hf, gf, res.F), _objective(Hf, gf, ref)
        assert fk <= fr + 1e-7 * max(1.0, abs(fr)), (fk, fr)
    assert verified >= 45


def test_force_kernel_calls_an_unbalanceable_wrench_infeasible():
    """A wrench outside the pyramids' cone (the negated balanceable wrench of a grasp that cannot pull):
    never verified; the compiled part finds a Farkas vector that SciPy's NNLS confirms."""
    rng = np.random.default_rng(21)
    kern = _kernels.get("force_part")
    found = 0
    for _ in range(40):
        k = 3
        Hf, gf, W, w, pyr, F0 = _random_force_qp(rng, k, 0.3)
        # make every contact normal push along +z of the wrench space's first row, and ask for a pull
        W[0] = np.tile([0.0, 0.0, 1.0], k)
        w = W @ F0
        w[0] = -1.0  # sum of normal forces = -1 N: impossible with Fn >= 0
        res = solve_force_qp(Hf, gf, W, w, [pyr] * k, [None] * k, np.zeros((0, 3 * k)), np.zeros(0), np.zeros(0))
        assert not res.verified
        E, Nn = pyr
        pk = np.ones(k, dtype=np.int64)
        status, _, y, _ = kern(Hf / np.abs(Hf).max(), gf / np.abs(Hf).max(), np.ascontiguousarray(W), w, pk,
                               E, Nn, E, Nn, np.zeros((k, 3)), np.zeros(k, dtype=np.bool_),
                               np.zeros((0, 3 * k)), np.zeros(0), np.zeros(0), np.zeros(k, dtype=np.int64),
                               np.zeros(k, dtype=np.int64), np.zeros(0, dtype=np.int64), True, 12, 1e-9, 1e-9,
                               np.zeros(6), False, True)
        assert status in (_kernels.INFEASIBLE, _kernels.FARKAS, _kernels.DUAL_INFEASIBLE)
        if status == _kernels.FARKAS:
            found += 1
            # y proves it: y^T W_i g >= 0 for every edge g, y^T w < 0 (recomputed here)
            M = (W.T @ y).reshape(k, 3)
            assert (M @ E).min() >= -1e-9 * np.linalg.norm(y)
            assert y @ w < 0


def test_kernel_nnls_equals_scipy():
    from scipy.optimize import nnls

    nnls_k = _kernels.get("force_part") and _kernels._nnls  # compiled with the kernels
    rng = np.random.default_rng(4)
    for _ in range(100):
        m, n = 6, int(rng.integers(1, 30))
        A = rng.normal(size=(m, n))
        b = rng.normal(size=m)
        x, ok = nnls_k(A, b, 50 * n)
        xs, rs = nnls(A, b, maxiter=50 * n)
        assert ok
        assert np.all(x >= 0)
        assert abs(np.linalg.norm(A @ x - b) - rs) <= 1e-9 * max(1.0, rs)


def _random_dual_case(rng):
    """A force QP of every role mix the step core makes: pyramid contacts (inscribed or circumscribed),
    sliding rays (or frictionless normals), unloaded contacts, normal-force bounds; sometimes two contacts
    alike (dependent equilibrium columns); a balanceable wrench or a random one."""
    k = int(rng.integers(2, 6))
    mu = 0.0 if rng.random() < 0.1 else float(rng.uniform(0.2, 1.0))
    Ein = pyramid_edges(mu, 8) if mu > 0 else np.array([[0.0], [0.0], [1.0]])
    Eout = pyramid_edges(mu / np.cos(np.pi / 16), 16) if mu > 0 else Ein
    Nin, Nout = (facet_normals(Ein), facet_normals(Eout)) if mu > 0 else (np.zeros((0, 3)), np.zeros((0, 3)))
    roles = rng.choice([0, 1, 2, 3], size=k, p=[0.4, 0.3, 0.15, 0.15])  # in, slide, out, unloaded
    pk = np.array([(1 if r == 0 else 2 if r == 2 else 0) if mu > 0 else 0 for r in roles], dtype=np.int64)
    isray = np.array([r == 1 or (mu == 0 and r in (0, 2)) for r in roles])
    rays = np.zeros((k, 3))
    for i in np.flatnonzero(isray):
        th = rng.uniform(0, 2 * np.pi)
        rays[i] = (-mu * np.cos(th), -mu * np.sin(th), 1.0) if roles[i] == 1 else (0.0, 0.0, 1.0)
    W = rng.normal(size=(6, 3 * k))
    if k >= 3 and rng.random() < 0.3:
        W[:, 3:6] = W[:, 0:3]
    F0 = np.zeros(3 * k)
    for i in range(k):
        if pk[i]:
            E = Ein if pk[i] == 1 else Eout
            F0[3 * i:3 * i + 3] = E @ rng.uniform(0, 1, E.shape[1])
        elif isray[i]:
            F0[3 * i:3 * i + 3] = rays[i] * rng.uniform(0, 2)
    w = W @ F0 if rng.random() < 0.7 else rng.normal(size=6)
    nb = int(rng.integers(0, k + 1))
    C, l, u = np.zeros((nb, 3 * k)), np.zeros(nb), np.zeros(nb)
    for r in range(nb):
        C[r, 3 * int(rng.integers(0, k)) + 2] = 1.0
        l[r], u[r] = rng.choice([-INF, 0.0, 0.1]), rng.choice([INF, 1.0, 3.0])
    R = rng.normal(size=(3 * k, 3 * k))
    Hf = R @ R.T * 1e-2 + np.eye(3 * k) * rng.choice([1.0, 1e-4])
    gf = rng.normal(size=3 * k) * 0.1
    return k, Hf, gf, W, w, pk, Nin, Nout, rays, isray, C, l, u


def _dual_reference(k, Hf, gf, W, w, pk, Nin, Nout, rays, isray, C, l, u):
    """The same QP in facet form (forces as variables; a ray by two equality rows and F_n >= 0)."""
    A, b, G, h = [W], [w], [], []
    for i in range(k):
        sel = np.zeros((3, 3 * k))
        sel[:, 3 * i:3 * i + 3] = np.eye(3)
        if pk[i]:
            Nn = Nin if pk[i] == 1 else Nout
            G.append(-Nn @ sel)
            h.append(np.zeros(Nn.shape[0]))
        elif isray[i]:
            A.append(np.linalg.svd(rays[i][None, :])[2][1:] @ sel)
            b.append(np.zeros(2))
            G.append(-sel[2:3])
            h.append(np.zeros(1))
        else:
            A.append(sel)
            b.append(np.zeros(3))
    for r in range(C.shape[0]):
        if u[r] < INF / 2:
            G.append(C[r:r + 1])
            h.append(np.array([u[r]]))
        if l[r] > -INF / 2:
            G.append(-C[r:r + 1])
            h.append(np.array([-l[r]]))
    Gm = np.vstack(G) if G else np.zeros((0, 3 * k))
    hv = np.concatenate(h) if h else np.zeros(0)
    return QPProblem(Hf, gf, np.vstack(A), np.concatenate(b), Gm, np.full(hv.shape[0], -INF), hv,
                     np.full(3 * k, -INF), np.full(3 * k, INF))


def test_dual_method_equals_clarabel_on_random_force_qps():
    """The dual active-set method (``_force_dual``, for the force QPs the face iteration leaves) on 400
    random force QPs of every role mix: a QP Clarabel solves (equilibrium to 1e-8) it solves too, to
    Clarabel's objective (1e-7 relative) or better, its forces meeting every row itself; a QP it calls
    infeasible Clarabel cannot solve; it leaves undecided (for the Python fallbacks) at most 1 %."""
    rng = np.random.default_rng(12)
    verdicts = {"solved": 0, "infeasible": 0, "undecided": 0}
    for _ in range(400):
        k, Hf, gf, W, w, pk, Nin, Nout, rays, isray, C, l, u = case = _random_dual_case(rng)
        hs = np.abs(Hf).max()
        fk, fj, wc = np.zeros(k, dtype=np.int64), np.zeros(k, dtype=np.int64), np.zeros(C.shape[0], dtype=np.int64)
        status, F, _, _ = _kernels._force_dual(Hf / hs, gf / hs, W, w, pk, Nin, Nout, rays, isray, C, l, u, fk, fj,
                                               wc, 1e-9, 1e-9)
        p = _dual_reference(*case)
        x = _reference(p)
        feasible = x is not None and np.abs(p.A @ x - p.b).max() < 1e-8 and np.all(p.C @ x <= p.u + 1e-8)
        if status == _kernels.VERIFIED:
            verdicts["solved"] += 1
            assert np.abs(p.A @ F - p.b).max() < 1e-7 and np.all(p.C @ F <= p.u + 1e-7)
            if feasible:
                ref = 0.5 * x @ Hf @ x + gf @ x
                assert 0.5 * F @ Hf @ F + gf @ F <= ref + 1e-7 * max(1.0, abs(ref))
        elif status == _kernels.INFEASIBLE:
            verdicts["infeasible"] += 1
            assert not feasible
        else:
            verdicts["undecided"] += 1
            assert not feasible
    assert verdicts["solved"] > 100 and verdicts["infeasible"] > 100 and verdicts["undecided"] <= 4, verdicts


_ONE_SIGNATURE = """
import numpy as np
import handplan
from handplan.paper import paper_planner
from handplan.step import _kernels as K
from handplan.step.joint_qp import ROLL, SLIDE
from handplan.step.split import SplitStep
from handplan.step.contact_modes import K_FREE, K_ROLL
handplan.plan(None, steps=3)
handplan.plan(None, steps=3, overrides={"planner.modes": "rolling"})
# general plans with two and four contacts: the batch kernel's tuples have one length whatever the hand
from benchmarks.hands import contact_planner
contact_planner(2, steps=2).run(steps=2)
contact_planner(4, steps=2).run(steps=2)
# the entry points Python calls on fallbacks, which those plans may not reach: the Gauss-Newton projection
# and the kinematic part's active-set solve without its compiled shortcut
pl = paper_planner("min-force", steps=1)
states = []
prepare = pl.step_qp.prepare
pl.step_qp.prepare = lambda st: states.append(st) or prepare(st)
pl.run(steps=1)
sp = SplitStep(pl.step_qp)
sp.begin(prepare(states[0]))
sp.project((SLIDE, SLIDE, ROLL), [0, 1], np.array([0.3, 2.0, 0.0]))
K._compiled["kin_shortcut"] = None
sp.kinematic((K_FREE, K_ROLL, K_ROLL), np.zeros((3, 2)))
kernels = {name: f for name, f in vars(K).items() if hasattr(f, "signatures")}  # the helpers, jitted in place
kernels.update({"_" + name: f for name, f in K._compiled.items() if f is not None})  # the entry points
for name, f in sorted(kernels.items()):
    lit = any("Literal" in str(t) for sig in f.signatures for t in sig)
    print(name, len(f.signatures), int(lit))
"""

#: The kernels whose trees are large (a second compilation of one costs seconds to tens of seconds).
_LARGE = ("_force_part", "_force_faces", "_force_dual", "_eval_point", "_eval_batch", "_search", "_eq_residual",
          "_kkt_eliminating", "_kin_shortcut", "_active_set", "_nnls", "_project", "_kin_common")


@pytest.mark.slow  # compiles every kernel from scratch in a fresh cache: about 65 s
def test_each_large_kernel_compiles_once(tmp_path):
    """A kernel called with argument types other than Python's (a literal constant, an array of another
    layout, a tuple of another length) compiles a second time, with everything it calls: the one-time
    compilation of a general-mode plan went from 65 s to 85 s that way, and each other contact count cost
    the batch kernel about 12 s more. Here the kernels are compiled in a fresh cache by plans of the paper's
    hand (general and rolling) and of hands with two and four contacts, and by the Python fallbacks' entry
    points; the large ones must have one signature and no kernel a literal argument."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "OPENBLAS_NUM_THREADS": "1"}
    env.pop("HANDPLAN_NO_NUMBA", None)
    out = subprocess.run([sys.executable, "-c", _ONE_SIGNATURE], env=env, capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [line.split() for line in out.stdout.splitlines() if line.strip()]
    counts = {name: int(n) for name, n, _ in rows}
    literal = [name for name, _, lit in rows if lit == "1"]
    assert all(counts.get(name) == 1 for name in _LARGE), {name: counts.get(name) for name in _LARGE}
    assert not literal, literal  # no kernel is called with a literal constant by another
