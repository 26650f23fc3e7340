"""The laws a plan obeys, recomputed by the tests from what it saved (shared by the test files).

Part 1, a saved plan (``docs/result-format.md``): a :class:`handplan.results.Result` or a :class:`Plan` read
here with NumPy alone. Every law is recomputed from the file's arrays and ``meta``, with NumPy and, where the
fingertips' motion is needed, Pinocchio on the plan's URDF (a model the caller passes). Nothing here calls
handplan.

- :func:`balance_residual`: Newton-Euler about the centre of mass, sum of contact forces and moments against
  gravity and inertia;
- :func:`force_parts`, :func:`cone_excess`, :func:`sliding_friction`, :func:`pyramid_normals`,
  :func:`cone_margin`: friction (cone, the cone's edge against the slip, the inscribed pyramid);
- :func:`measured_slip`, :func:`rolling_slip`: the slip and spin of each contact from the two bodies' saved
  motion (forward kinematics at the saved ``q``, finite differences over each step), none at rolling
  contacts, and the saved slip and spin against them;
- :func:`recomputed_gap`: the signed distance of each tip sphere from the object's surface;
- :func:`limit_excess`: joint position, velocity, acceleration and normal-force limits;
- :func:`active_flags`, :func:`contact_states`, :func:`released_force`, :func:`clearance`: finger gaiting, the
  contacts each step holds (``active``, all held in a file without it), the force on a released finger and
  the distance of a moving fingertip from the object (Pinocchio's forward kinematics);
- :func:`differing_arrays`: what two plans do not share bit for bit.

Part 2, one step (:class:`handplan.step.state.StepState` and a step's solution, forces and slips in the object's
contact frames): :func:`step_residuals` recomputes the same laws, per contact mode, from the state's affine
velocity maps ``v = a - B qdot``, ``w = c - D qdot`` and wrench maps. Only the mode constants are taken
from ``handplan.step.joint_qp``.

The functions return residuals (how far each law is from holding, in the law's own units), not verdicts:
every test keeps its own tolerance.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

# --------------------------------------------------------------------------------------------------
# reading a plan, rotations


class Plan:
    """A saved plan read with NumPy alone: its arrays as attributes (``plan.qdot``), ``arrays``, ``meta``."""

    def __init__(self, path):
        self.path = Path(path)
        with np.load(self.path, allow_pickle=False) as z:
            self.arrays = {k: z[k] for k in z.files if k != "meta"}
            self.meta = json.loads(str(z["meta"][()]))

    def __getattr__(self, name):
        try:
            return self.__dict__["arrays"][name]
        except KeyError:
            raise AttributeError(name) from None


def quat_matrix(q) -> np.ndarray:
    """Rotation matrices of unit quaternions ``(x, y, z, w)``: shape ``(..., 4)`` to ``(..., 3, 3)``."""
    q = np.asarray(q, dtype=float)
    x, y, z, w = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    R = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                  2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                  2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1)
    return R.reshape(q.shape[:-1] + (3, 3))


def rotation_vector(R) -> np.ndarray:
    """Axis times angle of a rotation matrix (angles well below pi)."""
    c = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    th = math.acos(c)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2
    return v if th < 1e-12 else v * th / math.sin(th)


def urdf_model(r):
    """The Pinocchio model of the URDF named in ``meta.urdf``, after checking its sha256 and joint names."""
    import pinocchio as pin

    urdf = Path(r.meta["urdf"]["path"])
    assert hashlib.sha256(urdf.read_bytes()).hexdigest() == r.meta["urdf"]["sha256"], urdf
    model = pin.buildModelFromUrdf(str(urdf))
    assert list(model.names)[1:] == r.meta["joint_names"]
    return model


def link_poses(r, model, rows=None) -> list:
    """Pose of each fingertip link at every saved ``q`` (or at the rows ``rows``): lists of ``pin.SE3``."""
    import pinocchio as pin

    data = model.createData()
    fids = [model.getFrameId(tip["link"]) for tip in r.meta["fingertips"]]
    out = []
    for q in (r.q if rows is None else r.q[list(rows)]):
        pin.framesForwardKinematics(model, data, q)
        out.append([data.oMf[f].copy() for f in fids])
    return out


# --------------------------------------------------------------------------------------------------
# equilibrium

def balance_residual(r) -> tuple[np.ndarray, np.ndarray]:
    """Per step: the largest |force residual| [N] and |moment residual| [N m] of Newton-Euler about the
    centre of mass, ``sum F_i = m (a_com - g)``, ``sum (x_i - c) x F_i = I alpha + w x I w`` (palm frame)."""
    o = r.meta["object"]
    m, com = o["mass"], np.array(o["com"], dtype=float)
    inertia = np.array(o["inertia"], dtype=float).reshape(3, 3)
    g = np.array(r.meta["gravity"], dtype=float)
    N = r.qdot.shape[0]
    fres, mres = np.zeros(N), np.zeros(N)
    for i in range(N):
        p, R = r.object_pose[i, :3], quat_matrix(r.object_pose[i, 3:])
        rc = R @ com
        w = r.object_twist[i, 3:]
        a_o, alpha = r.object_accel[i, :3], r.object_accel[i, 3:]
        a_com = a_o + np.cross(alpha, rc) + np.cross(w, np.cross(w, rc))
        Iw = R @ inertia @ R.T
        F, X = r.contact_force[i], r.contact_point[i]
        fres[i] = np.abs(F.sum(axis=0) - m * (a_com - g)).max()
        mres[i] = np.abs(np.cross(X - (p + rc), F).sum(axis=0) - (Iw @ alpha + np.cross(w, Iw @ w))).max()
    return fres, mres


# --------------------------------------------------------------------------------------------------
# friction

def normal_force(r) -> np.ndarray:
    """``F_n = -F . n_o`` of every step and contact (N, k) [N]: the push along the object's inward normal."""
    return -np.einsum("ijk,ijk->ij", r.contact_force, r.object_normal[:-1])


def force_parts(r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normal force ``F_n`` (N, k), tangential force ``F_t`` (N, k, 3) and tangential slip (N, k, 3), palm frame."""
    n = r.object_normal[:-1]
    Fn = normal_force(r)
    Ft = r.contact_force + Fn[..., None] * n
    s = r.slip_velocity
    st = s - np.einsum("ijk,ijk->ij", s, n)[..., None] * n
    return Fn, Ft, st


def cone_excess(Ft, Fn, mu) -> np.ndarray:
    """``|F_t| - mu F_n`` [N]: positive outside the friction cone, 0 on its edge."""
    return np.linalg.norm(Ft, axis=-1) - mu * np.asarray(Fn)


def friction_off_slip(Ft, Fn, d, mu) -> np.ndarray:
    """``|F_t + mu F_n d|`` [N]: 0 when the friction is on the cone's edge against the unit slip direction ``d``
    (``F_t = -mu F_n d``, eq. 23 with the sign of ``docs/method.md``)."""
    return np.linalg.norm(np.asarray(Ft) + mu * np.asarray(Fn)[..., None] * d, axis=-1)


class Sliding(NamedTuple):
    """:func:`sliding_friction`: the contact-steps that slip, and the law's residuals there [N]."""

    slipping: np.ndarray   # (N, k) bool: saved in the slide mode with a tangential slip above 1e-9 m/s
    edge: np.ndarray       # ||F_t| - mu F_n| at each of them
    against: np.ndarray    # |F_t + mu F_n d|, d the unit slip
    cos_loaded: np.ndarray  # cos(F_t, d) where F_n > 1e-3 N (the force defines a direction there): -1


def sliding_friction(r, slide: int) -> Sliding:
    """Friction of the sliding contacts that slip (mode index ``slide``): on the cone's edge, against the slip."""
    mu = r.meta["mu"]
    Fn, Ft, st = force_parts(r)
    speed = np.linalg.norm(st, axis=-1)
    slipping = (r.mode == slide) & (speed > 1e-9)
    d = st[slipping] / speed[slipping][:, None]
    Fn_s, Ft_s = Fn[slipping], Ft[slipping]
    loaded = Fn_s > 1e-3
    cos = np.einsum("ij,ij->i", Ft_s[loaded], d[loaded]) / np.linalg.norm(Ft_s[loaded], axis=-1)
    return Sliding(slipping, np.abs(cone_excess(Ft_s, Fn_s, mu)), friction_off_slip(Ft_s, Fn_s, d, mu), cos)


def pyramid_normals(mu: float, facets: int, unit: bool = True) -> np.ndarray:
    """Inward facet normals (facets, 3) of the pyramid with edges ``g_j = (mu cos th_j, mu sin th_j, 1)``,
    ``th_j = 2 pi j / facets``: the normal of the plane through two neighbouring edges, ``g_j x g_j+1``,
    signed to point at the axis; of unit length (``n . F`` is then a distance [N]) unless ``unit`` is false."""
    th = 2 * math.pi * np.arange(facets) / facets
    g = np.stack((mu * np.cos(th), mu * np.sin(th), np.ones(facets)), axis=1)
    n = np.cross(g, np.roll(g, -1, axis=0))
    n *= np.sign(n[:, 2:3])
    return n / np.linalg.norm(n, axis=1, keepdims=True) if unit else n


def cone_margin(Ft, Fn, mu) -> np.ndarray:
    """Distance of a force from the friction cone's edge, ``(mu F_n - |F_t|) / sqrt(1 + mu^2)`` [N]."""
    return -cone_excess(Ft, Fn, mu) / math.sqrt(1 + mu * mu)


# --------------------------------------------------------------------------------------------------
# rolling and slip: the bodies' own motion

def measured_slip(r, model) -> tuple[np.ndarray, np.ndarray]:
    """Slip from the bodies' saved motion: (N, k, 3) tangential velocity of the object's material point
    relative to the fingertip's, by forward differences over each step, and (N, k) spin about the normal."""
    dt = r.meta["dt"]
    poses = link_poses(r, model)
    N, k = r.qdot.shape[0], r.gap.shape[1]
    slip, spin = np.zeros((N, k, 3)), np.zeros((N, k))
    for i in range(N):
        p0, R0 = r.object_pose[i, :3], quat_matrix(r.object_pose[i, 3:])
        p1, R1 = r.object_pose[i + 1, :3], quat_matrix(r.object_pose[i + 1, 3:])
        w_obj = rotation_vector(R1 @ R0.T) / dt
        for j in range(k):
            x, n = r.contact_point[i, j], r.object_normal[i, j]
            x_obj = p1 + R1 @ (R0.T @ (x - p0))          # object's material point, moved
            M0, M1 = poses[i][j], poses[i + 1][j]
            x_tip = M1.act(M0.actInv(x))                  # fingertip's material point, moved
            d = (x_obj - x_tip) / dt
            slip[i, j] = d - (d @ n) * n
            w_tip = rotation_vector(M1.rotation @ M0.rotation.T) / dt
            spin[i, j] = (w_obj - w_tip) @ n
    return slip, spin


class Rolling(NamedTuple):
    """:func:`rolling_slip`: the slip of the rolling contacts, measured and saved, and how the two agree."""

    measured: np.ndarray   # |slip| from the bodies' motion at each rolling contact-step [m/s]
    saved: np.ndarray      # |saved tangential slip_velocity| there [m/s]
    slip_gap: float        # largest |measured - saved tangential slip|, every contact-step [m/s]
    spin_gap: float        # largest |measured - saved spin| [rad/s]
    spin: np.ndarray       # the measured spin (N, k) [rad/s]


def rolling_slip(r, model, slide: int) -> Rolling:
    """Rolling contacts (saved in a mode other than ``slide``) do not slip: their slip measured from the
    bodies' motion (:func:`measured_slip`) and the saved one, and the saved slip and spin against the
    measured ones."""
    slip, spin = measured_slip(r, model)
    _, _, st = force_parts(r)
    rolling = r.mode != slide
    assert rolling.any()
    return Rolling(np.linalg.norm(slip, axis=-1)[rolling], np.linalg.norm(st[rolling], axis=-1),
                   float(np.abs(slip - st).max()), float(np.abs(spin - r.spin).max()), spin)


# --------------------------------------------------------------------------------------------------
# contact maintenance

def distance_to_object(o, x) -> float:
    """Signed distance from a body-frame point outside the object (``meta.object``) to its surface."""
    if o["shape"] == "sphere":
        return float(np.linalg.norm(x - np.array(o.get("centre", [0, 0, 0]))) - o["radius"])
    if o["shape"] == "cylinder":
        assert abs(x[0]) <= o["length"] / 2
        return math.hypot(x[1], x[2]) - o["radius"]
    assert o["shape"] == "ellipsoid", o["shape"]
    from scipy.optimize import brentq

    a = np.array(o["axes"], dtype=float)
    p = x - np.array(o.get("centre", [0, 0, 0]))
    assert np.sum((p / a) ** 2) > 1  # outside
    # closest point: a_i^2 p_i / (t + a_i^2) with t >= 0 the root of sum (a_i p_i / (t + a_i^2))^2 = 1
    t = brentq(lambda t: np.sum((a * p / (t + a * a)) ** 2) - 1, 0.0, 10 * np.linalg.norm(p) * a.max())
    return float(np.linalg.norm(p - a * a * p / (t + a * a)))


def recomputed_gap(r, model, rows=None) -> np.ndarray:
    """Signed distance between each tip sphere and the object, from the saved poses and forward kinematics
    (N+1, k) [m] (only the rows ``rows`` when given, zeros elsewhere)."""
    o = r.meta["object"]
    rows = range(r.q.shape[0]) if rows is None else rows
    poses = link_poses(r, model, rows)
    gaps = np.zeros(r.gap.shape)
    for i, row in zip(rows, poses):
        p, R = r.object_pose[i, :3], quat_matrix(r.object_pose[i, 3:])
        for j, (M, tip) in enumerate(zip(row, r.meta["fingertips"])):
            centre = R.T @ (M.act(np.array(tip["centre"], dtype=float)) - p)   # tip centre, body frame
            gaps[i, j] = distance_to_object(o, centre) - tip["radius"]
    return gaps


# --------------------------------------------------------------------------------------------------
# limits

def limit_excess(r, lower, upper, velocity, acceleration, force_min=None, force_max=None) -> dict:
    """How far the plan goes past each limit (positive: violated): ``position`` [rad] (``q`` against
    ``lower``/``upper``), ``velocity`` [rad/s] (``|qdot|``), ``acceleration`` [rad/s] (the change of ``qdot``
    over a step, from rest, against ``acceleration * dt``), ``force`` [N] (``F_n`` against the bounds)."""
    dq = np.diff(np.vstack((np.zeros(r.qdot.shape[1]), r.qdot)), axis=0)
    out = {"position": max(float(np.max(lower - r.q)), float(np.max(r.q - upper))),
           "velocity": float(np.abs(r.qdot).max() - velocity),
           "acceleration": float(np.abs(dq).max() - acceleration * r.meta["dt"])}
    Fn = normal_force(r)
    out["force"] = max(float(Fn.max() - force_max) if force_max is not None else -math.inf,
                       float(force_min - Fn.min()) if force_min is not None else -math.inf)
    return out


# --------------------------------------------------------------------------------------------------
# finger gaiting: released contacts

def active_flags(r) -> np.ndarray:
    """Whether each contact is held in each step (N, k), from the saved ``active`` (all true without it)."""
    a = r.arrays.get("active")
    return np.ones(r.mode.shape, dtype=bool) if a is None else np.asarray(a, dtype=bool)


def contact_states(r) -> np.ndarray:
    """Which state rows are contacts (N+1, k): row ``s`` when the contact is held in step ``s`` or ``s - 1``."""
    a = active_flags(r)
    out = np.zeros((a.shape[0] + 1, a.shape[1]), dtype=bool)
    out[:-1] |= a
    out[1:] |= a
    return out


def released_force(r) -> float:
    """The largest force component on a released contact [N] (0 when none is released)."""
    free = ~active_flags(r)
    return float(np.abs(r.contact_force[free]).max()) if free.any() else 0.0


def clearance(r, model) -> np.ndarray:
    """The signed distance of each released fingertip from the object at every state row that is not a
    contact, from forward kinematics (:func:`recomputed_gap`) [m] (empty when no contact is released)."""
    free = ~contact_states(r)
    rows = sorted(set(np.flatnonzero(free.any(axis=1)).tolist()))
    if not rows:
        return np.zeros(0)
    gaps = recomputed_gap(r, model, rows)
    return gaps[free]


# --------------------------------------------------------------------------------------------------
# determinism

def differing_arrays(a, b, skip=("solve_time",)) -> list:
    """The names of the arrays two plans do not share bit for bit (dtype included; ``skip`` left out), and
    of those only one has."""
    names = set(a.arrays) ^ set(b.arrays)
    for name in set(a.arrays) & set(b.arrays):
        if name not in skip:
            x, y = a.arrays[name], b.arrays[name]
            if x.dtype != y.dtype or not np.array_equal(x, y):
                names.add(name)
    return sorted(names)


# --------------------------------------------------------------------------------------------------
# Part 2: the same laws at one step

def relative_velocity(state, qdot) -> tuple[np.ndarray, np.ndarray]:
    """``v = a - B qdot`` and ``w = c - D qdot`` (k, 3) of each contact, in its contact frame (eq. 10)."""
    return (state.a - np.einsum("kij,j->ki", state.B, qdot), state.c - np.einsum("kij,j->ki", state.D, qdot))


def step_residuals(state, qdot, force, modes, directions, *, mu, facets, gap_gain, qdot_lower, qdot_upper,
                   relaxed_facets=None) -> dict:
    """The largest residual of each law of one step's solution (forces ``(Fx, Fy, Fn)`` (k, 3) and slip
    directions (k, 2) in the contact frames), recomputed from the state:

    - ``equilibrium``: ``|sum_i W_i F_i - w|`` relative to ``max(1, |w|)``;
    - ``contact``: ``|v_z - gap_gain gap / dt|`` (contact maintenance with gap feedback);
    - ``joint bounds``: ``qdot`` past ``qdot_lower``/``qdot_upper``;
    - roll and pure roll: ``no slip`` ``|v_x|, |v_y|``, ``pyramid`` the force outside a facet plane of the
      inscribed pyramid (facet rows ``g_j x g_j+1``, not unit);
    - pure roll: ``no spin`` ``|w_z|``;
    - slide (direction ``d``): ``slip along d`` (``v_t = s d``, ``s >= 0``: the negative part of ``s`` and the
      slip off ``d``), ``friction on edge`` ``|F_t + mu F_n d|``, ``normal force`` a negative ``F_n``;
    - unloaded: ``zero force`` ``|F|``;
    - relaxed: ``relaxed cone``, ``|F_t| - (mu / cos(pi/N)) F_n`` with ``N = relaxed_facets`` (default
      ``facets``): the circumscribed pyramid is inside that cone.

    Laws that no contact's mode asks for are 0.
    """
    from handplan.step.joint_qp import PURE_ROLL, RELAXED, ROLL, SLIDE, UNLOADED

    F, q = np.asarray(force), np.asarray(qdot)
    wrench = sum(state.wrench_map[i] @ F[i] for i in range(state.k))
    v, w = relative_velocity(state, q)
    res = dict.fromkeys(("no slip", "pyramid", "no spin", "slip along d", "friction on edge", "normal force",
                         "zero force", "relaxed cone"), 0.0)
    res["equilibrium"] = float(np.abs(wrench - state.wrench).max() / max(1.0, np.abs(state.wrench).max()))
    res["contact"] = float(np.abs(v[:, 2] - gap_gain * state.gap / state.dt).max())
    res["joint bounds"] = float(max(np.max(qdot_lower - q), np.max(q - qdot_upper), 0.0))
    rows = pyramid_normals(mu, facets, unit=False)
    nr = relaxed_facets or facets

    def worst(key, value):
        res[key] = max(res[key], float(value))

    for i, m in enumerate(modes):
        if m in (ROLL, PURE_ROLL):
            worst("no slip", np.abs(v[i, :2]).max())
            worst("pyramid", np.max(-(rows @ F[i])))
        if m == PURE_ROLL:
            worst("no spin", abs(w[i, 2]))
        if m == SLIDE:
            d = np.asarray(directions[i], dtype=float)
            s = v[i, :2] @ d
            worst("slip along d", max(-s, np.abs(v[i, :2] - s * d).max()))
            worst("friction on edge", np.abs(F[i, :2] + mu * F[i, 2] * d).max())
            worst("normal force", -F[i, 2])
        if m == UNLOADED:
            worst("zero force", np.abs(F[i]).max())
        if m == RELAXED:
            worst("relaxed cone", cone_excess(F[i, :2], F[i, 2], mu / math.cos(math.pi / nr)))
    return res
