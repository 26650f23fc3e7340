r"""The free-space path of a released finger, from its release to its placement (issue 17).

:func:`plan_transfer` moves the finger's joints (its chain: the joints that support the fingertip's frame
in Pinocchio, checked to move no other fingertip) from ``q_0`` at ``t_0`` to the placement's ``q_1`` at
``t_1`` while the object moves. With :math:`\tau = (t - t_0)/(t_1 - t_0)` the tip sphere's centre follows,
in the moving object's body frame,

.. math::

    P(\tau) = c(u(\sigma)) + \big(\rho(\sigma) + H\,b(\tau)\big)\, n(u(\sigma)) + e(\sigma)
               + (t_1 - t_0)\, dv\, g(\tau), \qquad u(\sigma) = u_0 + \sigma\,(u_1 - u_0)

(:math:`c, n` the object chart and its outward normal; :math:`\rho, e` the centre's normal offset and
tangential residual interpolated between the ends; the height :math:`b` 0 -> 1 over :math:`\tau \in
[0, 0.3]` and back over :math:`[0.7, 1]`, the progress :math:`\sigma` 0 -> 1 over :math:`[0.1, 0.9]`,
both quintic; :math:`dv` the centre's velocity relative to the object before the release, faded out by
:math:`g(x) = x(1 - x)^3`). The relative velocity is zero at both ends (so is the relative normal velocity
of the contact point). The joints at each sample come from damped least-squares steps on Pinocchio's
Jacobian of the centre, nearest a joint reference (a quintic Hermite between the ends, kept
:data:`AVOID` off the limits it comes near) along the null space, clipped to the limits; velocities by
central differences of those solves; cubic Hermite interpolation between samples. The clearance over
:math:`\tau \in [0.3, 0.7]` is measured from forward kinematics (the height raised when it falls short);
the speeds and, given ``acceleration_limit``, the steps' accelerations are checked. Spherical tips only.
``docs/gaiting-placement.md`` ("Transfer") has the method in full and its measures.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from handplan.exceptions import ParameterError
from handplan.gait.errors import TransferError
from handplan.gait.kinematics import TipKinematics, end_velocity, short_way, skew, sphere_gap, tip_radius
from handplan.gait.placement import Placement
from handplan.geometry.surfaces import Surface
from handplan.model.hand import HandModel
from handplan.model.motion import ObjectMotion
from handplan.model.objects import ObjectModel

#: ``tau`` phases: the lift-off ends, the move along the surface starts, ends; the descent starts.
LIFT_END, MOVE_START, MOVE_END, DESCENT_START = 0.3, 0.1, 0.9, 0.7
#: Time step of the central differences that give the joint velocities [s].
FD_STEP = 1e-6
#: Damping of the least-squares steps [m].
DAMPING = 1e-4
#: The joint reference is pushed this far [rad] from the joint limits it comes nearer, faded in and out over
#: this part of ``tau`` at each end (a joint held at its limit by the clipping would jump in speed).
AVOID, AVOID_FADE = 0.15, 0.2


@dataclass(frozen=True)
class TransferPath:
    """The joints of a released finger from its release (``t0``) to its touchdown (``t1``).

    Attributes:
        contact: Fingertip / contact index.
        joints: Indices into ``q`` of the finger's joints (its kinematic chain).
        t0, t1: Release and touchdown times [s].
        min_clearance: Smallest fingertip-object distance between the lift-off and the descent [m].
        times, q_samples, qdot_samples: Sample times [s] (K + 1,), ``t0`` to ``t1``; the finger's joints
            [rad] and velocities [rad/s] there (K + 1, m).
        min_gap: Smallest fingertip-object distance over the whole path, ends included [m].
        height: Height ``H`` of the move over the surface [m].
        lift_end, descent_start: End of the lift-off and start of the descent [s].
    """

    contact: int
    joints: np.ndarray
    t0: float
    t1: float
    min_clearance: float
    times: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    q_samples: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    qdot_samples: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    min_gap: float = math.nan
    height: float = math.nan
    lift_end: float = math.nan
    descent_start: float = math.nan

    def _segment(self, t: float) -> tuple[int, float, float]:
        t = min(max(float(t), self.t0), self.t1)
        K = len(self.times) - 1
        k = min(max(int(np.searchsorted(self.times, t, side="right")) - 1, 0), K - 1)
        h = float(self.times[k + 1] - self.times[k])
        return k, h, (t - float(self.times[k])) / h  # 0 and 1 exactly at the samples

    def q(self, t: float) -> np.ndarray:
        """The finger's joints at ``t`` [rad] (``len(joints)``,); ``t`` is clamped to ``[t0, t1]``."""
        k, h, s = self._segment(t)
        q0, q1, v0, v1 = self.q_samples[k], self.q_samples[k + 1], self.qdot_samples[k], self.qdot_samples[k + 1]
        s2, s3 = s * s, s * s * s
        return ((2 * s3 - 3 * s2 + 1) * q0 + (s3 - 2 * s2 + s) * h * v0 + (-2 * s3 + 3 * s2) * q1
                + (s3 - s2) * h * v1)

    def qdot(self, t: float) -> np.ndarray:
        """Their velocities [rad/s]: the derivative of :meth:`q` (at the clamped ``t``)."""
        k, h, s = self._segment(t)
        q0, q1, v0, v1 = self.q_samples[k], self.q_samples[k + 1], self.qdot_samples[k], self.qdot_samples[k + 1]
        s2 = s * s
        return ((6 * s2 - 6 * s) * q0 / h + (3 * s2 - 4 * s + 1) * v0 + (-6 * s2 + 6 * s) * q1 / h
                + (3 * s2 - 2 * s) * v1)


def _quintic(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)


def _height(tau: float) -> float:
    """``b(tau)``: 0 -> 1 over the lift-off, 1, 1 -> 0 over the descent."""
    return (_quintic(tau / LIFT_END) if tau <= LIFT_END else
            _quintic((1.0 - tau) / (1.0 - DESCENT_START)) if tau >= DESCENT_START else 1.0)


def _progress(tau: float) -> float:
    """``sigma(tau)``: 0 -> 1 over the move along the surface."""
    return _quintic((tau - MOVE_START) / (MOVE_END - MOVE_START))


class _Path:
    """The centre's target and the joints' reference of one transfer (the module docstring)."""

    def __init__(self, surface: Surface, motion: ObjectMotion, t0: float, t1: float, c0_b: np.ndarray,
                 c1_b: np.ndarray, u0: np.ndarray, u1: np.ndarray, q0: np.ndarray, q1: np.ndarray, height: float,
                 v0: np.ndarray | None = None, v1: np.ndarray | None = None) -> None:
        self.surface, self.motion, self.t0, self.t1 = surface, motion, t0, t1
        self.u0, self.du = np.asarray(u0, dtype=float), short_way(surface, u0, u1)
        self.q0, self.q1, self.H = q0, q1, height
        self.v0 = np.zeros(len(q0)) if v0 is None else v0
        self.v1 = np.zeros(len(q0)) if v1 is None else v1
        self.dv = self.dv1 = None  # the centre's velocity relative to the object at release, touchdown [m/s]
        # the finger's joint limits (lower, upper) [rad]: the reference keeps AVOID off them
        self.limits: tuple[np.ndarray, np.ndarray] | None = None
        g0, g1 = surface.at(self.u0), surface.at(self.u0 + self.du)
        n0, n1 = g0.frame[:, 2], g1.frame[:, 2]
        self.rho0, self.rho1 = float(n0 @ (c0_b - g0.point)), float(n1 @ (c1_b - g1.point))
        self.e0 = c0_b - g0.point - self.rho0 * n0
        self.e1 = c1_b - g1.point - self.rho1 * n1

    def tau(self, t: float) -> float:
        return min(max((t - self.t0) / (self.t1 - self.t0), 0.0), 1.0)

    def u(self, tau: float) -> np.ndarray:
        return self.u0 + _progress(tau) * self.du

    def body_target(self, tau: float, x: float | None = None) -> np.ndarray:
        """``P(tau)``, body frame [m], plus the start-velocity term ``(t1 - t0) dv g(x)`` (``x``: ``tau``
        unclamped; :math:`g(x) = x (1 - x)^3` on ``[0, 1]``, ``x`` before it, 0 after)."""
        sig = _progress(tau)
        g = self.surface.at(self.u0 + sig * self.du)
        rho = (1 - sig) * self.rho0 + sig * self.rho1
        P = g.point + (rho + self.H * _height(tau)) * g.frame[:, 2] + (1 - sig) * self.e0 + sig * self.e1
        x = tau if x is None else x
        if self.dv is not None and x < 1.0:
            P = P + (self.t1 - self.t0) * self.dv * (x if x < 0.0 else x * (1.0 - x) ** 3)
        if self.dv1 is not None and x > 0.0:  # the end's: h(x) = (x - 1) x^3, h(1) = 0, h'(1) = 1
            P = P + (self.t1 - self.t0) * self.dv1 * ((x - 1.0) * x**3 if x < 1.0 else x - 1.0)
        return P

    def target(self, t: float) -> np.ndarray:
        """``x*(t)``, palm frame [m]."""
        return self.motion.pose(t).act(self.body_target(self.tau(t), (t - self.t0) / (self.t1 - self.t0)))

    def reference(self, t: float) -> np.ndarray:
        """``q_ref(t)``: the quintic Hermite from ``(q0, v0)`` to ``(q1, v1)``, zero accelerations at the ends;
        before ``t0`` and after ``t1`` it goes on at ``v0``, ``v1`` (a smooth continuation; the end samples'
        velocities do not use it)."""
        if t < self.t0:
            return self.q0 + (t - self.t0) * self.v0
        if t > self.t1:
            return self.q1 + (t - self.t1) * self.v1
        x = self.tau(t)
        x3, x4, x5 = x**3, x**4, x**5
        D = self.t1 - self.t0
        ref = ((1 - 10 * x3 + 15 * x4 - 6 * x5) * self.q0 + (10 * x3 - 15 * x4 + 6 * x5) * self.q1
               + D * ((x - 6 * x3 + 8 * x4 - 3 * x5) * self.v0 + (-4 * x3 + 7 * x4 - 3 * x5) * self.v1))
        if self.limits is None:
            return ref
        # away from the joint limits, faded in and out (0 at both ends: the ends are exact)
        lo, hi = self.limits
        fade = _quintic(min(x, 1.0 - x) / AVOID_FADE)
        return ref + fade * (np.maximum(AVOID - (ref - lo), 0.0) - np.maximum(AVOID - (hi - ref), 0.0))


def plan_transfer(hand: HandModel, obj: ObjectModel, motion: ObjectMotion, contact: int, q_release: np.ndarray,
                  t0: float, t1: float, placement: Placement, clearance: float = 0.002, dt: float = 0.005, *,
                  lower: ArrayLike | None = None, upper: ArrayLike | None = None,
                  velocity_limit: ArrayLike | None = None, height: float | None = None, retries: int = 3,
                  qdot_release: np.ndarray | None = None, acceleration_limit: ArrayLike | None = None,
                  touchdown: str = "rest") -> TransferPath:
    """The path of released contact ``contact``'s finger from ``q_release`` at ``t0`` to ``placement`` at ``t1``.

    Args:
        hand, obj, motion: The hand (spherical tips), the object and its motion.
        contact: Index of the released contact (fingertip).
        q_release: Joints at release [rad] (n,); the fingertip touches the object at ``motion.pose(t0)``.
        t0, t1: Release and touchdown times [s].
        placement: Where it goes (:func:`handplan.gait.placement.choose_placement`), at ``motion.pose(t1)``.
        clearance: Smallest fingertip-object distance between the lift-off and the descent [m].
        dt: Largest time between samples [s].
        lower, upper: Joint limits [rad] (default the hand's).
        velocity_limit: Largest joint speed [rad/s], scalar or (n,) (default the hand's URDF limits; ``inf``
            or 0: not checked).
        height: Height of the move over the surface [m] (default ``1.25 * clearance``).
        retries: How many times the height is raised when the measured clearance falls short.
        qdot_release: The joint velocities just before the release [rad/s] (n,): the path starts with
            exactly those (the centre with its velocity relative to the object then, fading out); without
            it, with the centre at rest relative to the object.
        acceleration_limit: The steps' joint acceleration limit [rad/s^2], scalar or (n,) (``None``: not
            checked): the velocities ``(q(t + dt) - q(t)) / dt`` the planner's steps take along the path
            (``qdot_release`` before it) change by at most ``acceleration_limit * dt`` a step.
        touchdown: ``"rest"``: the centre lands at rest relative to the object; ``"rolling"``: the finger
            lands with the least-norm joint velocities of a rolling contact there (the contact point at
            rest relative to the object; the centre's relative velocity ``dv1`` fades in, mirroring the start).

    Raises:
        TransferError: ``reason`` ``"unsupported"`` (a tip that is not a sphere, a finger whose joints move
            another fingertip), ``"touch"`` (the fingertip does not touch the object at release, or the
            placement at touchdown), ``"joint-limit"`` / ``"tracking"`` (the differential IK cannot follow
            the path; the time is named), ``"velocity"``, ``"transfer-limits"`` (an acceleration),
            ``"clearance"`` (the measured distance falls short or the tip enters the object).
        ParameterError: Bad times, clearance, ``dt`` or joint vector.
    """
    job = _Job(hand, obj, motion, contact, lower, upper, velocity_limit)
    if touchdown not in ("rest", "rolling"):
        raise ParameterError(f"must be 'rest' or 'rolling', got {touchdown!r}", "touchdown", "plan_transfer", touchdown)
    job.rolling = touchdown == "rolling"
    q_release = hand.joints(q_release, "q_release", "plan_transfer").copy()
    t0, t1 = float(t0), float(t1)
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise ParameterError(f"must be after t0 = {t0} s, got {t1}", "t1", "plan_transfer", t1)
    for pname, v in (("clearance", clearance), ("dt", dt)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ParameterError(f"must be a positive number, got {v!r}", pname, "plan_transfer", v)
    if placement.contact != job.contact:
        raise ParameterError(f"is a placement of contact {placement.contact}, not of contact {job.contact}",
                             "placement", "plan_transfer", placement.contact)
    J = job.J
    qa, qb = q_release[J].copy(), hand.joints(placement.q, "placement.q", "plan_transfer")[J].copy()
    for qq, what, tt in ((qa, "release", t0), (qb, "placement", t1)):
        j = np.flatnonzero((qq < job.lower[J] - 1e-12) | (qq > job.upper[J] + 1e-12))
        if j.size:
            jj = int(J[j[0]])
            raise job.fail(f"the {what} joints put {hand.joint_names[jj]} = {qq[j[0]]:.6g} rad outside its limits "
                           f"[{job.lower[jj]:.6g}, {job.upper[jj]:.6g}]", "joint-limit", tt)
    job.full = q_release.copy()
    prev = None if qdot_release is None else hand.joints(qdot_release, "qdot_release", "plan_transfer")[J]
    ends = _ends(job, qa, qb, t0, t1, placement, prev)
    K = max(2, int(math.ceil((t1 - t0) / dt - 1e-9)))
    times = np.append(t0 + (t1 - t0) * np.arange(K) / K, t1)
    H = 1.25 * clearance if height is None else float(height)
    qs, qds, gaps, taus, min_clear, H = _follow(job, ends, qa, qb, t0, t1, placement, times, H, clearance, retries)
    floor = min(ends["gap0"], ends["gap1"], 0.0) - 1e-9
    if np.min(gaps) < floor:
        i = int(np.argmin(gaps))
        raise job.fail(f"the fingertip enters the object on its path: distance {gaps[i]:.3g} m", "clearance",
                       t0 + (t1 - t0) * float(taus[i]))
    out = TransferPath(job.contact, J.copy(), t0, t1, min_clear, times, qs, qds, float(np.min(gaps)), H,
                       t0 + LIFT_END * (t1 - t0), t0 + DESCENT_START * (t1 - t0))
    if acceleration_limit is not None:
        amax = np.broadcast_to(np.asarray(acceleration_limit, dtype=float), (hand.nq,))[J]
        _check_acceleration(out, prev, amax, dt, job.fail, job.names)
    return out


class _Job:
    """What one :func:`plan_transfer` works with: the finger (its joints ``J``, checked to move no other
    fingertip; its tip sphere's radius), the limits, a private kinematics and joint vector ``full``."""

    def __init__(self, hand: HandModel, obj: ObjectModel, motion: ObjectMotion, contact: int, lower: Any, upper: Any,
                 velocity_limit: Any) -> None:
        k = len(hand.fingertips)
        if not (isinstance(contact, (int, np.integer)) and 0 <= contact < k):
            raise ParameterError(f"must be a fingertip index 0..{k - 1}, got {contact!r}", "contact",
                                 "plan_transfer", contact)
        self.hand, self.obj, self.motion, self.contact = hand, obj, motion, int(contact)
        self.tip = tip = hand.fingertips[self.contact]
        self.lower = np.asarray(hand.lower if lower is None else lower, dtype=float)
        self.upper = np.asarray(hand.upper if upper is None else upper, dtype=float)
        v = hand.velocity_limit if velocity_limit is None else velocity_limit
        self.vmax = np.broadcast_to(np.asarray(v, dtype=float), (hand.nq,))
        radius = tip_radius(tip)
        if radius is None:
            raise self.fail(f"its {tip.surface.name} fingertip is not a sphere: the transfer tracks a sphere's centre, "
                            "and another tip would need its orientation tracked along the path (not supported); use "
                            "a spherical or hemispherical fingertip", "unsupported")
        self.radius: float = radius
        self.kin = TipKinematics(hand)
        self.J = J = self.kin.indices(self.contact)
        for j in range(k):
            shared = np.intersect1d(J, self.kin.indices(j)) if j != self.contact else np.zeros(0)
            if shared.size:
                raise self.fail(f"its joint {hand.joint_names[int(shared[0])]} also moves contact {j} "
                                f"({hand.fingertips[j].name}): only a finger whose joints move no other fingertip "
                                "can be moved alone", "unsupported")
        self.names, self.full = [hand.joint_names[j] for j in J], np.zeros(hand.nq)
        self.rolling = False  # touch down rolling (plan_transfer's touchdown)

    def fail(self, message: str, reason: str, time: float | None = None) -> TransferError:
        return TransferError(message, contact=self.contact, finger=self.tip.name, time=time, reason=reason)

    def centre_at(self, qf: np.ndarray) -> np.ndarray:
        self.full[self.J] = qf
        self.kin.update(self.full)
        return self.kin.centre(self.contact)


def _ends(job: _Job, qa: np.ndarray, qb: np.ndarray, t0: float, t1: float, placement: Placement,
          qd: np.ndarray | None) -> dict:
    """The path's ends: the centres in the body frame at release and placement (both must touch), the
    contact's object coordinates at release, the joint reference's end velocities and the centre's start
    velocity relative to the object (with ``qd``, the joint velocities before the release)."""
    surface, motion, kin, J, i = job.obj.surface, job.motion, job.kin, job.J, job.contact
    T0, T1 = motion.pose(t0), motion.pose(t1)
    c0, c1 = job.centre_at(qa), job.centre_at(qb)
    gap0, u0 = sphere_gap(surface, T0, c0, job.radius, surface.project(T0.rotation.T @ (c0 - T0.translation)))
    gap1, _ = sphere_gap(surface, T1, c1, job.radius, placement.u_object)
    for gap, what, tt in ((gap0, "at release", t0), (gap1, "at the placement", t1)):
        if abs(gap) > 1e-4:
            raise job.fail(f"the fingertip does not touch the object {what}: gap {gap:.3g} m", "touch", tt)
    n0 = T0.rotation @ surface.at(u0).frame[:, 2]
    n1 = T1.rotation @ surface.at(placement.u_object).frame[:, 2]
    dv = None
    if qd is None:
        v0 = end_velocity(kin, i, J, job.full, qa, motion, t0, n0, job.vmax[J])
    else:  # start with the finger's velocities before release (module docstring)
        job.full[J] = qa
        kin.update(job.full, jacobians=True)
        Jc = kin.centre_jacobian(i)[:, J]
        v_o, w_o = (np.asarray(a, dtype=float) for a in motion.twist(t0))
        Jp = np.linalg.pinv(Jc, rcond=1e-9)
        v0 = (np.eye(len(J)) - Jp @ Jc) @ qd
        dv = T0.rotation.T @ (Jc @ qd - (v_o + np.cross(w_o, c0 - T0.translation)))
        nb = T0.rotation.T @ n0
        dv = dv - min(float(dv @ nb), 0.0) * nb  # never towards the object (a held contact has none)
    v1, dv1 = end_velocity(kin, i, J, job.full, qb, motion, t1, n1, job.vmax[J]), None
    if job.rolling:  # touch down rolling: the least-norm rolling joint velocities (the planner's next step)
        job.full[J] = qb
        kin.update(job.full, jacobians=True)
        J6 = kin.centre_jacobian(i, angular=True)[:, J]
        v_o, w_o = (np.asarray(a, dtype=float) for a in motion.twist(t1))
        p1 = c1 - job.radius * n1
        qr = np.linalg.lstsq(J6[:3] - skew(p1 - c1) @ J6[3:], v_o + np.cross(w_o, p1 - T1.translation), rcond=1e-9)[0]
        Jp = np.linalg.pinv(J6[:3], rcond=1e-9)
        v1 = (np.eye(len(J)) - Jp @ J6[:3]) @ qr
        dv1 = T1.rotation.T @ (J6[:3] @ qr - (v_o + np.cross(w_o, c1 - T1.translation)))
    return {"dv1": dv1, "c0_b": T0.actInv(c0), "c1_b": T1.actInv(c1), "u0": u0, "gap0": gap0, "gap1": gap1, "v0": v0,
            "v1": v1, "dv": dv}


def _follow(job: _Job, ends: dict, qa: np.ndarray, qb: np.ndarray, t0: float, t1: float, placement: Placement,
            times: np.ndarray, H: float, clearance: float, retries: int) -> tuple:
    """The joints along the path and the measured distances, the height raised while the clearance falls
    short: ``(q samples, qdot samples, distances, their tau, min clearance, height)``."""
    surface, J = job.obj.surface, job.J
    for _attempt in range(retries + 1):
        path = _Path(surface, job.motion, t0, t1, ends["c0_b"], ends["c1_b"], ends["u0"], placement.u_object, qa, qb,
                     H, ends["v0"], ends["v1"])
        path.dv, path.dv1 = ends["dv"], ends["dv1"]
        path.limits = (job.lower[J], job.upper[J])
        vmax = np.where((job.vmax[J] > 0) & np.isfinite(job.vmax[J]), job.vmax[J], np.inf)
        qs, qds = _track(job.kin, job.contact, J, job.full, path, times, job.lower, job.upper, job.fail, job.names,
                         vmax)
        tp = TransferPath(job.contact, J.copy(), t0, t1, math.nan, times, qs, qds)
        gaps, taus = _measure(tp, job.kin, job.contact, job.full, surface, job.motion, job.radius, path)
        move = (taus >= LIFT_END - 1e-12) & (taus <= DESCENT_START + 1e-12)
        min_clear = float(np.min(gaps[move]))
        if min_clear >= clearance:
            return qs, qds, gaps, taus, min_clear, H
        H += 1.5 * (clearance - min_clear) + 1e-4
    raise job.fail(f"the fingertip comes within {min_clear:.3g} m of the object over the surface (clearance "
                   f"{clearance:g} m), even {H:.3g} m above it; a smaller clearance or another placement",
                   "clearance", float(times[0] + (t1 - t0) * taus[move][np.argmin(gaps[move])]))


def _check_acceleration(tp: TransferPath, prev: np.ndarray | None, amax: np.ndarray, dt: float, fail: Any,
                        names: list) -> None:
    """The steps' joint velocities along ``tp`` change by at most ``amax * dt`` a step (the module's
    ``plan_transfer``, ``acceleration_limit``); raises ``fail(..., "transfer-limits")``."""
    n = max(1, int(round((tp.t1 - tp.t0) / dt)))
    v = np.diff(np.array([tp.q(tp.t0 + k * dt) for k in range(n)] + [tp.q(tp.t1)]), axis=0) / dt
    v = v if prev is None else np.vstack((prev, v))
    jump = np.abs(np.diff(v, axis=0)) / np.where(np.isfinite(amax) & (amax > 0), amax * dt, np.inf)
    if jump.size and float(np.max(jump)) > 1.0 + 1e-9:
        k, j = np.unravel_index(int(np.argmax(jump)), jump.shape)
        t = tp.t0 + (k if prev is not None else k + 1) * dt
        raise fail(f"its path changes the speed of joint {names[j]} by {jump[k, j] * amax[j]:.4g} rad/s^2 at "
                   f"t = {t:.4g} s (limit {amax[j]:g} rad/s^2); give the finger more time or a nearer placement",
                   "transfer-limits", float(t))


def _solve(kin: TipKinematics, i: int, J: np.ndarray, full: np.ndarray, target: np.ndarray, ref: np.ndarray,
           start: np.ndarray, lower: np.ndarray, upper: np.ndarray, iterations: int = 50) -> tuple:
    """The finger's joints with tip ``i``'s centre at ``target`` nearest ``ref`` along the null space (the
    module docstring); ``(q, distance left [m], the positions in ``J`` of the joints held at a limit)``."""
    lo, hi = lower[J], upper[J]
    q = np.clip(np.asarray(start, dtype=float).copy(), lo, hi)
    n = len(J)
    err, limited = math.inf, np.zeros(0, dtype=int)
    for _ in range(iterations):
        full[J] = q
        kin.update(full, jacobians=True)
        e = target - kin.centre(i)
        err = float(np.linalg.norm(e))
        Jc = kin.centre_jacobian(i)[:, J]
        free = np.ones(n, dtype=bool)
        for _inner in range(n):
            Jf = Jc[:, free]
            A = Jf.T @ np.linalg.inv(Jf @ Jf.T + DAMPING**2 * np.eye(3))
            Nf = np.eye(int(free.sum())) - np.linalg.pinv(Jf, rcond=1e-9) @ Jf
            dq = np.zeros(n)
            dq[free] = A @ e + Nf @ (ref - q)[free]
            x = q + dq
            out = free & (((x < lo) & (dq < 0)) | ((x > hi) & (dq > 0)))
            if not out.any():
                break
            free &= ~out
            if not free.any():
                break
        limited = np.flatnonzero(~free)
        q = np.clip(q + dq, lo, hi)
        if err < 1e-10 and float(np.max(np.abs(dq))) < 1e-12:
            break
    return q, err, limited


def _track(kin: TipKinematics, i: int, J: np.ndarray, full: np.ndarray, path: _Path, times: np.ndarray,
           lower: np.ndarray, upper: np.ndarray, fail: Callable[..., TransferError], names: list[str] | None = None,
           vmax: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The samples' joints and velocities (central differences of the solves at ``t +- FD_STEP``); given
    ``vmax`` (the finger's), the first sample faster than it is a ``"velocity"`` error at once."""
    K = len(times) - 1
    qs, qds = np.empty((K + 1, len(J))), np.empty((K + 1, len(J)))
    q_prev, v_prev, t_prev = path.q0.copy(), np.zeros(len(J)), times[0]
    for k, t in enumerate(times):
        start = q_prev + v_prev * (t - t_prev)
        q, err, limited = _solve(kin, i, J, full, path.target(t), path.reference(t), start, lower, upper)
        if err > 1e-7:
            held = ", ".join(f"{names[j] if names else int(J[j])} = {q[j]:.4g} rad" for j in limited)
            raise fail(f"the finger cannot follow its path over the object: the fingertip stays {err:.3g} m off it"
                       + (f" with {held} at its limit" if len(limited) else "")
                       + "; release it earlier (before the limit), place it elsewhere, or give it more time",
                       "joint-limit" if len(limited) else "tracking", float(t))
        def at(dt_: float, q: np.ndarray = q, t: float = t) -> np.ndarray:
            return _solve(kin, i, J, full, path.target(t + dt_), path.reference(t + dt_), q, lower, upper)[0]

        h = FD_STEP
        if k == 0:  # one-sided (second order) at the ends: nothing of the path before t0 or after t1 is used
            v = (-3 * q + 4 * at(h) - at(2 * h)) / (2 * h)
        elif k == K:
            v = (3 * q - 4 * at(-h) + at(-2 * h)) / (2 * h)
        else:
            v = (at(h) - at(-h)) / (2 * h)
        if k == 0:
            q = path.q0.copy()
        elif k == K:
            if float(np.max(np.abs(q - path.q1))) > 1e-6:
                raise fail("the differential IK reaches the placement's fingertip position with other joints "
                           f"(off by {float(np.max(np.abs(q - path.q1))):.3g} rad); another placement", "tracking",
                           float(t))
            q = path.q1.copy()
        qs[k], qds[k] = q, v
        over = np.flatnonzero(np.abs(v) > vmax) if vmax is not None else ()  # (the speeds, checked here)
        if len(over) and vmax is not None:  # (over is empty without vmax)
            j = int(over[np.argmax(np.abs(v[over]) / vmax[over])])
            raise fail(f"its path needs {abs(v[j]):.3g} rad/s at joint {names[j] if names else int(J[j])} (limit "
                       f"{vmax[j]:g} rad/s); give the finger more time or a nearer placement", "velocity", float(t))
        q_prev, v_prev, t_prev = q, v, t
    return qs, qds


def _measure(tp: TransferPath, kin: TipKinematics, i: int, full: np.ndarray, surface: Surface, motion: ObjectMotion,
             radius: float, path: _Path, per: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """The fingertip-object distance [m] on ``per`` points a sample interval (Pinocchio's forward kinematics
    of the interpolated joints, :func:`sphere_gap`), and their ``tau``."""
    K = len(tp.times) - 1
    taus = np.arange(K * per + 1) / (K * per)
    gaps = np.empty(len(taus))
    for n, tau in enumerate(taus):
        t = tp.t0 + tau * (tp.t1 - tp.t0)
        full[tp.joints] = tp.q(t)
        kin.update(full)
        gaps[n], _ = sphere_gap(surface, motion.pose(t), kin.centre(i), radius, path.u(tau))
    return gaps, taus


__all__ = ["TransferPath", "plan_transfer", "sphere_gap"]
