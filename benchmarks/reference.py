r"""The slow exact reference of a step: every assignment, every variant, a dense scan of the slip directions.

For one recorded :class:`handplan.step.state.StepState`, :func:`reference_step` evaluates, with a **fresh**
:class:`handplan.step.split.SplitStep` (so the answer does not depend on the run's history: no working
set, warm start or cached certificate from earlier steps), every roll/slide assignment of the contacts
and, for each sliding set :math:`S`, every split of :math:`S` into unloaded contacts (no force, free
slip) and loaded ones (force on the cone's edge against a slip direction :math:`d_i =
(\cos\theta_i, \sin\theta_i)`) -- the assignments of ``brute_force`` in ``tests/test_modes.py``. Each
point is :meth:`SplitStep.solve` (the kinematic and the force QP, each verified by its KKT conditions).
No bound prunes anything. The loaded angles are searched by the structure of the equilibrium
(:meth:`SplitStep.equilibrium_residual`): with :math:`m` loaded angles and a *deficit* :math:`d` (how
many force directions the equilibrium misses with every rolling force free; generic in the angles, so
taken as the smallest over a few random angles):

- :math:`d = 0` (the equilibrium can hold on open sets of angles): a grid of the angles, ``scan``
  values for one loaded contact (72 by default, 5 degrees), ``scan2`` per angle for two (a 2-D grid),
  ``scan3`` per angle beyond;
- :math:`d = 1`, :math:`m = 2` (the equilibrium holds only on a *curve* of the two angles, e.g. two
  loaded sliding contacts and one rolling): the first angle over ``scan`` values and, for each, the
  second angle **on the curve**, in closed form: with :math:`Q` an orthonormal basis of what the
  rolling contacts' forces cannot produce (3-dimensional here) and :math:`a_i(\theta_i) = W_i(-\mu
  \cos\theta_i, -\mu\sin\theta_i, 1)`, the equilibrium needs :math:`\det[Q^Ta_1, Q^Ta_2, Q^Tw] = 0`,
  which for a fixed :math:`\theta_1` reads :math:`\alpha\cos\theta_2 + \beta\sin\theta_2 + \gamma =
  0`: at most two roots, both taken (the curve's two branches over :math:`\theta_1`). A point of the
  curve is missed only where the whole circle of :math:`\theta_2` satisfies it (then contact 2 carries
  no force, which the unloaded variant covers);
- :math:`d = m` (isolated points, e.g. three loaded contacts): Gauss-Newton on the residual from a grid
  of starts (``starts`` per angle), the distinct converged points each evaluated;
- :math:`d > m`: more missing directions than angles, infeasible for angles in general position;
  checked by the same multi-start Gauss-Newton (any zero of the residual found is evaluated);
- any other case (more than three contacts): a grid projected on the equilibrium's manifold by
  Gauss-Newton (coarse; reported as ``"projected grid"``).

**Local refinement.** The best ``refine`` local minima of each scan (over the grid, cyclic) are refined
by a shrinking pattern search: 9 points over :math:`\pm h` in each angle (on the curve: in
:math:`\theta_1`, the branch kept), :math:`h` from the grid's spacing divided by 4 at each of
``levels`` levels (10: down to about 1e-7 rad for 72 angles), so an optimum inside a feasible arc or at
its end is reached to well below the 1e-6 relative tolerance of the comparison.

**Independence.** A point where the core fails (neither a verified solution nor a certificate) is decided
by Clarabel at 1e-12 on the failed part QP (:class:`_Eval`), not taken as infeasible.

This is slow by design (about a thousand evaluations a step); :func:`compare_run` runs it on sampled steps.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from handplan.step.joint_qp import ROLL, SLIDE, UNLOADED
from handplan.step.split import SplitStep

from .metrics import relative_excess
from .record import key_name

#: Relative excess above which a step counts as worse than the reference.
REL_TOL = 1e-6


@dataclass
class Variant:
    """What the reference found for one assignment (modes with loaded ``SLIDE`` and ``UNLOADED`` contacts)."""

    modes: tuple
    method: str
    objective: float = math.inf
    thetas: np.ndarray | None = None
    evaluations: int = 0


@dataclass
class ReferenceResult:
    """The reference optimum of a step."""

    objective: float
    modes: tuple
    thetas: np.ndarray
    evaluations: int
    failed: int
    rescued: int
    seconds: float
    variants: list = field(default_factory=list)


class _Eval:
    """``f(modes, thetas)``: the split step's objective (``inf`` unless solved), counted.

    A point where the core *fails* (neither a verified solution nor a certificate of infeasibility) is not
    taken as infeasible: its failed part QP (the kinematic QP as the core built it, or the force QP in the
    form of :meth:`SplitStep.force_problem`) is solved by the test set's reference solver (Clarabel at
    1e-12, :func:`benchmarks.qpbench.reference`), so the reference does not share the core's failures.
    """

    def __init__(self, split: SplitStep, k: int):
        self.split = split
        self.k = k
        self.count = 0
        self.failed = 0
        self.rescued = 0

    def __call__(self, modes, thetas) -> float:
        self.count += 1
        th = np.asarray(thetas, dtype=float)
        dirs = np.column_stack((np.cos(th), np.sin(th)))
        sol = self.split.solve(modes, dirs)
        if sol.status == "solved":
            return float(sol.objective)
        if sol.status == "failed":
            self.failed += 1
            return self._rescue(modes, dirs)
        return math.inf

    def _rescue(self, modes, dirs) -> float:
        from handplan.step.split import _FORCE_ROLE, _KIN_ROLE

        from .qpbench import reference

        sp = self.split
        modes = tuple(int(m) for m in modes)
        d = np.zeros_like(dirs)
        for i, m in enumerate(modes):
            if m == SLIDE:
                d[i] = dirs[i] / np.linalg.norm(dirs[i])
        kr, fr = tuple(_KIN_ROLE[m] for m in modes), tuple(_FORCE_ROLE[m] for m in modes)
        fs = sp.force(fr, d)
        if fs.status == "infeasible":
            return math.inf
        if fs.status == "solved":
            vf = fs.value
        else:
            p = sp.force_problem(fr, d)
            status, x, c, _ = reference(p)
            if status != "feasible":
                return math.inf
            vf = c + sp.cf
        captured = []
        sp.cache_kin.pop(kr, None)
        sp.on_part = lambda r: captured.append(r)
        try:
            ks = sp.kinematic(kr, d)
        finally:
            sp.on_part = None
        if ks.status == "infeasible":
            return math.inf
        if ks.status == "solved":
            vk = ks.value
        else:
            if not captured:
                return math.inf
            status, x, c, _ = reference(captured[-1]["qp"])
            if status != "feasible":
                return math.inf
            vk = c + sp.cq
        self.rescued += 1
        return float(vk + vf + sp.prep.offset)


def _local_minima(vals: np.ndarray, top: int) -> list:
    """Indices of the ``top`` best local minima of a finite-or-inf array over a cyclic grid (any shape)."""
    vals = np.asarray(vals, dtype=float)
    fin = np.isfinite(vals)
    if not fin.any():
        return []
    mins = []
    for idx in zip(*np.nonzero(fin)):
        v = vals[idx]
        ok = True
        for ax in range(vals.ndim):
            for s in (-1, 1):
                j = list(idx)
                j[ax] = (j[ax] + s) % vals.shape[ax]
                if vals[tuple(j)] < v:
                    ok = False
        if ok:
            mins.append((v, idx))
    mins.sort(key=lambda t: t[0])
    out, seen = [], set()
    for v, idx in mins:  # plateaus: one point per value
        if v in seen:
            continue
        seen.add(v)
        out.append(idx)
        if len(out) >= top:
            break
    return out


def _pattern(f, x0: np.ndarray, v0: float, h: float, levels: int, points: int = 9):
    """Shrinking pattern search of ``f`` (a function of a vector) from ``x0``: ``points`` values over
    ``+-h`` along each coordinate, then ``h / 4``."""
    x, v = np.array(x0, dtype=float), v0
    for _ in range(levels):
        for ax in range(len(x)):
            for t in np.linspace(-h, h, points):
                if t == 0.0:
                    continue
                y = x.copy()
                y[ax] += t
                fy = f(y)
                if fy < v:
                    x, v = y, fy
        h /= 4
    return x, v


class Reference:
    """The reference of one step (see the module docstring)."""

    def __init__(self, step_qp, state, scan: int = 72, scan2: int = 24, scan3: int = 8, starts: int = 8,
                 refine: int = 3, levels: int = 10):
        self.state = state
        self.k = state.k
        self.prep = step_qp.prepare(state)
        if not SplitStep.separable(self.prep):
            raise ValueError("the reference needs a separable step (no user term coupling q' and F)")
        self.split = SplitStep(step_qp, use_proxsuite=True)
        self.split.begin(self.prep)
        self.mu = step_qp.mu
        self.f = _Eval(self.split, self.k)
        self.scan, self.scan2, self.scan3, self.starts = scan, scan2, scan3, starts
        self.refine, self.levels = refine, levels
        self._rng = np.random.default_rng(0)

    # ------------------------------------------------------------------------------------------------
    def run(self) -> ReferenceResult:
        t0 = time.perf_counter()
        k = self.k
        variants = [self._fixed((ROLL,) * k, "all rolling")]
        for r in range(1, k + 1):
            for S in itertools.combinations(range(k), r):
                for nl in range(len(S) + 1):
                    for L in itertools.combinations(S, nl):
                        modes = tuple(SLIDE if i in L else UNLOADED if i in S else ROLL for i in range(k))
                        variants.append(self._fixed(modes, "one QP pair") if not L else self._loaded(modes, L))
        best = min(variants, key=lambda v: v.objective)
        th = best.thetas if best.thetas is not None else np.zeros(k)
        return ReferenceResult(best.objective, best.modes, th, self.f.count, self.f.failed, self.f.rescued,
                               time.perf_counter() - t0, variants)

    def _fixed(self, modes, method) -> Variant:
        return Variant(modes, method, self.f(modes, np.zeros(self.k)), np.zeros(self.k), 1)

    def _deficit(self, modes, L) -> int:
        ds = []
        for _ in range(3):
            th = np.zeros(self.k)
            th[list(L)] = self._rng.uniform(0, 2 * math.pi, len(L))
            ds.append(int(self.split.equilibrium_residual(modes, th)[1]))
        return min(ds)

    def _loaded(self, modes, L) -> Variant:
        m = len(L)
        c0 = self.f.count
        d = self._deficit(modes, L)
        if d == 0:
            v = self._grid(modes, L)
        elif d == 1 and m == 2:
            v = self._curve(modes, L)
        elif d >= m:
            v = self._points(modes, L, "isolated points (multi-start Gauss-Newton)" if d == m
                             else "rank: infeasible (multi-start Gauss-Newton check)")
        else:
            v = self._projected_grid(modes, L)
        v.evaluations = self.f.count - c0
        return v

    def _thetas(self, L, values) -> np.ndarray:
        th = np.zeros(self.k)
        th[list(L)] = values
        return th

    # -- d = 0: a grid, then the pattern search ---------------------------------------------------------
    def _grid(self, modes, L) -> Variant:
        m = len(L)
        n = self.scan if m == 1 else self.scan2 if m == 2 else self.scan3
        grid = 2 * math.pi * np.arange(n) / n
        vals = np.full((n,) * m, math.inf)
        for idx in itertools.product(range(n), repeat=m):
            vals[idx] = self.f(modes, self._thetas(L, grid[list(idx)]))
        best = Variant(modes, f"grid {'x'.join([str(n)] * m)} + pattern search")
        for idx in _local_minima(vals, self.refine):
            x0 = grid[list(idx)]
            x, v = _pattern(lambda y: self.f(modes, self._thetas(L, y)), x0, vals[idx], 2 * math.pi / n, self.levels)
            if v < best.objective:
                best.objective, best.thetas = v, self._thetas(L, x)
        return best

    # -- d = 1, m = 2: the curve, in closed form ----------------------------------------------------------
    def _curve_setup(self, modes, L):
        st = self.prep.state
        W = self.split.Wstack
        cols = [W[:, 3 * i:3 * i + 3] for i, md in enumerate(modes) if md == ROLL]
        if cols:
            U, sv, _ = np.linalg.svd(np.hstack(cols), full_matrices=True)
            rank = int(np.sum(sv > 1e-12 * max(float(sv[0]), 1e-300)))
            Q = U[:, rank:]
        else:
            Q = np.eye(6)
        if Q.shape[1] != 3:
            return None
        i1, i2 = L
        mu = self.mu
        P1, P2 = Q.T @ W[:, 3 * i1:3 * i1 + 3], Q.T @ W[:, 3 * i2:3 * i2 + 3]
        return P1, P2, Q.T @ st.wrench, mu

    def _on_curve(self, setup, t1: float) -> list:
        """The second angles on the curve at first angle ``t1`` (0, 1 or 2)."""
        P1, P2, w, mu = setup
        a1 = P1 @ np.array([-mu * math.cos(t1), -mu * math.sin(t1), 1.0])
        nvec = np.cross(w, a1)  # det[a1, a2, w] = a2 . (w x a1)
        alpha, beta, gamma = -mu * float(nvec @ P2[:, 0]), -mu * float(nvec @ P2[:, 1]), float(nvec @ P2[:, 2])
        R = math.hypot(alpha, beta)
        if R <= 1e-300 or abs(gamma) > R:
            return []
        phi, delta = math.atan2(beta, alpha), math.acos(max(-1.0, min(1.0, -gamma / R)))
        return [phi + delta, phi - delta] if delta > 0 else [phi]

    def _curve(self, modes, L) -> Variant:
        setup = self._curve_setup(modes, L)
        if setup is None:
            return self._projected_grid(modes, L)
        n = self.scan
        grid = 2 * math.pi * np.arange(n) / n
        best = Variant(modes, f"curve: {n} first angles x both branches (closed form) + pattern search")

        def h(t1, branch):
            roots = self._on_curve(setup, t1)
            if not roots:
                return math.inf, None
            t2 = roots[min(branch, len(roots) - 1)]
            th = self._thetas(L, [t1, t2])
            return self.f(modes, th), th

        for branch in (0, 1):
            vals = np.full(n, math.inf)
            for j, t1 in enumerate(grid):
                vals[j] = h(t1, branch)[0]
            for (j,) in _local_minima(vals, self.refine):
                x, v = _pattern(lambda y, b=branch: h(y[0], b)[0], np.array([grid[j]]), vals[j], 2 * math.pi / n,
                                self.levels)
                if v < best.objective:
                    best.objective, best.thetas = v, h(x[0], branch)[1]
        return best

    # -- d >= m: isolated points (or none) ---------------------------------------------------------------
    def _gauss_newton(self, modes, L, th, iterations: int = 30):
        # Deliberately not SplitStep.project, which it resembles: the reference checks the core's slip-direction
        # search, so it runs its own Newton (more iterations, a 1e-12 acceptance, never the compiled kernel)
        # on the core's equilibrium residual, and a point the core's projection misses can still be found.
        idx = list(L)
        th = th.copy()
        scale = max(1.0, float(np.linalg.norm(self.prep.state.wrench)))
        for _ in range(iterations):
            r, _, J = self.split.equilibrium_residual(modes, th, idx)
            if np.linalg.norm(r) <= 1e-14 * scale:
                return th
            step = np.linalg.lstsq(J, -r, rcond=1e-10)[0]
            nrm = float(np.max(np.abs(step)))
            if nrm > 0.5:
                step *= 0.5 / nrm
            th[idx] = th[idx] + step
        r = self.split.equilibrium_residual(modes, th)[0]
        return th if np.linalg.norm(r) <= 1e-12 * scale else None

    def _points(self, modes, L, method) -> Variant:
        m = len(L)
        n = self.starts
        grid = 2 * math.pi * np.arange(n) / n
        found = []
        for idx in itertools.product(range(n), repeat=m):
            th = self._gauss_newton(modes, L, self._thetas(L, grid[list(idx)]))
            if th is None:
                continue
            x = np.mod(th[list(L)], 2 * math.pi)
            if not any(np.max(np.abs(np.angle(np.exp(1j * (x - y))))) < 1e-7 for y in found):
                found.append(x)
        best = Variant(modes, method + f", {n}^{m} starts, {len(found)} points")
        for x in found:
            v = self.f(modes, self._thetas(L, x))
            if v < best.objective:
                best.objective, best.thetas = v, self._thetas(L, x)
        return best

    def _projected_grid(self, modes, L) -> Variant:
        m = len(L)
        n = self.scan3
        grid = 2 * math.pi * np.arange(n) / n
        best = Variant(modes, f"projected grid {n}^{m} (coarse)")
        for idx in itertools.product(range(n), repeat=m):
            th = self._gauss_newton(modes, L, self._thetas(L, grid[list(idx)]))
            if th is None:
                continue
            v = self.f(modes, th)
            if v < best.objective:
                best.objective, best.thetas = v, th
        return best


def reference_step(step_qp, state, **kw) -> ReferenceResult:
    """The reference optimum of the step of ``state`` (see the module docstring; ``kw`` go to
    :class:`Reference`)."""
    return Reference(step_qp, state, **kw).run()


def sample_steps(n_steps: int, every: int) -> list[int]:
    """Steps ``0, every, 2 every, ...`` below ``n_steps``."""
    return list(range(0, n_steps, max(1, int(every))))


def compare_run(planner, rec, every: int = 10, log=None, **kw) -> list[dict]:
    """The reference on every ``every``-th recorded step of ``rec`` against handplan's choice there.

    One row per step: handplan's objective and modes, the reference's, ``rel_excess`` (handplan's excess
    over the reference, relative: positive means handplan is worse), evaluations, failures and time.
    """
    rows = []
    t0 = time.perf_counter()
    for step in sample_steps(rec.n_steps, every):
        b = rec.best[step]
        ref = reference_step(planner.step_qp, rec.states[step], **kw)
        hp = b["objective"] if b["status"] == "solved" else math.inf
        ex = relative_excess(hp, ref.objective) if math.isfinite(ref.objective) else math.nan
        rows.append({"run": rec.label, "step": step, "handplan_objective": hp, "handplan_modes": key_name(b["modes"]),
                     "reference_objective": ref.objective, "reference_modes": key_name(ref.modes),
                     "reference_thetas": " ".join(f"{t:.9f}" for t in ref.thetas), "rel_excess": ex,
                     "worse": bool(ex > REL_TOL) if math.isfinite(ex) else False,
                     "reference_worse": bool(ex < -REL_TOL) if math.isfinite(ex) else False,
                     "evaluations": ref.evaluations, "failed_evaluations": ref.failed,
                     "rescued_evaluations": ref.rescued, "seconds": ref.seconds})
    if log:
        worse = sum(r["worse"] for r in rows)
        log(f"  reference {rec.label}: {len(rows)} steps, handplan worse by > {REL_TOL:g} on {worse}, "
            f"max excess {max((r['rel_excess'] for r in rows if math.isfinite(r['rel_excess'])), default=math.nan):.2g}"
            " "
            f"({time.perf_counter() - t0:.1f} s)")
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Per run (and ``all``): steps compared, steps worse by more than :data:`REL_TOL`, the largest excess."""
    out = []
    runs = list(dict.fromkeys(r["run"] for r in rows))
    for run in runs + (["all"] if len(runs) > 1 else []):
        rs = [r for r in rows if run == "all" or r["run"] == run]
        ex = np.array([r["rel_excess"] for r in rs], dtype=float)
        fin = np.isfinite(ex)
        out.append({"run": run, "steps": len(rs), "compared": int(fin.sum()),
                    "worse_steps": int(np.sum(ex[fin] > REL_TOL)),
                    "reference_worse_steps": int(np.sum(ex[fin] < -REL_TOL)),
                    "max_rel_excess": float(np.max(ex[fin])) if fin.any() else math.nan,
                    "min_rel_excess": float(np.min(ex[fin])) if fin.any() else math.nan,
                    "failed_evaluations": int(sum(r["failed_evaluations"] for r in rs)),
                    "rescued_evaluations": int(sum(r["rescued_evaluations"] for r in rs)),
                    "median_evaluations": float(np.median([r["evaluations"] for r in rs])) if rs else math.nan,
                    "median_seconds": float(np.median([r["seconds"] for r in rs])) if rs else math.nan,
                    "total_seconds": float(sum(r["seconds"] for r in rs))})
    return out
