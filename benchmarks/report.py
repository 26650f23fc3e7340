"""CSV files, plots (matplotlib, Agg) and the Markdown report of a benchmark run."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from . import qpbench
from .metrics import SHIFT

TARGET_STEP = 0.5e-3
TARGET_SLSQP = 30.0
TARGET_IPOPT = 90.0
TARGET_REL = 1e-3


def write_csv(path: Path, rows: list[dict]):
    keys = []
    for r in rows:
        for k in r:
            if k not in keys and not k.startswith("_"):
                keys.append(k)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _csv_value(r.get(k)) for k in keys})


def _csv_value(v):
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    return v


def _ms(t):
    return "-" if t is None or not np.isfinite(t) else f"{1e3 * t:.3g}"


def _g(v, fmt=".2g"):
    if v is None:
        return "-"
    if isinstance(v, float) and math.isnan(v):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return format(v, fmt)


def table(headers, rows) -> str:
    out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    for r in rows:
        out.append("| " + " | ".join(str(c) for c in r) + " |")
    return "\n".join(out)


# ----------------------------------------------------------------------------------------------------
def plots(results, figdir: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figdir.mkdir(parents=True, exist_ok=True)
    made = {}
    rows = results["step_rows"]
    runs = list(dict.fromkeys(r["run"] for r in rows))
    style = {("handplan", "exact modes"): ("C0", "handplan (exact modes)"), ("slsqp", "combined"): ("C1", "SLSQP"),
             ("ipopt", "combined"): ("C2", "IPOPT")}
    if runs:
        fig, axes = plt.subplots(len(runs), 2, figsize=(11, 2.6 * len(runs)), squeeze=False)
        for i, run in enumerate(runs):
            ax, bx = axes[i]
            for (method, form), (color, label) in style.items():
                rs = [r for r in rows if r["run"] == run and r["method"] == method and r["form"] == form]
                if not rs:
                    continue
                st = np.array([r["step"] for r in rs])
                t = np.array([r["time"] for r in rs])
                ok = np.array([r["success"] for r in rs])
                ax.semilogy(st, 1e3 * t, ".", ms=3, color=color, label=label)
                if (~ok).any():
                    ax.semilogy(st[~ok], 1e3 * t[~ok], "x", ms=4, color=color)
                if method != "handplan":
                    ex = np.array([r.get("rel_excess", np.nan) for r in rs], dtype=float)
                    sel = np.isfinite(ex)
                    bx.plot(st[sel], ex[sel], ".", ms=3, color=color, label=f"{label} vs handplan")
            ax.axhline(1e3 * TARGET_STEP, color="k", lw=0.8, ls="--")
            ax.set_ylabel("time [ms]")
            ax.set_title(f"{run}: time per step (x: failed)", fontsize=9)
            bx.axhline(0.0, color="k", lw=0.6)
            bx.set_yscale("symlog", linthresh=1e-6)
            bx.set_ylabel("(J_nlp - J_handplan)/|J_handplan|")
            bx.set_title(f"{run}: NLP objective relative to handplan (>0: handplan better)", fontsize=9)
            if i == 0:
                ax.legend(fontsize=7)
                bx.legend(fontsize=7)
        axes[-1][0].set_xlabel("step")
        axes[-1][1].set_xlabel("step")
        fig.tight_layout()
        fig.savefig(figdir / "steps.png", dpi=110)
        plt.close(fig)
        made["steps"] = "steps.png"
    srows = results["scaling_summary"]
    if srows:
        fig, ax = plt.subplots(figsize=(6.5, 4))
        for j, method in enumerate(dict.fromkeys(r["method"] for r in srows)):
            rs = [r for r in srows if r["method"] == method]
            ax.semilogy([r["contacts"] for r in rs], [1e3 * r["median_time"] for r in rs], "o-", label=method)
        ax.axhline(1e3 * TARGET_STEP, color="k", lw=0.8, ls="--", label="0.5 ms target")
        ax.set_xlabel("contacts")
        ax.set_ylabel("median time per step [ms]")
        ax.set_xticks(sorted({r["contacts"] for r in srows}))
        ax.legend(fontsize=7)
        ax.set_title("Problem I time against the number of contacts", fontsize=9)
        fig.tight_layout()
        fig.savefig(figdir / "scaling.png", dpi=110)
        plt.close(fig)
        made["scaling"] = "scaling.png"
    qrows = [r for r in results["qp"]["rows"] if r["reference"] == "feasible" and r["settings"] == "default"]
    if qrows:
        solvers = sorted({r["solver"] for r in qrows},
                         key=lambda s: np.median([r["runtime"] for r in qrows if r["solver"] == s]))
        fig, ax = plt.subplots(figsize=(7, 0.35 * len(solvers) + 1.2))
        data = [1e6 * np.array([r["runtime"] for r in qrows if r["solver"] == s]) for s in solvers]
        ax.boxplot(data, orientation="horizontal", whis=(5, 95), showfliers=False)
        ax.set_yticks(range(1, len(solvers) + 1), solvers, fontsize=8)
        ax.set_xscale("log")
        ax.set_xlabel("runtime per QP [us] (default settings; box: quartiles, whiskers: 5-95 %)")
        fig.tight_layout()
        fig.savefig(figdir / "qp_runtimes.png", dpi=110)
        plt.close(fig)
        made["qp"] = "qp_runtimes.png"
    return made


# ----------------------------------------------------------------------------------------------------
def _verdict(results) -> tuple[list, list]:
    ss = results["step_summary"]
    rows, notes = [], []

    def get(run, method, form="combined"):
        for d in ss:
            if d["run"] == run and d["method"] == method and (method == "handplan" or d["form"] == form):
                return d
        return None

    runs = [d["run"] for d in ss if d["method"] == "handplan" and d["run"] != "all"]
    hp_all = get("all", "handplan")
    if hp_all:
        per = ", ".join(f"{r} {_ms(get(r, 'handplan')['median_time'])}" for r in runs)
        rows.append(["handplan full step, median <= 0.5 ms", f"{_ms(hp_all['median_time'])} ms (all presets; {per})",
                     "met" if hp_all["median_time"] <= TARGET_STEP else "**missed**"])
    for method, target in (("slsqp", TARGET_SLSQP), ("ipopt", TARGET_IPOPT)):
        d = get("all", method)
        if d is None or hp_all is None:
            continue
        per = ", ".join(f"{r} {_g(get(r, method)['speedup_of_handplan'], '.3g')}x" for r in runs if get(r, method))
        rows.append([f">= {target:g}x faster than warm-started {method.upper()} (median over median, same steps)",
                     f"{_g(d['speedup_of_handplan'], '.3g')}x ({per})",
                     "met" if d["speedup_of_handplan"] >= target else "**missed**"])
    if hp_all:
        rows.append([f"objective no worse than the best successful NLP by > {TARGET_REL:g} (relative)",
                     f"{hp_all['worse_steps']} of {hp_all['compared_steps']} compared steps worse; "
                     f"largest excess {_g(hp_all['max_rel_excess'])}",
                     "met" if hp_all["worse_steps"] == 0 else "**missed**"])
    return rows, notes


def _why_summary(results) -> list[str]:
    """The reasons behind the verdict, from the measurements."""
    out = []
    ss = results["step_summary"]
    base = results["baseline"]
    recs = [r for k, r in results["records"].items() if not k.startswith("contacts-")]
    if not recs:
        return out
    qps = np.concatenate([np.asarray(r.qp_count) for r in recs])
    t = np.concatenate([r.t_step for r in recs])
    sec = [q.meta["handplan_seconds"] for r in recs for q in r.qps]
    out.append(f"**Step time.** A general-mode step solves a median of {np.median(qps):.0f} QPs (mode "
               f"assignments, their relaxed bounds, and the slip-direction search of sliding sets); one QP in "
               f"handplan's ProxSuite solver takes a median of {1e6 * np.median(sec):.0f} us here, and a step "
               f"with a single QP (the all-rolling baseline) already takes {_ms(base)} ms. The median general "
               f"step, {_ms(np.median(t))} ms, is {np.median(t) / TARGET_STEP:.0f}x the 0.5 ms target: the "
               "target is out of reach while a step solves tens of QPs, whatever the QP solver.")
    summ = {d["solver"]: d for d in qpbench.summarize(results["qp"]["rows"], "default")}
    a, b = summ.get("handplan solver (replay)"), summ.get("handplan solver, no polish (replay)")
    w = summ.get("proxsuite-warm")
    if a and b:
        out.append(f"**handplan's QP solver.** Replayed on the test set, handplan's ProxSuiteSolver takes a median "
                   f"of {1e6 * a['median_runtime']:.0f} us a QP, {1e6 * b['median_runtime']:.0f} us without its "
                   f"polish step (an `np.linalg.lstsq` of the active set's KKT system, done on every QP)"
                   + (f"; ProxSuite alone, warm-started the same way, {1e6 * w['median_runtime']:.0f} us" if w else "")
                   + ". The polish is most of the QP's time. Rare fallbacks (a warm start that fails and runs to "
                   "the iteration cap, then cold, phase 1, DAQP, elastic) cost tens to hundreds of ms each "
                   "(table of paths below) and make the slow tail of the steps.")
    for method in ("slsqp", "ipopt"):
        d = [x for x in ss if x["run"] == "all" and x["method"] == method and x["form"] == "combined"]
        if d:
            d = d[0]
            out.append(f"**{method.upper()}**, warm-started from the previous step, needs a median of "
                       f"{d['median_iterations']:.0f} iterations ({_ms(d['median_time'])} ms) a step and succeeds "
                       f"on {d['success_rate']:.0f} % of the steps: it is "
                       f"{1 / d['speedup_of_handplan']:.3g}x *faster* than handplan's step on the median "
                       f"(the target asked handplan to be {TARGET_SLSQP if method == 'slsqp' else TARGET_IPOPT:g}x "
                       f"faster). An NLP iteration costs about {_ms(d['median_time'] / max(d['median_iterations'], 1))} "
                       f"ms (median time over median iterations) against {1e3 * np.median(sec):.3g} ms for one of "
                       "handplan's QPs, and a step takes "
                       + ("fewer" if d["median_iterations"] < np.median(qps) else "more")
                       + f" iterations ({d['median_iterations']:.0f}) than handplan solves QPs ({np.median(qps):.0f}).")
    lit = [x for x in ss if x["form"] in ("paper", "split") and x["run"] != "all"]
    if lit:
        cells = ", ".join(f"{x['method'].upper()}/{x['form']} {x['success_rate']:.0f} %" for x in lit)
        out.append("**The NLP's form matters.** Written as in the paper (complementarity and alignment as "
                   f"separate equations), the NLP is rarely solved: {cells} of the steps (the rows of an MPCC "
                   "are degenerate at every rolling or sliding point: SLSQP's subproblem is singular). The "
                   "`combined` form, one equivalent vector equation per contact, is what makes the NLP fast "
                   "and reliable here; it is a reformulation made for this benchmark, not the paper's.")
    hp = [x for x in ss if x["run"] == "all" and x["method"] == "handplan"]
    nl = [x for x in ss if x["run"] == "all" and x["method"] != "handplan"]
    if hp:
        better = sum(x.get("worse_than_handplan_steps", 0) for x in nl)
        out.append(f"**Objective.** handplan is worse than the best successful NLP answer by more than "
                   f"{TARGET_REL:g} on {hp[0]['worse_steps']} of {hp[0]['compared_steps']} steps (largest excess "
                   f"{_g(hp[0]['max_rel_excess'])}; see the diagnosis below). The other way round, an NLP solver "
                   f"that succeeded ended worse than handplan by more than {TARGET_REL:g} on {better} "
                   "solver-steps (a worse local optimum: the NLP keeps the modes it is warm-started with), which "
                   "is where exact mode selection pays.")
    return out


def _why(results) -> list[str]:
    """Measured reasons behind the step times."""
    out = []
    recs = results["records"]
    base = results["baseline"]
    for run, rec in recs.items():
        if run.startswith("contacts-"):
            continue
        qps = np.asarray(rec.qp_count)
        t = rec.t_step
        sec = [q.meta["handplan_seconds"] for q in rec.qps]
        per_qp = float(np.median(sec)) if sec else math.nan
        modes = [b["modes"] for b in rec.best]
        sliding = np.mean([any(m in (1, 4) for m in ms) for ms in modes]) if modes else math.nan
        out.append(f"`{run}`: median {np.median(qps):.0f} QPs a step (min {qps.min()}, max {qps.max()}), "
                   f"median {1e6 * per_qp:.0f} us per QP in handplan's ProxSuite solver (recorded steps), "
                   f"median step {_ms(np.median(t))} ms = {np.median(t) / base:.0f}x the one-QP all-rolling "
                   f"baseline ({_ms(base)} ms); {100 * sliding:.0f} % of steps end with a sliding contact.")
    return out


def markdown(results, figs: dict, figprefix: str) -> str:
    env, cfg = results["env"], results["config"]
    base = results["baseline"]
    L = []
    L.append("# handplan benchmarks\n")
    kind = "quick run (`--quick`)" if cfg.quick else "full run"
    cpu = env["cpu"]
    L.append(table(["", ""], [
        ["date (UTC)", env["date"]],
        ["run", f"{kind}, `python -m benchmarks` ({env['wall_seconds']:.0f} s)"],
        ["handplan", f"{env['versions'].get('handplan', '?')} at git {env.get('git') or '?'}"],
        ["CPU", f"{cpu.get('Model name', '?')}, {cpu.get('CPU(s)', cpu.get('logical_cpus'))} logical CPUs"
                + (f", {cpu['Hypervisor vendor']} guest" if cpu.get("Hypervisor vendor") else "")],
        ["load average (1, 5, 15 min)", f"start {env['load_average']}, end {env.get('load_average_end')}; this "
                                        f"process had {100 * env.get('cpu_share', float('nan')):.0f} % of a core "
                                        "over the run (other processes shared the machine: absolute times are "
                                        "inflated, ratios within the run are not)" if env.get('cpu_share', 1) < 0.9
                                        else f"start {env['load_average']}, end {env.get('load_average_end')}"],
        ["threads", "BLAS and OpenMP limited to 1 thread for every method (" + ", ".join(env["blas_threads_limited"]) + ")"],
        ["baseline", f"handplan, all contacts rolling (one QP a step), paper task, `min-joint-velocity`, "
                     f"{cfg.baseline_steps} steps: median step {_ms(env['baseline']['start'])} ms at the start, "
                     f"{_ms(env['baseline']['end'])} ms at the end. Times below are also given as multiples "
                     f"of the start value (x base)."],
    ]))
    L.append("")
    L.append("## Verdict on the targets\n")
    vrows, _ = _verdict(results)
    L.append(table(["target", "measured", ""], vrows))
    L.append("")
    for line in _why_summary(results):
        L.append(f"- {line}")
    L.append("")
    L.append("Per preset (measured):\n")
    for line in _why(results):
        L.append(f"- {line}")
    L.append("")

    # -- handplan vs NLP
    L.append("## handplan against the paper's NLP, on the same states\n")
    L.append("Every step of handplan's own run is also solved as the paper's Problem I (eqs. 24-33) by SLSQP "
             "(SciPy, analytic Jacobians) and IPOPT (CasADi, exact Hessian), each step warm-started from the "
             "NLP's previous solution (step 0 cold). Forms of the complementarity (32) and alignment (33): "
             "`combined` = one equivalent vector equation mu Fn v_t + |v_t| F_t = 0 (the form the solvers "
             "handle best, used for the targets); `paper` = delta |v_t| = 0 and F_t |v_t| + |F_t| v_t = 0 as "
             "written, with delta = mu Fn - |F_t| >= 0; `split` = smooth component-wise delta~ v_t = 0, "
             "F_t x v_t = 0, F_t . v_t <= 0 (delta~ = mu^2 Fn^2 - |F_t|^2). A step *succeeds* when the solver "
             f"converged and every violation is below {1e-6:g} (N, N m, m/s, N m/s). handplan's time is its "
             "whole step (StepState, QP data, mode selection; `solve_time` of the plan); the NLP's is the "
             "solver call only (its data built beforehand).\n")
    hdr = ["run", "method", "form", "steps", "success %", "median ms", "x base", "p90 ms", "NLP/handplan time",
           "max viol. (all steps): equil.", "cone", "compl.", "align.", "objective vs handplan"]
    trs = []
    for d in results["step_summary"]:
        if d["method"] == "handplan":
            obj = (f"worse than best NLP on {d['worse_steps']}/{d['compared_steps']} steps "
                   f"(max {_g(d['max_rel_excess'])})")
            speed = "1"
        else:
            obj = (f"NLP better on {d['better_than_handplan_steps']}, worse on {d['worse_than_handplan_steps']} "
                   f"of {d['compared_steps']} (range {_g(d['min_rel_excess'])} .. {_g(d['max_rel_excess'])})")
            speed = f"{d['speedup_of_handplan']:.3g}"
        trs.append([d["run"], d["method"], d["form"], d["steps"], f"{d['success_rate']:.0f}", _ms(d["median_time"]),
                    f"{d['median_time'] / base:.3g}", _ms(d["p90_time"]), speed, _g(d["max_viol_equilibrium"]),
                    _g(d["max_viol_cone"]), _g(d["max_viol_complementarity"]), _g(d["max_viol_alignment"]), obj])
    L.append(table(hdr, trs))
    L.append("")
    L.append("`NLP/handplan time`: the NLP's median time over handplan's median step time (> 1: handplan is "
             "faster). Objective columns compare steps where both succeeded, relative to handplan "
             f"(threshold {TARGET_REL:g}). Per-step rows: `steps.csv`.\n")
    if "steps" in figs:
        L.append(f"![time per step and objectives]({figprefix}{figs['steps']})\n")
    diag = results.get("diagnosis") or []
    if diag:
        L.append("### Where handplan's objective is worse than the NLP's\n")
        reach = sum(d["qp_reaches_nlp"] for d in diag)
        L.append(f"On {len(diag)} steps handplan's step is worse than the best NLP answer by more than "
                 f"{TARGET_REL:g}. For each, the NLP answer's mode assignment (a contact slides when its slip "
                 "exceeds 1e-7 m/s) and slip directions were given to handplan's own step QP "
                 f"(`StepQP.solve`): it reaches the NLP's objective (closes at least 99 % of the gap) on {reach} of them, "
                 "so on those "
                 "steps the two formulations agree and it is handplan's search over modes and slip directions "
                 "that missed the better step (the direction of a loaded sliding contact is searched locally, and "
                 "refined only while the assignment can still beat the best found).\n")
        groups = {}
        for d in diag:
            groups.setdefault((d["run"], d["handplan_modes"], d["nlp_modes"]), []).append(d)
        L.append(table(["run", "handplan's modes", "NLP's modes", "steps", "handplan's QP reaches the NLP",
                        "largest excess", "steps (first ones)"],
                       [[run, hm, nm, len(ds), sum(d["qp_reaches_nlp"] for d in ds),
                         _g(max(d["rel_excess"] for d in ds)), ", ".join(str(d["step"]) for d in ds[:8])
                         + (" ..." if len(ds) > 8 else "")] for (run, hm, nm), ds in sorted(groups.items())]))
        L.append("\nModes: R roll, S slide (loaded), U slide unloaded, one letter per contact. "
                 "Per-step rows: `diagnosis.csv`.\n")

    # -- scaling
    L.append("## Time per step against the number of contacts\n")
    L.append(f"Hands with 2 to 5 copies of the paper's finger around the paper's cylinder (`benchmarks/hands.py`), "
             f"the paper's task, `min-joint-velocity`, the first {cfg.scaling_steps} steps. At every step of the full-"
             "enumeration run the same prepared step also goes to a local-search selector "
             "(`ModeSelector(enumerate_max=0)`) and an all-rolling one (one QP), each with its own solver; "
             "times are Problem I (QP data + mode selection). The NLP (combined form, warm-started) is solved on "
             "the same states.\n")
    srs = []
    for d in results["scaling_summary"]:
        srs.append([d["contacts"], d["method"], d["steps"], _ms(d["median_time"]), f"{d['median_time'] / base:.3g}",
                    _ms(d["p90_time"]), f"{d['median_qps']:.0f}", d["solved_steps"],
                    f"{d['worse_than_enumeration_steps']} / {d['better_than_enumeration_steps']}",
                    _g(d["max_rel_excess"])])
    L.append(table(["contacts", "method", "steps", "median ms", "x base", "p90 ms", "QPs (NLP: iterations)",
                    "steps solved", "worse / better than enumeration (> 1e-3)", "max rel. excess"], srs))
    L.append("")
    if "scaling" in figs:
        L.append(f"![scaling]({figprefix}{figs['scaling']})\n")

    # -- QP solvers
    qp = results["qp"]
    nprob = len(qp["references"])
    nfeas = sum(1 for r in qp["references"] if r[1] == "feasible")
    L.append("## QP solvers on the step QPs (qpbenchmark's metrics)\n")
    L.append(f"Test set: {nprob} step QPs recorded from the runs above (every QP of steps "
             f"{', '.join(str(s) for s in cfg.qp_steps)} of each preset's 3-contact run, and of steps "
             f"{', '.join(str(s) for s in cfg.scaling_qp_steps)} of the "
             f"{' and '.join(str(k) for k in cfg.scaling_qp_contacts)}-contact runs), saved in `testset/` "
             f"(format: `benchmarks/record.py`). {nfeas} are feasible by the reference (Clarabel at 1e-12), "
             f"{nprob - nfeas} are not ({sum(1 for r in qp['references'] if r[1] == 'infeasible')} certified infeasible) "
             "and are left out of the tables. Metrics as qpbenchmark computes them: success rate; shifted "
             f"geometric means (shift {SHIFT:g}) of runtime, primal residual, dual residual, duality gap and "
             "cost error, a failure counted at the time limit or tolerance, divided by the best solver's "
             "(1.0 is the best). With a shift of 10 s and runtimes of microseconds the runtime mean is in "
             "effect an arithmetic mean; the median runtime is given beside it. Time limit "
             f"{1e3 * qpbench.TIME_LIMIT:g} ms a QP.\n")
    for setting in ("default", "high_accuracy"):
        tol = qpbench.TOLERANCES[setting]
        summ = qpbench.summarize(qp["rows"], setting)
        if not summ:
            continue
        summ.sort(key=lambda d: (-d["success_rate"], d["rel_runtime"]))
        L.append(f"### {setting.replace('_', ' ').capitalize()} settings\n")
        L.append(f"Tolerances: primal {tol.primal:g}, dual {tol.dual:g}, gap {tol.gap:g}, cost {tol.cost:g} "
                 f"(relative), runtime {1e3 * tol.runtime:g} ms.\n")
        L.append(table(["solver", "success %", "runtime (shm)", "median us", "x base", "primal (shm)", "dual (shm)",
                        "gap (shm)", "cost error (shm)"],
                       [[d["solver"], f"{d['success_rate']:.1f}", f"{d['rel_runtime']:.2f}",
                         f"{1e6 * d['median_runtime']:.0f}", f"{d['median_runtime'] / base:.2f}",
                         _g(d["rel_primal_residual"]), _g(d["rel_dual_residual"]), _g(d["rel_duality_gap"]),
                         _g(d["rel_cost_error"])] for d in summ]))
        L.append("")
    ks = sorted({r["contacts"] for r in qp["rows"]})
    if len(ks) > 1:
        L.append("Success rate [%] (default settings) and median runtime [us] by number of contacts:\n")
        solvers = sorted({r["solver"] for r in qp["rows"]})
        trs = []
        for s in solvers:
            cells = [s]
            for k in ks:
                d = [x for x in qpbench.summarize(qp["rows"], "default", group=("contacts", k)) if x["solver"] == s]
                cells.append(f"{d[0]['success_rate']:.0f} / {1e6 * d[0]['median_runtime']:.0f}" if d else "-")
            trs.append(cells)
        L.append(table(["solver"] + [f"{k} contacts" for k in ks], trs))
        L.append("")
    if qp["skipped"]:
        L.append("Left out: " + "; ".join(f"`{s}` ({why})" for s, why in sorted(qp["skipped"].items())) + ".\n")
    L.append("`proxsuite-cold`/`-warm`: ProxSuite dense called directly, cold, or warm-started as the planner "
             "does (one object per mode assignment, `update` + `WARM_START_WITH_PREVIOUS_RESULT`, in the order "
             "the planner solved them; across steps from the previous recorded step, which is the step before "
             "for the second step of each recorded pair). `handplan (in run)`: handplan's own ProxSuiteSolver "
             "(warm start and safeguards) timed inside the run; its success uses the primal residual and "
             "the cost only (multipliers exist only for accepted warm/cold ProxSuite solves). `handplan solver "
             "(replay)` is the same solver replayed on the test set in the recorded order, and `no polish` with "
             "`polish=False` (no NumPy re-solve of the active set's KKT system); same success rule. The other "
             "rows are qpsolvers backends, cold. Per-QP rows: `qp_results.csv`.\n")
    paths = {}
    for run, rec in results["records"].items():
        for q in rec.qps:
            paths.setdefault(q.meta["handplan_attempts"], []).append(q.meta["handplan_seconds"])
    if paths:
        total = sum(sum(v) for v in paths.values())
        L.append("handplan's solver in the run, by the path each QP took (recorded steps): warm = the warm start "
                 "was accepted; cold, phase1, daqp, elastic = its fallbacks (`handplan/qp.py`):\n")
        L.append(table(["path", "QPs", "median us", "share of the solver's time"],
                       [[k, len(v), f"{1e6 * np.median(v):.0f}", f"{100 * sum(v) / total:.1f} %"]
                        for k, v in sorted(paths.items(), key=lambda kv: -len(kv[1]))]))
        L.append("")
    if "qp" in figs:
        L.append(f"![QP runtimes]({figprefix}{figs['qp']})\n")
    if results.get("qp_extra"):
        qe = results["qp_extra"]
        L.append(f"### The committed test set (`benchmarks/data`, {len(qe['references'])} QPs), default settings\n")
        summ = qpbench.summarize(qe["rows"], "default")
        summ.sort(key=lambda d: (-d["success_rate"], d["rel_runtime"]))
        L.append(table(["solver", "success %", "runtime (shm)", "median us"],
                       [[d["solver"], f"{d['success_rate']:.1f}", f"{d['rel_runtime']:.2f}",
                         f"{1e6 * d['median_runtime']:.0f}"] for d in summ]))
        L.append("")

    # -- environment
    L.append("## Environment and settings\n")
    L.append(table(["library", "version"], [[k, v] for k, v in env["versions"].items()]))
    L.append("")
    L.append("CPU (lscpu): " + "; ".join(f"{k}: {v}" for k, v in cpu.items()) + "\n")
    L.append("Settings: handplan's defaults (ProxSuite dense, eps_abs 1e-10, 8 pyramid facets, enumeration up to 4 "
             "contacts); the paper's task of `handplan.paper` (mu 0.5, normal force 0-20 N, dt 5 ms); "
             f"{cfg.steps} steps per preset. NLP: SLSQP `ftol` 1e-10, at most 100 iterations; IPOPT `tol` 1e-8, at "
             f"most 500 iterations ({cfg.literal_ipopt_max_iter} for the literal forms), MUMPS, |v_t| smoothed by "
             "1e-6 cm/s; complementarity and alignment rows scaled by 100 (slips in cm/s), objective by "
             "1/max(1, max diag Q); the true friction cone (handplan's rolling contacts use the inscribed "
             "8-facet pyramid, its sliding contacts the true cone).\n")
    L.append("Files: `steps.csv`, `steps_summary.csv`, `scaling.csv`, `scaling_summary.csv`, `qp_results.csv`, "
             "`qp_summary.csv`, `qp_references.csv`, `environment.json`, `log.txt`, `figures/`, `testset/`.\n")
    return "\n".join(L)


def write_all(results, out: Path, docs=None):
    out = Path(out)
    write_csv(out / "steps.csv", results["step_rows"])
    write_csv(out / "steps_summary.csv", results["step_summary"])
    write_csv(out / "diagnosis.csv", results.get("diagnosis") or [])
    write_csv(out / "scaling.csv", results["scaling_rows"])
    write_csv(out / "scaling_summary.csv", results["scaling_summary"])
    write_csv(out / "qp_results.csv", results["qp"]["rows"])
    summ = []
    for setting in ("default", "high_accuracy"):
        for d in qpbench.summarize(results["qp"]["rows"], setting):
            summ.append({"settings": setting, **d})
    write_csv(out / "qp_summary.csv", summ)
    write_csv(out / "qp_references.csv", [{"problem": a, "status": b, "cost": c, "solver": d}
                                          for a, b, c, d in results["qp"]["references"]])
    figs = plots(results, out / "figures")
    (out / "report.md").write_text(markdown(results, figs, "figures/"))
    if docs:
        docs = Path(docs)
        root = Path(__file__).resolve().parents[1]
        figdir = Path(__file__).resolve().parent / "figures"
        figdir.mkdir(exist_ok=True)
        for name in figs.values():
            (figdir / name).write_bytes((out / "figures" / name).read_bytes())
        try:
            rel = Path(*([".."] * len(docs.resolve().parent.relative_to(root).parts))) / "benchmarks" / "figures"
            prefix = rel.as_posix() + "/"
        except ValueError:
            prefix = figdir.as_posix() + "/"
        docs.parent.mkdir(parents=True, exist_ok=True)
        docs.write_text(markdown(results, figs, prefix))
