"""CSV files, plots (matplotlib, Agg) and the Markdown report of a benchmark run."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from . import qpbench
from . import steps as S
from .metrics import SHIFT
from .record import key_kind

# issue 12's targets (ratios and times measured in the same run)
TARGET_STEP = 1.0e-3  # general-mode step, median, every preset
TARGET_P90 = 3.0e-3  # and its 90th percentile
TARGET_TAIL = 20.0  # no step over this multiple of the median
TARGET_SLSQP = 3.0  # x faster than warm SLSQP, median over median, every preset
TARGET_IPOPT = 3.0  # x faster than warm IPOPT
TARGET_REL = 1e-6  # objective excess over the exact reference and over the best NLP answer (relative)
EXACT_TOL = S.EXACT_TOL  # the NLP answers the objectives are compared with meet every constraint to this
FEASIBILITY_TOL = S.FEASIBILITY_TOL  # a step succeeds when every violation is below this
TARGET_ROLLING = 0.3e-3  # rolling and pure-rolling step, median
TARGET_CONTACTS = 5.0  # 5-contact step over the 3-contact step

PATHS = ("shortcut", "proxsuite", "dual", "daqp", "nearest", "certificate", "phase1", "failed")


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
            ax.set_ylabel("time [ms] (--: 1 ms target)")
            ax.set_title(f"{run}: time per step (x: failed)", fontsize=9)
            bx.axhline(0.0, color="k", lw=0.6)
            bx.set_yscale("symlog", linthresh=1e-6)
            bx.set_ylabel("(J_nlp - J_handplan)/|J_handplan|")
            bx.set_title(f"{run}: NLP objective (answers exact to {EXACT_TOL:g}) relative to handplan "
                         "(>0: handplan better)", fontsize=9)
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
        for method in dict.fromkeys(r["method"] for r in srows):
            rs = [r for r in srows if r["method"] == method]
            ax.semilogy([r["contacts"] for r in rs], [1e3 * r["median_time"] for r in rs], "o-", label=method)
        ax.axhline(1e3 * TARGET_STEP, color="k", lw=0.8, ls="--", label=f"{1e3 * TARGET_STEP:g} ms target (3 contacts)")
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
def _get(ss, run, method, form="combined"):
    for d in ss:
        if d["run"] == run and d["method"] == method and (method == "handplan" or d["form"] == form):
            return d
    return None


def _mark(ok) -> str:
    return "-" if ok is None else "met" if ok else "**MISSED**"


def _general_times(results) -> dict:
    """Per preset: handplan's general-mode step times [s]."""
    return {k: r.t_step for k, r in results["records"].items() if not k.startswith("contacts-")}


def _verdict(results) -> list:
    ss = results["step_summary"]
    rows = []
    times = _general_times(results)
    runs = list(times)
    if runs:
        med = {r: float(np.median(t)) if len(t) else math.nan for r, t in times.items()}
        p90 = {r: float(np.percentile(t, 90)) if len(t) else math.nan for r, t in times.items()}
        tail = {r: float(np.max(t) / np.median(t)) if len(t) else math.nan for r, t in times.items()}
        rows.append([f"general-mode step (state, data, mode selection), median <= {_ms(TARGET_STEP)} ms on every "
                     "preset",
                     ", ".join(f"{r} {_ms(med[r])} ms" for r in runs),
                     _mark(all(v <= TARGET_STEP for v in med.values()))])
        rows.append([f"p90 <= {_ms(TARGET_P90)} ms on every preset", ", ".join(f"{r} {_ms(p90[r])} ms" for r in runs),
                     _mark(all(v <= TARGET_P90 for v in p90.values()))])
        rows.append([f"no step over {TARGET_TAIL:g}x the median (slowest step / median)",
                     ", ".join(f"{r} {tail[r]:.3g}x" for r in runs),
                     _mark(all(v <= TARGET_TAIL for v in tail.values()))])
    for method, target in (("ipopt", TARGET_IPOPT), ("slsqp", TARGET_SLSQP)):
        per = [(r, _get(ss, r, method)) for r in runs]
        per = [(r, d) for r, d in per if d is not None]
        if not per:
            continue
        rows.append([f">= {target:g}x faster than warm-started {method.upper()} (its median over handplan's, same "
                     "states, every preset)",
                     ", ".join(f"{r} {_g(d['speedup_of_handplan'], '.3g')}x" for r, d in per),
                     _mark(all(d["speedup_of_handplan"] >= target for _, d in per))])
    rs = results.get("reference_summary") or []
    ref_all = [d for d in rs if d["run"] == "all"] or rs[-1:]
    if ref_all:
        d = ref_all[0]
        per = ", ".join(f"{x['run']} {x['worse_steps']}/{x['compared']}" for x in rs if x["run"] != "all")
        rows.append([f"objective no worse than the slow exact reference by > {TARGET_REL:g} (relative) on any step "
                     f"(every {results['config'].reference_every}th step)",
                     f"worse on {d['worse_steps']} of {d['compared']} steps ({per}); largest excess "
                     f"{_g(d['max_rel_excess'])}", _mark(d["worse_steps"] == 0)])
    else:
        rows.append(["objective no worse than the slow exact reference", "not run", "-"])
    hp_all = _get(ss, "all", "handplan")
    if hp_all:
        per = ", ".join(f"{r} {_get(ss, r, 'handplan')['worse_steps']}" for r in runs if _get(ss, r, "handplan"))
        rows.append([f"objective no worse than the best NLP answer by > {TARGET_REL:g} (relative); answers that "
                     f"meet every constraint to {EXACT_TOL:g}, the tolerance handplan is held to (its steps that "
                     f"meet it: {hp_all.get('exact_rate', math.nan):.0f} %)",
                     f"worse on {hp_all['worse_steps']} of {hp_all['compared_steps']} steps ({per}; by > 1e-3 on "
                     f"{hp_all.get('worse_steps_coarse', '-')}); largest excess {_g(hp_all['max_rel_excess'])}. "
                     f"Against all the answers that succeeded (to {FEASIBILITY_TOL:g}): worse on "
                     f"{hp_all.get('worse_steps_loose', '-')} of {hp_all.get('compared_steps_loose', '-')} (largest "
                     f"{_g(hp_all.get('max_rel_excess_loose', math.nan))}; what their violations buy: diagnosis in "
                     "the NLP section)",
                     _mark(hp_all["worse_steps"] == 0)])
    mr = results.get("mode_runs") or []
    if mr:
        ok = all(d["steps"] > 0 and not d["stopped"] and d["median_time"] <= TARGET_ROLLING for d in mr)
        cells = []
        for d in mr:
            cell = f"{d['run']}/{d['modes']} {_ms(d['median_time'])}"
            if d["stopped"]:
                cell += f" (stopped after {d['steps']} steps)"
            cells.append(cell)
        rows.append([f"rolling and pure-rolling step, median <= {_ms(TARGET_ROLLING)} ms", "; ".join(cells) + " ms",
                     _mark(ok)])
    sc = {(d["contacts"], d["method"]): d for d in results.get("scaling_summary") or []}
    if (3, "full enumeration") in sc and (5, "full enumeration") in sc:
        t3 = sc[(3, "full enumeration")]["median_time"]
        em = results["env"].get("core", {}).get("enumerate_max", 5)
        full = sc[(5, "full enumeration")]["median_time"] / t3
        tag_full = f" (the default: enumerate_max = {em})" if em >= 5 else ""
        tag_local = f" (the default beyond enumerate_max = {em})" if em < 5 else ""
        cells = [f"full enumeration{tag_full} {full:.3g}x "
                 f"({_ms(sc[(5, 'full enumeration')]['median_time'])} against {_ms(t3)} ms)"]
        default = full  # the ratio of the method the planner uses by default on five contacts
        if (5, "local search") in sc:
            local = sc[(5, "local search")]["median_time"] / t3
            cells.append(f"local search{tag_local} "
                         f"{local:.3g}x ({_ms(sc[(5, 'local search')]['median_time'])} ms)")
            default = full if em >= 5 else local
        rows.append([f"5 contacts at most {TARGET_CONTACTS:g}x the 3-contact step (medians, first "
                     f"{results['config'].scaling_steps} steps, against 3-contact full enumeration; the verdict on "
                     f"the default method)", "; ".join(cells), _mark(default <= TARGET_CONTACTS)])
    return rows


def _path_counts(results) -> dict:
    """Per general run: ``selector.split.stats`` over the run (part QPs by path, every step)."""
    return {k: r.paths for k, r in results["records"].items() if not k.startswith("contacts-") and r.paths}


def _parts_per_step(rec) -> np.ndarray:
    return np.asarray(rec.part_counts, dtype=float)


def _why_summary(results) -> list[str]:
    """The reasons behind the verdict, from the measurements."""
    out = []
    ss = results["step_summary"]
    base = results["baseline"]
    recs = [r for k, r in results["records"].items() if not k.startswith("contacts-")]
    if not recs:
        return out
    parts = np.concatenate([_parts_per_step(r) for r in recs])
    assigns = np.concatenate([np.asarray(r.qp_count) for r in recs])
    t = np.concatenate([r.t_step for r in recs])
    part_sec = [q.meta["handplan_seconds"] for r in recs for q in r.qps if key_kind(q.meta["key"]) != "joint"]
    split_share = np.mean(np.concatenate([np.asarray(r.split_steps, dtype=float) for r in recs])) if recs else math.nan
    per_part = float(np.median(part_sec)) if part_sec else math.nan
    out.append(f"**Step time.** A general-mode step evaluates a median of {np.median(assigns):.0f} mode assignments "
               f"(all-rolling, the relaxed bound of each sliding set, the unloaded and loaded variants and the "
               f"slip-direction scan and Newton steps of loaded contacts) and solves a median of "
               f"{np.median(parts):.0f} part QPs for them (a kinematic and a force QP each, minus the parts the core "
               f"takes from its per-step cache); one part QP takes a median of {1e6 * per_part:.0f} us in the run "
               f"(recorded steps, every path), and the all-rolling baseline step (one assignment) "
               f"{_ms(base)} ms. The median general step, {_ms(np.median(t))} ms, is "
               f"{np.median(t) / TARGET_STEP:.3g}x the {_ms(TARGET_STEP)} ms target. "
               f"{100 * split_share:.0f} % of the steps went through the split step (the rest, the joint QP of "
               "coupled user terms). The QP test set is recorded in a second, untimed run of each preset (the "
               "recording hook builds each part's solver-neutral QP and makes its steps take the Python search, "
               "which the compiled one does not call), so the timed runs carry no recording cost; the per-part "
               "times come from that recording run. The runs follow a warm-up of "
               "three general and three rolling steps in the same process: the first call of each compiled kernel "
               "in a process loads it from Numba's disk cache (about 0.1 s in all, once; the force part's own "
               "kernel, which rolling steps call every step and general steps rarely, about 50 ms), which is not "
               "a step's cost; and before each "
               "timed run (handplan's and the NLP solvers') the objects the benchmark holds are moved out of the "
               "garbage collector's reach (`gc.freeze()`: its full passes over them were ~50 ms pauses inside a "
               "step).")
    pc = _path_counts(results)
    if pc:
        tot = {p: sum(d.get(p, 0) for d in pc.values()) for p in PATHS}
        n = sum(tot.values())
        if n:
            cells = ", ".join(f"{p} {100 * tot[p] / n:.1f} %" for p in PATHS if tot[p])
            out.append(f"**Paths.** Of the {n} part QPs the core solved in the general runs (every step), "
                       f"{cells} (table below). `certificate` and `phase1` decide infeasible parts; `failed` parts "
                       "are neither solved nor certified, and their assignment is dropped.")
    for method in ("ipopt", "slsqp"):
        d = _get(ss, "all", method)
        if d:
            sp = d["speedup_of_handplan"]
            rel = (f"takes {sp:.3g}x the time of handplan's step" if sp >= 1 else
                   f"is {1 / sp:.3g}x *faster* than handplan's step")
            target = TARGET_SLSQP if method == "slsqp" else TARGET_IPOPT
            out.append(f"**{method.upper()}**, warm-started from the previous step, needs a median of "
                       f"{d['median_iterations']:.0f} iterations ({_ms(d['median_time'])} ms) a step and succeeds "
                       f"on {d['success_rate']:.0f} % of the steps: on the median over all presets it {rel} "
                       f"(the target asks handplan to be {target:g}x faster; per preset in the verdict).")
    lit = [x for x in ss if x["form"] in ("paper", "split") and x["run"] != "all"]
    if lit:
        cells = ", ".join(f"{x['method'].upper()}/{x['form']} {x['success_rate']:.0f} %" for x in lit)
        lit_runs = list(dict.fromkeys(x["run"] for x in lit))
        comb = [x for x in ss if x["form"] == "combined" and x["run"] in lit_runs]
        against = ", ".join(f"{x['method'].upper()}/combined {x['success_rate']:.0f} %" for x in comb)
        where = f" of `{lit_runs[0]}`" if len(lit_runs) == 1 else ""
        out.append("**The NLP's form matters.** Written with complementarity and alignment as separate "
                   "equations (`paper`, as in the paper, and its smooth `split`), the NLP is solved on "
                   f"{cells} of the steps{where}" + (f", against {against} in the combined form" if against else "")
                   + " (the rows of an MPCC "
                   "are degenerate at every rolling or sliding point: SLSQP's subproblem is singular). The "
                   "`combined` form, one equivalent vector equation per contact, is what makes the NLP fast "
                   "and reliable here; it is a reformulation made for this benchmark, not the paper's.")
    rs = [d for d in results.get("reference_summary") or [] if d["run"] == "all"] or \
        (results.get("reference_summary") or [])[-1:]
    if rs:
        d = rs[0]
        out.append(f"**Against the exact reference.** On {d['compared']} sampled steps, handplan's step is worse "
                   f"than the reference by more than {TARGET_REL:g} on {d['worse_steps']} (largest excess "
                   f"{_g(d['max_rel_excess'])}); the reference is worse than handplan by more than {TARGET_REL:g} on "
                   f"{d['reference_worse_steps']}"
                   + (" (where its grid and refinement fall short of handplan's search, or handplan's tie-break "
                      "took the other side of a tie)." if d["reference_worse_steps"] else "."))
    hp = _get(ss, "all", "handplan")
    nl = [x for x in ss if x["run"] == "all" and x["method"] != "handplan"]
    if hp:
        better = sum(x.get("worse_than_handplan_steps", 0) for x in nl)
        out.append(f"**Against the NLP.** handplan is worse than the best NLP answer that meets every constraint to "
                   f"{EXACT_TOL:g} by more than {TARGET_REL:g} on {hp['worse_steps']} of {hp['compared_steps']} steps "
                   f"(by more than 1e-3 on {hp.get('worse_steps_coarse', '-')}; largest excess "
                   f"{_g(hp['max_rel_excess'])}), and worse than the best of all the answers that succeeded (to "
                   f"{FEASIBILITY_TOL:g}) on {hp.get('worse_steps_loose', '-')} of "
                   f"{hp.get('compared_steps_loose', '-')} (largest excess "
                   f"{_g(hp.get('max_rel_excess_loose', math.nan))}; see the diagnosis below). The other way round, "
                   f"an NLP solver's exact answer was worse than handplan by more than {TARGET_REL:g} on {better} "
                   "solver-steps (a worse local optimum: the NLP keeps the modes it is warm-started with), which is "
                   "where exact mode selection pays.")
    return out


def _why(results) -> list[str]:
    """Per preset: what a step does and costs."""
    out = []
    base = results["baseline"]
    for run, rec in results["records"].items():
        if run.startswith("contacts-"):
            continue
        parts = _parts_per_step(rec)
        assigns = np.asarray(rec.qp_count)
        t = rec.t_step
        if not len(t):
            out.append(f"`{run}`: no step planned ({rec.result.stopped['message'] if rec.result.stopped else '?'})")
            continue
        sec = [q.meta["handplan_seconds"] for q in rec.qps]
        per_qp = float(np.median(sec)) if sec else math.nan
        modes = [b["modes"] for b in rec.best]
        sliding = np.mean([any(m in (1, 4) for m in ms) for ms in modes]) if modes else math.nan
        stop = f" STOPPED after {rec.n_steps} steps: {rec.result.stopped['message']}" if rec.result.stopped else ""
        out.append(f"`{run}`: median {np.median(assigns):.0f} assignments (min {assigns.min()}, max {assigns.max()}) "
                   f"and {np.median(parts):.0f} part QPs (min {parts.min():.0f}, max {parts.max():.0f}) a step, "
                   f"median {1e6 * per_qp:.0f} us per part QP (recorded steps), median step {_ms(np.median(t))} ms "
                   f"(p90 {_ms(np.percentile(t, 90))}, slowest {_ms(np.max(t))}) = {np.median(t) / base:.3g}x the "
                   f"all-rolling baseline ({_ms(base)} ms); {100 * sliding:.0f} % of steps end with a sliding "
                   f"contact; the whole run took {_ms(rec.wall / max(rec.n_steps, 1))} ms a step (the step, then "
                   f"Problem II's contact update and the result's recording, and the benchmark's wrappers).{stop}")
    return out


def _paths_section(results) -> list[str]:
    L = []
    pc = _path_counts(results)
    if not pc:
        return L
    L.append("## The step core's paths\n")
    L.append("Which path solved each part QP of the split step (`handplan/step/split.py`): `shortcut` = the "
             "verified active-set solve (`handplan/step/active_set.py`, the force QP on the pyramids' faces in "
             "`handplan/step/force_qp.py`) from the part's last working set; `proxsuite` = ProxSuite warm-started per "
             "part and assignment (kinematic parts only), its working set then verified; `dual` = the dual "
             "active-set method of Goldfarb and Idnani on the equilibrium's null space (compiled: "
             "`handplan/step/_kernels.py`, `_force_dual`), for a force part the faces do not decide: solved with "
             "its KKT conditions checked, or infeasible by a checked dual ray; `daqp` = DAQP, "
             "verified the same way; `certificate` = infeasible by a Farkas vector (non-negative least squares "
             "on the equilibrium, cached per assignment and re-checked first; for a force part that the shortcut "
             "did not verify, tried before DAQP) or by the force floor of an unloaded contact; `phase1` = "
             "infeasible by the phase-1 least-squares QP; `failed` = none of them. A kinematic part falls back "
             "to ProxSuite, DAQP, then phase 1; a force part to a certificate, the dual method, DAQP, then phase 1; "
             "the hook "
             "records the path that decided each part. Counts from "
             "`selector.split.stats` over every step of each general-mode run (parts taken from the core's "
             "per-step cache are not counted):\n")
    runs = list(pc)
    trs = []
    for p in PATHS:
        tot = sum(pc[r].get(p, 0) for r in runs)
        trs.append([p] + [f"{100 * pc[r].get(p, 0) / max(sum(pc[r].values()), 1):.1f} %" for r in runs]
                   + [tot, f"{100 * tot / max(sum(sum(d.values()) for d in pc.values()), 1):.1f} %"])
    trs.append(["all"] + [str(sum(pc[r].values())) for r in runs] + [sum(sum(d.values()) for d in pc.values()),
                                                                      "100 %"])
    L.append(table(["path"] + runs + ["part QPs (all runs)", "share"], trs))
    L.append("")
    mr = [d for d in results.get("mode_runs") or [] if d.get("paths")]
    if mr:
        cells = []
        for d in mr:
            n = sum(d["paths"].values())
            listed = ", ".join(f"{p} {d['paths'][p]} ({100 * d['paths'][p] / n:.1f} %)"
                               for p in PATHS if d["paths"].get(p)) if n else "none"
            cells.append(f"{d['run']}/{d['modes']}: " + listed)
        L.append("Rolling modes (one assignment a step), part QPs by path: " + "; ".join(cells) + ".\n")
    # recorded steps: by kind, path and status, with times
    groups = {}
    for rec in results["records"].values():
        for q in rec.qps:
            kind = key_kind(q.meta["key"])
            groups.setdefault((kind, q.meta["handplan_attempts"], q.meta["handplan_status"]), []).append(
                q.meta["handplan_seconds"])
    if groups:
        total = sum(sum(v) for v in groups.values())
        L.append("On the recorded steps (the QP test set below), with the time of each path in the run:\n")
        L.append(table(["part", "path", "status", "QPs", "share", "median us", "share of the part QPs' time"],
                       [[k[0], k[1], k[2], len(v), f"{100 * len(v) / sum(len(x) for x in groups.values()):.1f} %",
                         f"{1e6 * np.median(v):.0f}", f"{100 * sum(v) / total:.1f} %"]
                        for k, v in sorted(groups.items(), key=lambda kv: -len(kv[1]))]))
        L.append("")
    return L


def _reference_section(results) -> list[str]:
    L = []
    rs = results.get("reference_summary") or []
    if not rs:
        return L
    cfg = results["config"]
    L.append("## handplan against a slow exact reference\n")
    L.append(f"On every {cfg.reference_every}th step of each preset's run, `benchmarks/reference.py` evaluates, with a "
             "fresh split step (no working set, warm start or certificate from earlier steps), every roll/slide "
             "assignment and every unloaded/loaded variant of each sliding set, with no pruning; the loaded "
             f"contacts' slip directions by a dense scan: {cfg.reference_scan} angles for one loaded contact; for two "
             f"loaded contacts, where the equilibrium holds only on a curve of the two angles, {cfg.reference_scan} "
             "first angles with the second on the curve in closed form (both branches); Gauss-Newton from a grid "
             "of starts where it holds at isolated points (three loaded contacts) or, by rank, nowhere; then the "
             "best local minima refined by a shrinking pattern search (to about 1e-7 rad). A point where the core "
             "fails is decided by Clarabel at 1e-12 on the failed part QP instead. handplan's step is *worse* when "
             f"its objective exceeds the reference's by more than {TARGET_REL:g} relative.\n")
    L.append(table(["run", "steps", "handplan worse (> 1e-6)", "largest excess", "reference worse (> 1e-6)",
                    "smallest excess", "core failures (decided by Clarabel: feasible)", "evaluations / step",
                    "s / step"],
                   [[d["run"], d["compared"], d["worse_steps"], _g(d["max_rel_excess"]), d["reference_worse_steps"],
                     _g(d["min_rel_excess"]), f"{d['failed_evaluations']} ({d['rescued_evaluations']})",
                     f"{d['median_evaluations']:.0f}", f"{d['median_seconds']:.2g}"] for d in rs]))
    L.append("")
    rows = results.get("reference_rows") or []
    worse = [r for r in rows if r["worse"]]
    if worse:
        L.append("Steps where handplan is worse than the reference:\n")
        L.append(table(["run", "step", "handplan's modes", "objective", "reference's modes", "objective", "excess"],
                       [[r["run"], r["step"], r["handplan_modes"], f"{r['handplan_objective']:.10g}",
                         r["reference_modes"], f"{r['reference_objective']:.10g}", _g(r["rel_excess"])]
                        for r in worse[:30]]))
        L.append("" if len(worse) <= 30 else f"\n... and {len(worse) - 30} more (`reference.csv`).")
        L.append("")
    L.append("Modes: R roll, S slide (loaded), U slide unloaded, one letter per contact. Per-step rows: "
             "`reference.csv`.\n")
    return L


def _modes_section(results) -> list[str]:
    mr = results.get("mode_runs") or []
    if not mr:
        return []
    base = results["baseline"]
    L = ["## Rolling and pure-rolling modes\n",
         "The same task and presets with every contact rolling (`--modes rolling`, spin free) or purely rolling "
         "(`pure-rolling`, no spin): one assignment a step, a kinematic and a force QP.\n"]
    L.append(table(["run", "modes", "steps", "median ms", "x base", "p90 ms", "slowest ms", "stopped"],
                   [[d["run"], d["modes"], d["steps"], _ms(d["median_time"]), _g(d["median_time"] / base, ".3g"),
                     _ms(d["p90_time"]), _ms(d["max_time"]), d["stopped"][:160] or "-"] for d in mr]))
    L.append("")
    return L


def _diagnosis_cases(reach: int, n: int, exact: bool) -> str:
    """What the diagnosis of handplan's worse steps shows, as the counts have it (``exact``: against answers
    that meet every constraint to EXACT_TOL, which leaves the pyramid as the formulations' difference)."""
    search = "handplan's search over modes and slip directions missed the better step"
    if exact:
        other = ("the NLP's answer, exact to the tolerance, is one handplan's step does not allow: a rolling "
                 "contact's force between the inscribed 8-facet pyramid and the true cone, which the NLP uses.")
    else:
        other = ("the NLP's answer is one handplan's step does not allow: it meets the constraints only within "
                 "the NLP's tolerance (the violation columns).")
    if reach == 0:
        return ("So on none of them did handplan's search over modes and slip directions miss a step its "
                "formulation allows; on each " + other)
    if reach == n:
        return f"On all of them the two formulations agree and {search}."
    return f"On those steps the two formulations agree and {search}; on the others {other}"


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
        ["threads", "BLAS and OpenMP limited to 1 thread for every method ("
         + ", ".join(env["blas_threads_limited"]) + ")"],
        ["baseline", f"handplan, all contacts rolling (one assignment a step: a kinematic and a force QP), paper "
                     f"task, `min-joint-velocity`, "
                     f"{cfg.baseline_steps} steps: median step {_ms(env['baseline']['start'])} ms at the start, "
                     f"{_ms(env['baseline']['end'])} ms at the end. Times below are also given as multiples "
                     f"of the start value (x base)."],
    ]))
    L.append("")
    L.append("## Verdict on the targets\n")
    L.append("The targets of issue 12 (the step core), measured in this run: times as medians over each preset's "
             "run, ratios over the same states.\n")
    vrows = _verdict(results)
    L.append(table(["target", "measured", ""], vrows))
    L.append("")
    for line in _why_summary(results):
        L.append(f"- {line}")
    L.append("")
    L.append("Per preset (measured):\n")
    for line in _why(results):
        L.append(f"- {line}")
    L.append("")
    L += _paths_section(results)
    L += _reference_section(results)
    L += _modes_section(results)

    # -- handplan vs NLP
    L.append("## handplan against the paper's NLP, on the same states\n")
    L.append("Every step of handplan's own run is also solved as the paper's Problem I (eqs. 24-33) by SLSQP "
             "(SciPy, analytic Jacobians) and IPOPT (CasADi, exact Hessian), each step warm-started from the "
             "NLP's previous solution (step 0 cold). Forms of the complementarity (32) and alignment (33): "
             "`combined` = one equivalent vector equation mu Fn v_t + |v_t| F_t = 0 (the form the solvers "
             "handle best, used for the targets); `paper` = delta |v_t| = 0 and F_t |v_t| + |F_t| v_t = 0 as "
             "written, with delta = mu Fn - |F_t| >= 0; `split` = smooth component-wise delta~ v_t = 0, "
             "F_t x v_t = 0, F_t . v_t <= 0 (delta~ = mu^2 Fn^2 - |F_t|^2). IPOPT smooths |v_t| as "
             "sqrt(|v_t|^2 + eps^2) in the `combined` and `paper` forms, eps = 1e-6 in its scaled units "
             "(1e-8 m/s). A step *succeeds* when the solver "
             f"converged and every violation is below {FEASIBILITY_TOL:g} (N, N m, m/s, N m/s). handplan's time is "
             "its whole step (StepState, QP data, mode selection; `solve_time` of the plan); the NLP's is the "
             "solver call only (its data built beforehand).\n\n"
             f"Objectives are compared between answers that meet every constraint to {EXACT_TOL:g} (`exact %`; "
             "handplan is held to the same tolerance, a step of its own that missed it would count as worse): "
             f"at the NLP's own tolerance an answer can buy more than {TARGET_REL:g} of the objective with its "
             "violations (diagnosis below). Each IPOPT answer of a smoothed form that succeeded is also solved "
             f"again from itself with eps = {S.REFINE_EPS:g} (1e-11 m/s), and the better of the two that meet "
             f"{EXACT_TOL:g} is compared (`again`: the steps where that is the second answer). That second solve "
             "is not timed (the times are the first solve's; the second solves' total is in the text below the "
             "table), and it is a solve of its own: it may also reach a better optimum. SLSQP solves the rows "
             "unsmoothed. The violation columns are those of the first (timed) answers.\n")
    hdr = ["run", "method", "form", "steps", "success %", "exact %", "again", "median ms", "x base", "p90 ms",
           "NLP/handplan time", "max viol. (all steps): equil.", "cone", "compl.", "align.", "objective vs handplan"]
    trs = []
    for d in results["step_summary"]:
        if d["method"] == "handplan":
            obj = (f"worse than best NLP on {d['worse_steps']}/{d['compared_steps']} steps "
                   f"(max {_g(d['max_rel_excess'])}); all answers that succeeded: worse on "
                   f"{d.get('worse_steps_loose', '-')}/{d.get('compared_steps_loose', '-')} "
                   f"(max {_g(d.get('max_rel_excess_loose', math.nan))})")
            speed = "1"
        else:
            obj = (f"NLP better on {d['better_than_handplan_steps']}, worse on {d['worse_than_handplan_steps']} "
                   f"of {d['compared_steps']} (range {_g(d['min_rel_excess'])} .. {_g(d['max_rel_excess'])}); "
                   f"all answers that succeeded: better on "
                   f"{d.get('better_than_handplan_steps_loose', '-')} of {d.get('compared_steps_loose', '-')}")
            speed = f"{d['speedup_of_handplan']:.3g}"
        trs.append([d["run"], d["method"], d["form"], d["steps"], f"{d['success_rate']:.0f}",
                    f"{d.get('exact_rate', math.nan):.0f}",
                    d.get("refined_steps", "-") if d["method"] == "ipopt" else "-", _ms(d["median_time"]),
                    f"{d['median_time'] / base:.3g}", _ms(d["p90_time"]), speed, _g(d["max_viol_equilibrium"]),
                    _g(d["max_viol_cone"]), _g(d["max_viol_complementarity"]), _g(d["max_viol_alignment"]), obj])
    L.append(table(hdr, trs))
    L.append("")
    L.append("`NLP/handplan time`: the NLP's median time over handplan's median step time (> 1: handplan is "
             "faster). Objective columns compare steps where both have an exact answer, relative to handplan "
             f"(threshold {TARGET_REL:g}). Per-step rows: `steps.csv`.\n")
    again = [d for d in results["step_summary"] if d["run"] == "all" and d["method"] == "ipopt"]
    if again:
        L.append(f"IPOPT's second solves (eps = {S.REFINE_EPS:g}, untimed) took "
                 f"{sum(d.get('refine_seconds', 0.0) for d in again):.1f} s in all, against "
                 f"{sum(d['total_time'] for d in again):.1f} s for its timed solves.\n")
    if "steps" in figs:
        L.append(f"![time per step and objectives]({figprefix}{figs['steps']})\n")
    diag = results.get("diagnosis") or []
    if diag:
        L.append("### Where handplan's objective is worse than the NLP's\n")
        own = [d for d in diag if d["against"] == "handplan"]
        if own:
            L.append(f"On {len(own)} steps handplan's own answer misses {EXACT_TOL:g} (counted as worse): steps "
                     + ", ".join(f"{d['run']} {d['step']}" for d in own[:8]) + (" ..." if len(own) > 8 else "")
                     + "; largest violations: "
                     + ", ".join(f"{key} {_g(max(d['handplan_viol_' + key] for d in own))}"
                                 for key in ("equilibrium", "cone", "complementarity", "alignment", "limits"))
                     + ".\n")
        for against in ("exact", "loose"):
            ds_all = [d for d in diag if d["against"] == against]
            if not ds_all:
                continue
            reach = sum(d["qp_reaches_nlp"] for d in ds_all)
            if against == "exact":
                L.append(f"On {len(ds_all)} steps handplan's step is worse by more than {TARGET_REL:g} than the best "
                         f"NLP answer that meets every constraint to {EXACT_TOL:g}. For each, the NLP answer's mode "
                         "assignment (a contact slides when its slip exceeds 1e-7 m/s) and slip directions were given "
                         "to handplan's own step (`SplitStep.solve` on a fresh split step): it reaches the NLP's "
                         f"objective (closes at least 99 % of the gap) on {reach} of them. "
                         f"{_diagnosis_cases(reach, len(ds_all), exact=True)}\n")
            else:
                ex = [d["exact_excess"] for d in ds_all if np.isfinite(d["exact_excess"])]
                L.append(f"On {len(ds_all)} steps handplan's step is worse by more than {TARGET_REL:g} than the best "
                         f"of all the NLP answers that succeeded (to {FEASIBILITY_TOL:g}), but not than the best "
                         f"that meets {EXACT_TOL:g}: its largest excess over that one on these steps is "
                         f"{_g(max(ex)) if ex else '-'} (no exact answer on {len(ds_all) - len(ex)}). The violation "
                         "columns say what the better answer buys its objective with: a contact whose force is "
                         "inside the cone but that slips (IPOPT's smoothing of |v_t| lets a rolling contact slip by "
                         "about eps), or a force outside the cone. Given the answer's mode assignment (a contact "
                         "slides when its slip exceeds 1e-7 m/s) and slip directions, handplan's own step "
                         f"(`SplitStep.solve` on a fresh split step) reaches its objective on {reach} of them. "
                         f"{_diagnosis_cases(reach, len(ds_all), exact=False)}\n")
            groups = {}
            for d in ds_all:
                groups.setdefault((d["run"], d["handplan_modes"], d["nlp_modes"]), []).append(d)

            def top(ds, key):
                vals = [d[key] for d in ds if not np.isnan(d[key])]
                return _g(max(vals)) if vals else "-"

            L.append(table(["run", "handplan's modes", "NLP's modes", "steps", "handplan's step reaches the NLP",
                            "largest excess", "against the exact answers", "NLP's cone violation [N]",
                            "complementarity [N m/s]", "slip inside the cone [m/s]", "steps (first ones)"],
                           [[run, hm, nm, len(ds), sum(d["qp_reaches_nlp"] for d in ds), top(ds, "rel_excess"),
                             top(ds, "exact_excess"), top(ds, "nlp_viol_cone"), top(ds, "nlp_viol_complementarity"),
                             top(ds, "nlp_inside_slip"),
                             ", ".join(str(d["step"]) for d in ds[:8]) + (" ..." if len(ds) > 8 else "")]
                            for (run, hm, nm), ds in sorted(groups.items())]))
            L.append("")
        L.append("Modes: R roll, S slide (loaded), U slide unloaded, one letter per contact. Largest values over the "
                 "group's steps; `slip inside the cone` is the largest slip of a contact whose force is inside the "
                 f"cone by more than {EXACT_TOL:g} N (such a contact should roll). Per-step rows: "
                 "`diagnosis.csv`.\n")

    # -- scaling
    L.append("## Time per step against the number of contacts\n")
    L.append(f"Hands with 2 to 5 copies of the paper's finger around the paper's cylinder (`benchmarks/hands.py`), "
             f"the paper's task, `min-joint-velocity`, the first {cfg.scaling_steps} steps. At every step of the full-"
             "enumeration run the same prepared step also goes to a local-search selector "
             "(`ModeSelector(enumerate_max=0)`) and an all-rolling one (one assignment), each with its own step core; "
             "times are Problem I (QP data + mode selection). The NLP (combined form, warm-started) is solved on "
             "the same states.\n")
    srs = []
    for d in results["scaling_summary"]:
        srs.append([d["contacts"], d["method"], d["steps"], _ms(d["median_time"]), f"{d['median_time'] / base:.3g}",
                    _ms(d["p90_time"]), f"{d['median_qps']:.0f}", d["solved_steps"],
                    f"{d['worse_than_enumeration_steps']} / {d['better_than_enumeration_steps']}",
                    _g(d["max_rel_excess"])])
    L.append(table(["contacts", "method", "steps", "median ms", "x base", "p90 ms", "assignments (NLP: iterations)",
                    "steps solved", "worse / better than enumeration (> 1e-3)", "max rel. excess"], srs))
    L.append("")
    if "scaling" in figs:
        L.append(f"![scaling]({figprefix}{figs['scaling']})\n")

    # -- QP solvers
    qp = results["qp"]
    nprob = len(qp["references"])
    nfeas = sum(1 for r in qp["references"] if r[1] == "feasible")
    L.append("## QP solvers on the step QPs (qpbenchmark's metrics)\n")
    kinds = {}
    for kd in {r["problem"]: r.get("kind", "joint") for r in qp["rows"]}.values():
        kinds[kd] = kinds.get(kd, 0) + 1
    kind_text = ", ".join(f"{n} {k}" for k, n in sorted(kinds.items()))
    n_rec = sum(len(rec.qps) for rec in results["records"].values())
    scaled = [k for k in cfg.scaling_qp_contacts if results["records"].get(f"contacts-{k}")]
    L.append(f"Test set: {nprob} QPs ({kind_text}"
             + (f"; evenly spaced among the {n_rec} recorded" if n_rec > nprob else "")
             + f") recorded from the runs above: every QP the step core solved in steps "
             f"{', '.join(str(s) for s in cfg.qp_steps)} of each preset's 3-contact run"
             + (f", and in steps {', '.join(str(s) for s in cfg.scaling_qp_steps)} of the "
                f"{' and '.join(str(k) for k in scaled)}-contact runs" if scaled else "")
             + ", saved in `testset/` "
             "(format: `benchmarks/record.py`). A *kinematic* QP has the joint velocities and the slip speeds as "
             "variables, a *force* QP the contact forces (facet rows of the friction pyramids, a sliding force on "
             "its ray, an unloaded one zero: `SplitStep.force_problem`); a *joint* QP is the whole step QP of the "
             "path for coupled user terms. "
             f"{nfeas} are feasible by the reference (Clarabel at 1e-12), "
             f"{nprob - nfeas} are not ({sum(1 for r in qp['references'] if r[1] == 'infeasible')} certified "
             "infeasible: "
             "mostly force QPs of assignments whose forces cannot balance the object) "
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
    kinds_rows = sorted({r.get("kind", "joint") for r in qp["rows"]})
    if len(kinds_rows) > 1:
        L.append("Success rate [%] (default settings) and median runtime [us] by kind of QP:\n")
        solvers = sorted({r["solver"] for r in qp["rows"]})
        trs = []
        for s_ in solvers:
            cells = [s_]
            for kd in kinds_rows:
                d = [x for x in qpbench.summarize(qp["rows"], "default", group=("kind", kd)) if x["solver"] == s_]
                cells.append(f"{d[0]['success_rate']:.0f} / {1e6 * d[0]['median_runtime']:.0f}" if d else "-")
            trs.append(cells)
        L.append(table(["solver"] + [f"{kd} QPs" for kd in kinds_rows], trs))
        L.append("")
    L.append("`proxsuite-cold`/`-warm`: ProxSuite dense called directly, cold, or warm-started as if it were the "
             "core's only solver (one object per part and role assignment, `update` + "
             "`WARM_START_WITH_PREVIOUS_RESULT`, in the order the planner solved them; across steps from the "
             "previous recorded step, which is the step before for the second step of each recorded pair). "
             "`handplan (in run)`: the step core's own solve of each QP as the planner ran it (its shortcut, or "
             "the fallback that solved it), timed inside the run; its success uses the primal residual and the "
             "cost only (the core hands out no multipliers). `handplan shortcut, cold (replay)`: the core's "
             "verified active-set shortcut alone (`solve_active_set` for a kinematic QP, `solve_force_qp` on the "
             "pyramids' faces for a force QP) from an empty working set; `warm (replay)`: from the working set it "
             "last verified for the same key, in the recorded order; an answer that does not verify counts as a "
             "failure (in the run the core then falls back); same success rule. The other rows are qpsolvers "
             "backends, cold. Per-QP rows: `qp_results.csv`.\n")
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
    core = env.get("core", {})
    L.append("Settings: handplan's defaults (the split step: verified active-set shortcut; a kinematic part then "
             "falls back to ProxSuite dense at eps_abs 1e-10, DAQP and the phase-1 QP, a force part to a Farkas "
             f"certificate, DAQP and the phase-1 QP; {core.get('facets', 8)} pyramid facets for rolling "
             f"contacts, {core.get('relaxed_facets', 64)} for the relaxation's circumscribed pyramid; enumeration up "
             f"to {core.get('enumerate_max', 5)} contacts; slip directions by a scan of {core.get('scan', 8)} angles "
             f"and up to {core.get('newton_iterations', 12)} Newton steps; ties within {core.get('tie_tol', 1e-6):g} "
             "relative); the paper's task of `handplan.paper` (mu 0.5, normal force 0-20 N, dt 5 ms); "
             f"{cfg.steps} steps per preset. NLP: SLSQP `ftol` 1e-10, at most 100 iterations; IPOPT `tol` 1e-8, at "
             f"most 500 iterations ({cfg.literal_ipopt_max_iter} for the literal forms), MUMPS, |v_t| smoothed by "
             "1e-6 cm/s; complementarity and alignment rows scaled by 100 (slips in cm/s), objective by "
             "1/max(1, max diag Q); the true friction cone (handplan's rolling contacts use the inscribed "
             "8-facet pyramid, its sliding contacts the true cone).\n")
    L.append("Files: `steps.csv`, `steps_summary.csv`, `diagnosis.csv`, `reference.csv`, `reference_summary.csv`, "
             "`modes.csv`, `paths.csv`, `scaling.csv`, `scaling_summary.csv`, `qp_results.csv`, `qp_summary.csv`, "
             "`qp_references.csv`, `environment.json`, `log.txt`, `figures/`, `testset/`.\n")
    return "\n".join(L)


def write_all(results, out: Path, docs=None):
    out = Path(out)
    write_csv(out / "steps.csv", results["step_rows"])
    write_csv(out / "steps_summary.csv", results["step_summary"])
    write_csv(out / "diagnosis.csv", results.get("diagnosis") or [])
    write_csv(out / "reference.csv", results.get("reference_rows") or [])
    write_csv(out / "reference_summary.csv", results.get("reference_summary") or [])
    write_csv(out / "modes.csv", [{k: v for k, v in d.items() if k != "paths"} | {f"path_{p}": d["paths"].get(p, 0)
                                                                                 for p in PATHS}
                                  for d in results.get("mode_runs") or []])
    write_csv(out / "paths.csv", [{"run": run, **{p: d.get(p, 0) for p in PATHS}}
                                  for run, d in _path_counts(results).items()])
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
