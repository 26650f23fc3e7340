"""The reproduction's report (``report.md``: the cases, the paper's claims and handplan's numbers, the
figures in the paper's layout, the friction sweep, the choices the paper leaves open) and its numbers
(``summary.json``)."""

from __future__ import annotations

import inspect
import json
import math
from pathlib import Path

import numpy as np

from handplan import __version__, paper, plots
from handplan.plots.common import _finger_joints
from handplan.reproduce.cases import CASES, REFERENCE_CASES, compared
from handplan.reproduce.claims import (
    DIFFER_TOL,
    JUMP_FACTOR,
    LOWER_RATIO,
    SIMILAR_RTOL,
    UNIQUE_TOL,
    floor_of,
    force_cost,
    joint_velocity_cost,
    qdot_difference,
)
from handplan.reproduce.text import QDOT_NOISE, SLIP_NOISE, _fmt, _fmt_tol, _pct, _row, _tol
from handplan.results import normal_force, sliding, sliding_share


def _img(path: Path, root: Path, alt: str) -> str:
    """A Markdown image with a link relative to ``root`` (no ``|`` or brackets in the alt text)."""
    rel = path.relative_to(root).as_posix()
    alt = alt.replace("|", "").replace("[", "(").replace("]", ")")
    return f"![{alt}]({rel})"


def _finger_row(root: Path, folder: Path, kind: str, fingers: list[str], caption: str) -> list[str]:
    cells = []
    for i, name in enumerate(fingers):
        p = folder / f"{kind}_finger_{plots.finger_slug(name, i)}.png"
        cells.append(_img(p, root, f"{caption}, {name}"))
    return ["| " + " | ".join(fingers) + " |", "|" + "---|" * len(fingers), "| " + " | ".join(cells) + " |", ""]


def _extremes(results: dict, lower: np.ndarray, upper: np.ndarray) -> dict:
    """The largest joint velocity, acceleration and normal force, and the closest approach to a joint
    limit, over every plan."""
    used = {"qdot": 0.0, "qddot": 0.0, "fn": 0.0, "margin": math.inf}
    for r in results.values():
        if r.n_steps == 0:
            continue
        qd = np.vstack((np.zeros((1, r.qdot.shape[1])), r.qdot))
        used["qdot"] = max(used["qdot"], float(np.max(np.abs(r.qdot))))
        used["qddot"] = max(used["qddot"], float(np.max(np.abs(np.diff(qd, axis=0) / np.diff(r.t)[:, None]))))
        used["fn"] = max(used["fn"], float(np.max(normal_force(r))))
        used["margin"] = min(used["margin"], float(np.min(np.minimum(r.q - lower, upper - r.q))))
    return used


def _limit(lower: np.ndarray, upper: np.ndarray, j: int) -> str:
    """Joint ``j``'s position limits."""
    if np.isclose(-lower[j], upper[j]):
        return f"\u00b1{_fmt(float(upper[j]))} rad"
    return f"[{lower[j]:.4g}, {upper[j]:.4g}] rad"


def _open_choices(results: dict, steps: int) -> list[tuple[str, str, str, str]]:
    """Rows (choice, the paper, value used, why) of the choices the paper leaves open."""
    from handplan.model.catalogue import paper_hand
    from handplan.planner import PlannerSettings
    from handplan.step.objectives import PRESETS, REG
    from handplan.step.selection import ModeSelector

    r0 = results["min-force"]
    hand = paper_hand()
    lower, upper = np.asarray(hand.lower), np.asarray(hand.upper)
    used = _extremes(results, lower, upper)
    j1, jo = _limit(lower, upper, 0), _limit(lower, upper, 1)
    prof = paper.PROFILE
    angle = prof["peak"] * (prof["ramp"] + prof["hold"])
    tie = inspect.signature(ModeSelector.__init__).parameters["tie_tol"].default
    facets = r0.meta.get("facets", PlannerSettings().facets)
    psi0 = ", ".join(f"{_fmt_tol(float(p), 1e-9)}" for p in r0.psi[0])
    uo0 = "; ".join(f"({_fmt_tol(float(u[0]), 1e-9)}, {_fmt_tol(float(u[1]), 1e-9)})" for u in r0.u_object[0])
    presets = "; ".join(f"{k}: " + " + ".join(f"{w:g}|{t}|\u00b2" for t, w in v) for k, v in PRESETS.items())
    return [
        ("Hand construction (finger bases, joint frames)", "not given",
         "docs/paper-task.md construction: bases rotated +90\u00b0 about z, joints 2-4 parallel to the cylinder axis; "
         f"initial max |gap| = {_fmt(float(np.max(np.abs(r0.gap[0]))), 2)} m",
         "the one construction found that puts Table 3's joints on Table 4's contacts"),
        ("Table 4 object coordinates (\u03b7, \u03be)", "garbled", uo0 + " (measured at t = 0)",
         "read as (0, +0.02), (0, -0.02), (\u03c0, 0) (docs/conventions.md)"),
        ("Contact angle \u03c8 (Table 4)", "depends on frames not given", psi0 + " rad (computed at t = 0)",
         "computed from the configuration, as docs/conventions.md defines it"),
        ("Velocity profile (Fig. 6 lost)", "a smooth profile about x",
         f"trapezoid: 0 -> {_fmt(prof['peak'])} rad/s over {_fmt(prof['ramp'])} s, hold {_fmt(prof['hold'])} s, "
         f"down over {_fmt(prof['ramp'])} s ({_fmt(angle)} rad); dt = {_fmt(paper.DT)} s, "
         f"{paper.STEPS} steps (this report: {steps})", "docs/paper-task.md default"),
        ("Joint position limits (eq. 28)", "not given", f"joint 1: {j1}; joints 2-4: {jo}",
         f"docs/paper-task.md; closest approach to a limit in any case: {_fmt(used['margin'])} rad"),
        ("Joint velocity / acceleration limits (eqs. 29-30)", "not given",
         f"{_fmt(paper.VELOCITY_LIMIT)} rad/s, {_fmt(paper.ACCELERATION_LIMIT)} rad/s\u00b2",
         f"docs/paper-task.md; largest reached in any case: {_fmt(used['qdot'])} rad/s, "
         f"{_fmt(used['qddot'])} rad/s\u00b2"),
        ("Normal-force limits (eq. 31)", "not given",
         f"[{_fmt(paper.FORCE_MIN)}, {_fmt(paper.FORCE_MAX)}] N; also a 0.01 N floor for min-joint-velocity",
         "docs/solver-notes.md: a zero floor lets fingers slide unloaded, a positive floor models a minimum grip; both "
         f"are run (see 'Why the floor matters'); largest normal force in any case: {_fmt(used['fn'])} N"),
        ("Norms in the indices", "\u2016q'\u2016 + \u2016F\u2016 (norms)",
         f"squared norms: {presets}; regularisation {REG:g}", "squared norms make every step a QP"),
        ("Friction cone (eq. 26)", "Coulomb cone", f"rolling: inscribed pyramid, {facets} facets (edges on the "
         "true cone); sliding: force exactly on the cone edge opposite the slip",
         "linear constraints; the inscribed pyramid never exceeds the true cone"),
        ("Mode-selection ties", "not discussed",
         f"objectives within {tie:g} (relative) are equal; ties go to fewer sliding contacts, then the "
         "lexicographically smallest assignment", "deterministic results"),
        ("Gravity", "along -z (finger III carries the weight)",
         f"{r0.meta['gravity']} m/s\u00b2", "docs/paper-task.md"),
        ("Solver", "IDOL (augmented Lagrangian)", f"{r0.meta.get('solver')} QP per mode assignment, exact "
         "enumeration of roll/slide assignments", "convex QPs with exact complementarity per assignment"),
    ]


def _notes(results: dict, sweep: list[dict]) -> list[str]:
    """Observations beyond the claims, each from the plans' numbers (a note is left out when its
    premise does not hold)."""
    out = []
    mf, pr = results["min-force"], results["pure-rolling"]
    n = min(mf.n_steps, pr.n_steps)
    if n:
        a, b = force_cost(mf, n), force_cost(pr, n)
        fa = float(np.max(np.linalg.norm(mf.contact_force[:n], axis=2)))
        fb = float(np.max(np.linalg.norm(pr.contact_force[:n], axis=2)))
        if a > 1.01 * b and sliding_share(mf) > 0:
            out.append(f"Minimising |F|\u00b2 step by step does not minimise it over the motion: the min-force plan "
                       f"(general modes) has \u03a3|F|\u00b2\u0394t = {_fmt(a)} N\u00b2s and max |F| = {_fmt(fa)} N, "
                       f"against {_fmt(b)} N\u00b2s and {_fmt(fb)} N with pure rolling: once its upper fingers slide, "
                       "the grasp evolves differently and later steps need more force.")
    diffs = {obj: qdot_difference(results[f"rolling-{obj}"], pr) for obj in ("min-force", "min-joint-velocity")}
    if all(d["steps"] and d["max_abs"] < QDOT_NOISE for d in diffs.values()):
        out.append(f"Rolling with free spin gives the pure-rolling motion for both min-force and min-joint-velocity "
                   f"(max |\u0394q'| < {_tol(QDOT_NOISE)} rad/s): neither uses the spin freedom on this grasp, so the "
                   "savings of the general modes come from sliding.")
    jv = results["min-joint-velocity"]
    if jv.n_steps and "slide" in jv.mode_names:
        slide = sliding(jv)
        groups = _finger_joints(jv)
        still = []
        for i, name in enumerate(jv.finger_names):
            if slide[:, i].any():
                still.append((name, float(np.max(np.abs(jv.qdot[slide[:, i]][:, groups[i]]))),
                              float(np.max(plots.tangential_slip(jv)[slide[:, i], i]))))
        if still:
            how = "barely move" if all(q < 0.01 for _, q, _ in still) else "keep moving"
            out.append(f"In the min-joint-velocity plan the sliding fingers {how} while they slide: " + "; ".join(
                f"{nm}: max |q'| {_fmt_tol(q, QDOT_NOISE)} rad/s, slipping at up to {_fmt_tol(v, SLIP_NOISE)} m/s"
                for nm, q, v in still) + ".")
    same = [s_["mu"] for s_ in sweep if s_["stopped"] is None and s_["dqdot_vs_ref"] < QDOT_NOISE]
    if len(same) > 1:
        out.append("In the friction sweep the plans for \u03bc = " + ", ".join(f"{m:g}" for m in same)
                   + f" are the same (max |\u0394q'| from the \u03bc = {paper.MU:g} plan < {_tol(QDOT_NOISE)} rad/s).")
    for s_ in sweep:
        if s_["stopped"] is not None:
            out.append(f"With \u03bc = {s_['mu']:g} the plan stops at t = {_fmt(s_['stopped']['time'])} s "
                       f"({s_['stopped']['reason']}): {s_['stopped'].get('message', '')}")
    return out


def _header(steps: int) -> list[str]:
    """The title and, for a shortened horizon, its warning."""
    L = []
    L += ["# handplan reproduction of the paper's section 6", "",
          "*A Quasistatic Manipulation for Multifingered Robotic Hands*, section 6: three fingers re-orienting a "
          "circular cylinder. Generated by `handplan.reproduce.reproduce` "
          f"(handplan {__version__}); every number below is computed from the plans in `plans/`. "
          "Regenerate with `handplan reproduce -o DIR" + ("" if steps == paper.STEPS else f" --steps {steps}") + "`.",
          ""]
    if steps != paper.STEPS:
        L += [f"> **Shortened horizon:** {steps} steps (t <= {_fmt(steps * paper.DT)} s) of the paper's "
              f"{paper.STEPS} ({_fmt(paper.STEPS * paper.DT)} s): the first {steps} steps of the same profile. "
              "Claims that need a phase beyond the horizon are *not measured*.", ""]
    return L


def _cases_section(results: dict) -> list[str]:
    """The table of the cases."""
    L = []
    L += ["## Cases", "",
          "| case | objective | modes | force floor [N] | steps | stopped | "
          "\u03a3\\|q'\\|\u00b2\u0394t [rad\u00b2/s] | "
          "\u03a3\\|F\\|\u00b2\u0394t [N\u00b2s] | max \\|F\\| [N] | sliding contact-steps | max \\|gap\\| [m] | "
          "max drift [m] | reproduces |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for case in CASES:
        r = results[case.key]
        st = f"step {r.stopped['step']}: {r.stopped['reason']}" if r.stopped else "no"
        fmax = float(np.max(np.linalg.norm(r.contact_force, axis=2))) if r.n_steps else math.nan
        drift = float(np.max(r.contact_drift)) if r.n_steps and "contact_drift" in r.arrays else math.nan
        L.append(_row(f"`{case.key}`", case.objective, case.modes, _fmt(case.force_min), r.n_steps, st,
                      _fmt(joint_velocity_cost(r)), _fmt(force_cost(r)), _fmt(fmax), _pct(sliding_share(r)),
                      _fmt(float(np.max(np.abs(r.gap))), 2), _fmt(drift, 2), case.paper))
    L += ["", "Plans: `plans/<case>.npz` (`handplan-result/1`; `meta.reproduce` records the case).", ""]
    return L


def _claims_section(claims: list) -> list[str]:
    """The paper's claims beside the measured numbers, and the criteria."""
    L = []
    L += ["## The paper's claims and handplan's numbers", "",
          "| # | the paper says | handplan measures | verdict |", "|---|---|---|---|"]
    for i, (claim, res) in enumerate(claims, 1):
        L.append(_row(i, claim, res["measure"], f"**{res['verdict']}**"))
    L += ["", "Criteria: (1) finger III's share of \u03a3\\|F_z\\| above 50 % at every step; (2) every detrended force "
          f"jump where the acceleration changes above {_fmt(JUMP_FACTOR)} x the largest detrended change elsewhere; "
          f"(3) max \\|\u0394q'\\| <= {_tol(UNIQUE_TOL)} rad/s; "
          f"(4) RMS \\|\u0394q'\\| below {_pct(SIMILAR_RTOL)} of pure "
          f"rolling's; (5) cost ratio below {_fmt(LOWER_RATIO)} with some sliding; (6) at least two distinct motions "
          f"among the general-mode objectives (plans within {_tol(DIFFER_TOL)} rad/s everywhere count as one).", ""]
    return L


def _floor_section(results: dict, claims: list) -> list[str]:
    """Why the floor matters (when the sliding claim measured a floor)."""
    L = []
    fl = claims[4][1]
    if "floor" in fl:
        f0, f1 = fl, fl["floor"]
        L += ["## Why the floor matters", "",
              "docs/solver-notes.md: with a 0.01 N floor no sliding assignment beats all-rolling (measured at cruise, "
              "acceleration and deceleration in the initial grasp); with 0 N, fingers I and II sliding unloaded "
              "lowers the objective. Measured over the whole plan:", "",
              "| force floor | \u03a3\\|q'\\|\u00b2\u0394t [rad\u00b2/s] | ratio to pure rolling | "
              "sliding contact-steps | "
              "first sliding step at t [s] |", "|---|---|---|---|---|",
              _row("0 N", _fmt(f0["cost"]), _fmt(f0["ratio"]), _pct(f0["sliding_share"]), _fmt(f0["first_slide"])),
              _row(floor_of(results["min-joint-velocity-floor-0.01"]), _fmt(f1["cost"]), _fmt(f1["ratio"]),
                   _pct(f1["sliding_share"]), _fmt(f1["first_slide"])),
              ""]
        if f1["sliding_share"] == 0 and f0["sliding_share"] == 0:
            L += ["Neither plan slides within this horizon.", ""]
        elif f1["sliding_share"] > 0:
            L += [f"With the 0.01 N floor the plan slides too ({_pct(f1['sliding_share'])} of contact-steps, from "
                  f"t = {_fmt(f1['first_slide'])} s; with 0 N from t = {_fmt(f0['first_slide'])} s), its sliding "
                  f"contacts loaded with F_n from {_fmt(f1['slide_fn'][0])} to {_fmt(f1['slide_fn'][1])} N (0 N floor: "
                  f"{_fmt(f0['slide_fn'][0])} to {_fmt(f0['slide_fn'][1])} N). The note's finding (no sliding with a "
                  "positive floor) holds at the start of the motion only: once the cylinder has turned, loaded sliding "
                  "pays as well, and the joint-velocity saving is "
                  + ("similar" if abs(f1["ratio"] - f0["ratio"]) < 0.1 else "different")
                  + f" (ratio {_fmt(f1['ratio'])} vs {_fmt(f0['ratio'])}). Both floors are shown below.", ""]
        else:
            L += ["With the 0.01 N floor no contact slides: the paper's Figs. 16-18 need the zero floor.", ""]
    return L


def _figures_section(root: Path, figdir: Path, results: dict, formats: tuple[str, ...]) -> list[str]:
    """The figures in the paper's layout."""
    L = []
    names = results["min-force"].finger_names
    main = compared(results)
    fd = figdir
    colours = ", ".join(f"{n} {plots.FINGER_COLOUR_NAMES[i % len(plots.FINGER_COLOUR_NAMES)]}"
                        for i, n in enumerate(names))
    L += ["## Figures in the paper's layout", "",
          f"Colours: one per finger in every figure of a plan ({colours}); "
          "components and joints by line style and shade; "
          "in comparison figures one per plan, with a line style and marker per plan."
          + (" Each PNG has an SVG (vector) next to it." if "svg" in formats else ""), ""]
    if results["min-force"].n_steps:
        L += ["### Fig. 6: the object's velocity profile", "",
              _img(fd / "min-force" / "object_velocity.png", root, "object velocity profile"), "",
              "### Figs. 7-9: minimum contact forces (min |F|\u00b2, general modes, floor 0 N)", ""]
        L += _finger_row(root, fd / "min-force", "contact_force", names, "contact force")
    for title, key in (("Figs. 10-12: joint velocities with pure rolling", "pure-rolling"),
                       ("Figs. 13-15: joint velocities with minimum sliding (min |v_t|\u00b2)", "min-slip"),
                       ("Figs. 16-18: minimum joint velocities (min |q'|\u00b2 + |F|\u00b2), floor 0 N",
                        "min-joint-velocity"),
                       ("Figs. 16-18 with a 0.01 N force floor", "min-joint-velocity-floor-0.01"),
                       ("Beyond the paper: min |q''|\u00b2 (mentioned, no figure)", "min-joint-acceleration")):
        if results[key].n_steps:
            L += [f"### {title}", ""] + _finger_row(root, fd / key, "joint_velocity", names, title)
    if len(main) > 1:
        L += ["### Comparisons across cases", ""]
        L += _finger_row(root, fd / "comparison", "joint_velocity", names, "joint velocities across cases")
        L += ["| contact forces | cumulative \u222b\\|q'\\|\u00b2dt | sliding share |", "|---|---|---|",
              "| " + " | ".join(_img(fd / "comparison" / f"{s}.png", root, s)
                                for s in ("contact_force_norm", "joint_velocity_cost", "sliding_share")) + " |", ""]
    return L


def _beyond_section(root: Path, fd: Path, results: dict) -> list[str]:
    """The contact figures beyond the paper."""
    L = []
    kinds = (("contact_paths", "contact paths"), ("contact_modes", "contact modes"), ("slip", "slip and spin"),
             ("friction_ratio", "friction ratio"), ("gap_drift", "gap and drift"))
    L += ["## Beyond the paper: contacts", "",
          "Contact modes and paths of the min-joint-velocity plan (floor 0 N):", "",
          "| modes | paths |", "|---|---|",
          f"| {_img(fd / 'min-joint-velocity' / 'contact_modes.png', root, 'contact modes')} | "
          f"{_img(fd / 'min-joint-velocity' / 'contact_paths.png', root, 'contact paths')} |", "",
          "Each case's folder `figures/<case>/` also holds its figures in the paper's layout (object velocity, "
          "contact forces and joint velocities per finger); the reference cases ("
          + ", ".join(f"`{k}`" for k in REFERENCE_CASES) + ") have their joint velocities only.", "",
          "| case | " + " | ".join(k for _, k in kinds) + " |", "|---|" + "---|" * len(kinds)]
    for case in CASES:
        if results[case.key].n_steps and case.key not in REFERENCE_CASES:
            L.append(f"| `{case.key}` | " + " | ".join(
                f"[png]({(fd / case.key / (s + '.png')).relative_to(root).as_posix()})" for s, _ in kinds) + " |")
    L.append("")
    return L


def _sweep_section(root: Path, fd: Path, results: dict, sweep: list[dict]) -> list[str]:
    """The friction sweep."""
    L = []
    pure = results["pure-rolling"]
    L += ["## Friction sweep", "",
          "min-joint-velocity, general modes, floor 0 N; the pure-rolling reference is the same over the sweep "
          "(pure rolling fixes the joint velocities kinematically, whatever \u03bc, as long as it is feasible). "
          f"\u03bc = {paper.MU:g} is the `min-joint-velocity` case.", "",
          "| \u03bc | steps | stopped | \u03a3\\|q'\\|\u00b2\u0394t [rad\u00b2/s] | "
          "ratio to pure rolling (same steps) | "
          f"sliding contact-steps | max \\|\u0394q'\\| vs \u03bc = {paper.MU:g} [rad/s] |",
          "|---|---|---|---|---|---|---|"]
    for s in sweep:
        ref = joint_velocity_cost(pure, s["steps"])
        st = f"t = {_fmt(s['stopped']['time'])} s: {s['stopped']['reason']}" if s["stopped"] else "no"
        L.append(f"| {s['mu']:g} | {s['steps']} | {st} | {_fmt(s['cost'])} | "
                 f"{_fmt(s['cost'] / ref if ref > 0 else math.nan)} | {_pct(s['sliding_share'])} | "
                 f"{_fmt_tol(s['dqdot_vs_ref'], QDOT_NOISE)} |")
    L += ["", _img(fd / "friction_sweep.png", root, "friction sweep"), ""]
    return L


def _choices_section(results: dict, steps: int) -> list[str]:
    """The choices the paper leaves open."""
    L = []
    L += ["## Choices the paper leaves open", "", "| choice | the paper | value used | why |", "|---|---|---|---|"]
    for row in _open_choices(results, steps):
        L.append(_row(*row))
    L.append("")
    return L


def write_report(root: Path, steps: int, results: dict, sweep: list[dict], claims: list,
                 formats: tuple[str, ...]) -> Path:
    """Write ``root/report.md`` from the plans, the sweep and the claims; returns its path."""
    figdir = root / "figures"
    L = _header(steps) + _cases_section(results) + _claims_section(claims) + _floor_section(results, claims)
    notes = _notes(results, sweep)
    if notes:
        L += ["## Observations", ""] + [f"- {x}" for x in notes] + [""]
    L += _figures_section(root, figdir, results, formats)
    L += _beyond_section(root, figdir, results)
    L += _sweep_section(root, figdir, results, sweep)
    L += _choices_section(results, steps)
    report = root / "report.md"
    report.write_text("\n".join(L), encoding="utf-8")
    return report


def write_summary(root: Path, steps: int, results: dict, sweep: list[dict], claims: list) -> Path:
    """Write ``root/summary.json`` (every number of the report); returns its path."""
    summary = {"handplan_version": __version__, "steps": steps,
               "cases": {c.key: {"objective": c.objective, "modes": c.modes, "force_min": c.force_min, "mu": c.mu,
                                 "steps": results[c.key].n_steps, "stopped": results[c.key].stopped,
                                 "joint_velocity_cost": joint_velocity_cost(results[c.key]),
                                 "force_cost": force_cost(results[c.key]),
                                 "sliding_share": sliding_share(results[c.key])} for c in CASES},
               "claims": [{"claim": c, **res} for c, res in claims],
               "sweep": [{k: (str(v) if isinstance(v, Path) else v) for k, v in s.items()} for s in sweep]}
    path = root / "summary.json"
    path.write_text(json.dumps(_clean(summary), indent=1, sort_keys=True), encoding="utf-8")
    return path


def _clean(o: object) -> object:
    """JSON-ready copy: numpy scalars and arrays to Python, non-finite floats to ``None``, paths to str."""
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, (np.floating, float)):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (str, int, bool)) or o is None:
        return o
    return str(o)

