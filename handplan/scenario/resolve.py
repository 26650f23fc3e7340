"""A scenario checked as a whole and its defaults filled in (:func:`resolve`): each field against its kind
(:mod:`handplan.scenario.schema`), its range, and its consistency with the others."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from handplan.scenario.fields import scenario_fields
from handplan.scenario.schema import (
    GAIT_SCHEDULE_KEYS,
    MAX_STEPS,
    MIN_DURATION,
    QUATERNION_TOL,
    RANGES,
    REQUIRED,
    SCHEMA,
    START_TOL,
    UNITS,
    VECTOR_BOUNDS,
    _check,
    _err,
    _finite,
    _fmt,
    _short,
    _suggest,
)


def resolve(data: dict, source: str | None = None) -> dict:
    """Validate a scenario and fill in every default.

    Every field is checked for its type, its range (:data:`RANGES`, :data:`VECTOR_BOUNDS`) and its
    consistency with the others (force bounds ordered, joint limits ordered, waypoint times increasing,
    unit quaternions, a positive-definite inertia...).

    Raises:
        ScenarioError: For a missing required field, a wrong type or value, or an unknown key; it names
            the file, the dotted field and the value.
    """
    if not isinstance(data, dict):
        raise _err("a scenario must be a table", None, data, source)
    out: dict[str, dict[str, Any]] = {}
    for section in data:
        if section not in SCHEMA:
            raise _err(f"unknown section '{section}'{_suggest(section, SCHEMA)}", str(section), None, source)
        if not isinstance(data[section], dict):
            raise _err(f"'{section}' must be a table ([{section}])", section, data[section], source)
    for section, fields in SCHEMA.items():
        given = data.get(section, {})
        sec = {}
        for key in given:
            if key not in fields:
                raise _err(f"unknown key '{key}'{_suggest(key, fields)}", f"{section}.{key}", None, source)
        for key, (kind, default, _doc) in fields.items():
            field = f"{section}.{key}"
            if key in given:
                sec[key] = _check(kind, given[key], field, source)
            elif default is REQUIRED:
                raise _err("is required", field, None, source)
            else:
                sec[key] = copy.deepcopy(default)
        out[section] = sec
    _consistency(out, source)
    _gait_schedule(out["gait"], source)
    _timings(out, source)
    _waypoint_start(out, set(data.get("object", {})), source)
    return out


def _gait_schedule(g: dict, source: str | None) -> None:
    """``gait.mode`` and each ``[[gait.schedule]]`` entry on its own: its keys, a time >= 0 [s], a finger (a name
    or an index >= 0), a target of 2 numbers, a duration and a clearance in :data:`RANGES`' ranges
    (``g["schedule"]`` is replaced by the checked entries). The times against the plan's duration and the
    fingers against the hand are checked when the planner is built (:mod:`handplan.scenario.build`)."""
    from handplan.gait.schedule import GAIT_MODES

    if g["mode"] not in GAIT_MODES:
        raise _err(f"unknown gait mode '{g['mode']}'{_suggest(g['mode'], GAIT_MODES)}", "gait.mode", None, source)
    entries = g["schedule"]
    if entries is None:
        return
    out = []
    for i, e in enumerate(entries):
        f = f"gait.schedule[{i}]"
        for key in e:
            if key not in GAIT_SCHEDULE_KEYS:
                raise _err(f"unknown key '{key}'{_suggest(key, GAIT_SCHEDULE_KEYS)}", f"{f}.{key}", None, source)
        for key in ("time", "finger"):
            if key not in e:
                raise _err(f"needs '{key}' (a release: time [s], finger, and optionally target, duration, clearance)",
                           f, None, source)
        entry = {"time": _check("float", e["time"], f"{f}.time", source)}
        if not 0 <= entry["time"] <= 1e5:
            raise _err(f"must be a time in [0, 1e5] s, got {_fmt(entry['time'])}", f"{f}.time", entry["time"], source)
        finger = e["finger"]
        if isinstance(finger, bool) or not isinstance(finger, (str, int)) or (isinstance(finger, int) and finger < 0):
            raise _err("must be a fingertip's name (e.g. \"index\") or its index (0, 1, ...)", f"{f}.finger", finger,
                       source)
        entry["finger"] = finger
        if "target" in e:
            target = _check("floats", e["target"], f"{f}.target", source)
            if len(target) != 2:
                raise _err(f"must be 2 object surface coordinates [u1, u2], got {len(target)} numbers",
                           f"{f}.target", e["target"], source)
            entry["target"] = target
        for key in ("duration", "clearance"):
            if key in e:
                v = _check("float", e[key], f"{f}.{key}", source)
                lo, hi, lo_open = RANGES[f"gait.{key}"]
                if lo_open and not v > lo or not lo_open and not v >= lo or not v <= hi:
                    want = f"positive, at most {_fmt(hi)}" if lo_open else f"in [{_fmt(lo)}, {_fmt(hi)}]"
                    raise _err(f"must be {want} {UNITS[f'gait.{key}']}, got {_fmt(v)}", f"{f}.{key}", v, source)
                entry[key] = v
        out.append(entry)
    g["schedule"] = out


def _timings(s: dict, source: str | None) -> None:
    """Durations of at least :data:`MIN_DURATION` (a microsecond): a ramp, a hold (or 0), the planned
    duration, and each gap between waypoint times. Shorter ones are typos that would give a NaN or an
    acceleration of 1e400."""
    m, pl = s["motion"], s["planner"]
    us = f"{MIN_DURATION:g} s (a microsecond)"
    if m["ramp"] < MIN_DURATION:
        raise _err(f"must be at least {us}, got {m['ramp']!r}", "motion.ramp", m["ramp"], source)
    if 0 < m["hold"] < MIN_DURATION:
        raise _err(f"must be 0 or at least {us}, got {m['hold']!r}", "motion.hold", m["hold"], source)
    if pl["duration"] is not None and pl["duration"] < MIN_DURATION:
        raise _err(f"must be at least {us}, got {pl['duration']!r}", "planner.duration", pl["duration"], source)
    times = m["times"]
    if times is not None:
        for i, (a, b) in enumerate(zip(times, times[1:])):
            if not b - a >= MIN_DURATION:
                raise _err(f"times[{i}] = {a!r} and times[{i + 1}] = {b!r} s are less than {us} apart: waypoint "
                           "times must increase by at least that", "motion.times", times, source)


def _waypoint_start(s: dict, given: set, source: str | None) -> None:
    """A waypoints motion starts at its first pose: ``[object]`` position and orientation, when given,
    must be that pose (else the plan would start elsewhere than the scenario says); when not given, they
    are set to it, so ``meta.scenario`` records where the object really starts."""
    o, m = s["object"], s["motion"]
    if m["type"] != "waypoints" or not m["poses"]:
        return
    first = m["poses"][0]
    if "position" in given:
        d = math.dist(o["position"], first[:3])
        if d > START_TOL:
            raise _err(f"{o['position']} is {d:.3g} m from the first waypoint motion.poses[0] = {first[:3]}: a "
                       "waypoints motion starts at its first pose; make the two agree or drop object.position",
                       "object.position", None, source)
    if "orientation" in given:
        q, p = np.array(o["orientation"]), np.array(first[3:])
        angle = 2 * math.acos(min(1.0, abs(float(q @ p)) / (np.linalg.norm(q) * np.linalg.norm(p))))
        if angle > START_TOL:
            raise _err(f"{o['orientation']} is {angle:.3g} rad from the first waypoint's orientation "
                       f"motion.poses[0][3:] = {first[3:]}: a waypoints motion starts at its first pose; make the "
                       "two agree or drop object.orientation", "object.orientation", None, source)
    o["position"], o["orientation"] = list(first[:3]), list(first[3:])


def _in_range(field: str, v: Any, source: str | None) -> None:
    lo, hi, lo_open = RANGES[field]
    unit = f" {UNITS[field]}" if field in UNITS else ""
    if lo_open and not v > lo or not lo_open and not v >= lo or not v <= hi:
        if lo_open and lo == 0:
            want = f"positive, at most {_fmt(hi)}{unit}"
        else:
            want = f"in [{_fmt(lo)}, {_fmt(hi)}]{unit}" if not lo_open else f"in ({_fmt(lo)}, {_fmt(hi)}]{unit}"
        raise _err(f"must be {want}, got {_fmt(v)}", field, v, source)


def _quaternion(q: Any, field: str, source: str | None) -> None:
    norm = math.sqrt(sum(x * x for x in q)) if len(q) == 4 else math.nan
    if not abs(norm - 1.0) <= QUATERNION_TOL:
        what = f"norm {norm:.6g}" if len(q) == 4 else f"{len(q)} numbers"
        raise _err(f"must be a unit quaternion [x, y, z, w], got {_short(q)} ({what})", field, q, source)


def _inertia(value: Any, source: str | None) -> None:
    field = "object.inertia"
    if not (isinstance(value, list) and len(value) == 3
            and all(isinstance(row, list) and len(row) == 3 and all(_finite(x) for x in row) for row in value)):
        raise _err("must be a 3x3 matrix of finite numbers [kg m^2], e.g. [[Ixx, 0, 0], [0, Iyy, 0], [0, 0, Izz]]",
                   field, value, source)
    inertia = np.array(value, dtype=float)
    if np.abs(inertia).max() > 1e4:
        raise _err("has entries beyond 1e4 kg m^2", field, value, source)
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(inertia).max())):
        raise _err("must be symmetric", field, value, source)
    ev = np.linalg.eigvalsh(inertia)
    if ev[0] <= 0 or ev[0] + ev[1] < ev[2] * (1 - 1e-12):
        raise _err(f"is not physical: its principal moments {[float(f'{e:.6g}') for e in ev]} kg m^2 must be "
                   "positive and each at most the sum of the other two", field, value, source)


def _weights(value: Any, source: str | None) -> dict:
    from handplan.step.objectives import TERMS

    field = "planner.weights"
    if not isinstance(value, dict) or not value:
        raise _err(f"must be a table of objective terms and weights, e.g. {{contact-force = 1.0, "
                   f"joint-velocity = 0.1}}; terms: {', '.join(TERMS)}", field, value, source)
    out = {}
    for term, w in value.items():
        if term not in TERMS:
            raise _err(f"unknown objective term '{term}'{_suggest(term, TERMS)}", f"{field}.{term}", None, source)
        if not _finite(w) or not 0 <= w <= 1e6:
            raise _err(f"must be a finite weight in [0, 1e6], got {_short(w)}", f"{field}.{term}", w, source)
        out[term] = float(w)
    if not any(w > 0 for w in out.values()):
        raise _err("needs at least one positive weight", field, value, source)
    return out


def _grip_margin_fits(lim: dict, contact: dict, source: str | None) -> None:
    r"""``limits.grip_margin`` against friction and the force bounds: a margin ``m`` needs friction, and
    it implies a normal force of at least :math:`m\sqrt{1+\mu^2c^2}/(\mu c)`, :math:`c = \cos(\pi/N)`
    (``handplan.step.limits.GripMarginLimit``), which must not exceed ``limits.force_max``."""
    m, mu, facets = lim["grip_margin"], contact["mu"], contact["facets"]
    if not mu > 0:
        raise _err("needs friction (contact.mu > 0): without it the friction cone is the normal's ray and no force "
                   "is inside it", "limits.grip_margin", m, source)
    c = mu * math.cos(math.pi / facets)
    floor = m * math.sqrt(1 + c * c) / c
    if floor > lim["force_max"]:
        raise _err(f"asks each normal force to be at least {floor:.4g} N (the margin over sin beta, beta the pyramid's "
                   f"half-angle at mu = {mu:g}, {facets} facets), more than limits.force_max ({lim['force_max']:g} N)",
                   "limits.grip_margin", m, source)


def _consistency(s: dict, source: str | None) -> None:
    """The checks across fields, in this order: the object, the limits, the planner, the motion, the hand
    and the mode set (the first one that fails raises)."""
    _object_consistency(s, source)
    _limits_consistency(s["limits"], s["contact"], source)
    _planner_consistency(s["planner"], source)
    _motion_consistency(s["motion"], source)
    if s["hand"]["name"] is None and s["hand"]["urdf"] is None:
        raise _err("give a named hand (name = \"paper\") or a urdf with fingertips", "hand.name", None, source)
    from handplan.step.selection import MODE_SETS  # the mode selector's names, checked here to name the nearest one

    pl = s["planner"]
    if pl["modes"] not in MODE_SETS:
        raise _err(f"unknown mode set '{pl['modes']}'{_suggest(pl['modes'], MODE_SETS)}", "planner.modes", None,
                   source)


def _object_consistency(s: dict, source: str | None) -> None:
    """The object's shape and its dimensions, every field's range and vector bound, the object's
    orientation and inertia."""
    o = s["object"]
    shapes = ("cylinder", "sphere", "ellipsoid")
    if o["shape"] not in shapes:
        raise _err(f"unknown shape '{o['shape']}'{_suggest(o['shape'], shapes)}", "object.shape", None, source)
    if o["shape"] in ("cylinder", "sphere") and o["radius"] is None:
        raise _err(f"is required for a {o['shape']} [m]", "object.radius", None, source)
    if o["shape"] == "cylinder" and o["length"] is None:
        raise _err("is required for a cylinder [m]", "object.length", None, source)
    if o["shape"] == "ellipsoid" and (o["axes"] is None or len(o["axes"]) != 3):
        raise _err("an ellipsoid needs 3 semi-axes [m]", "object.axes", o["axes"], source)
    for field in RANGES:
        section, key = field.split(".")
        v = s[section][key]
        if v is not None:
            _in_range(field, v, source)
    for field, bound in VECTOR_BOUNDS.items():
        section, key = field.split(".")
        vec = s[section][key]
        if vec is not None and any(abs(x) > bound for x in vec):
            unit = f" {UNITS[field]}" if field in UNITS else ""
            raise _err(f"components must be at most {bound:g}{unit} in magnitude", field, vec, source)
    if o["shape"] == "ellipsoid" and not all(a > 0 for a in o["axes"]):
        raise _err("semi-axes must be positive [m]", "object.axes", o["axes"], source)
    _quaternion(o["orientation"], "object.orientation", source)
    if o["inertia"] is not None:
        _inertia(o["inertia"], source)


def _limits_consistency(lim: dict, c: dict, source: str | None) -> None:
    """The force bounds ordered, the grip margin within them, the joint limits paired and ordered."""
    if lim["force_min"] > lim["force_max"]:
        raise _err(f"must not exceed limits.force_max ({lim['force_max']:g} N), got {lim['force_min']:g}",
                   "limits.force_min", lim["force_min"], source)
    if lim["grip_margin"] > 0:
        _grip_margin_fits(lim, c, source)
    lower, upper = lim["joint_lower"], lim["joint_upper"]
    if lower is not None and upper is not None:
        if len(lower) != len(upper):
            raise _err(f"must have as many values as limits.joint_lower ({len(lower)})", "limits.joint_upper",
                       upper, source)
        for j, (a, b) in enumerate(zip(lower, upper)):
            if a > b:
                raise _err(f"joint {j}: the lower limit {a:g} rad exceeds the upper limit {b:g} rad "
                           "(limits.joint_upper)", "limits.joint_lower", None, source)


def _planner_consistency(pl: dict, source: str | None) -> None:
    """The planned duration within the steps one run may plan, the objective's weights or preset, a solver
    named (``pl["weights"]`` is replaced by its checked copy)."""
    if pl["steps"] is None and pl["duration"] is not None and pl["duration"] / pl["dt"] > MAX_STEPS:
        raise _err(f"is {pl['duration'] / pl['dt']:.3g} steps of planner.dt = {pl['dt']:g} s; at most {MAX_STEPS} "
                   "steps can be planned in one run", "planner.duration", pl["duration"], source)
    if pl["weights"] is not None:
        pl["weights"] = _weights(pl["weights"], source)
    else:
        from handplan.step.objectives import PRESETS

        if pl["objective"] not in PRESETS:
            raise _err(f"unknown objective preset '{pl['objective']}'{_suggest(pl['objective'], PRESETS)}",
                       "planner.objective", None, source)
    if not pl["solver"].strip():
        raise _err("must name a QP solver: proxsuite, or a qpsolvers solver (daqp, quadprog, ...)", "planner.solver",
                   pl["solver"], source)


def _motion_consistency(m: dict, source: str | None) -> None:
    """The motion's type, a trapezoid's axis, the waypoints' times and poses (``m["poses"]`` is replaced by
    floats)."""
    types = ("trapezoid", "twist", "waypoints")
    if m["type"] not in types:
        raise _err(f"unknown motion type '{m['type']}'{_suggest(m['type'], types)}", "motion.type", None, source)
    if m["type"] == "trapezoid":  # the motion's own check of its axis, named motion.axis
        from handplan.model.motion import unit_axis

        with scenario_fields(source):
            unit_axis(m["axis"], "axis", "TrapezoidRotation")
    if m["type"] == "waypoints" or m["poses"] is not None:
        times, poses = m["times"], m["poses"]
        if times is None or len(times) < 2:
            raise _err("a waypoints motion needs at least 2 times [s]", "motion.times", times, source)
        if times[0] != 0 or any(b <= a for a, b in zip(times, times[1:])):
            raise _err("must start at 0 and increase strictly [s]", "motion.times", times, source)
        if not isinstance(poses, list) or len(poses) != len(times):
            raise _err(f"needs one pose [x, y, z, qx, qy, qz, qw] per time ({len(times)})", "motion.poses", poses,
                       source)
        for i, p in enumerate(poses):
            f = f"motion.poses[{i}]"
            if not (isinstance(p, list) and len(p) == 7 and all(_finite(x) for x in p)):
                raise _err("must be [x, y, z, qx, qy, qz, qw] (7 finite numbers)", f, p, source)
            if any(abs(x) > VECTOR_BOUNDS["object.position"] for x in p[:3]):
                raise _err(f"position components must be at most {VECTOR_BOUNDS['object.position']:g} m in magnitude",
                           f, p, source)
            _quaternion(p[3:], f, source)
        m["poses"] = [[float(x) for x in p] for p in poses]
