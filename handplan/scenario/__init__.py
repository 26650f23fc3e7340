"""Scenario files (TOML): a hand, an object, a grasp, a motion and the planner's settings.

Every field, its unit and default is listed in :data:`SCHEMA` (and in ``docs/scenarios.md``). A
scenario is validated field by field: a wrong type, value or an unknown key raises
:class:`handplan.exceptions.ScenarioError` naming the file, the dotted field and the value (unknown
keys get the nearest valid name). :func:`resolve` fills in every default; the resolved scenario is
saved in each plan's ``meta.scenario`` so a run can be repeated from it. :func:`build_planner` leaves the
checks of the core's own parameters to the core: it builds the core's objects inside
:func:`handplan.scenario.fields.scenario_fields`, which turns their
:class:`~handplan.exceptions.ParameterError` into a :class:`ScenarioError` naming the field
(``docs/bad-input.md``, "Two layers of bad values").

The paper's task ships as ``handplan/scenario/data/paper.toml`` and is the default scenario.
"""

from __future__ import annotations

import copy
import datetime
import difflib
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from handplan.exceptions import ContactError, MissingExtraError, ModelError, ScenarioError, SolverError, SurfaceError
from handplan.nesting import toml_nesting
from handplan.scenario.fields import scenario_fields

SCENARIO_DIR = Path(__file__).resolve().parent / "data"
DEFAULT_SCENARIO = SCENARIO_DIR / "paper.toml"

# field: (kind, default, description with unit). kind: "float", "int", "bool", "str", "vec3", "floats",
# "table" (free-form list of tables), "any". A default of REQUIRED must be given.
REQUIRED = object()
SCHEMA: dict[str, dict[str, tuple]] = {
    "hand": {
        "name": ("str", None, "a named hand: \"paper\", \"allegro_right\", \"allegro_left\" (docs/hands.md); "
                 "or give urdf and fingertips"),
        "urdf": ("str", None, "path to the hand's URDF (relative to the scenario file), or a package:// URI"),
        "fingertips": ("table", None, "list of {link, radius [m], centre [m], axes [m], distal, pole, name}: "
                       "radius and centre default to the link's collision sphere; axes (across, distal, pole) "
                       "make a half-ellipsoid tip; distal default [1, 0, 0], pole [0, 0, 1] (link frame)"),
        "package_dirs": ("any", None, "folders in which package:// paths resolve (relative to the scenario file; "
                         "example-robot-data's and the URDF's parent folders are always searched)"),
    },
    "object": {
        "shape": ("str", "cylinder", "cylinder | sphere | ellipsoid"),
        "radius": ("float", None, "radius [m] (cylinder, sphere), at most 10"),
        "length": ("float", None, "length [m] (cylinder, along body x), at most 10"),
        "axes": ("floats", None, "semi-axes [m] (ellipsoid)"),
        "mass": ("float", REQUIRED, "mass [kg], at most 1e4"),
        "com": ("vec3", None, "centre of mass in the body frame [m] (default: the solid's centre)"),
        "inertia": ("any", None, "3x3 inertia about the com, body axes [kg m^2] (default: uniform solid): symmetric, "
                    "positive principal moments, each at most the sum of the other two"),
        "position": ("vec3", [0.0, 0.0, 0.0], "initial position of the body frame in the palm frame [m] (waypoints: "
                     "the first pose)"),
        "orientation": ("floats", [0.0, 0.0, 0.0, 1.0], "initial orientation, quaternion x, y, z, w (waypoints: the "
                        "first pose)"),
    },
    "grasp": {
        "q": ("floats", None, "initial joint angles [rad], in the hand's joint order (Pinocchio's: "
              "meta.joint_names); with contacts: the inverse kinematics' starting guess"),
        "contacts": ("any", None, "object surface coordinates [u1, u2] of each fingertip's contact, in fingertip "
                     "order: the joints are found by inverse kinematics (give q or contacts)"),
        "tolerance": ("float", 1e-9, "largest distance [m] the inverse kinematics may leave between a fingertip "
                      "and its contact"),
    },
    "motion": {
        "type": ("str", "trapezoid", "trapezoid | twist | waypoints"),
        "axis": ("vec3", [1.0, 0.0, 0.0], "trapezoid: rotation axis (palm frame)"),
        "peak": ("float", 1.0, "trapezoid: peak angular velocity [rad/s], at most 1e3 in magnitude"),
        "ramp": ("float", 0.25, "trapezoid: duration of each ramp [s], at least 1e-6"),
        "hold": ("float", 0.5, "trapezoid: duration at peak speed [s], 0 or at least 1e-6"),
        "centre": ("vec3", [0.0, 0.0, 0.0], "trapezoid: a point of the axis [m]"),
        "repeat": ("bool", False, "trapezoid: loop the profile"),
        "linear": ("vec3", [0.0, 0.0, 0.0], "twist: velocity of the body origin [m/s]"),
        "angular": ("vec3", [0.0, 0.0, 0.0], "twist: angular velocity [rad/s]"),
        "times": ("floats", None, "waypoints: times [s], the first one 0, each at least 1e-6 after the one before"),
        "poses": ("any", None, "waypoints: poses [x, y, z, qx, qy, qz, qw] [m], one per time, unit quaternions; the "
                  "first one is the object's start (object.position and orientation, when given, must agree)"),
    },
    "contact": {
        "mu": ("float", 0.5, "friction coefficient, 0 to 100"),
        "facets": ("int", 8, "facets of the friction pyramid, 3 to 64"),
        "tolerance": ("float", 1e-4, "largest |gap| before a contact counts as lost [m], at most 0.01"),
    },
    "limits": {
        "velocity": ("float", 5.0, "joint velocity limit [rad/s] (> 0)"),
        "acceleration": ("float", 200.0, "joint acceleration limit [rad/s^2] (> 0)"),
        "force_min": ("float", 0.0, "lower bound of each normal force [N] (a positive floor = a minimum grip), "
                      "at most force_max"),
        "force_max": ("float", 20.0, "upper bound of each normal force [N] (> 0)"),
        "grip_margin": ("float", 0.0, "grip margin [N]: every contact's force at least this far inside each facet "
                        "of its friction pyramid (so every contact rolls, loaded; docs/method.md), 0 for none; needs "
                        "contact.mu > 0"),
        "joint_lower": ("floats", None, "joint lower limits [rad] (default: the URDF's)"),
        "joint_upper": ("floats", None, "joint upper limits [rad] (default: the URDF's)"),
    },
    "planner": {
        "dt": ("float", 0.005, "time step [s], 1e-5 to 1"),
        "duration": ("float", None, "planned time [s], at least 1e-6 (default: one cycle of the motion)"),
        "steps": ("int", None, "number of steps (overrides duration), at most 1e6"),
        "objective": ("str", "min-joint-velocity", "preset: min-force | min-slip | min-joint-velocity | "
                      "min-joint-acceleration"),
        "weights": ("any", None, "objective terms and weights instead of a preset, e.g. "
                    "{contact-force = 1.0, joint-velocity = 0.1}"),
        "modes": ("str", "general", "general (roll or slide) | rolling (no slip) | pure-rolling (no slip, no spin)"),
        "solver": ("str", "proxsuite", "proxsuite, or a qpsolvers solver (daqp, quadprog, osqp, clarabel, piqp, highs)"),
        "gap_gain": ("float", 1.0, "share of the measured gap closed per step (0 to 1)"),
        "enumerate_max": ("int", 4, "largest number of contacts for exhaustive mode enumeration"),
        "gravity": ("vec3", [0.0, 0.0, -9.81], "gravity [m/s^2] (palm frame)"),
    },
}


#: Ranges of the scalar fields, in their units: ``field: (low, high, low_open)`` (``high`` is inclusive).
#: Values beyond them are mistakes (a wrong unit or sign) the planner would not survive: an overflow, a
#: QP of millions of rows, a step of 1e-300 s... Vector fields bound each component (:data:`VECTOR_BOUNDS`).
RANGES = {
    "object.radius": (0.0, 10.0, True), "object.length": (0.0, 10.0, True), "object.mass": (0.0, 1e4, True),
    "motion.peak": (-1e3, 1e3, False), "motion.ramp": (0.0, 1e4, True), "motion.hold": (0.0, 1e4, False),
    "contact.mu": (0.0, 100.0, False), "contact.facets": (3, 64, False), "contact.tolerance": (0.0, 0.01, True),
    "limits.velocity": (0.0, 1e3, True), "limits.acceleration": (0.0, 1e6, True),
    "limits.force_min": (0.0, 1e5, False), "limits.force_max": (0.0, 1e5, True),
    "limits.grip_margin": (0.0, 1e5, False),
    "planner.dt": (1e-5, 1.0, False), "planner.duration": (0.0, 1e5, True), "planner.steps": (1, 10**6, False),
    "planner.gap_gain": (0.0, 1.0, True), "planner.enumerate_max": (0, 10, False),
}
#: Largest magnitude of each component of the vector fields (their units).
VECTOR_BOUNDS = {
    "object.axes": 10.0, "object.com": 10.0, "object.position": 10.0,
    "motion.axis": 1e6, "motion.centre": 10.0, "motion.linear": 100.0, "motion.angular": 1e3,
    "motion.times": 1e5, "limits.joint_lower": 1e3, "limits.joint_upper": 1e3, "planner.gravity": 1e3,
}
#: Largest number of steps a run may plan (the result is kept in memory).
MAX_STEPS = RANGES["planner.steps"][1]
#: Largest distance of a quaternion's norm from 1.
QUATERNION_TOL = 1e-3
#: Shortest duration a timing may have (a ramp, a hold, the gap between two waypoints) [s]: 1 us.
MIN_DURATION = 1e-6
#: Deepest nesting a scenario text may have (``handplan.nesting``; a scenario needs 4 or 5), and its size.
MAX_TOML_DEPTH, MAX_SCENARIO_BYTES = 24, 16 * 2**20
#: Largest distance [m] and angle [rad] between ``[object]``'s pose and the first waypoint.
START_TOL = 1e-6
UNITS = {"object.radius": "m", "object.length": "m", "object.mass": "kg", "motion.peak": "rad/s", "motion.ramp": "s",
         "motion.hold": "s", "contact.tolerance": "m", "limits.velocity": "rad/s", "limits.acceleration": "rad/s^2",
         "limits.force_min": "N", "limits.force_max": "N", "limits.grip_margin": "N", "planner.dt": "s",
         "planner.duration": "s", "object.axes": "m", "object.com": "m", "object.position": "m", "motion.centre": "m",
         "motion.linear": "m/s", "motion.angular": "rad/s", "motion.times": "s", "limits.joint_lower": "rad",
         "limits.joint_upper": "rad", "planner.gravity": "m/s^2"}


def _short(value, limit: int = 120) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 5] + " ...]"


def _err(msg, field, value, source):
    """A :class:`ScenarioError` whose message ends with the offending value (unless it shows it already)."""
    if value is not None and "got " not in msg:
        msg = f"{msg}, got {_short(value)}"
    return ScenarioError(msg, field=field, value=value, source=source)


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _subnormal(x) -> bool:
    """A non-zero float below the smallest normal one (2.2e-308): a typo or a unit gone wrong."""
    return isinstance(x, float) and x != 0.0 and abs(x) < sys.float_info.min


def _no_subnormal(values, field: str, source) -> None:
    for x in values:
        if _subnormal(x):
            raise _err(f"must be 0 or at least {sys.float_info.min:.3g} in magnitude (a normal number), got the "
                       f"subnormal {x!r}: a typo or a unit mistake", field, x, source)


def _fmt(v) -> str:
    """A bound or value as written: integers whole (1000001, not 1e+06), floats short."""
    return str(v) if isinstance(v, int) and not isinstance(v, bool) else f"{v:g}"


def _check(kind: str, value, field: str, source):
    if kind == "float":
        if not _finite(value):
            raise _err(f"must be a finite number, got {_short(value)}", field, value, source)
        _no_subnormal([value], field, source)
        return float(value)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise _err(f"must be an integer, got {_short(value)}", field, value, source)
        return int(value)
    if kind == "bool":
        if not isinstance(value, bool):
            raise _err(f"must be true or false, got {_short(value)}", field, value, source)
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise _err(f"must be a string, got {_short(value)}", field, value, source)
        return value
    if kind in ("vec3", "floats"):
        if not isinstance(value, (list, tuple)) or not all(_finite(x) for x in value):
            raise _err(f"must be a list of finite numbers, got {_short(value)}", field, value, source)
        if kind == "vec3" and len(value) != 3:
            raise _err(f"must be 3 numbers, got {len(value)}: {_short(value)}", field, value, source)
        _no_subnormal(value, field, source)
        return [float(x) for x in value]
    if kind == "table":
        if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
            raise _err("must be a list of tables ([[...]] in TOML)", field, value, source)
    when = _date_in(value)
    if when is not None:  # TOML dates and times mean nothing here (and do not go into a plan's JSON meta)
        raise _err(f"must not contain a date or time, got {when!r}", field, value, source)
    return copy.deepcopy(value)


def _date_in(value):
    """The first date, time or datetime inside ``value`` (lists and tables searched), or ``None``."""
    if isinstance(value, (datetime.date, datetime.time)):
        return value
    items = value.values() if isinstance(value, dict) else value if isinstance(value, list) else ()
    for item in items:
        found = _date_in(item)
        if found is not None:
            return found
    return None


def _suggest(key: str, valid) -> str:
    close = difflib.get_close_matches(str(key), [str(v) for v in valid], n=1, cutoff=0.5)
    return f"; did you mean '{close[0]}'?" if close else f"; valid: {', '.join(str(v) for v in valid)}"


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
    _timings(out, source)
    _waypoint_start(out, set(data.get("object", {})), source)
    return out


def _timings(s: dict, source) -> None:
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


def _waypoint_start(s: dict, given: set, source) -> None:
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


def _in_range(field: str, v, source) -> None:
    lo, hi, lo_open = RANGES[field]
    unit = f" {UNITS[field]}" if field in UNITS else ""
    if lo_open and not v > lo or not lo_open and not v >= lo or not v <= hi:
        if lo_open and lo == 0:
            want = f"positive, at most {_fmt(hi)}{unit}"
        else:
            want = f"in [{_fmt(lo)}, {_fmt(hi)}]{unit}" if not lo_open else f"in ({_fmt(lo)}, {_fmt(hi)}]{unit}"
        raise _err(f"must be {want}, got {_fmt(v)}", field, v, source)


def _quaternion(q, field: str, source) -> None:
    norm = math.sqrt(sum(x * x for x in q)) if len(q) == 4 else math.nan
    if not abs(norm - 1.0) <= QUATERNION_TOL:
        what = f"norm {norm:.6g}" if len(q) == 4 else f"{len(q)} numbers"
        raise _err(f"must be a unit quaternion [x, y, z, w], got {_short(q)} ({what})", field, q, source)


def _inertia(value, source) -> None:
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


def _weights(value, source) -> dict:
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


def _grip_margin_fits(lim: dict, contact: dict, source) -> None:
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


def _consistency(s: dict, source) -> None:
    o, lim, pl, c, m = s["object"], s["limits"], s["planner"], s["contact"], s["motion"]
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
    if s["hand"]["name"] is None and s["hand"]["urdf"] is None:
        raise _err("give a named hand (name = \"paper\") or a urdf with fingertips", "hand.name", None, source)
    from handplan.step.selection import MODE_SETS  # the mode selector's names, checked here to name the nearest one

    if pl["modes"] not in MODE_SETS:
        raise _err(f"unknown mode set '{pl['modes']}'{_suggest(pl['modes'], MODE_SETS)}", "planner.modes", None,
                   source)


def parse_value(text: str):
    """A ``--set`` value: a TOML value (number, bool, array, quoted string), else a bare string."""
    depth, _ = toml_nesting(f"v = {text}")
    if depth > MAX_TOML_DEPTH:
        raise ScenarioError(f"the value nests {depth} levels deep, more than {MAX_TOML_DEPTH}", source="--set",
                            value=text[:40])
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict, overrides: dict, source: str | None = None) -> dict:
    """Set dotted keys (``{"contact.mu": 0.3}``) in a raw scenario.

    Raises:
        ScenarioError: For a key that is not ``section.field`` of the schema (nearest name suggested).
    """
    data = copy.deepcopy(data)
    for key, value in overrides.items():
        parts = key.split(".")
        if len(parts) != 2:
            raise _err("--set keys are 'section.field', e.g. contact.mu=0.3", key, None, "--set")
        section, field = parts
        if section not in SCHEMA:
            raise _err(f"unknown section '{section}'{_suggest(section, SCHEMA)}", key, None, "--set")
        if field not in SCHEMA[section]:
            raise _err(f"unknown key '{field}'{_suggest(field, SCHEMA[section])}", key, None, "--set")
        if not isinstance(data.get(section, {}), dict):
            raise _err(f"'{section}' must be a table ([{section}])", section, data[section], source)
        data.setdefault(section, {})[field] = value
    return data


def load_scenario(path=None, overrides: dict | None = None) -> tuple[dict, Path]:
    """Read, override and resolve a scenario file (default: the paper's task).

    Returns:
        ``(resolved, path)``.

    Raises:
        ScenarioError: Missing or unparsable file, or an invalid field.
    """
    path = DEFAULT_SCENARIO if path is None else Path(path)
    if path.is_dir():
        raise ScenarioError("is a folder, not a scenario file (.toml)", source=str(path))
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path}", source=str(path))
    try:
        data = read_toml(path)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ScenarioError(f"not valid TOML: {err}", source=str(path)) from None
    except OSError as err:
        raise ScenarioError(f"cannot read the scenario file: {err.strerror or err}", source=str(path)) from None
    overrides = overrides or {}
    data = apply_overrides(data, overrides, source=str(path))
    try:
        resolved = resolve(data, source=str(path))
    except ScenarioError as err:
        key = _overridden(err.field, overrides)
        if key is None:
            raise
        text = str(err).split(f"field '{err.field}': ", 1)[-1]
        raise ScenarioError(text, field=err.field, value=err.value, source=f"{path} (--set {key})") from None
    resolved["_source"] = str(path.resolve())
    return resolved, path


def read_toml(path: Path) -> dict:
    """A TOML file's data, its size and nesting checked before it is parsed (:mod:`handplan.nesting`).

    Raises:
        ScenarioError: A file over :data:`MAX_SCENARIO_BYTES`, or nested more than :data:`MAX_TOML_DEPTH`.
        tomllib.TOMLDecodeError, UnicodeDecodeError, OSError: As reading and parsing raise them.
    """
    size = path.stat().st_size
    if size > MAX_SCENARIO_BYTES:
        raise ScenarioError(f"is {size} bytes, more than the {MAX_SCENARIO_BYTES} a scenario file may have",
                            source=str(path))
    text = path.read_text(encoding="utf-8")
    depth, line = toml_nesting(text)
    if depth > MAX_TOML_DEPTH:
        raise ScenarioError(f"line {line}: nests {depth} levels deep (tables, keys, arrays), more than "
                            f"{MAX_TOML_DEPTH}: not a scenario", source=str(path))
    return tomllib.loads(text)


def _overridden(field: str | None, overrides: dict) -> str | None:
    """The ``--set`` key that set ``field`` (or the table holding it), if any."""
    if not field:
        return None
    for key in overrides:
        if field == key or field.startswith(key + ".") or field.startswith(key + "["):
            return key
    return None


FINGERTIP_KEYS = ("link", "radius", "centre", "axes", "distal", "pole", "name")


def _build_hand(h: dict, base_dir: Path, src):
    """The hand of a scenario's ``[hand]``: a named hand, or a URDF and its fingertips."""
    from handplan.model.catalogue import load_hand, resolve_package_uri, urdf_fingertip, urdf_hand

    dirs = h["package_dirs"] if h["package_dirs"] is not None else []
    if not (isinstance(dirs, list) and all(isinstance(d, str) for d in dirs)):
        raise ScenarioError("must be a list of folder names", field="hand.package_dirs", value=dirs, source=src)
    dirs = [str(Path(d) if Path(d).is_absolute() else base_dir / d) for d in dirs]
    if h["urdf"] is None:
        if h["fingertips"]:
            raise ScenarioError(f"fingertips are given by the named hand '{h['name']}'; to choose your own, give "
                                "hand.urdf instead of hand.name", field="hand.fingertips", source=src)
        try:
            hand = load_hand(h["name"])
        except MissingExtraError:  # a one-line install hint, as it is
            raise
        except ModelError as err:
            raise ScenarioError(str(err), field="hand.name", value=h["name"], source=src) from None
        hand.package_dirs = list(dict.fromkeys(dirs + hand.package_dirs))
        return hand
    if h["name"] is not None:
        raise ScenarioError("give hand.name (a named hand) or hand.urdf with fingertips, not both",
                            field="hand.name", value=h["name"], source=src)
    if not h["fingertips"]:
        raise ScenarioError("a URDF hand needs [[hand.fingertips]] entries", field="hand.fingertips", source=src)
    tips = []
    for i, ft in enumerate(h["fingertips"]):
        f = f"hand.fingertips[{i}]"
        unknown = [key for key in ft if key not in FINGERTIP_KEYS]
        if unknown:
            raise ScenarioError(f"unknown key '{unknown[0]}'{_suggest(unknown[0], FINGERTIP_KEYS)}", field=f,
                                value=ft, source=src)
        if "link" not in ft:
            raise ScenarioError("needs 'link' (the URDF link carrying the fingertip)", field=f, value=ft, source=src)
        args = {"link": _check("str", ft["link"], f + ".link", src), "name": _check("str", ft.get("name", ""),
                                                                                   f + ".name", src)}
        if "radius" in ft:
            args["radius"] = _check("float", ft["radius"], f + ".radius", src)
            if not args["radius"] > 0:
                raise ScenarioError("must be positive [m]", field=f + ".radius", value=args["radius"], source=src)
        if "axes" in ft:
            args["axes"] = _check("vec3", ft["axes"], f + ".axes", src)
            if min(args["axes"]) <= 0:
                raise ScenarioError("must be 3 positive semi-axes [m]", field=f + ".axes", value=ft["axes"],
                                    source=src)
        for key in ("centre", "distal", "pole"):
            if key in ft:
                args[key] = _check("vec3", ft[key], f"{f}.{key}", src)
        tips.append(args)
    raw = h["urdf"]
    try:
        urdf = resolve_package_uri(raw, dirs)
    except MissingExtraError:
        raise
    except ModelError as err:
        raise ScenarioError(str(err), field="hand.urdf", value=raw, source=src) from None
    if not urdf.is_absolute():
        urdf = base_dir / urdf
    if not urdf.is_file():
        raise ScenarioError(f"URDF file not found: {urdf}", field="hand.urdf", value=raw, source=src)
    built = []
    for i, args in enumerate(tips):
        try:
            built.append(urdf_fingertip(urdf, **args))
        except ModelError as err:
            raise ScenarioError(str(err), field=f"hand.fingertips[{i}]", value=h["fingertips"][i], source=src) from None
    return urdf_hand(urdf, built, dirs)


def _build_object(o: dict, src):
    """The object of a scenario's ``[object]`` (uniform solid's com and inertia unless given)."""
    from handplan.model.objects import make_object

    try:
        return make_object(o["shape"], o["mass"], radius=o.get("radius"), length=o.get("length"), axes=o.get("axes"),
                           centre=o.get("centre"), chart=o.get("chart"), bounds=o.get("bounds"), com=o["com"],
                           inertia=o["inertia"])
    except ModelError as err:
        raise ScenarioError(str(err), field="object", source=src) from None


def _grasp_guess(g: dict, hand, src) -> np.ndarray:
    """``grasp.q`` (checked against the hand), or the middle of the joint limits with contacts."""
    if g["q"] is None:
        if g["contacts"] is None:
            raise ScenarioError("give the initial joints (grasp.q) or the contacts (grasp.contacts)",
                                field="grasp.q", source=src)
        lo = np.where(np.isfinite(hand.lower), hand.lower, -math.pi)
        hi = np.where(np.isfinite(hand.upper), hand.upper, math.pi)
        return 0.5 * (lo + hi)
    with scenario_fields(src):  # the planner's check of its q0
        return hand.joints(g["q"], "q0", "Planner")


def _grasp_ik(g: dict, hand, obj, T0, q_guess, lower, upper, src) -> np.ndarray:
    """The joints that put the fingertips on ``grasp.contacts`` (:func:`handplan.model.grasp.solve_grasp`)."""
    from handplan.model.grasp import solve_grasp

    contacts = g["contacts"]
    if not isinstance(contacts, list):
        raise ScenarioError("must be a list of [u1, u2], one per fingertip", field="grasp.contacts", value=contacts,
                            source=src)
    try:
        guess = None if g["q"] is None else np.clip(q_guess, lower, upper)
        with scenario_fields(src):  # solve_grasp checks the tolerance, the contacts and the guess
            return solve_grasp(hand, obj, T0.rotation, T0.translation, contacts, q_guess=guess, lower=lower,
                               upper=upper, tolerance=g["tolerance"]).q
    except ModelError as err:
        raise ScenarioError(str(err), field="grasp.contacts", source=src) from None


def build_planner(resolved: dict, base_dir: Path | None = None):
    """A :class:`handplan.planner.Planner` from a resolved scenario.

    Raises:
        ScenarioError, ModelError: When the scenario does not fit the hand (joint count, links...); the
            core's checks of the objects built here come out as a :class:`ScenarioError` naming the field
            (:data:`handplan.scenario.fields.SCENARIO_FIELDS`).
    """
    import pinocchio as pin

    from handplan.step.limits import (GripMarginLimit, JointAccelerationLimit, JointPositionLimit, JointVelocityLimit,
                         NormalForceLimit)
    from handplan.model.motion import ConstantTwist, TrapezoidRotation, Waypoints
    from handplan.step.objectives import preset, terms_from_weights
    from handplan.planner import Planner, PlannerSettings

    s = resolved
    src = s.get("_source")
    base_dir = Path(base_dir) if base_dir is not None else (Path(src).parent if src else Path.cwd())
    hand = _build_hand(s["hand"], base_dir, src)
    o = s["object"]
    obj = _build_object(o, src)
    x, y, z, w = o["orientation"]
    T0 = pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), np.array(o["position"]))
    m = s["motion"]
    with scenario_fields(src):
        if m["type"] == "trapezoid":
            motion = TrapezoidRotation(m["axis"], m["peak"], m["ramp"], m["hold"], m["centre"], T0, m["repeat"])
        elif m["type"] == "twist":
            motion = ConstantTwist(m["linear"], m["angular"], T0)
        else:
            poses = [pin.SE3(pin.Quaternion(p[6], p[3], p[4], p[5]).normalized().matrix(), np.array(p[:3]))
                     for p in m["poses"]]
            motion = Waypoints(m["times"], poses)
    q0 = _grasp_guess(s["grasp"], hand, src)
    lim = s["limits"]
    lower = hand.lower if lim["joint_lower"] is None else np.asarray(lim["joint_lower"])
    upper = hand.upper if lim["joint_upper"] is None else np.asarray(lim["joint_upper"])
    for name, arr in (("limits.joint_lower", lower), ("limits.joint_upper", upper)):
        if arr.shape != (hand.nq,):
            raise ScenarioError(f"needs {hand.nq} values [rad], one per joint ({', '.join(hand.joint_names)}), got "
                                f"{arr.size}", field=name, value=arr.tolist(), source=src)
    for j in np.flatnonzero(lower > upper):
        raise ScenarioError(f"joint {hand.joint_names[j]}: the lower limit {lower[j]:.6g} rad exceeds the upper limit "
                            f"{upper[j]:.6g} rad", field="limits.joint_lower" if lim["joint_lower"] is not None
                            else "limits.joint_upper", value=float(lower[j]), source=src)
    if s["grasp"]["contacts"] is not None:  # the joints from the contacts (inverse kinematics)
        q0 = _grasp_ik(s["grasp"], hand, obj, T0, q0, lower, upper, src)
    outside = np.flatnonzero((q0 < lower - 1e-9) | (q0 > upper + 1e-9))
    if len(outside):
        j = int(outside[0])
        raise ScenarioError(f"joint {hand.joint_names[j]} = {q0[j]:.6g} rad is outside its limits "
                            f"[{lower[j]:.6g}, {upper[j]:.6g}]", field="grasp.q", value=q0[j], source=src)
    pl = s["planner"]
    with scenario_fields(src):
        limits = [JointPositionLimit(lower, upper), JointVelocityLimit(lim["velocity"]),
                  JointAccelerationLimit(lim["acceleration"]), NormalForceLimit(lim["force_min"], lim["force_max"])]
        if lim["grip_margin"] > 0:
            limits.append(GripMarginLimit(lim["grip_margin"], s["contact"]["facets"]))
        objectives = terms_from_weights(pl["weights"]) if pl["weights"] else preset(pl["objective"])
    steps = pl["steps"]
    if steps is None:
        duration = pl["duration"] if pl["duration"] is not None else motion.duration
        if not math.isfinite(duration):
            raise ScenarioError("give planner.duration [s] or planner.steps for a motion without an end",
                                field="planner.duration", source=src)
        if duration / pl["dt"] > MAX_STEPS:
            raise ScenarioError(f"the motion lasts {duration:.6g} s: {duration / pl['dt']:.3g} steps of "
                                f"{pl['dt']:g} s, more than the {MAX_STEPS} one run can plan; give planner.steps or "
                                "planner.duration", field="planner.duration", source=src)
        steps = max(1, int(round(duration / pl["dt"])))
    _check_motion(motion, m["type"], pl["dt"], steps, src)
    settings = PlannerSettings(dt=pl["dt"], steps=steps, mu=s["contact"]["mu"], facets=s["contact"]["facets"],
                               modes=pl["modes"], enumerate_max=pl["enumerate_max"], gap_gain=pl["gap_gain"],
                               contact_tolerance=s["contact"]["tolerance"], gravity=pl["gravity"])
    public = {k: v for k, v in s.items() if not k.startswith("_")}
    solver = _make_solver(pl["solver"], src)
    try:
        with scenario_fields(src):  # the planner, its step QP and mode selector check their settings
            return Planner(hand, obj, motion, q0, objectives, limits, settings, solver, scenario=public)
    except (ContactError, SurfaceError) as err:  # the fingertips do not touch the object at the start
        field = "grasp.contacts" if s["grasp"].get("contacts") is not None else "grasp.q"
        raise ScenarioError(f"the initial grasp: {err}", field=field, source=src) from None


#: The QP solvers of the ``solvers`` extra (``pip install "handplan[solvers]"``) and their packages.
EXTRA_SOLVERS = {"quadprog": "quadprog", "clarabel": "clarabel", "piqp": "piqp", "osqp": "osqp", "highs": "highspy"}


#: The fields each motion type is made of (named when the motion gives a NaN).
_MOTION_FIELDS = {"trapezoid": "motion.peak, motion.ramp, motion.hold", "twist": "motion.linear, motion.angular",
                  "waypoints": "motion.times, motion.poses"}


def _check_motion(motion, kind: str, dt: float, steps: int, src) -> None:
    """The motion's pose, twist and acceleration are finite where the planner will ask for them: at the
    start, at each waypoint and between, at the trapezoid's corners, and on 257 times over the plan.

    Raises:
        ScenarioError: Naming the motion's fields and the first time [s] that gives a non-finite value.
    """
    end = steps * dt
    times = list(np.linspace(0.0, end, 257)) + [0.5 * dt, dt]
    own = getattr(motion, "times", None)
    if own is not None:
        own = np.asarray(own, dtype=float)
        times += list(own) + list(0.5 * (own[1:] + own[:-1]))
    if hasattr(motion, "ramp") and hasattr(motion, "hold"):
        times += [motion.ramp, motion.ramp + motion.hold, 2 * motion.ramp + motion.hold]
    for t in sorted(set(float(t) for t in times if 0.0 <= t <= end)):
        with np.errstate(all="ignore"):
            T = motion.pose(t)
            values = [T.translation, T.rotation, *motion.twist(t), *motion.accel(t)]
        if not all(np.all(np.isfinite(v)) for v in values):
            raise ScenarioError(f"the motion is not finite at t = {t:.6g} s (its pose, velocity or acceleration is "
                                "NaN or infinite): check these fields' values and units",
                                field=_MOTION_FIELDS.get(kind, "motion"), source=src)


def _make_solver(name: str, src):
    """The QP solver named by ``planner.solver``.

    Raises:
        MissingExtraError: For a solver of the ``solvers`` extra that is not installed.
        ScenarioError: For an unknown solver (the nearest name suggested).
    """
    from handplan.step.backends import make_solver

    if name in EXTRA_SOLVERS:
        import qpsolvers

        if name not in qpsolvers.available_solvers:
            raise MissingExtraError(f"the QP solver '{name}' (planner.solver)", EXTRA_SOLVERS[name], "solvers")
    try:
        return make_solver(name)
    except SolverError as err:
        known = ["proxsuite"]
        try:
            import qpsolvers

            known += sorted(qpsolvers.available_solvers)
        except ImportError:  # pragma: no cover
            pass
        close = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
        hint = f"; did you mean '{close[0]}'?" if close and close[0] != name else ""
        raise ScenarioError(f"{err}{hint}", field="planner.solver", value=name, source=src) from None
