r"""Reproduce the paper's section 6 and compare its claims with handplan's numbers.

:func:`reproduce` plans every case of the section with :func:`handplan.paper.paper_planner`, saves the
plans (``plans/<case>.npz``) and their figures (``figures/<case>/``, :mod:`handplan.plots`), runs a
short friction sweep, and writes ``report.md``: the figures in the paper's layout, the paper's claims
beside the measured numbers with a verdict each, and the choices the paper leaves open with the values
used. Every number in the report is computed here from the plans, so regenerating the report from
the same code gives the same text (solver wall times are left out for that reason).

Cases (:data:`CASES`); every run uses the paper's task (``docs/paper-task.md``) with a normal-force floor of
0 N unless said:

=================================== ====================== ============ ====================================
case                                objective              modes        paper
=================================== ====================== ============ ====================================
``min-force``                       min-force              general      Figs. 7-9 (forces), Fig. 6 (profile)
``pure-rolling``                    min-force              pure-rolling Figs. 10-12
``pure-rolling-min-joint-velocity`` min-joint-velocity     pure-rolling "unique whatever the objective"
``rolling-min-force``               min-force              rolling      (spin free, no slip: a reference)
``rolling-min-joint-velocity``      min-joint-velocity     rolling      (spin free, no slip: a reference)
``min-slip``                        min-slip               general      Figs. 13-15
``min-joint-velocity``              min-joint-velocity     general      Figs. 16-18
``min-joint-velocity-floor-0.01``   min-joint-velocity     general      Figs. 16-18 with a 0.01 N floor
``min-joint-acceleration``          min-joint-acceleration general      the text after Figs. 16-18
=================================== ====================== ============ ====================================

Friction sweep (:data:`SWEEP_MU`): ``min-joint-velocity``, general modes, floor 0 N, for each
:math:`\mu`.
"""

from __future__ import annotations

import inspect
import itertools
import json
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from handplan import __version__
from handplan import paper
from handplan import plots
from handplan.plots.common import _finger_joints, _formats
from handplan.exceptions import HandplanError
from handplan.results import Result, normal_force, sliding, sliding_share, sliding_share_per_contact


class ReproduceError(HandplanError):
    """The reproduction cannot run (bad argument, unwritable folder)."""


@dataclass(frozen=True)
class Case:
    """One planning case of the reproduction.

    Attributes:
        key: Name of its files (``plans/<key>.npz``, ``figures/<key>/``).
        objective: Objective preset (:mod:`handplan.step.objectives`).
        modes: ``"general"``, ``"rolling"`` or ``"pure-rolling"``.
        force_min: Normal-force floor [N].
        mu: Friction coefficient.
        paper: What it reproduces in the paper.
    """

    key: str
    objective: str
    modes: str
    force_min: float = 0.0
    mu: float = paper.MU
    paper: str = ""

    @property
    def label(self) -> str:
        """Name of the case in figure titles and tables."""
        floor = f", floor {self.force_min:g} N"
        mu = "" if self.mu == paper.MU else f", \u03bc = {self.mu:g}"
        return f"{self.objective}, {self.modes} modes{floor}{mu}"


CASES = (
    Case("min-force", "min-force", "general", 0.0, paper="Figs. 7-9 (contact forces); Fig. 6"),
    Case("pure-rolling", "min-force", "pure-rolling", 0.0, paper="Figs. 10-12"),
    Case("pure-rolling-min-joint-velocity", "min-joint-velocity", "pure-rolling", 0.0,
         paper="pure rolling is unique whatever the objective"),
    Case("rolling-min-force", "min-force", "rolling", 0.0, paper="reference: rolling with free spin"),
    Case("rolling-min-joint-velocity", "min-joint-velocity", "rolling", 0.0,
         paper="reference: rolling with free spin"),
    Case("min-slip", "min-slip", "general", 0.0, paper="Figs. 13-15"),
    Case("min-joint-velocity", "min-joint-velocity", "general", 0.0, paper="Figs. 16-18"),
    Case("min-joint-velocity-floor-0.01", "min-joint-velocity", "general", 0.01,
         paper="Figs. 16-18 with a 0.01 N floor (docs/solver-notes.md: when sliding pays)"),
    Case("min-joint-acceleration", "min-joint-acceleration", "general", 0.0,
         paper="the min |q''| index mentioned after Figs. 16-18 (no figure)"),
)
#: Cases run as references for the claims: only their joint-velocity figures are drawn.
REFERENCE_CASES = ("pure-rolling-min-joint-velocity", "rolling-min-force", "rolling-min-joint-velocity")
#: Friction coefficients of the sweep (min-joint-velocity, general modes, floor 0 N).
SWEEP_MU = (0.2, 0.35, 0.5, 0.75, 1.0)

#: A pure-rolling plan is "unique" when two objectives give joint velocities this close [rad/s].
UNIQUE_TOL = 1e-6
#: Two plans "differ" when their joint velocities differ by more than this somewhere [rad/s].
DIFFER_TOL = 1e-3
#: Two plans are "similar" when the RMS of their joint-velocity difference is below this share of the
#: reference's RMS joint velocity.
SIMILAR_RTOL = 0.1
#: An inertial jump "stands out" when it is this many times the largest detrended step-to-step force
#: change elsewhere in the plan.
JUMP_FACTOR = 5.0
#: Sliding "lowers" the joint velocities when the cost ratio is below this.
LOWER_RATIO = 0.99

SUPPORTED, CONTRADICTED, NOT_MEASURED = "supported", "contradicted", "not measured"


# ----------------------------------------------------------------------------------------------------
# measures (pure functions of plans)
def _fmt(x, sig: int = 3) -> str:
    """A number for the report: ``sig`` significant digits; ``nan`` as "n/a"."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    x = float(x)
    if x == 0:
        return "0"
    if 1e3 <= abs(x) < 1e5:
        return f"{float(f'{x:.{sig}g}'):.0f}"
    if 1e-3 <= abs(x) < 1e3:
        return f"{x:.{sig}g}"
    m, e = f"{x:.{sig - 1}e}".split("e")
    return f"{m}e{int(e)}"


#: Joint-velocity differences [rad/s] and slip speeds [m/s] below these are rounding noise: runs of
#: the same plan differ by about 1e-9 rad/s. They are reported as "< tol" so that the report
#: regenerates identically.
QDOT_NOISE = 1e-6
SLIP_NOISE = 1e-9


def _tol(t: float) -> str:
    """A tolerance, compactly: ``1e-06`` -> ``1e-6``."""
    m = re.fullmatch(r"([0-9.]+)e([+-])0*([0-9]+)", f"{t:g}")
    return f"{m.group(1)}e{'-' if m.group(2) == '-' else ''}{m.group(3)}" if m else f"{t:g}"


def _fmt_tol(x, tol: float, sig: int = 3) -> str:
    """``_fmt(x)``, or ``"< tol"`` when ``|x| < tol`` (a value at the noise level)."""
    if x is not None and math.isfinite(x) and abs(x) < tol:
        return f"< {_tol(tol)}"
    return _fmt(x, sig)


def _eq(x, tol: float, sig: int = 3) -> str:
    """``"= x"``, or ``"< tol"`` for a value at the noise level."""
    if x is not None and math.isfinite(x) and abs(x) < tol:
        return f"< {_tol(tol)}"
    return f"= {_fmt(x, sig)}"


def _dq(d: dict) -> str:
    """A joint-velocity difference: max and relative RMS, or "< noise" when it is noise."""
    if d["max_abs"] < QDOT_NOISE:
        return f"max |\u0394q'| < {_tol(QDOT_NOISE)} rad/s"
    return f"max |\u0394q'| = {_fmt(d['max_abs'])} rad/s (relative RMS {_pct(d['rel_rms'])})"


def _pct(x) -> str:
    """A share in [0, 1] as a percentage (small non-zero shares in scientific notation)."""
    if x is None or not math.isfinite(x):
        return "n/a"
    if x != 0 and abs(100 * x) < 0.05:
        return f"{_fmt(100 * x, 2)} %"
    return f"{100 * x:.1f} %"


def _row(*cells) -> str:
    """A Markdown table row; ``|`` inside a cell is escaped."""
    return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"


def joint_velocity_cost(r: Result, steps: int | None = None) -> float:
    r""":math:`\sum_i |\dot q_i|^2 \Delta t` [rad^2/s] over the first ``steps`` steps (default all)."""
    n = r.n_steps if steps is None else min(steps, r.n_steps)
    return float(np.sum(r.qdot[:n] ** 2 * np.diff(r.t[:n + 1])[:, None]))


def force_cost(r: Result, steps: int | None = None) -> float:
    r""":math:`\sum_i |F_i|^2 \Delta t` [N^2 s] (all contacts) over the first ``steps`` steps."""
    n = r.n_steps if steps is None else min(steps, r.n_steps)
    return float(np.sum(r.contact_force[:n] ** 2 * np.diff(r.t[:n + 1])[:, None, None]))


def first_slide_time(r: Result) -> float:
    """Time [s] of the first step in which some contact slides (``nan`` if none)."""
    idx = np.flatnonzero(np.any(sliding(r), axis=1))
    return float(r.t[idx[0]]) if idx.size else math.nan


def sliding_normal_force(r: Result) -> tuple[float, float]:
    """Smallest and largest normal force [N] of a sliding contact over the plan (``nan`` if none)."""
    sel = normal_force(r)[sliding(r)]
    return (float(sel.min()), float(sel.max())) if sel.size else (math.nan, math.nan)


def _finger_iii(r: Result) -> int:
    names = r.finger_names
    if "finger III" in names:
        return names.index("finger III")
    return int(np.argmax(r.contact_force[:, :, 2].mean(axis=0)))


def qdot_difference(a: Result, b: Result) -> dict:
    """Joint-velocity difference over the steps both plans have: ``max_abs`` [rad/s] and ``rel_rms``
    (RMS of the difference over the RMS of ``b``'s joint velocities)."""
    n = min(a.n_steps, b.n_steps)
    if n == 0:
        return {"steps": 0, "max_abs": math.nan, "rel_rms": math.nan}
    d = a.qdot[:n] - b.qdot[:n]
    ref = float(np.sqrt(np.mean(b.qdot[:n] ** 2)))
    return {"steps": n, "max_abs": float(np.max(np.abs(d))),
            "rel_rms": float(np.sqrt(np.mean(d**2)) / ref) if ref > 0 else math.nan}


def claim_weight(r: Result) -> dict:
    r"""Paper: the weight is carried mostly by finger III's z-force (Figs. 7-9, min-force plan).

    Measures, over the steps: finger III's :math:`F_z` as a share of :math:`\sum_i |F_{z,i}|` (mean
    and minimum) and as a multiple of the weight :math:`m g`. Supported when the share stays above
    one half at every step.
    """
    if r.n_steps == 0:
        return {"verdict": NOT_MEASURED, "measure": "no steps"}
    i3 = _finger_iii(r)
    Fz = r.contact_force[:, :, 2]
    share = Fz[:, i3] / np.maximum(np.sum(np.abs(Fz), axis=1), 1e-300)
    weight = r.meta["object"]["mass"] * float(np.linalg.norm(r.meta["gravity"]))
    out = {"finger": r.finger_names[i3], "share_mean": float(share.mean()), "share_min": float(share.min()),
           "fz_mean_over_weight": float(Fz[:, i3].mean() / weight), "weight": weight,
           "fz_others_mean": [float(Fz[:, i].mean()) for i in range(r.n_contacts) if i != i3]}
    out["verdict"] = SUPPORTED if out["share_min"] > 0.5 else CONTRADICTED
    out["measure"] = (f"{out['finger']}'s F_z is {_pct(out['share_mean'])} of sum |F_z| on average "
                      f"(min {_pct(out['share_min'])}); on average {_fmt(out['fz_mean_over_weight'])} x the weight "
                      f"m g = {_fmt(weight)} N (fingers I and II press down: mean F_z "
                      + ", ".join(f"{_fmt(v)} N" for v in out["fz_others_mean"]) + ")")
    return out


def inertial_jumps(r: Result) -> dict:
    r"""Force jumps where the object's acceleration changes (the ends of the ramps of Fig. 6).

    At a step boundary ``b`` (acceleration of step ``b`` != step ``b+1``) the *detrended jump* of
    finger ``f`` is :math:`|\Delta F_b - (\Delta F_{b-1} + \Delta F_{b+1})/2|` with
    :math:`\Delta F_i = F_{i+1} - F_i` [N]: the step change in force beyond the slow drift of the
    grasp's geometry. ``noise`` is the largest detrended change at every other step (away from the
    boundaries and from mode switches).
    """
    F = r.contact_force
    N = len(F)
    acc = r.object_accel
    bounds = [int(b) for b in np.flatnonzero(np.any(np.abs(np.diff(acc, axis=0)) > 1e-12, axis=1))]
    bounds = [b for b in bounds if 1 <= b <= N - 3]
    if N < 4:
        return {"boundaries": [], "noise": math.nan}
    d = np.diff(F, axis=0)
    D = np.full((N, F.shape[1]), np.nan)
    for i in range(1, N - 2):
        D[i] = np.linalg.norm(d[i] - 0.5 * (d[i - 1] + d[i + 1]), axis=1)
    switch = np.any(np.diff(r.mode, axis=0) != 0, axis=1)
    base = [i for i in range(1, N - 2) if all(abs(i - b) > 1 for b in bounds) and not switch[i - 1:i + 2].any()]
    noise = float(np.nanmax(D[base])) if base else math.nan
    out = []
    for b in bounds:
        fmag = np.linalg.norm(F[b], axis=1)
        f = int(np.argmax(D[b]))
        out.append({"step": b + 1, "time": float(r.t[b + 1]), "accel_before": float(acc[b, 3]),
                    "accel_after": float(acc[b + 1, 3]), "jump": [float(x) for x in D[b]],
                    "max_finger": r.finger_names[f], "max_jump": float(D[b, f]),
                    "relative": float(D[b, f] / fmag[f]) if fmag[f] > 0 else math.nan})
    return {"boundaries": out, "noise": noise}


def claim_inertia(r: Result) -> dict:
    """Paper: inertia forces appear during acceleration and deceleration (Figs. 7-9).

    Supported when, at every change of the object's acceleration within the horizon, the detrended
    force jump (:func:`inertial_jumps`) is more than :data:`JUMP_FACTOR` times the largest detrended
    change elsewhere; not measured when the horizon has no such change.
    """
    j = inertial_jumps(r)
    I = np.asarray(r.meta["object"]["inertia"], dtype=float).reshape(3, 3)
    alpha = float(np.max(np.abs(r.object_accel[:, 3:]))) if r.n_steps else math.nan
    out = {**j, "inertial_moment": float(I[0, 0] * alpha) if math.isfinite(alpha) else math.nan}
    if not j["boundaries"]:
        out["verdict"] = NOT_MEASURED
        out["measure"] = (f"the horizon ({r.n_steps} steps, to t = {_fmt(float(r.t[-1]))} s) has no change of the "
                          f"object's acceleration away from its ends")
        return out
    noise = j["noise"]
    ratios = [b["max_jump"] / noise if noise > 0 else math.inf for b in j["boundaries"]]
    out["ratios"] = ratios
    out["verdict"] = SUPPORTED if all(q > JUMP_FACTOR for q in ratios) else CONTRADICTED
    parts = [f"t = {_fmt(b['time'])} s (\u03b1 {_fmt(b['accel_before'])} -> {_fmt(b['accel_after'])} rad/s\u00b2): "
             f"{b['max_finger']} jumps by {_fmt(b['max_jump'])} N ({_pct(b['relative'])} of its force), "
             f"{_fmt(q)} x the largest detrended change elsewhere ({_fmt(noise)} N)"
             for b, q in zip(j["boundaries"], ratios)]
    out["measure"] = "; ".join(parts) + (f"; for scale, I_xx |\u03b1| = {_fmt(out['inertial_moment'])} N m")
    return out


def claim_unique(a: Result, b: Result, rolling: tuple | None = None) -> dict:
    """Paper: with rolling alone the motion is the same whatever the objective (Figs. 10-12).

    ``a`` and ``b``: pure-rolling plans with two objectives. Supported when their joint velocities
    agree within :data:`UNIQUE_TOL`. ``rolling``: optionally two rolling (spin free) plans, reported
    alongside.
    """
    d = qdot_difference(a, b)
    out = {**d, "objectives": [plots.objective_name(a.meta), plots.objective_name(b.meta)]}
    out["verdict"] = SUPPORTED if d["max_abs"] <= UNIQUE_TOL else CONTRADICTED
    out["measure"] = (f"max |q'({out['objectives'][0]}) - q'({out['objectives'][1]})| "
                      f"{_eq(d['max_abs'], QDOT_NOISE)} rad/s "
                      f"over {d['steps']} steps (max |q'| = {_fmt(float(np.max(np.abs(a.qdot[:d['steps']]))))} rad/s)")
    if rolling is not None:
        dr = qdot_difference(*rolling)
        out["rolling"] = dr
        out["measure"] += f"; rolling with free spin: {_dq(dr)}"
    return out


def claim_sliding_lowers(general: Result, pure: Result, floor: Result | None = None,
                         rolling: Result | None = None, complete: bool = True) -> dict:
    r"""Paper: letting contacts slide lowers the joint velocities (Figs. 16-18 vs 10-12).

    :math:`\sum|\dot q|^2\Delta t` of ``general`` (min-joint-velocity, general modes) over that of
    ``pure`` (pure rolling), over the steps both have, and the share of sliding contact-steps;
    optionally the same for ``floor`` (general modes with a positive force floor) and ``rolling``
    (rolling with free spin, no slip: separates the gain of sliding from that of spin). Supported when
    the ratio is below :data:`LOWER_RATIO` and some contact slides; when no contact slides on a
    shortened horizon (``complete`` false), not measured.
    """
    def one(r):
        n = min(r.n_steps, pure.n_steps)
        c, cp = joint_velocity_cost(r, n), joint_velocity_cost(pure, n)
        return {"steps": n, "cost": c, "cost_pure": cp, "ratio": c / cp if cp > 0 else math.nan,
                "sliding_share": sliding_share(r), "first_slide": first_slide_time(r),
                "slide_fn": sliding_normal_force(r)}

    out = one(general)
    if out["steps"] == 0:
        return {**out, "verdict": NOT_MEASURED, "measure": "no steps"}
    out["verdict"] = SUPPORTED if out["ratio"] < LOWER_RATIO and out["sliding_share"] > 0 else CONTRADICTED
    if out["sliding_share"] == 0 and not complete:
        out["verdict"] = NOT_MEASURED
    text = (f"sum |q'|\u00b2 dt = {_fmt(out['cost'])} rad\u00b2/s vs {_fmt(out['cost_pure'])} with pure rolling "
            f"(ratio {_fmt(out['ratio'])}); sliding in {_pct(out['sliding_share'])} of contact-steps")
    if floor is not None:
        out["floor"] = one(floor)
        text += (f"; with a {floor_of(floor)} floor: ratio {_fmt(out['floor']['ratio'])}, sliding "
                 f"{_pct(out['floor']['sliding_share'])}")
    if rolling is not None:
        out["rolling"] = one(rolling)
        text += f"; rolling with free spin (no slip): ratio {_fmt(out['rolling']['ratio'])}"
    if out["verdict"] == NOT_MEASURED:
        text += f" (no contact slides within the shortened horizon of {out['steps']} steps)"
    out["measure"] = text
    return out


def floor_of(r: Result) -> str:
    """The force floor of a reproduction plan, from ``meta.reproduce`` (else "positive")."""
    f = r.meta.get("reproduce", {}).get("force_min")
    return f"{f:g} N" if f is not None else "positive"


def claim_objectives_differ(runs: dict, complete: bool = True) -> dict:
    """Paper: with sliding, different objectives give different motions (several motions can be had by
    choosing the index, where rolling alone gives one).

    ``runs``: ``{name: Result}`` of general-mode plans with different objectives. Plans whose joint
    velocities agree within :data:`DIFFER_TOL` everywhere count as one motion. Supported when the
    objectives give two distinct motions or more; not measured when no plan slides on a shortened
    horizon (``complete`` false).
    """
    names = list(runs)
    pairs = []
    for na, nb in itertools.combinations(names, 2):
        pairs.append({"a": na, "b": nb, **qdot_difference(runs[na], runs[nb])})
    if not pairs or any(p["steps"] == 0 for p in pairs):
        return {"pairs": pairs, "verdict": NOT_MEASURED, "measure": "fewer than two plans with steps"}
    group = {n: n for n in names}  # union-find of "same motion"

    def root(n):
        while group[n] != n:
            n = group[n]
        return n

    for p in pairs:
        if p["max_abs"] <= DIFFER_TOL:
            group[root(p["b"])] = root(p["a"])
    motions = {}
    for n in names:
        motions.setdefault(root(n), []).append(n)
    shares = {name: sliding_share(r) for name, r in runs.items()}
    out = {"pairs": pairs, "distinct": len(motions), "motions": list(motions.values()), "sliding_share": shares,
           "verdict": SUPPORTED if len(motions) >= 2 else CONTRADICTED}
    same = [m for m in motions.values() if len(m) > 1]
    out["measure"] = (f"{len(names)} objectives give {len(motions)} distinct motion{'s' if len(motions) != 1 else ''}"
                      + (" (" + "; ".join(" = ".join(m) for m in same) + ")" if same else "") + ": "
                      + "; ".join(f"{p['a']} vs {p['b']}: {_dq(p)}" for p in pairs)
                      + "; sliding contact-steps: " + ", ".join(f"{k} {_pct(v)}" for k, v in shares.items()))
    if not complete and not any(v > 0 for v in shares.values()):
        out["verdict"] = NOT_MEASURED
        out["measure"] += " (no contact slides within the shortened horizon)"
    return out


def claim_similar(slip: Result, pure: Result) -> dict:
    """Paper: min |v_t| gives results similar to pure rolling (Figs. 13-15 vs 10-12).

    Supported when the RMS joint-velocity difference is below :data:`SIMILAR_RTOL` of pure rolling's.
    """
    d = qdot_difference(slip, pure)
    if d["steps"] == 0:
        return {**d, "verdict": NOT_MEASURED, "measure": "no steps"}
    out = {**d, "sliding_share": sliding_share(slip),
           "max_slip": float(np.max(plots.tangential_slip(slip))) if slip.n_steps else math.nan}
    out["verdict"] = SUPPORTED if d["rel_rms"] < SIMILAR_RTOL else CONTRADICTED
    diff = (f"RMS |\u0394q'| = {_pct(d['rel_rms'])} of pure rolling's, max |\u0394q'| = {_fmt(d['max_abs'])} rad/s"
            if d["max_abs"] >= QDOT_NOISE else f"max |\u0394q'| < {_tol(QDOT_NOISE)} rad/s")
    out["measure"] = (f"{diff}; the min-slip plan slides in {_pct(out['sliding_share'])} of contact-steps, max slip "
                      f"speed {_eq(out['max_slip'], SLIP_NOISE)} m/s")
    return out


# ----------------------------------------------------------------------------------------------------
# running
def _run_case(case: Case, steps: int, path: Path, progress) -> Result:
    planner = paper.paper_planner(case.objective, case.modes, force_min=case.force_min, mu=case.mu, steps=steps)
    cb = (lambda done, total: progress(case.key, done, total)) if progress is not None else None
    result = planner.run(steps=steps, out=None, on_stop="return", progress=cb)
    meta = dict(result.meta)
    meta["reproduce"] = {"case": case.key, "objective": case.objective, "modes": case.modes,
                         "force_min": case.force_min, "mu": case.mu}
    from handplan.results import read_result, write_result

    write_result(path, result.arrays, meta)
    return read_result(path)


def _open_choices(results: dict, steps: int) -> list[tuple[str, str, str, str]]:
    """Rows (choice, the paper, value used, why) of the choices the paper leaves open."""
    from handplan.model.catalogue import paper_hand
    from handplan.step.selection import ModeSelector
    from handplan.step.objectives import PRESETS, REG
    from handplan.planner import PlannerSettings

    r0 = results["min-force"]
    hand = paper_hand()
    lower, upper = np.asarray(hand.lower), np.asarray(hand.upper)
    used = {"qdot": 0.0, "qddot": 0.0, "fn": 0.0, "margin": math.inf}
    for r in results.values():
        if r.n_steps == 0:
            continue
        qd = np.vstack((np.zeros((1, r.qdot.shape[1])), r.qdot))
        used["qdot"] = max(used["qdot"], float(np.max(np.abs(r.qdot))))
        used["qddot"] = max(used["qddot"], float(np.max(np.abs(np.diff(qd, axis=0) / np.diff(r.t)[:, None]))))
        used["fn"] = max(used["fn"], float(np.max(normal_force(r))))
        used["margin"] = min(used["margin"], float(np.min(np.minimum(r.q - lower, upper - r.q))))
    def limit(j):
        if np.isclose(-lower[j], upper[j]):
            return f"\u00b1{_fmt(float(upper[j]))} rad"
        return f"[{lower[j]:.4g}, {upper[j]:.4g}] rad"

    j1, jo = limit(0), limit(1)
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
         f"docs/paper-task.md; largest reached in any case: {_fmt(used['qdot'])} rad/s, {_fmt(used['qddot'])} rad/s\u00b2"),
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


def _sweep_figure(sweep: list[dict], pure_cost: Callable[[int], float], outdir: Path, formats) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=plots.FIGSIZE, dpi=plots.DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots(1, 2)
    mu = np.array([s["mu"] for s in sweep])
    cost = np.array([s["cost"] for s in sweep])
    full = np.array([s["stopped"] is None for s in sweep])
    ax[0].plot(mu, cost, color="k", lw=1.2, label="general modes")
    ax[0].plot(mu[full], cost[full], "ko")
    if (~full).any():
        ax[0].plot(mu[~full], cost[~full], "o", mfc="white", mec="k", label="run stopped early (partial sum)")
        for s in sweep:
            if s["stopped"] is not None:
                ax[0].annotate(f"stopped at t = {s['stopped']['time']:g} s\n({s['stopped']['reason']})",
                               (s["mu"], s["cost"]), textcoords="offset points", xytext=(8, -24), fontsize=7)
    ref = np.array([pure_cost(s["steps"]) for s in sweep])
    ax[0].plot(mu, ref, color="0.5", ls="--", marker="s", ms=4,
               label=f"pure rolling (\u03bc = {paper.MU:g} plan), same steps")
    ax[0].set_xlabel("friction coefficient \u03bc [-]")
    ax[0].set_ylabel("\u03a3 |q\u0307|\u00b2 \u0394t [rad\u00b2/s]")
    ax[0].set_ylim(bottom=0)
    ax[0].grid(True, alpha=0.3)
    ax[0].legend(loc="best", fontsize=7)
    k = len(sweep[0]["share_per_finger"])
    for i in range(k):
        ax[1].plot(mu, [100 * s["share_per_finger"][i] for s in sweep], color=plots.finger_colour(i),
                   ls=plots.CASE_STYLES[i], marker="o", label=sweep[0]["fingers"][i])
    ax[1].plot(mu, [100 * s["sliding_share"] for s in sweep], color="k", lw=2, label="all contacts")
    ax[1].set_xlabel("friction coefficient \u03bc [-]")
    ax[1].set_ylabel("sliding contact-steps [%]")
    ax[1].set_ylim(-2, 102)
    ax[1].grid(True, alpha=0.3)
    ax[1].legend(loc="best", fontsize=7)
    fig.suptitle("Friction sweep: min-joint-velocity, general modes, floor 0 N", fontsize=11)
    return plots.save_figure(fig, outdir, "friction_sweep", formats)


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


def reproduce(outdir, steps: int | None = None, progress: Callable[[str, int, int], None] | None = None,
              formats=("png", "svg"), verbose: bool = True,
              stages: Callable[[str, int, int, str], None] | None = None) -> Path:
    """Reproduce the paper's section 6 in ``outdir`` and write ``outdir/report.md``.

    Args:
        outdir: Output folder (created if needed): ``plans/`` (the ``.npz`` plans, ``plans/sweep/``
            the friction sweep), ``figures/`` (per case, ``comparison/``, ``friction_sweep``),
            ``summary.json`` (every number of the report) and ``report.md``.
        steps: Number of steps of every run (default the paper's 200, i.e. 1 s). A smaller number plans
            the first ``steps`` steps of the same profile (a shortened horizon): claims that need a
            phase beyond it are reported "not measured".
        progress: ``progress(case, done, total)`` after each planned step of each run (``case`` is the
            case key or ``"sweep mu=<mu>"``).
        formats: Figure formats (:data:`handplan.plots.SUPPORTED_FORMATS`).
        verbose: Print the key numbers.
        stages: ``stages(stage, k, n, label)``: ``("case", k, n, key)`` before the k-th of the n runs
            (k from 1), then ``("figures", k, n, what)`` after each of the n groups of figures.

    Returns:
        The path of ``report.md``.

    Raises:
        ReproduceError: Bad ``steps``, unwritable ``outdir``.
        handplan.plots.PlotError: Bad ``formats``.
    """
    if steps is None:
        steps = paper.STEPS
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ReproduceError(f"steps must be a whole number of steps >= 1, got {steps!r}")
    steps = int(steps)
    formats = _formats(formats)
    root = Path(outdir)
    if root.exists() and not root.is_dir():
        raise ReproduceError(f"{root}: exists and is not a folder")
    try:
        for sub in ("plans/sweep", "figures"):
            (root / sub).mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ReproduceError(f"{root}: cannot create the output folder ({err.strerror or err})") from None
    say = print if verbose else (lambda *a, **k: None)
    t_start = time.perf_counter()

    # -- runs
    results: dict[str, Result] = {}
    n_runs = len(CASES) + sum(1 for mu in SWEEP_MU if mu != paper.MU)
    stage = stages if stages is not None else (lambda *a: None)
    for k, case in enumerate(CASES, 1):
        stage("case", k, n_runs, case.key)
        t0 = time.perf_counter()
        r = _run_case(case, steps, root / "plans" / f"{case.key}.npz", progress)
        results[case.key] = r
        stop = f", STOPPED at step {r.stopped['step']} ({r.stopped['reason']})" if r.stopped else ""
        say(f"[reproduce] {case.key}: {r.n_steps} steps in {time.perf_counter() - t0:.1f} s{stop}", flush=True)
    sweep, sweep_results = [], []
    for mu in SWEEP_MU:
        if mu == paper.MU:
            r = results["min-joint-velocity"]  # the same run: reuse it
        else:
            case = Case(f"mu_{mu:g}", "min-joint-velocity", "general", 0.0, mu=mu)
            stage("case", len(CASES) + 1 + [m for m in SWEEP_MU if m != paper.MU].index(mu), n_runs,
                  f"sweep mu={mu:g}")
            cb = (lambda c, d, t, mu=mu: progress(f"sweep mu={mu:g}", d, t)) if progress is not None else None
            r = _run_case(case, steps, root / "plans" / "sweep" / f"mu_{mu:g}.npz", cb)
        sweep_results.append(r)
        sweep.append({"mu": mu, "steps": r.n_steps, "stopped": r.stopped, "cost": joint_velocity_cost(r),
                      "sliding_share": sliding_share(r), "share_per_finger": sliding_share_per_contact(r).tolist(),
                      "fingers": r.finger_names,
                      "file": (root / "plans" / "sweep" / f"mu_{mu:g}.npz") if mu != paper.MU
                      else root / "plans" / "min-joint-velocity.npz"})
        say(f"[reproduce] sweep mu = {mu:g}: {r.n_steps} steps, sum |q'|^2 dt = {_fmt(sweep[-1]['cost'])}, "
            f"sliding {_pct(sweep[-1]['sliding_share'])}", flush=True)

    for s_, r in zip(sweep, sweep_results):
        s_["dqdot_vs_ref"] = qdot_difference(r, results["min-joint-velocity"])["max_abs"]

    # -- figures
    figdir = root / "figures"
    written = []
    n_groups = len(CASES) + 2
    for k, case in enumerate(CASES, 1):
        r = results[case.key]
        if r.n_steps:
            kinds = ("joint_velocity",) if case.key in REFERENCE_CASES else None
            written += plots.plot_result(r, figdir / case.key, formats, label=case.label, kinds=kinds)
        stage("figures", k, n_groups, case.key)
    main = ["min-force", "pure-rolling", "min-slip", "min-joint-velocity", "min-joint-velocity-floor-0.01",
            "min-joint-acceleration"]
    main = [k for k in main if results[k].n_steps]
    by_key = {c.key: c for c in CASES}
    if len(main) > 1:
        written += plots.plot_comparison([results[k] for k in main], figdir / "comparison", formats,
                                         [by_key[k].label for k in main])
    stage("figures", n_groups - 1, n_groups, "comparison")
    pure = results["pure-rolling"]
    written += _sweep_figure(sweep, lambda n: joint_velocity_cost(pure, n), figdir, formats)
    stage("figures", n_groups, n_groups, "friction sweep")

    # -- claims
    complete = steps >= paper.STEPS
    claims = [
        ("Figs. 7-9: the object's weight is carried mostly by finger III's z-force (min |F|)",
         claim_weight(results["min-force"])),
        ("Figs. 7-9: inertia forces appear during the acceleration and deceleration (min |F|)",
         claim_inertia(results["min-force"])),
        ("Figs. 10-12 and conclusion: with pure rolling the motion is unique, whatever the objective",
         claim_unique(results["pure-rolling"], results["pure-rolling-min-joint-velocity"],
                      (results["rolling-min-force"], results["rolling-min-joint-velocity"]))),
        ("Figs. 13-15: min |v_t| gives results similar to pure rolling",
         claim_similar(results["min-slip"], results["pure-rolling"])),
        ("Figs. 16-18: min |q'| + |F| lowers the joint velocities by letting contacts slide",
         claim_sliding_lowers(results["min-joint-velocity"], pure, results["min-joint-velocity-floor-0.01"],
                              results["rolling-min-joint-velocity"], complete)),
        ("Conclusion: with sliding, different objectives give different motions",
         claim_objectives_differ({k: results[k] for k in ("min-force", "min-slip", "min-joint-velocity",
                                                          "min-joint-acceleration")}, complete)),
    ]

    # -- report
    names = results["min-force"].finger_names
    L = []
    L += ["# handplan reproduction of the paper's section 6", "",
          "*A Quasistatic Manipulation for Multifingered Robotic Hands*, section 6: three fingers re-orienting a "
          "circular cylinder. Generated by `handplan.reproduce.reproduce` "
          f"(handplan {__version__}); every number below is computed from the plans in `plans/`. "
          "Regenerate with `handplan reproduce -o DIR" + ("" if steps == paper.STEPS else f" --steps {steps}") + "`.",
          ""]
    horizon = float(results["min-force"].t[-1]) if results["min-force"].n_steps else 0.0
    if steps != paper.STEPS:
        L += [f"> **Shortened horizon:** {steps} steps (t <= {_fmt(steps * paper.DT)} s) of the paper's "
              f"{paper.STEPS} ({_fmt(paper.STEPS * paper.DT)} s): the first {steps} steps of the same profile. "
              "Claims that need a phase beyond the horizon are *not measured*.", ""]
    # cases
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
    # claims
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
    # floor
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
    notes = _notes(results, sweep)
    if notes:
        L += ["## Observations", ""] + [f"- {x}" for x in notes] + [""]
    # figures in the paper's layout
    fd = figdir
    colours = ", ".join(f"{n} {plots.FINGER_COLOUR_NAMES[i % len(plots.FINGER_COLOUR_NAMES)]}"
                        for i, n in enumerate(names))
    L += ["## Figures in the paper's layout", "",
          f"Colours: one per finger in every figure of a plan ({colours}); components and joints by line style and shade; "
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
    # beyond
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
    # sweep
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
    # choices
    L += ["## Choices the paper leaves open", "", "| choice | the paper | value used | why |", "|---|---|---|---|"]
    for row in _open_choices(results, steps):
        L.append(_row(*row))
    L.append("")
    report = root / "report.md"
    report.write_text("\n".join(L), encoding="utf-8")

    summary = {"handplan_version": __version__, "steps": steps,
               "cases": {c.key: {"objective": c.objective, "modes": c.modes, "force_min": c.force_min, "mu": c.mu,
                                 "steps": results[c.key].n_steps, "stopped": results[c.key].stopped,
                                 "joint_velocity_cost": joint_velocity_cost(results[c.key]),
                                 "force_cost": force_cost(results[c.key]),
                                 "sliding_share": sliding_share(results[c.key])} for c in CASES},
               "claims": [{"claim": c, **res} for c, res in claims],
               "sweep": [{k: (str(v) if isinstance(v, Path) else v) for k, v in s.items()} for s in sweep]}
    (root / "summary.json").write_text(json.dumps(_clean(summary), indent=1, sort_keys=True),
                                       encoding="utf-8")
    say("[reproduce] claims:")
    for i, (claim, res) in enumerate(claims, 1):
        say(f"  {i}. {res['verdict'].upper()}: {claim}\n     {res['measure']}")
    say(f"[reproduce] {len(written)} figure files; report {report} ({time.perf_counter() - t_start:.0f} s)")
    return report


def _clean(o):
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


__all__ = ["reproduce", "CASES", "SWEEP_MU", "Case", "ReproduceError", "claim_weight", "claim_inertia",
           "claim_unique", "claim_sliding_lowers", "claim_objectives_differ", "claim_similar", "inertial_jumps",
           "joint_velocity_cost", "force_cost", "sliding_share", "qdot_difference"]
