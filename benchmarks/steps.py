"""handplan's step against the paper's NLP on the same states.

For a recorded run (:class:`benchmarks.record.RunRecord`), every step's NLP (:mod:`benchmarks.nlp`) is
built from the very :class:`StepState` handplan planned from, and solved in sequence, each step
warm-started from the NLP's previous solution. handplan's own answer at that step is evaluated with the
same objective and the same violation measures, so the rows compare like with like.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import nlp as N
from .metrics import relative_excess
from .record import key_name

#: A step's answer is feasible when every violation (physical units: N, N m, m/s, N m/s) is below this.
FEASIBILITY_TOL = 1e-6
#: The objectives are compared only between answers that meet every constraint to this (same units).
#: An answer feasible only to :data:`FEASIBILITY_TOL` can buy more than the comparison's 1e-6 (relative)
#: with its violations: a rolling contact that slips by 3e-9 m/s lowers min-joint-acceleration's
#: objective by 3e-5 (relative), since that objective weighs joint velocities by 1/dt^2; a cone exceeded by
#: 2.6e-7 N on a contact carrying 4e-4 N lowers min-force's by 2e-6 (IPOPT's answer at step 13 of the
#: paper's task, solved again with eps = 1e-9). handplan's answers are held to the same tolerance
#: (:func:`handplan_rows`; the report gives the share of its steps that meet it).
EXACT_TOL = 1e-9
#: IPOPT's smoothing of |v_t| (:class:`benchmarks.nlp.IpoptNLP`, scaled units: 1e-11 m/s) when it solves an
#: answer again for the objective comparison: the smoothing is a relaxation, whose gain scales with it.
REFINE_EPS = 1e-9
#: The NLP forms whose rows IPOPT smooths by ``eps`` (the ``split`` form has no norm to smooth).
SMOOTHED_FORMS = ("paper", "combined")


def build_nlps(planner, rec) -> list:
    """The NLP of every recorded step (built with the planner's own StepQP: objective, limits, mu)."""
    return [N.build_nlp(planner.step_qp, st) for st in rec.states]


def handplan_rows(rec, nlps) -> list[dict]:
    rows = []
    for i, (b, nl) in enumerate(zip(rec.best, nlps)):
        row = {"run": rec.label, "step": i, "method": "handplan", "form": "exact modes",
               "time": float(rec.t_step[i]), "time_problem1": float(rec.t_problem1[i]),
               "iterations": int(rec.qp_count[i]), "status": b["status"], "modes": key_name(b["modes"])}
        if b["status"] == "solved":
            viol = N.violations(nl, b["qdot"], b["force"])
            row["objective"] = nl.objective(np.concatenate((b["qdot"], np.asarray(b["force"]).reshape(-1))))
            row["converged"] = True
        else:
            viol = {k: math.inf for k in N.VIOLATION_KEYS}
            row["objective"] = math.inf
            row["converged"] = False
        row.update({"viol_" + k: v for k, v in viol.items()})
        row["success"] = bool(row["converged"] and N.feasible(viol, FEASIBILITY_TOL))
        row["exact"] = bool(row["converged"] and N.feasible(viol, EXACT_TOL))
        row["objective_exact"] = row["objective"] if row["exact"] else math.inf
        rows.append(row)
    return rows


def nlp_rows(label: str, nlps, method: str, form: str, ipopt_max_iter: int = 500, slsqp_maxiter: int = 100,
             log=None, refine: bool = True) -> list[dict]:
    """Solve the NLPs in sequence (warm-started) and return one row per step (none for IPOPT when
    CasADi is not installed); each with its exact answer (:func:`exact_answer`; IPOPT's answers of a
    smoothed form solved again with :data:`REFINE_EPS` unless ``refine`` is false)."""
    if method == "ipopt" and not N.have_ipopt():
        if log:
            log(f"  {label}: ipopt/{form}: not run (CasADi is not installed: pip install casadi)")
        return []
    t0 = time.perf_counter()
    ipopt = N.IpoptNLP(form=form, max_iter=ipopt_max_iter) if method == "ipopt" else None
    out = N.solve_sequence(nlps, method, tol=FEASIBILITY_TOL, ipopt=ipopt, form=form, slsqp_maxiter=slsqp_maxiter)
    again = (N.IpoptNLP(form=form, eps=REFINE_EPS, max_iter=ipopt_max_iter)
             if refine and method == "ipopt" and form in SMOOTHED_FORMS else None)
    rows = []
    for i, ((res, viol, ok), nl) in enumerate(zip(out, nlps)):
        row = {"run": label, "step": i, "method": method, "form": form, "time": res.seconds,
               "time_problem1": res.seconds, "iterations": res.iterations, "status": res.status,
               "converged": res.converged, "success": ok,
               "objective": nl.objective(res.z) if np.all(np.isfinite(res.z)) else math.inf, "_z": res.z}
        row.update({"viol_" + k: v for k, v in viol.items()})
        row.update(exact_answer(nl, res.z, viol, ok, again))
        rows.append(row)
    if log:
        ok = sum(r["success"] for r in rows)
        exact = sum(r["exact"] for r in rows)
        refined = sum(r["refined"] for r in rows)
        log(f"  {label}: {method}/{form}: {ok}/{len(rows)} steps feasible ({exact} to {EXACT_TOL:g}, "
            f"{refined} of them solved again), median "
            f"{1e3 * np.median([r['time'] for r in rows]):.2f} ms ({time.perf_counter() - t0:.1f} s)")
    return rows


def exact_answer(nl, z, viol: dict, success: bool, refine: N.IpoptNLP | None) -> dict:
    """The answer an NLP row's objective is compared by: ``z`` itself when it meets every constraint to
    :data:`EXACT_TOL`, else (IPOPT, ``refine``) the solver's answer again from ``z`` with the smoothing
    :data:`REFINE_EPS` when that one does; none when neither does or the step did not succeed.

    Returns ``exact`` (an answer was found), ``objective_exact`` (``inf`` when none), ``refined`` (it is
    the refined one), ``refine_seconds`` (the refinement's solver time: not in the row's ``time``) and
    ``_z_exact``."""
    out = {"exact": False, "objective_exact": math.inf, "refined": False, "refine_seconds": 0.0, "_z_exact": None}
    if not success:
        return out
    if N.feasible(viol, EXACT_TOL):
        out.update(exact=True, objective_exact=nl.objective(z), _z_exact=z)
    if refine is None:
        return out
    res = refine.solve(nl, z)
    out["refine_seconds"] = res.seconds
    if res.converged and np.all(np.isfinite(res.z)):
        q, F = nl.split(res.z)
        if N.feasible(N.violations(nl, q, F), EXACT_TOL) and nl.objective(res.z) < out["objective_exact"]:
            out.update(exact=True, objective_exact=nl.objective(res.z), refined=True, _z_exact=res.z)
    return out


def compare(rows: list[dict]) -> list[dict]:
    """Per run and step: handplan's objective against the best NLP answer that meets the constraints to
    :data:`EXACT_TOL` (:func:`exact_answer`), and against the best that succeeded (to
    :data:`FEASIBILITY_TOL`, the NLP's own answer).

    Adds to each handplan row ``best_nlp`` (objective), ``best_nlp_method`` and ``rel_excess`` (how much
    worse handplan is, relative; against the exact answers), and ``best_nlp_loose``,
    ``best_nlp_loose_method``, ``rel_excess_loose`` (against the answers that succeeded); to each NLP row
    ``rel_excess`` (its exact answer) and ``rel_excess_loose`` (its answer) against handplan (negative: the
    NLP is better).
    """
    by = {}
    for r in rows:
        by.setdefault((r["run"], r["step"]), []).append(r)
    for (_run, _step), rs in by.items():
        hp = [r for r in rs if r["method"] == "handplan"]
        if not hp:
            continue
        h = hp[0]
        for suffix, ok, obj in (("", "exact", "objective_exact"), ("_loose", "success", "objective")):
            nl = [r for r in rs if r["method"] != "handplan" and r[ok]]
            if nl:
                best = min(nl, key=lambda r: r[obj])
                h["best_nlp" + suffix] = best[obj]
                h["best_nlp" + suffix + "_method"] = f"{best['method']}/{best['form']}"
                h["rel_excess" + suffix] = relative_excess(h["objective"], best[obj]) if h[ok] else math.inf
            else:
                h["best_nlp" + suffix], h["best_nlp" + suffix + "_method"] = math.nan, ""
                h["rel_excess" + suffix] = math.nan
            for r in rs:
                if r["method"] != "handplan":
                    r["rel_excess" + suffix] = (relative_excess(r[obj], h["objective"]) if r[ok] and h[ok]
                                                else math.nan)
    return rows


#: Relative excess over the best NLP answer above which handplan's step counts as worse (issue 12's target).
REL_TOL = 1e-6
#: The coarser threshold of the earlier reports, also counted.
REL_TOL_COARSE = 1e-3


def summary(rows: list[dict], rel_tol: float = REL_TOL) -> list[dict]:
    """Per run and method/form: success, times, objective against handplan, and the speed ratio
    (median NLP time over median handplan step time, same steps)."""
    out = []
    runs = sorted({r["run"] for r in rows}, key=lambda s: [r["run"] for r in rows].index(s))
    for run in runs + ["all"]:
        rs = [r for r in rows if run == "all" or r["run"] == run]
        hp = [r for r in rs if r["method"] == "handplan"]
        t_hp = np.median([r["time"] for r in hp]) if hp else math.nan
        methods = []
        for r in rs:
            m = (r["method"], r["form"])
            if m not in methods:
                methods.append(m)
        for method, form in methods:
            ms = [r for r in rs if r["method"] == method and r["form"] == form]
            if run == "all" and len({r["run"] for r in ms}) < len(runs):
                continue  # a method run on some runs only has no pooled row
            d = {"run": run, "method": method, "form": form, "steps": len(ms),
                 "success_rate": 100.0 * np.mean([r["success"] for r in ms]),
                 "exact_rate": 100.0 * np.mean([r["exact"] for r in ms]),
                 "refined_steps": int(sum(r.get("refined", False) for r in ms)),
                 "refine_seconds": float(sum(r.get("refine_seconds", 0.0) for r in ms)),
                 "converged_rate": 100.0 * np.mean([r["converged"] for r in ms]),
                 "median_time": float(np.median([r["time"] for r in ms])),
                 "p90_time": float(np.percentile([r["time"] for r in ms], 90)),
                 "total_time": float(np.sum([r["time"] for r in ms])),
                 "median_time_problem1": float(np.median([r["time_problem1"] for r in ms])),
                 "median_iterations": float(np.median([r["iterations"] for r in ms]))}
            d["speedup_of_handplan"] = d["median_time"] / t_hp if method != "handplan" else 1.0
            for key in N.VIOLATION_KEYS:
                vals = [r["viol_" + key] for r in ms if np.isfinite(r["viol_" + key])]
                d["max_viol_" + key] = float(np.max(vals)) if vals else math.nan
            if method == "handplan":
                ex = np.array([r.get("rel_excess", math.nan) for r in ms], dtype=float)
                have = np.isfinite(ex) | np.isinf(ex)
                d["compared_steps"] = int(np.sum(~np.isnan(ex)))
                d["worse_steps"] = int(np.sum(ex[~np.isnan(ex)] > rel_tol))
                d["worse_steps_coarse"] = int(np.sum(ex[~np.isnan(ex)] > REL_TOL_COARSE))
                d["max_rel_excess"] = float(np.max(ex[have])) if have.any() else math.nan
                exl = np.array([r.get("rel_excess_loose", math.nan) for r in ms], dtype=float)
                d["compared_steps_loose"] = int(np.sum(~np.isnan(exl)))
                d["worse_steps_loose"] = int(np.sum(exl[~np.isnan(exl)] > rel_tol))
                d["max_rel_excess_loose"] = float(np.max(exl[~np.isnan(exl)])) if (~np.isnan(exl)).any() else math.nan
            else:
                ex = np.array([r.get("rel_excess", math.nan) for r in ms], dtype=float)
                ok = np.isfinite(ex)
                d["compared_steps"] = int(ok.sum())
                d["better_than_handplan_steps"] = int(np.sum(ex[ok] < -rel_tol))
                d["worse_than_handplan_steps"] = int(np.sum(ex[ok] > rel_tol))
                d["min_rel_excess"] = float(np.min(ex[ok])) if ok.any() else math.nan
                d["max_rel_excess"] = float(np.max(ex[ok])) if ok.any() else math.nan
                exl = np.array([r.get("rel_excess_loose", math.nan) for r in ms], dtype=float)
                d["better_than_handplan_steps_loose"] = int(np.sum(exl[np.isfinite(exl)] < -rel_tol))
                d["compared_steps_loose"] = int(np.sum(np.isfinite(exl)))
            out.append(d)
    return out


def diagnose_worse(planner, rec, rows: list[dict], rel_tol: float = REL_TOL, slip_tol: float = 1e-7) -> list[dict]:
    """For each step of ``rec`` where handplan is worse by more than ``rel_tol`` than the best NLP answer,
    either the best that meets the constraints to :data:`EXACT_TOL` (``against = "exact"``) or, where that
    one is not better, the best of all that succeeded (``against = "loose"``, feasible to
    :data:`FEASIBILITY_TOL`):

    - the answer's violations that :data:`EXACT_TOL` rejects (``nlp_viol_cone``, ``nlp_viol_complementarity``)
      and ``nlp_inside_slip``, the largest slip [m/s] of a contact whose force is strictly inside the cone
      (by more than 1e-9 N: a contact that should roll);
    - handplan's excess over the best exact answer (``exact_excess``);
    - the answer's mode assignment (a contact slides when its slip exceeds ``slip_tol``) and slip
      directions, handplan's own step for that assignment and those directions (:meth:`SplitStep.solve` on
      a fresh split step, or :meth:`StepQP.solve` when the step is not separable), and whether it reaches
      the NLP's objective (closes at least 99 % of the gap between handplan's step and the NLP's) -- if it
      does, the formulations agree and handplan's mode and direction search missed the better step; if
      not, the NLP's answer is one handplan's formulation does not allow (a violation within the NLP's
      tolerance, or a rolling force between the inscribed pyramid and the true cone).

    A step where handplan's own answer misses :data:`EXACT_TOL` (it counts as worse) has a row of its own,
    ``against = "handplan"``, with that answer's violations (``handplan_viol_*``)."""
    from handplan.step.joint_qp import ROLL, SLIDE
    from handplan.step.split import SplitStep

    out = []
    by = {(r["run"], r["step"]): [] for r in rows if r["run"] == rec.label}
    for r in rows:
        if r["run"] == rec.label:
            by[(r["run"], r["step"])].append(r)
    for (run, step), rs in sorted(by.items(), key=lambda kv: kv[0][1]):
        hp = [r for r in rs if r["method"] == "handplan"]
        if not hp:
            continue
        h = hp[0]
        ex, exl = h.get("rel_excess", math.nan), h.get("rel_excess_loose", math.nan)
        if h["success"] and not h["exact"]:
            # handplan's own step misses EXACT_TOL: it counts as worse; said as such, not as the NLP's doing
            out.append({"run": run, "step": step, "against": "handplan", "handplan_modes": h["modes"],
                        "handplan_objective": h["objective"], "rel_excess": ex, "exact_excess": ex,
                        **{"handplan_viol_" + key: h["viol_" + key] for key in N.VIOLATION_KEYS}})
            continue
        if not np.isnan(ex) and ex > rel_tol:
            against, ok, obj, zkey = "exact", "exact", "objective_exact", "_z_exact"
        elif not np.isnan(exl) and exl > rel_tol:
            against, ok, obj, zkey = "loose", "success", "objective", "_z"
        else:
            continue
        cands = [r for r in rs if r["method"] != "handplan" and r[ok] and r.get(zkey) is not None]
        best = min(cands, key=lambda r: r[obj])
        z = best[zkey]
        nl = N.build_nlp(planner.step_qp, rec.states[step])
        q, F = nl.split(z)
        viol = N.violations(nl, q, F)
        v = nl.slip(z)
        speed = np.linalg.norm(v, axis=1)
        inside = nl.mu * F[:, 2] - np.linalg.norm(F[:, :2], axis=1) > EXACT_TOL
        modes = tuple(SLIDE if sp > slip_tol else ROLL for sp in speed)
        dirs = np.array([vi / sp if sp > slip_tol else (1.0, 0.0) for vi, sp in zip(v, speed)])
        prep = planner.step_qp.prepare(rec.states[step])
        if SplitStep.separable(prep):
            split = SplitStep(planner.step_qp)
            split.begin(prep)
            sol = split.solve(modes, dirs)
        else:
            sol = planner.step_qp.solve(prep, modes, dirs, key=("benchmark-diagnosis", modes))
        qp_obj = sol.objective if sol.status == "solved" else math.inf
        out.append({"run": run, "step": step, "against": against, "handplan_modes": h["modes"],
                    "handplan_objective": h["objective"],
                    "nlp": f"{best['method']}/{best['form']}", "nlp_modes": key_name(modes),
                    "nlp_objective": best[obj], "refined": bool(best.get("refined")) and against == "exact",
                    "nlp_viol_cone": viol["cone"], "nlp_viol_complementarity": viol["complementarity"],
                    "nlp_inside_slip": float(np.max(speed[inside], initial=0.0)),
                    "handplan_qp_at_nlp_modes": qp_obj,
                    "qp_reaches_nlp": bool(np.isfinite(qp_obj) and qp_obj - best[obj]
                                           <= 0.01 * (h["objective"] - best[obj])),
                    "rel_excess": ex if against == "exact" else exl, "exact_excess": ex})
    return out
