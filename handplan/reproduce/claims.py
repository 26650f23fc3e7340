"""The paper's claims and the measures behind them (:mod:`handplan.reproduce`): pure functions of plans."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from handplan import plots
from handplan.reproduce.text import QDOT_NOISE, SLIP_NOISE, _dq, _eq, _fmt, _pct, _tol
from handplan.results import Result, normal_force, sliding, sliding_share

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
    def one(r: Result) -> dict:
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

    def root(n: str) -> str:
        while group[n] != n:
            n = group[n]
        return n

    for p in pairs:
        if p["max_abs"] <= DIFFER_TOL:
            group[root(p["b"])] = root(p["a"])
    motions: dict[str, list[str]] = {}
    for n in names:
        motions.setdefault(root(n), []).append(n)
    shares = {name: sliding_share(r) for name, r in runs.items()}
    out: dict[str, Any] = {"pairs": pairs, "distinct": len(motions), "motions": list(motions.values()),
                           "sliding_share": shares, "verdict": SUPPORTED if len(motions) >= 2 else CONTRADICTED}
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
    """Paper: min :math:`|v_t|` gives results similar to pure rolling (Figs. 13-15 vs 10-12).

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


def paper_claims(results: dict, complete: bool = True) -> list[tuple[str, dict]]:
    """``(the paper's claim, its measure)`` for each claim of the report, from the plans of
    :data:`handplan.reproduce.CASES`
    (``results``: ``{case key: Result}``); ``complete``: the horizon is the paper's whole motion."""
    pure = results["pure-rolling"]
    return [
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
