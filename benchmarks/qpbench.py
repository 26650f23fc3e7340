"""QP solvers on handplan's step QPs, measured the way qpbenchmark measures them.

Solvers:

- ``proxsuite-cold``: ProxSuite dense called directly (``proxqp.dense.QP``, box constraints as
  ProxSuite's box), ``init`` + ``solve`` from no initial guess;
- ``proxsuite-warm``: ProxSuite warm-started as if it were the core's only solver (:class:`WarmReplay`):
  one QP object per key (part and role assignment, or joint mode assignment), reused along the test set
  in the order the planner solved the QPs, ``update`` (no new preconditioner) and
  ``WARM_START_WITH_PREVIOUS_RESULT`` (the core's ProxSuite fallback keeps its objects the same way, but
  updates the preconditioner and caps a warm solve at 100 iterations). Within a step the chain
  is the planner's own (the same key solved for several slip directions); across steps it is the
  previous *recorded* step (the test set records pairs of consecutive steps, so the second of each pair
  is warm-started from the step before, as in the planner). No safeguard: a failed solve is a failure;
- ProxSuite's iteration cap is the planner's (300) in both; ProxSuite's default (10000 outer x 1500
  inner) lets a bad start run for seconds;
- ``handplan (in run)``: the step core's own solves as the planner ran them, timed in the run: for a
  part QP of the split step the path that solved it (the verified active-set shortcut from the part's
  last working set, else ProxSuite warm-started per part and assignment, DAQP, a certificate), for a
  joint step QP handplan's :class:`~handplan.step.backends.ProxSuiteSolver`. Part QPs carry no multipliers (and a
  joint QP's exist only when a warm or cold ProxSuite solve was accepted), so its success is judged on
  the primal residual and the cost error only;
- ``handplan shortcut, cold (replay)`` and ``handplan shortcut, warm (replay)``: the core's verified
  active-set shortcut alone, replayed on the part QPs of the test set --
  :func:`handplan.step.active_set.solve_active_set` for a kinematic QP, :func:`handplan.step.force_qp.solve_force_qp`
  (on the pyramids' faces, rebuilt from the problem's meta) for a force QP -- *cold* from an empty
  working set (the largest faces for a force QP), *warm* from the working set it verified last for the
  same run and key, in the recorded order (as the core keeps them, except that the core's chain also
  runs through the steps that are not recorded). An answer that does not verify is a failure (the core
  would fall back to ProxSuite); same success rule as ``handplan (in run)``. Joint step QPs (the path
  of coupled user terms, which the benchmark's presets do not take) are not replayed;
- every open-source backend of qpsolvers that is installed, cold, through ``qpsolvers.solve_problem``
  (``G = [C; -C]`` over the finite bounds). JAX-based backends (``jaxopt_osqp``, ``qpax``) are left out:
  they compile for seconds per call.

Settings (qpbenchmark's): ``default`` (each solver's defaults, solutions validated at 1e-6) and
``high_accuracy`` (``eps_abs = 1e-9``, ``eps_rel = 0`` through each solver's own parameters, validated
at 1e-9). A solver without accuracy parameters runs once and counts for both. Time limit 10 ms a QP
(the step's target is a millisecond for tens of part QPs): passed to the solvers that take one, and a
solve that takes longer does not succeed. A *probe* of the first problems drops a solver that finds no
solution to any of them or whose median time exceeds the limit (reported, not silently).

Reference optimum: Clarabel with 1e-12 tolerances (then PIQP and ProxSuite at 1e-12, then Clarabel and
PIQP at their defaults, if it fails);
problems the reference finds infeasible are excluded from the metrics and counted apart.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np

from handplan.step.backends import proxsuite_dense, to_qpsolvers

from .metrics import BIG, SHIFT, cost, primal_residual, qp_metrics, shgeom
from .record import key_contacts, key_kind

JAX_SOLVERS = ("jaxopt_osqp", "qpax")
COMMERCIAL = ("gurobi", "mosek", "copt", "cplex")
TIME_LIMIT = 0.01
PROXSUITE_MAX_ITER = 300  # the planner's; ProxSuite's default (10000 x 1500 inner) can run for seconds


@dataclass(frozen=True)
class Tolerance:
    primal: float
    dual: float
    gap: float
    cost: float
    runtime: float = TIME_LIMIT


TOLERANCES = {"default": Tolerance(1e-6, 1e-6, 1e-6, 1e-6), "high_accuracy": Tolerance(1e-9, 1e-9, 1e-9, 1e-8)}


def solver_settings(solver: str, settings: str, time_limit: float = TIME_LIMIT) -> dict | None:
    """Keyword arguments of ``solver`` for ``settings`` (qpbenchmark's mapping); ``None`` when the solver
    has no accuracy parameter (high accuracy = its defaults)."""
    kw: dict = {}
    if solver == "highs":
        kw["time_limit"] = time_limit
    if solver == "osqp":
        kw["time_limit"] = time_limit
    if solver == "scs":
        kw["time_limit_secs"] = time_limit
    if settings == "default":
        return kw
    eps = 1e-9
    table = {
        "clarabel": {"tol_feas": eps, "tol_gap_abs": eps, "tol_gap_rel": 0.0},
        "cvxopt": {"feastol": eps},
        "daqp": {"primal_tol": eps, "dual_tol": eps},
        "ecos": {"feastol": eps},
        "highs": {"dual_feasibility_tolerance": eps, "primal_feasibility_tolerance": eps},
        "osqp": {"eps_abs": eps, "eps_rel": 0.0},
        "piqp": {"eps_abs": eps, "eps_rel": 0.0, "check_duality_gap": True, "eps_duality_gap_abs": eps,
                 "eps_duality_gap_rel": 0.0},
        "proxqp": {"eps_abs": eps, "eps_rel": 0.0, "check_duality_gap": True, "eps_duality_gap_abs": eps,
                   "eps_duality_gap_rel": 0.0},
        "qpalm": {"eps_abs": eps, "eps_rel": 0.0},
        "scs": {"eps_abs": eps, "eps_rel": 0.0},
    }
    if solver not in table:
        return None
    kw.update(table[solver])
    return kw


def qpsolvers_backends(requested=None) -> tuple[list[str], dict]:
    """The qpsolvers backends to run, and those left out with the reason."""
    import qpsolvers

    avail = list(qpsolvers.available_solvers)
    skipped = {}
    out = []
    for s in sorted(avail):
        if requested is not None and s not in requested:
            continue
        if s in JAX_SOLVERS:
            skipped[s] = "JAX-based: compiles for seconds on each call"
        elif s in COMMERCIAL:
            skipped[s] = "not open source"
        else:
            out.append(s)
    return out, skipped


def _duals_from_qpsolvers(sol, p, fin_u, fin_l):
    n, mi = p.H.shape[0], p.C.shape[0]
    y = None if sol.y is None else np.asarray(sol.y, dtype=float)
    z = None
    if mi:
        if sol.z is not None:
            zz = np.asarray(sol.z, dtype=float)
            nu = int(fin_u.sum())
            z = np.zeros(mi)
            z[fin_u] += zz[:nu]
            z[fin_l] -= zz[nu:]
        elif not (fin_u.any() or fin_l.any()):
            z = np.zeros(mi)
    zb = None if sol.z_box is None else np.asarray(sol.z_box, dtype=float)
    if zb is not None and zb.size != n:
        zb = None
    if zb is None and not np.any(np.abs(p.lb) < BIG) and not np.any(np.abs(p.ub) < BIG):
        zb = np.zeros(n)
    if not len(p.b):
        y = np.zeros(0)
    return y, z, zb


def solve_qpsolvers(p, solver: str, kw: dict):
    """``(x, y, z, z_box, seconds, found)``."""
    import qpsolvers

    prob, fin_u, fin_l = to_qpsolvers(p, drop_free_bounds=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        try:
            sol = qpsolvers.solve_problem(prob, solver=solver, **kw)
        except Exception:  # noqa: BLE001 - a solver's failure is a result
            sol = None
        dt = time.perf_counter() - t0
    if sol is None or not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
        return None, None, None, None, dt, False
    y, z, zb = _duals_from_qpsolvers(sol, p, fin_u, fin_l)
    return np.asarray(sol.x, dtype=float), y, z, zb, dt, True


def _proxsuite_new(p, settings: str):
    accuracy = {}
    if settings == "high_accuracy":
        accuracy = {"eps_abs": 1e-9, "eps_rel": 0.0, "check_duality_gap": True, "eps_duality_gap_abs": 1e-9,
                    "eps_duality_gap_rel": 0.0}
    return proxsuite_dense(p, max_iter=PROXSUITE_MAX_ITER, initial_guess="NO_INITIAL_GUESS", **accuracy)


def split_proxsuite_z(z, p):
    """ProxSuite's ``z`` -> ``(z of the rows of C, z_box)``; ``z_box`` is ``None`` when ProxSuite gave none
    although a variable bound is finite (zeros when no bound is finite)."""
    n, mi = p.H.shape[0], p.C.shape[0]
    z = np.asarray(z, dtype=float)
    if z.size == mi + n:
        return z[:mi], z[mi:]
    boxed = np.any(np.abs(p.lb) < BIG) or np.any(np.abs(p.ub) < BIG)
    return z[:mi], (None if boxed else np.zeros(n))


def _proxsuite_out(qp, p, dt: float):
    from proxsuite import proxqp

    r = qp.results
    found = r.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED and bool(np.all(np.isfinite(r.x)))
    if not found:
        return None, None, None, None, dt, False, int(r.info.iter)
    z, zb = split_proxsuite_z(r.z, p)
    return np.array(r.x), np.array(r.y), z, zb, dt, True, int(r.info.iter)


def solve_proxsuite(p, settings: str):
    """ProxSuite dense directly, cold: ``(x, y, z, z_box, seconds, found, iterations)``."""
    t0 = time.perf_counter()
    qp = _proxsuite_new(p, settings)
    qp.solve()
    return _proxsuite_out(qp, p, time.perf_counter() - t0)


class WarmReplay:
    """ProxSuite warm-started as the planner does it: one QP object per (run, mode assignment key),
    ``update`` without a new preconditioner and ``WARM_START_WITH_PREVIOUS_RESULT`` from that object's
    previous solve; a key's first solve, or the one after a failure, is cold (``init``)."""

    def __init__(self, settings: str):
        self.settings = settings
        self.objects = {}

    def solve(self, pr):
        from proxsuite import proxqp

        p = pr.qp
        key = (pr.meta.get("run"), pr.meta.get("key"))
        dims = (p.H.shape[0], p.A.shape[0], p.C.shape[0])
        entry = self.objects.get(key)
        t0 = time.perf_counter()
        if entry is not None and entry[0] == dims and entry[2]:
            qp = entry[1]
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.update(p.H, p.g, p.A, p.b, p.C, p.l, p.u, p.lb, p.ub, update_preconditioner=False)
            qp.solve()
            warm = True
        else:
            qp = _proxsuite_new(p, self.settings)
            qp.solve()
            warm = False
        out = _proxsuite_out(qp, p, time.perf_counter() - t0)
        self.objects[key] = (dims, qp, out[5])
        return out, warm


def _force_inputs(pr):
    """The arguments of :func:`handplan.step.force_qp.solve_force_qp` for a recorded force QP (from its meta)."""
    from handplan.step.force_qp import facet_normals
    from handplan.step.joint_qp import pyramid_edges

    m, p = pr.meta, pr.qp
    roles, dirs, mu = m["roles"], np.asarray(m["dirs"], dtype=float), m["mu"]
    pin = pout = None
    if m.get("facets_in"):
        E = pyramid_edges(mu, m["facets_in"])
        pin = (E, facet_normals(E))
    if m.get("facets_out"):
        E = pyramid_edges(mu, m["facets_out"], outer=True)
        pout = (E, facet_normals(E))
    pyr, rays = [], []
    for i, ro in enumerate(roles):
        if mu == 0 and ro in (0, 2):
            pyr.append(None)
            rays.append(np.array([0.0, 0.0, 1.0]))
            continue
        pyr.append(pin if ro == 0 else pout if ro == 2 else None)
        rays.append(np.array([-mu * dirs[i, 0], -mu * dirs[i, 1], 1.0]) if ro == 1 else None)
    nb = int(m.get("n_bounds", 0))
    mi = p.C.shape[0]
    C, l, u = p.C[mi - nb:], p.l[mi - nb:], p.u[mi - nb:]
    return p.H, p.g, p.A[:6], p.b[:6], pyr, rays, C, l, u


class ShortcutReplay:
    """The core's verified active-set shortcut alone on recorded part QPs, cold or warm (see the module
    docstring). ``solve(pr)`` returns ``(x, seconds, verified)``, or ``None`` for a joint step QP."""

    def __init__(self, warm: bool):
        self.warm = warm
        self.ws = {}

    def solve(self, pr):
        from handplan.step.active_set import solve_active_set
        from handplan.step.force_qp import solve_force_qp

        kind = key_kind(pr.meta.get("key", ""))
        key = (pr.meta.get("run"), pr.meta.get("key"))
        last = self.ws.get(key) if self.warm else None
        if kind == "kinematic":
            p = pr.qp
            rows = bounds = None
            if last is not None and len(last[0]) == p.C.shape[0] and len(last[1]) == p.H.shape[0]:
                rows, bounds = last
            t0 = time.perf_counter()
            res = solve_active_set(p.H, p.g, p.A, p.b, p.C, p.l, p.u, p.lb, p.ub, rows, bounds)
            dt = time.perf_counter() - t0
            if res.verified:
                self.ws[key] = (res.rows, res.bounds)
            return res.x, dt, bool(res.verified)
        if kind == "force":
            if "roles" not in pr.meta or "dirs" not in pr.meta:
                return None
            args = _force_inputs(pr)
            t0 = time.perf_counter()
            res = solve_force_qp(*args, last[0] if last else None, last[1] if last else None)
            dt = time.perf_counter() - t0
            if res.verified:
                self.ws[key] = (res.faces, res.rows)
            return res.F, dt, bool(res.verified)
        return None


def reference(p):
    """``(status, x, cost, solver)``: ``status`` is ``"feasible"``, ``"infeasible"`` or ``"unknown"``."""
    import clarabel  # noqa: F401

    tight = 1e-12
    attempts = (("clarabel", {"tol_feas": tight, "tol_gap_abs": tight, "tol_gap_rel": tight, "max_iter": 400}),
                ("piqp", {"eps_abs": tight, "eps_rel": 0.0, "max_iter": 1000}),
                ("proxqp", {"eps_abs": tight, "eps_rel": 0.0, "max_iter": 10000}),
                ("clarabel", {}), ("piqp", {}))
    import qpsolvers

    prob, _, _ = to_qpsolvers(p, drop_free_bounds=True)
    infeasible = False
    for solver, kw in attempts:
        if solver not in qpsolvers.available_solvers:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                sol = qpsolvers.solve_problem(prob, solver=solver, **kw)
            except Exception:  # noqa: BLE001
                continue
        if sol.found and sol.x is not None and primal_residual(p, sol.x) <= (1e-8 if kw else 1e-7):
            return "feasible", np.asarray(sol.x), cost(p, sol.x), solver
        status = str((sol.extras or {}).get("status", ""))
        if solver == "clarabel" and "Infeasible" in status and "Primal" in status:
            infeasible = True
    return ("infeasible" if infeasible else "unknown"), None, math.nan, ""


# ----------------------------------------------------------------------------------------------------
def run_qp_benchmark(problems, solvers=None, settings=("default", "high_accuracy"), in_run=None,
                     probe: int = 10, log=print) -> dict:
    """Run every solver on every problem.

    Args:
        problems: :class:`benchmarks.record.TestProblem` list.
        solvers: qpsolvers backends to consider (default: every open-source one installed).
        settings: Settings names.
        in_run: Per problem, handplan's in-run outcome ``(x, y, z, seconds, status)`` or ``None``.
        probe: Number of problems of the probe.

    Returns:
        ``{"rows": [...], "references": [...], "skipped": {solver: reason}, "probe": {...}}``.
    """
    backends, skipped = qpsolvers_backends(solvers)
    refs = []
    t0 = time.perf_counter()
    for pr in problems:
        refs.append(reference(pr.qp))
    log(f"  references: {sum(r[0] == 'feasible' for r in refs)} feasible, "
        f"{sum(r[0] == 'infeasible' for r in refs)} infeasible, {sum(r[0] == 'unknown' for r in refs)} unknown "
        f"({time.perf_counter() - t0:.1f} s)")
    rows = []

    def add(pr, ref, solver, setting, found, dt, x, y, z, zb, iters=None, success_rule="full"):
        status, _, ref_cost, _ = ref
        row = {"problem": pr.name, "run": pr.meta.get("run", ""), "contacts": key_contacts(pr.meta.get("key", "")),
               "kind": key_kind(pr.meta.get("key", "")), "step": pr.meta.get("step"), "key": pr.meta.get("key"),
               "n": pr.qp.H.shape[0],
               "n_eq": pr.qp.A.shape[0], "n_in": pr.qp.C.shape[0], "reference": status, "solver": solver,
               "settings": setting, "found": bool(found), "runtime": dt, "iterations": iters}
        if found:
            row.update(qp_metrics(pr.qp, x, y, z, zb, ref_cost if status == "feasible" else None))
        else:
            row.update({"primal_residual": math.nan, "dual_residual": math.nan, "duality_gap": math.nan,
                        "cost_error": math.nan})
        tol = TOLERANCES[setting]
        if success_rule == "primal-cost":
            ok = found and row["primal_residual"] <= tol.primal and row["cost_error"] <= tol.cost
        else:
            ok = (found and row["primal_residual"] <= tol.primal and row["dual_residual"] <= tol.dual
                  and row["duality_gap"] <= tol.gap and row["cost_error"] <= tol.cost)
        row["success"] = bool(ok and dt <= tol.runtime)
        row["success_rule"] = success_rule
        rows.append(row)

    probe_info = {}
    for setting in settings:
        t1 = time.perf_counter()
        replay = WarmReplay(setting)
        for pr, ref in zip(problems, refs):
            x, y, z, zb, dt, found, it = solve_proxsuite(pr.qp, setting)
            add(pr, ref, "proxsuite-cold", setting, found, dt, x, y, z, zb, it)
            (x, y, z, zb, dt, found, it), warm = replay.solve(pr)
            add(pr, ref, "proxsuite-warm", setting, found, dt, x, y, z, zb, it)
            rows[-1]["warm"] = warm
            if in_run is not None:
                outcome = in_run.get(pr.name)
                if outcome is not None:
                    x, y, z, dt, status = outcome
                    found = status == "solved" and x is not None
                    zin = zb = None
                    if z is not None:
                        zin, zb = split_proxsuite_z(z, pr.qp)
                    add(pr, ref, "handplan (in run)", setting, found, dt, x, y, zin, zb,
                        success_rule="primal-cost")
        log(f"  proxsuite direct, {setting}: {time.perf_counter() - t1:.1f} s")
    # the core's shortcut replayed on the part QPs, cold and warm, in the recorded order
    t1 = time.perf_counter()
    for label, warm in (("handplan shortcut, cold (replay)", False), ("handplan shortcut, warm (replay)", True)):
        replay = ShortcutReplay(warm)
        for pr, ref in zip(problems, refs):
            out = replay.solve(pr)
            if out is None:
                continue
            x, dt, ok = out
            for setting in settings:
                add(pr, ref, label, setting, ok and x is not None, dt, x, None, None, None, success_rule="primal-cost")
    log(f"  handplan's shortcut replayed: {time.perf_counter() - t1:.1f} s")
    for solver in backends:
        done_default = None
        for setting in settings:
            kw = solver_settings(solver, setting)
            if kw is None:  # no accuracy parameter: the default run counts for this settings too
                if done_default is not None:
                    for row in done_default:
                        r2 = dict(row)
                        r2["settings"] = setting
                        tol = TOLERANCES[setting]
                        r2["success"] = bool(r2["found"] and r2["primal_residual"] <= tol.primal
                                             and r2["dual_residual"] <= tol.dual and r2["duality_gap"] <= tol.gap
                                             and r2["cost_error"] <= tol.cost and r2["runtime"] <= tol.runtime)
                        rows.append(r2)
                    continue
                kw = {}
            t1 = time.perf_counter()
            start = len(rows)
            # probe
            times, founds = [], 0
            for pr in problems[:probe]:
                x, y, z, zb, dt, found = solve_qpsolvers(pr.qp, solver, kw)
                times.append(dt)
                founds += found
            if setting == settings[0] and (founds == 0 or np.median(times) > TIME_LIMIT):
                why = (f"probe: no solution found on the first {len(times)} problems" if founds == 0 else
                       f"probe: median time {1e3 * np.median(times):.1f} ms > the {1e3 * TIME_LIMIT:g} ms limit")
                skipped[solver] = why
                probe_info[solver] = {"found": founds, "median_s": float(np.median(times)), "n": len(times)}
                log(f"  {solver}: left out ({why})")
                break
            for pr, ref in zip(problems, refs):
                x, y, z, zb, dt, found = solve_qpsolvers(pr.qp, solver, kw)
                add(pr, ref, solver, setting, found, dt, x, y, z, zb)
            if setting == "default":
                done_default = rows[start:]
            log(f"  {solver}, {setting}: {time.perf_counter() - t1:.1f} s")
    return {"rows": rows, "references": [(pr.name, r[0], r[2], r[3]) for pr, r in zip(problems, refs)],
            "skipped": skipped, "probe": probe_info}


def summarize(rows, settings: str, only_feasible: bool = True, group=None) -> list[dict]:
    """qpbenchmark's table for one settings: per solver, success rate [%] and the shifted geometric
    means (relative to the best solver) of runtime, primal and dual residuals, duality gap and cost
    error; plus the median runtime [s]. ``group`` restricts to rows with ``row[key] == value``."""
    tol = TOLERANCES[settings]
    sel = [r for r in rows if r["settings"] == settings and (not only_feasible or r["reference"] == "feasible")]
    if group is not None:
        key, value = group
        sel = [r for r in sel if r[key] == value]
    solvers = sorted({r["solver"] for r in sel})
    out = []
    nf = {"runtime": tol.runtime, "primal_residual": tol.primal, "dual_residual": tol.dual,
          "duality_gap": tol.gap, "cost_error": tol.cost}
    for s in solvers:
        rs = [r for r in sel if r["solver"] == s]
        d = {"solver": s, "problems": len(rs), "success_rate": 100.0 * np.mean([r["success"] for r in rs]),
             "found_rate": 100.0 * np.mean([r["found"] for r in rs]),
             "median_runtime": float(np.median([r["runtime"] for r in rs]))}
        for metric, fallback in nf.items():
            vals = []
            for r in rs:
                v = r[metric] if r["found"] else fallback
                if v is None or not np.isfinite(v):
                    v = fallback  # e.g. handplan's in-run answers without multipliers
                vals.append(v)
            d["shm_" + metric] = shgeom(vals, SHIFT)
        out.append(d)
    for metric in nf:
        key = "shm_" + metric
        best = min((d[key] for d in out), default=math.nan)
        for d in out:
            d["rel_" + metric] = d[key] / best if best > 0 else (1.0 if d[key] == best else math.inf)
    return out
