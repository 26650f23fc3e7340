r"""The MuJoCo model of a plan: the plan's hand from its own URDF, its fingertips, and the object.

:func:`build_model` reads everything from the plan's ``meta`` (``docs/result-format.md``):

- **The hand** is MuJoCo's own import of the URDF the plan used (``meta.urdf.path``, checked against
  ``meta.urdf.sha256``), so its kinematics come from a second, independent URDF parser
  (``tests/test_simulate.py`` checks them against Pinocchio's). Static links are kept as bodies
  (``fusestatic`` off) so that the fingertip links exist. The URDF's own primitive geoms stay but
  collide with nothing (the plan models only fingertip contacts); its meshes are left out (MuJoCo
  would have to find their ``package://`` files, and they would touch nothing either).
- **The fingertips** are the plan's: for each contact, a collision geom in ``meta.fingertips[i].link``
  at ``centre``: a sphere of the plan's ``radius``, or an ellipsoid of the plan's semi-axes in the
  chart's frame (``rotation``); fingertips do not collide with each other (the plan does not model it;
  the replay reports how far they overlap). MuJoCo's sphere is whole where the plan's tip is a hemisphere; a
  contact that reached the other half would already have left the plan's chart.
- **The object** is a free body whose frame is the plan's body frame (so MuJoCo's pose compares with
  ``object_pose`` directly), with the plan's mass, centre of mass and full inertia (explicit, not from
  the geom), and one geom of the plan's shape: a cylinder along body x, a sphere or an ellipsoid about
  its centre. A ``generic`` chart bounds no solid MuJoCo knows: :class:`SimulationError`.
- **Contacts**: friction ``mu`` on both geoms (MuJoCo takes the larger of the two), ``condim`` 3 (a
  point contact with a friction cone, the plan's contact model: no torsional or rolling friction), an
  elliptic cone (the plan's cone, which it linearises with facets), ``solref`` and ``solimp`` from
  :class:`SimSettings` (``docs/simulation.md`` says why).
- **Links**: the URDF's masses and inertias; an inertia that breaks the triangle inequality (the Allegro
  URDF's) is balanced by MuJoCo's ``balanceinertia`` (it only changes how a servoed link accelerates).
- **Joints**: the URDF's limits, ``armature`` and the servo's damping (integrated implicitly by the
  ``implicitfast`` integrator) in place of the URDF's damping; no dry friction (the Allegro URDF's
  ``<dynamics friction>`` of 5-12 N m would swallow every planned torque, a few hundredths of N m: the
  plan assumes ideal torque-controlled joints); the hand's own weight is compensated (``gravcomp``), as the plan
  ignores it. Gravity is the plan's.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from handplan.exceptions import require
from handplan.simulation.settings import SimSettings, SimulationError

#: The object's body and geom name in the MuJoCo model.
OBJECT = "object"


def mujoco() -> ModuleType:
    """The ``mujoco`` module, or :class:`~handplan.MissingExtraError` naming the ``sim`` extra."""
    return require("mujoco", "handplan simulate", "sim")


@dataclass
class SimModel:
    """A compiled MuJoCo model of a plan and the names that tie it to the plan.

    Attributes:
        model: The ``mujoco.MjModel``.
        spec: The ``mujoco.MjSpec`` it was compiled from (``spec.to_xml()`` gives the MJCF).
        urdf: The hand's URDF [path].
        qpos_adr: For each plan joint (``meta.joint_names`` order), its index in ``qpos``.
        dof_adr: For each plan joint, its index in ``qvel``/``qfrc_applied``.
        tip_geoms: MuJoCo geom id of each contact's fingertip, in contact order.
        object_geom: Geom id of the object.
        object_body: Body id of the object.
        object_qpos: Index of the object's free joint in ``qpos`` (position xyz, quaternion wxyz).
        object_dof: Index of the object's free joint in ``qvel``.
    """

    model: Any  # mujoco.MjModel (MuJoCo ships no type information)
    spec: Any  # mujoco.MjSpec
    urdf: Path
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    tip_geoms: list
    object_geom: int
    object_body: int
    object_qpos: int
    object_dof: int


def plan_urdf(meta: dict, plan_path: Path | None) -> Path:
    """The URDF the plan used: ``meta.urdf.path`` (absolute, or relative to the plan file); for a named
    hand whose file moved (another machine's install), the named hand's URDF here. Its sha256 must be
    the plan's.

    Raises:
        SimulationError: No such file, or a file that is not the plan's (another sha256).
    """
    info = meta.get("urdf") or {}
    raw = info.get("path")
    if not raw:
        raise SimulationError("the plan's meta has no urdf.path: the hand it was planned with is unknown")
    path = Path(raw)
    if not path.is_absolute() and plan_path is not None:
        path = Path(plan_path).resolve().parent / path
    if not path.is_file():
        name = ((meta.get("scenario") or {}).get("hand") or {}).get("name")
        if name:
            from handplan.model.catalogue import load_hand

            path = load_hand(name).urdf_path
    if not path.is_file():
        raise SimulationError(f"the plan's URDF {raw} is not found")
    sha = info.get("sha256")
    if sha and hashlib.sha256(path.read_bytes()).hexdigest() != sha:
        raise SimulationError(f"the URDF {path} is not the one the plan used (its sha256 differs from "
                              "meta.urdf.sha256): plan again with this hand, or simulate with the plan's URDF")
    return path


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Rotation matrix to MuJoCo's quaternion (w, x, y, z)."""
    mj = mujoco()
    q = np.zeros(4)
    mj.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).reshape(9))
    return q


def _object_geom(body: Any, obj: dict, settings: SimSettings, mj: ModuleType) -> Any:
    """The object's geom of the plan's shape (cylinder along body x, sphere, ellipsoid)."""
    shape = obj.get("shape")
    g = body.add_geom()
    g.name = OBJECT
    if shape == "cylinder":
        g.type = mj.mjtGeom.mjGEOM_CYLINDER
        g.size = [float(obj["radius"]), 0.5 * float(obj["length"]), 0.0]
        g.quat = [math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0]  # MuJoCo's z onto body x
    elif shape == "sphere":
        g.type = mj.mjtGeom.mjGEOM_SPHERE
        g.size = [float(obj["radius"]), 0.0, 0.0]
        g.pos = [float(c) for c in obj.get("centre", (0.0, 0.0, 0.0))]
    elif shape == "ellipsoid":
        g.type = mj.mjtGeom.mjGEOM_ELLIPSOID
        g.size = [float(a) for a in obj["axes"]]
        g.pos = [float(c) for c in obj.get("centre", (0.0, 0.0, 0.0))]
    else:
        raise SimulationError(f"a {shape!r} object cannot be simulated: MuJoCo gets a cylinder, a sphere or an "
                              "ellipsoid (a generic chart bounds no solid it knows)")
    g.rgba = [0.85, 0.2, 0.2, 0.6]
    return g


#: Collision bits: a fingertip touches the object, not another fingertip (the plan models neither
#: finger-finger contact nor link contact; :func:`handplan.simulation.replay.fingertip_overlap` reports it).
TIP_BITS, OBJECT_BITS = (2, 1), (1, 2)


def _contact_params(g: Any, mu: float, settings: SimSettings, bits: tuple) -> None:
    g.friction = [float(mu), 0.0, 0.0]
    g.condim = int(settings.condim)
    g.solref = [float(settings.solref[0]), float(settings.solref[1])]
    g.solimp = [float(v) for v in settings.solimp]
    g.contype, g.conaffinity = bits


def _delete(spec: Any, element: Any) -> None:
    """Remove an element from a spec (``MjSpec.delete`` from MuJoCo 3.3, ``element.delete()`` before)."""
    if hasattr(spec, "delete"):
        spec.delete(element)
    else:
        element.delete()


def _drop_meshes(spec: Any, mj: ModuleType) -> None:
    """Remove the URDF's mesh geoms and meshes: they would collide with nothing here (the plan models
    fingertip contacts only), and MuJoCo would have to find their files, which a URDF names through
    ``package://`` paths MuJoCo does not resolve."""
    for g in list(spec.geoms):
        if g.type == mj.mjtGeom.mjGEOM_MESH:
            _delete(spec, g)
    for m in list(spec.meshes):
        _delete(spec, m)


def build_model(meta: dict, settings: SimSettings, plan_path: Path | None = None) -> SimModel:
    """Compile the MuJoCo model of a plan (see the module docstring).

    Args:
        meta: The plan's ``meta`` (``Result.meta``).
        settings: Timestep, contact and joint settings.
        plan_path: The plan's file, for a URDF path relative to it.

    Raises:
        SimulationError: An unknown URDF, a fingertip link MuJoCo's import lacks, an object shape it
            cannot simulate.
        MissingExtraError: Without ``mujoco`` (``pip install "handplan[sim]"``).
    """
    mj = mujoco()
    urdf = plan_urdf(meta, plan_path)
    try:
        spec = mj.MjSpec.from_file(str(urdf))
    except Exception as err:  # MuJoCo's parser raises ValueError with its message
        raise SimulationError(f"MuJoCo cannot import the URDF {urdf}: {err}") from None
    _set_options(spec, meta, settings, mj)
    _drop_meshes(spec, mj)
    _hand_bodies(spec, settings)
    bodies = {b.name: b for b in spec.bodies}
    mu = float(meta["mu"])
    tip_names = _add_tips(spec, bodies, meta["fingertips"], mu, settings, mj, urdf)
    _add_object(spec, meta["object"], mu, settings, mj)
    try:
        model = spec.compile()
    except Exception as err:
        raise SimulationError(f"MuJoCo cannot compile the model of the plan: {err}") from None
    qpos_adr, dof_adr = [], []
    for name in meta["joint_names"]:
        jid = mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise SimulationError(f"MuJoCo's import of {urdf.name} has no joint '{name}' (a joint of the plan)")
        qpos_adr.append(int(model.jnt_qposadr[jid]))
        dof_adr.append(int(model.jnt_dofadr[jid]))
    tips = [mj.mj_name2id(model, mj.mjtObj.mjOBJ_GEOM, n) for n in tip_names]
    ob = mj.mj_name2id(model, mj.mjtObj.mjOBJ_BODY, OBJECT)
    fj = int(model.body_jntadr[ob])
    return SimModel(model, spec, urdf, np.array(qpos_adr), np.array(dof_adr), tips,
                    mj.mj_name2id(model, mj.mjtObj.mjOBJ_GEOM, OBJECT), ob, int(model.jnt_qposadr[fj]),
                    int(model.jnt_dofadr[fj]))


def _set_options(spec: Any, meta: dict, settings: SimSettings, mj: ModuleType) -> None:
    """The compiler's and the simulation's options: the timestep, gravity, the integrator, the friction cone."""
    spec.compiler.fusestatic = False  # keep fixed-joint links (the fingertip links) as bodies
    spec.compiler.discardvisual = True
    spec.compiler.balanceinertia = True  # the Allegro URDF's links break A + B >= C; the object's is exact
    spec.modelname = "handplan_simulation"
    opt = spec.option
    opt.timestep = float(settings.timestep)
    opt.gravity = [float(g) for g in meta.get("gravity", (0.0, 0.0, -9.81))]
    opt.integrator = mj.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = mj.mjtCone.mjCONE_ELLIPTIC if settings.cone == "elliptic" else mj.mjtCone.mjCONE_PYRAMIDAL
    opt.impratio = float(settings.impratio)


def _hand_bodies(spec: Any, settings: SimSettings) -> None:
    """The URDF's geoms drawn only, its bodies' gravity compensation, its joints' armature, damping (the
    servo's) and no dry friction."""
    for g in spec.geoms:  # the URDF's own geoms: drawn, never touching
        g.contype = 0
        g.conaffinity = 0
        g.group = 1
    for b in spec.bodies:
        if b.name != "world":
            b.gravcomp = 1.0 if settings.hand_gravity_compensation else 0.0
    for j in spec.joints:
        j.armature = float(settings.armature)
        # the servo's damping, implicit (the velocity reference is added): a number before MuJoCo 4, its
        # polynomial's coefficients (linear first) from 4 on
        j.damping = [float(settings.kd), 0.0, 0.0] if np.ndim(j.damping) else float(settings.kd)
        j.frictionloss = 0.0  # the plan's joints are ideal (the Allegro URDF's dry friction is 5-12 N m)


def _add_tips(spec: Any, bodies: dict, fingertips: list, mu: float, settings: SimSettings, mj: ModuleType,
              urdf: Path) -> list:
    """A contact geom on each fingertip's link (a sphere or an ellipsoid); their names."""
    tip_names = []
    for i, tip in enumerate(fingertips):
        link = tip["link"]
        if link not in bodies:
            raise SimulationError(f"fingertip {i} ({tip.get('name', link)}): MuJoCo's import of {urdf.name} has no "
                                  f"body '{link}'")
        g = bodies[link].add_geom()
        g.name = f"tip{i}"
        surface = tip.get("surface") or {}
        R = np.asarray(tip.get("rotation", np.eye(3).reshape(-1)), dtype=float).reshape(3, 3)
        if tip.get("radius") is not None:
            g.type = mj.mjtGeom.mjGEOM_SPHERE
            g.size = [float(tip["radius"]), 0.0, 0.0]
        elif "axes" in surface:
            g.type = mj.mjtGeom.mjGEOM_ELLIPSOID
            g.size = [float(a) for a in surface["axes"]]
        else:
            raise SimulationError(f"fingertip {i} ({tip.get('name', link)}): a {surface.get('shape')!r} tip cannot "
                                  "be simulated (a sphere or an ellipsoid can)")
        g.pos = [float(c) for c in tip.get("centre", (0.0, 0.0, 0.0))]
        g.quat = list(_quat_wxyz(R))
        g.rgba = [0.95, 0.55, 0.1, 1.0]
        _contact_params(g, mu, settings, TIP_BITS)
        tip_names.append(g.name)
    return tip_names


def _add_object(spec: Any, obj: dict, mu: float, settings: SimSettings, mj: ModuleType) -> None:
    """The object: a free body with the plan's mass, com and inertia, and its contact geom."""
    body = spec.worldbody.add_body()
    body.name = OBJECT
    body.add_freejoint()
    body.explicitinertial = True
    body.mass = float(obj["mass"])
    body.ipos = [float(c) for c in obj.get("com", (0.0, 0.0, 0.0))]
    I = np.asarray(obj["inertia"], dtype=float).reshape(3, 3)
    body.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
    g = _object_geom(body, obj, settings, mj)
    _contact_params(g, mu, settings, OBJECT_BITS)
