"""A :class:`handplan.planner.Planner` from a resolved scenario (:func:`build_planner`): the hand, the
object, the motion, the grasp, the limits, the objective and the QP solver. The core's checks of the objects
built here come out as a :class:`~handplan.exceptions.ScenarioError` naming the field
(:func:`handplan.scenario.fields.scenario_fields`)."""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from handplan.exceptions import ContactError, MissingExtraError, ModelError, ScenarioError, SolverError, SurfaceError
from handplan.scenario.fields import scenario_fields
from handplan.scenario.schema import MAX_STEPS, _check, _suggest

if TYPE_CHECKING:
    import pinocchio as pin

    from handplan.gait.schedule import GaitSettings
    from handplan.model.hand import HandModel
    from handplan.model.motion import ObjectMotion
    from handplan.model.objects import ObjectModel
    from handplan.planner import Planner
    from handplan.step.backends import QPSolverBase

FINGERTIP_KEYS = ("link", "radius", "centre", "axes", "distal", "pole", "name")


def _build_hand(h: dict, base_dir: Path, src: str | None) -> HandModel:
    """The hand of a scenario's ``[hand]``: a named hand, or a URDF and its fingertips."""
    from handplan.model.catalogue import load_hand, urdf_fingertip, urdf_hand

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
    tips = [_fingertip_args(f"hand.fingertips[{i}]", ft, src) for i, ft in enumerate(h["fingertips"])]
    urdf = _urdf_path(h["urdf"], dirs, base_dir, src)
    built = []
    for i, args in enumerate(tips):
        try:
            built.append(urdf_fingertip(urdf, **args))
        except ModelError as err:
            raise ScenarioError(str(err), field=f"hand.fingertips[{i}]", value=h["fingertips"][i], source=src) from None
    return urdf_hand(urdf, built, dirs)


def _fingertip_args(f: str, ft: dict, src: str | None) -> dict:
    """The keyword arguments of :func:`handplan.model.catalogue.urdf_fingertip` from one
    ``[[hand.fingertips]]`` entry, checked (``f`` its field)."""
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
    return args


def _urdf_path(raw: str, dirs: list, base_dir: Path, src: str | None) -> Path:
    """The URDF file of ``hand.urdf`` (a package:// URI resolved in ``dirs``, a relative path in ``base_dir``)."""
    from handplan.model.catalogue import resolve_package_uri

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
    return urdf


def _build_object(o: dict, src: str | None) -> ObjectModel:
    """The object of a scenario's ``[object]`` (uniform solid's com and inertia unless given)."""
    from handplan.model.objects import make_object

    try:
        return make_object(o["shape"], o["mass"], radius=o.get("radius"), length=o.get("length"), axes=o.get("axes"),
                           centre=o.get("centre"), chart=o.get("chart"), bounds=o.get("bounds"), com=o["com"],
                           inertia=o["inertia"])
    except ModelError as err:
        raise ScenarioError(str(err), field="object", source=src) from None


def _grasp_guess(g: dict, hand: HandModel, src: str | None) -> np.ndarray:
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


def _grasp_ik(g: dict, hand: HandModel, obj: ObjectModel, T0: pin.SE3, q_guess: np.ndarray, lower: np.ndarray,
              upper: np.ndarray, src: str | None) -> np.ndarray:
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


def build_planner(resolved: dict, base_dir: Path | None = None) -> Planner:
    """A :class:`handplan.planner.Planner` from a resolved scenario.

    Raises:
        ScenarioError, ModelError: When the scenario does not fit the hand (joint count, links...); the
            core's checks of the objects built here come out as a :class:`ScenarioError` naming the field
            (:data:`handplan.scenario.fields.SCENARIO_FIELDS`).
    """
    import pinocchio as pin

    from handplan.planner import Planner, PlannerSettings
    from handplan.step.limits import (
        GripMarginLimit,
        JointAccelerationLimit,
        JointPositionLimit,
        JointVelocityLimit,
        NormalForceLimit,
    )
    from handplan.step.objectives import preset, terms_from_weights

    s = resolved
    src = s.get("_source")
    base_dir = Path(base_dir) if base_dir is not None else (Path(src).parent if src else Path.cwd())
    hand = _build_hand(s["hand"], base_dir, src)
    o = s["object"]
    obj = _build_object(o, src)
    x, y, z, w = o["orientation"]
    T0 = pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), np.array(o["position"]))
    m = s["motion"]
    motion = _build_motion(m, T0, src)
    q0 = _grasp_guess(s["grasp"], hand, src)
    lim = s["limits"]
    lower, upper = _joint_limits(lim, hand, src)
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
    steps = _steps(pl, motion, src)
    _check_motion(motion, m["type"], pl["dt"], steps, src)
    settings = PlannerSettings(dt=pl["dt"], steps=steps, mu=s["contact"]["mu"], facets=s["contact"]["facets"],
                               modes=pl["modes"], enumerate_max=pl["enumerate_max"], gap_gain=pl["gap_gain"],
                               contact_tolerance=s["contact"]["tolerance"], gravity=pl["gravity"])
    public = {k: v for k, v in s.items() if not k.startswith("_")}
    solver = _make_solver(pl["solver"], src)
    gait = _build_gait(s["gait"], hand, steps, pl["dt"], src)
    try:
        with scenario_fields(src):  # the planner, its step QP and mode selector check their settings
            return Planner(hand, obj, motion, q0, objectives, limits, settings, solver, scenario=public, gait=gait)
    except (ContactError, SurfaceError) as err:  # the fingertips do not touch the object at the start
        field = "grasp.contacts" if s["grasp"].get("contacts") is not None else "grasp.q"
        raise ScenarioError(f"the initial grasp: {err}", field=field, source=src) from None


def _build_gait(g: dict, hand: HandModel, steps: int, dt: float, src: str | None) -> GaitSettings:
    """The :class:`handplan.gait.schedule.GaitSettings` of ``[gait]``: each ``[[gait.schedule]]`` entry's finger
    named on the hand, its release and touchdown within the plan, no finger released again before it is
    back, and each released finger free to move (its joints move no other fingertip)."""
    from handplan.exceptions import HandplanError
    from handplan.gait.schedule import GaitRequest, GaitSettings, check_independent

    names = [tip.name for tip in hand.fingertips]
    if not 2 * dt <= g["duration"]:
        raise ScenarioError(f"must be at least 2 steps of planner.dt ({2 * dt:g} s), got {g['duration']:g}",
                            field="gait.duration", value=g["duration"], source=src)
    requests = []
    busy: dict[int, tuple[float, int]] = {}
    end = steps * dt
    for i, e in enumerate(g["schedule"] or []):
        f = f"gait.schedule[{i}]"
        finger = e["finger"]
        if isinstance(finger, int):
            if finger >= len(names):
                raise ScenarioError(f"finger index {finger} is not a fingertip of this hand: 0 to {len(names) - 1} "
                                    f"({', '.join(names)})", field=f"{f}.finger", value=finger, source=src)
            contact = finger
        elif finger in names:
            contact = names.index(finger)
        else:
            raise ScenarioError(f"unknown finger '{finger}'{_suggest(finger, names)}", field=f"{f}.finger",
                                value=finger, source=src)
        duration = e.get("duration", g["duration"])
        if duration < 2 * dt:
            raise ScenarioError(f"must be at least 2 steps of planner.dt ({2 * dt:g} s), got {duration:g}",
                                field=f"{f}.duration", value=duration, source=src)
        req = GaitRequest(time=e["time"], contact=contact, u_object=None if "target" not in e else tuple(e["target"]),
                          duration=duration, clearance=e.get("clearance", g["clearance"]), reason="schedule")
        s0, s1 = req.steps(dt)
        if s1 > steps:
            raise ScenarioError(f"the release at t = {e['time']:g} s lasts until t = {s1 * dt:.6g} s, after the plan's "
                                f"end (t = {end:.6g} s, {steps} steps): release earlier, shorten its duration or plan "
                                "longer", field=f"{f}.time", value=e["time"], source=src)
        if contact in busy and s0 < busy[contact][0]:
            raise ScenarioError(f"releases {names[contact]} at t = {e['time']:g} s, before it is back from "
                                f"gait.schedule[{busy[contact][1]}] (t = {busy[contact][0] * dt:.6g} s)",
                                field=f"{f}.time", value=e["time"], source=src)
        busy[contact] = (s1, i)
        try:
            check_independent(hand, contact)
        except HandplanError as err:
            raise ScenarioError(str(err), field=f"{f}.finger", value=finger, source=src) from None
        requests.append(req)
    requests.sort(key=lambda r: r.time)
    return GaitSettings(mode=g["mode"], duration=g["duration"], clearance=g["clearance"], lead=g["lead"],
                        horizon=g["horizon"], tries=g["tries"], schedule=tuple(requests))


def _build_motion(m: dict, T0: pin.SE3, src: str | None) -> ObjectMotion:
    """The motion of a scenario's ``[motion]``, starting at ``T0`` (waypoints: at their first pose)."""
    import pinocchio as pin

    from handplan.model.motion import ConstantTwist, TrapezoidRotation, Waypoints

    with scenario_fields(src):
        if m["type"] == "trapezoid":
            return TrapezoidRotation(m["axis"], m["peak"], m["ramp"], m["hold"], m["centre"], T0, m["repeat"])
        if m["type"] == "twist":
            return ConstantTwist(m["linear"], m["angular"], T0)
        poses = [pin.SE3(pin.Quaternion(p[6], p[3], p[4], p[5]).normalized().matrix(), np.array(p[:3]))
                 for p in m["poses"]]
        return Waypoints(m["times"], poses)


def _joint_limits(lim: dict, hand: HandModel, src: str | None) -> tuple[np.ndarray, np.ndarray]:
    """``limits.joint_lower`` and ``joint_upper`` (default: the hand's), one per joint and ordered."""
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
    return lower, upper


def _steps(pl: dict, motion: ObjectMotion, src: str | None) -> int:
    """``planner.steps``, else the planned duration (default: the motion's) in steps of ``planner.dt``."""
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
    return steps


#: The QP solvers of the ``solvers`` extra (``pip install "handplan[solvers]"``) and their packages.
EXTRA_SOLVERS = {"quadprog": "quadprog", "clarabel": "clarabel", "piqp": "piqp", "osqp": "osqp", "highs": "highspy"}


#: The fields each motion type is made of (named when the motion gives a NaN).
_MOTION_FIELDS = {"trapezoid": "motion.peak, motion.ramp, motion.hold", "twist": "motion.linear, motion.angular",
                  "waypoints": "motion.times, motion.poses"}


def _check_motion(motion: ObjectMotion, kind: str, dt: float, steps: int, src: str | None) -> None:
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


def _make_solver(name: str, src: str | None) -> QPSolverBase:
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
