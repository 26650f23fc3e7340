"""Scenario files (TOML): a hand, an object, a grasp, a motion and the planner's settings.

Every field, its unit and default is listed in :data:`SCHEMA` (and in ``docs/scenarios.md``). A
scenario is validated field by field: a wrong type, value or an unknown key raises
:class:`handplan.exceptions.ScenarioError` naming the file, the dotted field and the value (unknown
keys get the nearest valid name). :func:`resolve` fills in every default; the resolved scenario is
saved in each plan's ``meta.scenario`` so a run can be repeated from it.

The paper's task ships as ``handplan/scenarios/paper.toml`` and is the default scenario.
"""

from __future__ import annotations

import copy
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

from .exceptions import ModelError, ScenarioError

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
DEFAULT_SCENARIO = SCENARIO_DIR / "paper.toml"

# field: (kind, default, description with unit). kind: "float", "int", "bool", "str", "vec3", "floats",
# "table" (free-form list of tables), "any". A default of REQUIRED must be given.
REQUIRED = object()
SCHEMA: dict[str, dict[str, tuple]] = {
    "hand": {
        "name": ("str", None, "a named hand (\"paper\"); or give urdf and fingertips"),
        "urdf": ("str", None, "path to the hand's URDF (relative to the scenario file)"),
        "fingertips": ("table", None, "list of {link, radius [m], centre [m], distal, pole, name}"),
    },
    "object": {
        "shape": ("str", "cylinder", "cylinder | sphere | ellipsoid"),
        "radius": ("float", None, "radius [m] (cylinder, sphere)"),
        "length": ("float", None, "length [m] (cylinder, along body x)"),
        "axes": ("floats", None, "semi-axes [m] (ellipsoid)"),
        "mass": ("float", REQUIRED, "mass [kg]"),
        "com": ("vec3", None, "centre of mass in the body frame [m] (default: the solid's centre)"),
        "inertia": ("any", None, "3x3 inertia about the com, body axes [kg m^2] (default: uniform solid)"),
        "position": ("vec3", [0.0, 0.0, 0.0], "initial position of the body frame in the palm frame [m]"),
        "orientation": ("floats", [0.0, 0.0, 0.0, 1.0], "initial orientation, quaternion x, y, z, w"),
    },
    "grasp": {
        "q": ("floats", REQUIRED, "initial joint angles [rad], in the URDF's joint order"),
    },
    "motion": {
        "type": ("str", "trapezoid", "trapezoid | twist | waypoints"),
        "axis": ("vec3", [1.0, 0.0, 0.0], "trapezoid: rotation axis (palm frame)"),
        "peak": ("float", 1.0, "trapezoid: peak angular velocity [rad/s]"),
        "ramp": ("float", 0.25, "trapezoid: duration of each ramp [s]"),
        "hold": ("float", 0.5, "trapezoid: duration at peak speed [s]"),
        "centre": ("vec3", [0.0, 0.0, 0.0], "trapezoid: a point of the axis [m]"),
        "repeat": ("bool", False, "trapezoid: loop the profile"),
        "linear": ("vec3", [0.0, 0.0, 0.0], "twist: velocity of the body origin [m/s]"),
        "angular": ("vec3", [0.0, 0.0, 0.0], "twist: angular velocity [rad/s]"),
        "times": ("floats", None, "waypoints: increasing times [s], the first one 0"),
        "poses": ("any", None, "waypoints: poses [x, y, z, qx, qy, qz, qw] [m]"),
    },
    "contact": {
        "mu": ("float", 0.5, "friction coefficient (>= 0)"),
        "facets": ("int", 8, "facets of the friction pyramid (>= 3)"),
        "tolerance": ("float", 1e-4, "largest |gap| before a contact counts as lost [m]"),
    },
    "limits": {
        "velocity": ("float", 5.0, "joint velocity limit [rad/s]"),
        "acceleration": ("float", 200.0, "joint acceleration limit [rad/s^2]"),
        "force_min": ("float", 0.0, "lower bound of each normal force [N] (a positive floor = a minimum grip)"),
        "force_max": ("float", 20.0, "upper bound of each normal force [N]"),
        "joint_lower": ("floats", None, "joint lower limits [rad] (default: the URDF's)"),
        "joint_upper": ("floats", None, "joint upper limits [rad] (default: the URDF's)"),
    },
    "planner": {
        "dt": ("float", 0.005, "time step [s]"),
        "duration": ("float", None, "planned time [s] (default: one cycle of the motion)"),
        "steps": ("int", None, "number of steps (overrides duration)"),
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


def _err(msg, field, value, source):
    return ScenarioError(msg, field=field, value=value, source=source)


def _check(kind: str, value, field: str, source):
    def finite(x):
        return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

    if kind == "float":
        if not finite(value):
            raise _err(f"must be a finite number, got {value!r}", field, value, source)
        return float(value)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise _err(f"must be an integer, got {value!r}", field, value, source)
        return int(value)
    if kind == "bool":
        if not isinstance(value, bool):
            raise _err(f"must be true or false, got {value!r}", field, value, source)
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise _err(f"must be a string, got {value!r}", field, value, source)
        return value
    if kind in ("vec3", "floats"):
        if not isinstance(value, (list, tuple)) or not all(finite(x) for x in value):
            raise _err(f"must be a list of finite numbers, got {value!r}", field, value, source)
        if kind == "vec3" and len(value) != 3:
            raise _err(f"must be 3 numbers, got {len(value)}", field, value, source)
        return [float(x) for x in value]
    if kind == "table":
        if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
            raise _err("must be a list of tables ([[...]] in TOML)", field, value, source)
        return copy.deepcopy(value)
    return copy.deepcopy(value)


def _suggest(key: str, valid) -> str:
    close = difflib.get_close_matches(key, list(valid), n=1, cutoff=0.5)
    return f"; did you mean '{close[0]}'?" if close else f"; valid: {', '.join(valid)}"


def resolve(data: dict, source: str | None = None) -> dict:
    """Validate a scenario and fill in every default.

    Raises:
        ScenarioError: For a missing required field, a wrong type or value, or an unknown key.
    """
    if not isinstance(data, dict):
        raise _err("a scenario must be a table", None, data, source)
    out: dict[str, dict[str, Any]] = {}
    for section in data:
        if section not in SCHEMA:
            raise _err(f"unknown section '{section}'{_suggest(section, SCHEMA)}", section, None, source)
        if not isinstance(data[section], dict):
            raise _err(f"'{section}' must be a table ([{section}])", section, data[section], source)
    for section, fields in SCHEMA.items():
        given = data.get(section, {})
        sec = {}
        for key in given:
            if key not in fields:
                raise _err(f"unknown key '{key}'{_suggest(key, fields)}", f"{section}.{key}", given[key], source)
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
    return out


def _consistency(s: dict, source) -> None:
    o, lim, pl, c, m = s["object"], s["limits"], s["planner"], s["contact"], s["motion"]
    positive = [("object.mass", o["mass"]), ("planner.dt", pl["dt"])]
    if o["shape"] in ("cylinder", "sphere"):
        if o["radius"] is None:
            raise _err(f"is required for a {o['shape']}", "object.radius", None, source)
        positive.append(("object.radius", o["radius"]))
    if o["shape"] == "cylinder":
        if o["length"] is None:
            raise _err("is required for a cylinder", "object.length", None, source)
        positive.append(("object.length", o["length"]))
    if o["shape"] == "ellipsoid":
        if o["axes"] is None or len(o["axes"]) != 3:
            raise _err("an ellipsoid needs 3 semi-axes [m]", "object.axes", o["axes"], source)
        for a in o["axes"]:
            positive.append(("object.axes", a))
    if o["shape"] not in ("cylinder", "sphere", "ellipsoid"):
        raise _err(f"unknown shape '{o['shape']}'{_suggest(o['shape'], ['cylinder', 'sphere', 'ellipsoid'])}",
                   "object.shape", o["shape"], source)
    for field, v in positive:
        if not v > 0:
            raise _err(f"must be positive, got {v}", field, v, source)
    if len(o["orientation"]) != 4 or abs(np.linalg.norm(o["orientation"]) - 1) > 1e-6:
        raise _err("must be a unit quaternion [x, y, z, w]", "object.orientation", o["orientation"], source)
    if c["mu"] < 0:
        raise _err(f"must be >= 0, got {c['mu']}", "contact.mu", c["mu"], source)
    if c["facets"] < 3:
        raise _err(f"must be >= 3, got {c['facets']}", "contact.facets", c["facets"], source)
    if not c["tolerance"] > 0:
        raise _err(f"must be positive [m], got {c['tolerance']}", "contact.tolerance", c["tolerance"], source)
    for key in ("velocity", "acceleration", "force_max"):
        if not lim[key] > 0:
            raise _err(f"must be positive, got {lim[key]}", f"limits.{key}", lim[key], source)
    if lim["force_min"] < 0:
        raise _err(f"must be >= 0 [N], got {lim['force_min']}", "limits.force_min", lim["force_min"], source)
    if lim["force_min"] > lim["force_max"]:
        raise _err(f"must not exceed limits.force_max ({lim['force_max']} N), got {lim['force_min']}",
                   "limits.force_min", lim["force_min"], source)
    if not 0 < pl["gap_gain"] <= 1:
        raise _err(f"must be in (0, 1], got {pl['gap_gain']}", "planner.gap_gain", pl["gap_gain"], source)
    if pl["steps"] is not None and pl["steps"] < 1:
        raise _err(f"must be >= 1, got {pl['steps']}", "planner.steps", pl["steps"], source)
    if pl["duration"] is not None and not pl["duration"] > 0:
        raise _err(f"must be positive [s], got {pl['duration']}", "planner.duration", pl["duration"], source)
    if pl["enumerate_max"] < 0:
        raise _err("must be >= 0", "planner.enumerate_max", pl["enumerate_max"], source)
    if m["type"] not in ("trapezoid", "twist", "waypoints"):
        raise _err(f"unknown motion type '{m['type']}'{_suggest(m['type'], ['trapezoid', 'twist', 'waypoints'])}",
                   "motion.type", m["type"], source)
    if m["type"] == "trapezoid":
        if not m["ramp"] > 0:
            raise _err(f"must be positive [s], got {m['ramp']}", "motion.ramp", m["ramp"], source)
        if m["hold"] < 0:
            raise _err(f"must be >= 0 [s], got {m['hold']}", "motion.hold", m["hold"], source)
        if np.linalg.norm(m["axis"]) < 1e-12:
            raise _err("must be a non-zero vector", "motion.axis", m["axis"], source)
    if m["type"] == "waypoints":
        times, poses = m["times"], m["poses"]
        if times is None or poses is None or len(times) < 2 or len(times) != len(poses):
            raise _err("waypoints need 'times' and as many 'poses' (at least 2)", "motion.times", times, source)
        if times[0] != 0 or any(b <= a for a, b in zip(times, times[1:])):
            raise _err("must start at 0 and increase strictly", "motion.times", times, source)
        for i, p in enumerate(poses):
            if not (isinstance(p, list) and len(p) == 7 and all(isinstance(x, (int, float)) and math.isfinite(x)
                                                                for x in p)):
                raise _err("each pose must be [x, y, z, qx, qy, qz, qw]", f"motion.poses[{i}]", p, source)
    if s["hand"]["name"] is None and s["hand"]["urdf"] is None:
        raise _err("give a named hand (name = \"paper\") or a urdf with fingertips", "hand.name", None, source)
    if pl["modes"] not in ("general", "rolling", "pure-rolling"):
        raise _err(f"unknown mode set '{pl['modes']}'{_suggest(pl['modes'], ['general', 'rolling', 'pure-rolling'])}",
                   "planner.modes", pl["modes"], source)


def parse_value(text: str):
    """A ``--set`` value: a TOML value (number, bool, array, quoted string), else a bare string."""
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
            raise _err("--set keys are 'section.field', e.g. contact.mu=0.3", key, value, "--set")
        section, field = parts
        if section not in SCHEMA:
            raise _err(f"unknown section '{section}'{_suggest(section, SCHEMA)}", key, value, "--set")
        if field not in SCHEMA[section]:
            raise _err(f"unknown key '{field}'{_suggest(field, SCHEMA[section])}", key, value, "--set")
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
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path}", source=str(path))
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ScenarioError(f"not valid TOML: {err}", source=str(path)) from None
    data = apply_overrides(data, overrides or {})
    resolved = resolve(data, source=str(path))
    resolved["_source"] = str(path.resolve())
    return resolved, path


def build_planner(resolved: dict, base_dir: Path | None = None):
    """A :class:`handplan.planner.Planner` from a resolved scenario.

    Raises:
        ScenarioError, ModelError: When the scenario does not fit the hand (joint count, links...).
    """
    import pinocchio as pin

    from .hand import HandModel, distal_chart_rotation, sphere_fingertip
    from .hands import load_hand
    from .limits import JointAccelerationLimit, JointPositionLimit, JointVelocityLimit, NormalForceLimit
    from .motion import ConstantTwist, TrapezoidRotation, Waypoints
    from .objectives import preset, terms_from_weights
    from .objects import ObjectModel
    from .planner import Planner, PlannerSettings
    from .surfaces import Cylinder, Ellipsoid, Sphere

    s = resolved
    src = s.get("_source")
    base_dir = Path(base_dir) if base_dir is not None else (Path(src).parent if src else Path.cwd())
    h = s["hand"]
    if h["urdf"] is not None:
        if not h["fingertips"]:
            raise ScenarioError("a URDF hand needs [[hand.fingertips]] entries", field="hand.fingertips", source=src)
        tips = []
        for i, ft in enumerate(h["fingertips"]):
            f = f"hand.fingertips[{i}]"
            unknown = set(ft) - {"link", "radius", "centre", "distal", "pole", "name"}
            if unknown:
                raise ScenarioError(f"unknown keys {sorted(unknown)}", field=f, source=src)
            if "link" not in ft or "radius" not in ft:
                raise ScenarioError("needs 'link' and 'radius' [m]", field=f, source=src)
            r = _check("float", ft["radius"], f + ".radius", src)
            if r <= 0:
                raise ScenarioError("must be positive [m]", field=f + ".radius", value=r, source=src)
            rot = distal_chart_rotation(ft.get("distal", [1.0, 0.0, 0.0]), ft.get("pole", [0.0, 0.0, 1.0]))
            tips.append(sphere_fingertip(str(ft["link"]), r, ft.get("centre", [0.0, 0.0, 0.0]), rot,
                                         str(ft.get("name", ""))))
        urdf = Path(h["urdf"])
        if not urdf.is_absolute():
            urdf = base_dir / urdf
        hand = HandModel(urdf, tips)
    else:
        try:
            hand = load_hand(h["name"])
        except ModelError as err:
            raise ScenarioError(str(err), field="hand.name", value=h["name"], source=src) from None
    o = s["object"]
    if o["shape"] == "cylinder":
        surface = Cylinder(o["radius"], o["length"])
    elif o["shape"] == "sphere":
        surface = Sphere(o["radius"])
    else:
        surface = Ellipsoid(o["axes"])
    inertia = None if o["inertia"] is None else np.asarray(o["inertia"], dtype=float)
    try:
        obj = ObjectModel(surface, o["mass"], o["com"], inertia)
    except ModelError as err:
        raise ScenarioError(str(err), field="object", source=src) from None
    x, y, z, w = o["orientation"]
    T0 = pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), np.array(o["position"]))
    m = s["motion"]
    if m["type"] == "trapezoid":
        motion = TrapezoidRotation(m["axis"], m["peak"], m["ramp"], m["hold"], m["centre"], T0, m["repeat"])
    elif m["type"] == "twist":
        motion = ConstantTwist(m["linear"], m["angular"], T0)
    else:
        poses = [pin.SE3(pin.Quaternion(p[6], p[3], p[4], p[5]).normalized().matrix(), np.array(p[:3]))
                 for p in m["poses"]]
        motion = Waypoints(m["times"], poses)
    q0 = np.asarray(s["grasp"]["q"], dtype=float)
    if q0.shape != (hand.nq,):
        raise ScenarioError(f"needs {hand.nq} joint angles [rad] (joints: {', '.join(hand.joint_names)}), "
                            f"got {len(q0)}", field="grasp.q", value=s["grasp"]["q"], source=src)
    lim = s["limits"]
    lower = hand.lower if lim["joint_lower"] is None else np.asarray(lim["joint_lower"])
    upper = hand.upper if lim["joint_upper"] is None else np.asarray(lim["joint_upper"])
    for name, arr in (("limits.joint_lower", lower), ("limits.joint_upper", upper)):
        if arr.shape != (hand.nq,):
            raise ScenarioError(f"needs {hand.nq} values [rad]", field=name, value=arr.tolist(), source=src)
    if np.any(lower > upper):
        raise ScenarioError("joint_lower exceeds joint_upper", field="limits.joint_lower", source=src)
    outside = np.flatnonzero((q0 < lower - 1e-9) | (q0 > upper + 1e-9))
    if len(outside):
        j = int(outside[0])
        raise ScenarioError(f"joint {hand.joint_names[j]} = {q0[j]:.6g} rad is outside its limits "
                            f"[{lower[j]:.6g}, {upper[j]:.6g}]", field="grasp.q", value=q0[j], source=src)
    limits = [JointPositionLimit(lower, upper), JointVelocityLimit(lim["velocity"]),
              JointAccelerationLimit(lim["acceleration"]), NormalForceLimit(lim["force_min"], lim["force_max"])]
    pl = s["planner"]
    objectives = terms_from_weights(pl["weights"]) if pl["weights"] else preset(pl["objective"])
    steps = pl["steps"]
    if steps is None:
        duration = pl["duration"] if pl["duration"] is not None else motion.duration
        if not math.isfinite(duration):
            raise ScenarioError("give planner.duration [s] or planner.steps for a motion without an end",
                                field="planner.duration", source=src)
        steps = max(1, int(round(duration / pl["dt"])))
    settings = PlannerSettings(dt=pl["dt"], steps=steps, mu=s["contact"]["mu"], facets=s["contact"]["facets"],
                               modes=pl["modes"], enumerate_max=pl["enumerate_max"], gap_gain=pl["gap_gain"],
                               contact_tolerance=s["contact"]["tolerance"], gravity=pl["gravity"])
    public = {k: v for k, v in s.items() if not k.startswith("_")}
    return Planner(hand, obj, motion, q0, objectives, limits, settings, pl["solver"], scenario=public)
