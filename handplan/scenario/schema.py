"""The scenario's fields: their kinds, defaults, units and ranges (:data:`SCHEMA`, :data:`RANGES`,
:data:`VECTOR_BOUNDS`), and the check of one value against its kind (:func:`check_value`).

:mod:`handplan.scenario.resolve` checks a whole scenario with them.
"""

from __future__ import annotations

import copy
import datetime
import difflib
import math
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from handplan.exceptions import ScenarioError
from handplan.gait.schedule import GaitSettings as _GAIT  # the [gait] defaults are the planner's

SCENARIO_DIR = Path(__file__).resolve().parent / "data"
DEFAULT_SCENARIO = SCENARIO_DIR / "paper.toml"

# field: (kind, default, description with unit). kind: "float", "int", "bool", "str", "vec3", "floats",
# "table" (free-form list of tables), "any". A default of REQUIRED must be given.
REQUIRED = object()
#: Every field of a scenario, by table: ``{table: {field: (kind, default, description with unit)}}``
#: (``docs/scenarios.md`` is generated from it).
#:
#: :meta hide-value:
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
        "solver": ("str", "proxsuite",
                   "proxsuite, or a qpsolvers solver (daqp, quadprog, osqp, clarabel, piqp, highs)"),
        "gap_gain": ("float", 1.0, "share of the measured gap closed per step (0 to 1)"),
        "enumerate_max": ("int", 5, "largest number of contacts for exhaustive mode enumeration"),
        "gravity": ("vec3", [0.0, 0.0, -9.81], "gravity [m/s^2] (palm frame)"),
    },
    "gait": {
        "mode": ("str", _GAIT.mode, "finger gaiting (docs/gaiting.md): off (only the releases of gait.schedule) | "
                 "auto (the planner also releases a contact, and places it again, before a joint limit, its "
                 "fingertip's rim or a lost friction margin would stop the plan)"),
        "duration": ("float", _GAIT.duration, "time a released finger is away [s], at least 2 steps, at most 10"),
        "clearance": ("float", _GAIT.clearance, "smallest distance [m] between a released fingertip and the object "
                      "along its path, at most 0.1"),
        "lead": ("float", _GAIT.lead, "auto: how long before a failing step a contact is released [s], at most 10"),
        "horizon": ("float", _GAIT.horizon, "auto: release the held contact whose predicted failure (a joint limit "
                    "of its finger, the rim of its fingertip) comes first when it is this close [s], at most 10 (0: "
                    "only on a failing step)"),
        "tries": ("int", _GAIT.tries, "auto: the (release time, finger) choices tried for one failure, 1 to 100"),
        "schedule": ("table", None, "releases given by hand, [[gait.schedule]] entries: time [s] (required), finger "
                     "(required: its name or index), target [u1, u2] (the object surface coordinates to touch down at; "
                     "default: the placement's choice), duration [s], clearance [m] (default: gait.duration, "
                     "gait.clearance)"),
    },
}
#: The keys of a ``[[gait.schedule]]`` entry.
GAIT_SCHEDULE_KEYS = ("time", "finger", "target", "duration", "clearance")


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
    "gait.duration": (0.0, 10.0, True), "gait.clearance": (0.0, 0.1, False), "gait.lead": (0.0, 10.0, False),
    "gait.horizon": (0.0, 10.0, False),
    "gait.tries": (1, 100, False),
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
         "limits.joint_upper": "rad", "planner.gravity": "m/s^2", "gait.duration": "s", "gait.clearance": "m",
         "gait.lead": "s", "gait.horizon": "s"}


def _short(value: object, limit: int = 120) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 5] + " ...]"


def _err(msg: str, field: str | None, value: object, source: str | None) -> ScenarioError:
    """A :class:`ScenarioError` whose message ends with the offending value (unless it shows it already)."""
    if value is not None and "got " not in msg:
        msg = f"{msg}, got {_short(value)}"
    return ScenarioError(msg, field=field, value=value, source=source)


def _finite(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _subnormal(x: object) -> bool:
    """A non-zero float below the smallest normal one (2.2e-308): a typo or a unit gone wrong."""
    return isinstance(x, float) and x != 0.0 and abs(x) < sys.float_info.min


def _no_subnormal(values: Iterable, field: str, source: str | None) -> None:
    for x in values:
        if _subnormal(x):
            raise _err(f"must be 0 or at least {sys.float_info.min:.3g} in magnitude (a normal number), got the "
                       f"subnormal {x!r}: a typo or a unit mistake", field, x, source)


def _fmt(v: float) -> str:
    """A bound or value as written: integers whole (1000001, not 1e+06), floats short."""
    return str(v) if isinstance(v, int) and not isinstance(v, bool) else f"{v:g}"


def _check(kind: str, value: Any, field: str, source: str | None) -> Any:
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


def _date_in(value: object) -> datetime.date | datetime.time | None:
    """The first date, time or datetime inside ``value`` (lists and tables searched), or ``None``."""
    if isinstance(value, (datetime.date, datetime.time)):
        return value
    items = value.values() if isinstance(value, dict) else value if isinstance(value, list) else ()
    for item in items:
        found = _date_in(item)
        if found is not None:
            return found
    return None


def _suggest(key: str, valid: Iterable) -> str:
    close = difflib.get_close_matches(str(key), [str(v) for v in valid], n=1, cutoff=0.5)
    return f"; did you mean '{close[0]}'?" if close else f"; valid: {', '.join(str(v) for v in valid)}"
