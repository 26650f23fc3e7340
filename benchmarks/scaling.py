"""Time per step against the number of contacts (2 to 5), for handplan's full enumeration, its local
search, all-rolling (one assignment) and the NLP, on the same states.

For each hand of :data:`benchmarks.hands.LAYOUTS`, the planner runs the paper's task with full
enumeration (``enumerate_max = k``); at every step the same prepared step is also given to a local
search selector (``ModeSelector(enumerate_max=0)``) and to an all-rolling selector, each with its own
StepQP and step core (so working sets, warm starts and cached certificates do not mix), timed apart.
Problem I times (prepare + mode selection) are compared; the NLP (combined form, warm-started) is
solved on the recorded states after the run. The planner's default, ``enumerate_max = 5``, is full
enumeration up to 5 contacts and the local search beyond.
"""

from __future__ import annotations

import time

import numpy as np

from handplan.step.backends import make_solver
from handplan.step.joint_qp import StepQP
from handplan.step.selection import ModeSelector

from . import steps as S
from .hands import contact_planner
from .metrics import relative_excess
from .record import RunRecorder, key_name


def scaling_run(k: int, steps: int, objective: str = "min-joint-velocity", qp_steps=None,
                nlp_methods=("slsqp", "ipopt"), log=print):
    """Returns ``(rows, record)``: one row per step with the times of every method."""
    pl = contact_planner(k, objective, enumerate_max=k, steps=steps)
    st = pl.settings
    others = {}
    for name, modes, emax in (("local search", "general", 0), ("all rolling", "rolling", 0)):
        sq = StepQP(pl.objectives, pl.limits, st.mu, st.facets, st.gap_gain, make_solver("proxsuite"))
        others[name] = ModeSelector(sq, modes, emax)
    extra = []

    def after(prep, sel, t_prepare):
        row = {}
        for name, selector in others.items():
            t0 = time.perf_counter()
            s2 = selector.select(prep)
            row[name] = (t_prepare + time.perf_counter() - t0, s2.best.objective if s2.best.status == "solved"
                         else np.inf, s2.evaluated, key_name(s2.best.modes))
        extra.append(row)

    t0 = time.perf_counter()
    rec = RunRecorder(pl, f"contacts-{k}", qp_steps=qp_steps, after_select=after).run()
    rows = []
    for i in range(rec.n_steps):
        b = rec.best[i]
        base = {"contacts": k, "step": i, "joints": pl.hand.nq}
        rows.append({**base, "method": "full enumeration", "time": rec.t_problem1[i], "time_step": float(rec.t_step[i]),
                     "objective": b["objective"], "qps": b["evaluated"], "modes": key_name(b["modes"]),
                     "rel_excess_vs_enumeration": 0.0})
        for name in others:
            t, obj, n, modes = extra[i][name]
            rows.append({**base, "method": name, "time": t, "time_step": np.nan, "objective": obj, "qps": n,
                         "modes": modes,
                         "rel_excess_vs_enumeration": (relative_excess(obj, b["objective"]) if np.isfinite(obj)
                                                       else np.inf)})
    nlps = S.build_nlps(pl, rec)
    for method in nlp_methods:
        # compared as they succeed (to S.FEASIBILITY_TOL): the table's threshold, 1e-3, is far above what
        # that tolerance can buy (S.EXACT_TOL), so no answer is solved again
        nr = S.nlp_rows(f"contacts-{k}", nlps, method, "combined", refine=False)
        for i, r in enumerate(nr):
            obj = r["objective"] if r["success"] else np.inf
            rows.append({"contacts": k, "step": i, "joints": pl.hand.nq, "method": f"{method} (NLP)", "time": r["time"],
                         "time_step": np.nan, "objective": obj, "qps": r["iterations"], "modes": "",
                         "rel_excess_vs_enumeration": relative_excess(obj, rec.best[i]["objective"])
                         if np.isfinite(obj) else np.inf, "success": r["success"]})
    log(f"  {k} contacts: {rec.n_steps} steps, enumeration median "
        f"{1e3 * np.median(rec.t_problem1):.1f} ms, local search "
        f"{1e3 * np.median([e['local search'][0] for e in extra]):.1f} ms ({time.perf_counter() - t0:.1f} s)")
    return rows, rec


def summary(rows) -> list[dict]:
    out = []
    for k in sorted({r["contacts"] for r in rows}):
        for method in dict.fromkeys(r["method"] for r in rows if r["contacts"] == k):
            rs = [r for r in rows if r["contacts"] == k and r["method"] == method]
            ex = np.array([r["rel_excess_vs_enumeration"] for r in rs], dtype=float)
            fin = np.isfinite(ex)
            out.append({"contacts": k, "method": method, "steps": len(rs),
                        "median_time": float(np.median([r["time"] for r in rs])),
                        "p90_time": float(np.percentile([r["time"] for r in rs], 90)),
                        "median_qps": float(np.median([r["qps"] for r in rs])),
                        "solved_steps": int(fin.sum()),
                        "worse_than_enumeration_steps": int(np.sum(ex[fin] > 1e-3)),
                        "better_than_enumeration_steps": int(np.sum(ex[fin] < -1e-3)),
                        "max_rel_excess": float(np.max(ex[fin])) if fin.any() else float("nan")})
    return out
