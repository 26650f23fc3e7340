r"""The free-space path of a released finger, from its release to its placement (issue 17).

:func:`plan_transfer` moves the finger's joints (its kinematic chain: the joints that support the
fingertip's frame in Pinocchio, ``model.supports``, checked to move no other fingertip) from their
values at release ``q_0`` (time ``t_0``) to the placement's ``q_1`` (time ``t_1``) while the object moves
as ``motion`` says. With :math:`\tau = (t - t_0)/(t_1 - t_0)`:

**The path of the tip sphere's centre, in the moving object's body frame.** With the object chart
:math:`c(u)`, its outward normal :math:`n(u)`, ``u_0`` the object coordinates of the contact at release and
``u_1 = placement.u_object``, the centre (radius ``r``) is at

.. math::

    P(\tau) = c(u(\sigma)) + \big(\rho(\sigma) + H\,b(\tau)\big)\, n(u(\sigma)) + e(\sigma), \qquad
    u(\sigma) = u_0 + \sigma\,(u_1 - u_0),

where :math:`\rho(\sigma)` and :math:`e(\sigma)` interpolate linearly the centre's normal offset
(:math:`\rho = r` + the gap) and its tangential residual at the two ends, so :math:`P(0)` and :math:`P(1)`
are the centres at release and at the placement exactly. The height profile :math:`b` rises from 0 to 1
over the lift-off :math:`\tau \in [0, 0.3]`, stays 1, and falls back over the descent
:math:`[0.7, 1]`; the progress along the surface :math:`\sigma` goes from 0 to 1 over
:math:`[0.1, 0.9]` (both with the quintic :math:`s(x) = 10x^3 - 15x^4 + 6x^5`, zero velocity and
acceleration at its ends). So the fingertip first leaves along the object's normal, moves over the
surface at the height ``H`` (default :math:`1.25` ``clearance``), and comes down along the normal at the
placement; an angle coordinate (``rad``, unbounded: a sphere's ``beta``, a cylinder's ``eta``) goes the
short way round. In the palm frame the target is :math:`x^*(t) = T(t)\,P(\tau(t))`, ``T(t)`` the object's
pose. Since :math:`\dot\sigma = \dot b = 0` at both ends, the centre's velocity there is the object's
material point's: the relative velocity is zero at lift-off and at touchdown (so is the relative normal
velocity of the contact point; a tangential one, :math:`r\, n \times (\omega_f - \omega_o)`, is left
when the finger turns relative to the object: about 1-2 cm/s on the Allegro example's ball at 1 rad/s).

**Starting from the last step's motion** (``qdot_release``). Before the release the finger rolled on the
object, its centre moving relative to the object at :math:`dv = R_0^T (J \dot q_{release} - v^*)` (body
frame; a component towards the object is dropped). Given it, :math:`P` gets the term
:math:`(t_1 - t_0)\, dv\, g(\tau)`, :math:`g(x) = x(1 - x)^3` (:math:`g(0) = 0`, :math:`g'(0) = 1`,
:math:`g(1) = g'(1) = 0`), and the joint reference's start velocity is the null-space part of
:math:`\dot q_{release}`: the path starts with exactly the joint velocities before the release, the
contact point not slipping (no jump for the acceleration limits).

**The joints: differential IK at each sample.** At each sample time, starting from the previous sample,
damped least-squares steps on Pinocchio's frame Jacobian :math:`J` of the tip centre (3 rows, the finger's
columns, ``LOCAL_WORLD_ALIGNED``),

.. math:: \Delta q = J^T (J J^T + \lambda^2 I)^{-1} (x^* - x(q)) + (I - J^+ J)(q_{ref}(\tau) - q),

(:math:`\lambda = 10^{-4}` m) are iterated until the centre is on its target (1e-10 m) and the joints
are the ones nearest the reference :math:`q_{ref}(\tau)` along the null space of :math:`J` (the
redundancy of a four-joint finger, which fixes the tip's orientation). :math:`q_{ref}` is the quintic
Hermite from :math:`(q_0, v_0)` to :math:`(q_1, v_1)` (zero accelerations at the ends), whose end
velocities :math:`v_0, v_1` are null-space velocities chosen so that the contact point slips least while
the centre moves with the object (:func:`_end_velocity`): a four-joint finger cancels one of the two
tangential slip components, not both. Each step is clipped
to the joint limits (a joint a step would push past its limit is held there). At both ends :math:`q_{ref}`
and the target are those of ``q_0`` and ``q_1``, so the path starts at the release joints and ends at the
placement's exactly: the fingertip touches the object with the placement's ``u_finger`` (a hemispherical
tip's orientation, the paper's, is the placement's). The velocity at a sample is the central difference
of two such solves :math:`\pm 10^{-6}` s apart, one-sided (second order) at ``t0`` and ``t1`` (the
derivative of the solved path, not a model of it).

**Sampling.** The samples are ``dt`` apart at most (the interval is split evenly); between them
:meth:`TransferPath.q` is the cubic Hermite interpolant of the samples' joints and velocities, and
:meth:`TransferPath.qdot` its derivative, so ``qdot`` is exactly the derivative of ``q``.

**Clearance, measured.** On four points per sample interval the fingertip's distance to the object is
computed geometrically (Pinocchio's forward kinematics of the interpolated joints; the closest-point pair
of the tip sphere and the object's surface, :func:`handplan.geometry.contact.solve_contact_from`).
``min_clearance`` is its minimum between the lift-off and the descent (:math:`\tau \in [0.3, 0.7]`); when
it is below ``clearance`` the height is raised and the path planned again (at most 3 times). The
fingertip never enters the object: the distance is nowhere below the smaller end gap (minus 1e-9 m).

Only spherical (and hemispherical) fingertips: the centre tracks the path whatever the tip's
orientation; an ellipsoid tip would need its orientation tracked along the path, and raises a
:class:`handplan.gait.errors.TransferError` (``reason="unsupported"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from handplan.exceptions import HandplanError, ParameterError
from handplan.gait.errors import TransferError
from handplan.gait.placement import Placement, TipKinematics
from handplan.geometry.contact import solve_contact_from
from handplan.geometry.surfaces import Sphere
from handplan.model.hand import HandModel
from handplan.model.motion import ObjectMotion
from handplan.model.objects import ObjectModel

#: ``tau`` phases: the lift-off ends, the move along the surface starts, ends; the descent starts.
LIFT_END, MOVE_START, MOVE_END, DESCENT_START = 0.3, 0.1, 0.9, 0.7
#: Time step of the central differences that give the joint velocities [s].
FD_STEP = 1e-6
#: Damping of the least-squares steps [m].
DAMPING = 1e-4


@dataclass(frozen=True)
class TransferPath:
    """The joints of a released finger from its release (``t0``) to its touchdown (``t1``).

    Attributes:
        contact: Fingertip / contact index.
        joints: Indices into ``q`` of the finger's joints (its kinematic chain).
        t0, t1: Release and touchdown times [s].
        min_clearance: Smallest fingertip-object distance between the lift-off and the descent [m],
            measured (the module docstring).
        times: Sample times [s] (K + 1,), ``t0`` to ``t1``.
        q_samples: The finger's joints at the samples [rad] (K + 1, m).
        qdot_samples: Their velocities [rad/s] (K + 1, m).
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

    def _segment(self, t: float):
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
    if tau <= LIFT_END:
        return _quintic(tau / LIFT_END)
    if tau >= DESCENT_START:
        return _quintic((1.0 - tau) / (1.0 - DESCENT_START))
    return 1.0


def _progress(tau: float) -> float:
    """``sigma(tau)``: 0 -> 1 over the move along the surface."""
    return _quintic((tau - MOVE_START) / (MOVE_END - MOVE_START))


def _short_way(surface, u0: np.ndarray, u1: np.ndarray) -> np.ndarray:
    """``u1 - u0``, an unbounded angle coordinate wrapped to ``(-pi, pi]``."""
    d = np.asarray(u1, dtype=float) - np.asarray(u0, dtype=float)
    for j in range(2):
        lo, hi = surface.bounds[j]
        if surface.coordinate_units[j] == "rad" and not (math.isfinite(lo) or math.isfinite(hi)):
            d[j] = (d[j] + math.pi) % (2 * math.pi) - math.pi
            if d[j] == -math.pi:
                d[j] = math.pi
    return d


def _facing_frame(direction: np.ndarray) -> np.ndarray:
    """A rotation whose ``-y`` axis is ``direction`` (a full sphere's chart point ``(0, pi/2)`` faces it)."""
    y = -np.asarray(direction, dtype=float)
    y = y / np.linalg.norm(y)
    a = np.array([1.0, 0.0, 0.0]) if abs(y[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    z = np.cross(a, y)
    z /= np.linalg.norm(z)
    x = np.cross(y, z)
    return np.column_stack((x, y, z))


def sphere_gap(surface, T: pin.SE3, centre: np.ndarray, radius: float, u_guess) -> tuple[float, np.ndarray]:
    """The distance [m] between a sphere (``centre`` [m], palm frame; ``radius``) and the object's surface at
    pose ``T``, and the object coordinates of the nearest point: the geometric closest-point pair
    (:func:`handplan.geometry.contact.solve_contact_from`, a full sphere whose chart faces the object);
    when that solve fails, the distance from the centre to the object's point ``project`` gives, minus
    the radius."""
    R, p = np.asarray(T.rotation), np.asarray(T.translation)
    u_guess = np.asarray(u_guess, dtype=float)
    try:
        n = R @ surface.at(u_guess).frame[:, 2]
        g, _ = solve_contact_from(surface, R, p, Sphere(radius), _facing_frame(-n), centre,
                                  guess=(u_guess, np.array([0.0, math.pi / 2])))
        return float(g.contact.gap), np.asarray(g.contact.u_object, dtype=float)
    except HandplanError:
        uo = surface.project(R.T @ (np.asarray(centre) - p))
        point = p + R @ surface.point(uo)
        outside = (np.asarray(centre) - point) @ (R @ surface.at(uo).frame[:, 2]) >= 0
        d = float(np.linalg.norm(np.asarray(centre) - point))
        return (d if outside else -d) - radius, np.asarray(uo, dtype=float)


class _Path:
    """The centre's target and the joints' reference of one transfer (the module docstring)."""

    def __init__(self, surface, motion, t0, t1, c0_b, c1_b, u0, u1, q0, q1, height, v0=None, v1=None):
        self.surface, self.motion, self.t0, self.t1 = surface, motion, t0, t1
        self.u0, self.du = np.asarray(u0, dtype=float), _short_way(surface, u0, u1)
        self.q0, self.q1, self.H = q0, q1, height
        self.v0 = np.zeros(len(q0)) if v0 is None else v0
        self.v1 = np.zeros(len(q0)) if v1 is None else v1
        self.dv = None  # the centre's velocity relative to the object at release, body frame [m/s]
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
        return ((1 - 10 * x3 + 15 * x4 - 6 * x5) * self.q0 + (10 * x3 - 15 * x4 + 6 * x5) * self.q1
                + D * ((x - 6 * x3 + 8 * x4 - 3 * x5) * self.v0 + (-4 * x3 + 7 * x4 - 3 * x5) * self.v1))


def _tip_radius(tip) -> float | None:
    s = tip.surface
    if isinstance(s, Sphere) or (hasattr(s, "axes") and np.allclose(s.axes, s.axes[0])):
        return float(getattr(s, "radius", s.axes[0]))
    return None


def plan_transfer(hand: HandModel, obj: ObjectModel, motion: ObjectMotion, contact: int, q_release: np.ndarray,
                  t0: float, t1: float, placement: Placement, clearance: float = 0.002, dt: float = 0.005, *,
                  lower=None, upper=None, velocity_limit=None, height: float | None = None,
                  retries: int = 3, qdot_release=None) -> TransferPath:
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
        qdot_release: The joint velocities just before the release [rad/s] (n,), e.g. the last step's:
            the path then starts with the finger's joints at exactly those velocities (no jump for the
            acceleration limits): the centre starts with its velocity relative to the object then (a
            rolling contact's), fading out, and the joint reference's start velocity is their null-space
            part. Without it the path starts with the centre at rest relative to the object.

    Raises:
        TransferError: ``reason`` ``"unsupported"`` (a tip that is not a sphere, a finger whose joints move
            another fingertip), ``"touch"`` (the fingertip does not touch the object at release, or the
            placement at touchdown), ``"joint-limit"`` / ``"tracking"`` (the differential IK cannot follow
            the path; the time is named), ``"velocity"``, ``"clearance"`` (the measured distance falls short
            or the tip enters the object).
        ParameterError: Bad times, clearance, ``dt`` or joint vector.
    """
    k = len(hand.fingertips)
    if not (isinstance(contact, (int, np.integer)) and 0 <= contact < k):
        raise ParameterError(f"must be a fingertip index 0..{k - 1}, got {contact!r}", "contact", "plan_transfer",
                             contact)
    contact = int(contact)
    tip = hand.fingertips[contact]
    name = tip.name
    q_release = hand.joints(q_release, "q_release", "plan_transfer").copy()
    t0, t1 = float(t0), float(t1)
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise ParameterError(f"must be after t0 = {t0} s, got {t1}", "t1", "plan_transfer", t1)
    for pname, v in (("clearance", clearance), ("dt", dt)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ParameterError(f"must be a positive number, got {v!r}", pname, "plan_transfer", v)
    if placement.contact != contact:
        raise ParameterError(f"is a placement of contact {placement.contact}, not of contact {contact}", "placement",
                             "plan_transfer", placement.contact)
    lower = np.asarray(hand.lower if lower is None else lower, dtype=float)
    upper = np.asarray(hand.upper if upper is None else upper, dtype=float)
    vmax = np.broadcast_to(np.asarray(hand.velocity_limit if velocity_limit is None else velocity_limit, dtype=float),
                           (hand.nq,))

    def fail(message, reason, time=None):
        return TransferError(message, contact=contact, finger=name, time=time, reason=reason)

    radius = _tip_radius(tip)
    if radius is None:
        raise fail(f"its {tip.surface.name} fingertip is not a sphere: the transfer tracks a sphere's centre, and "
                   "another tip would need its orientation tracked along the path (not supported); use a spherical "
                   "or hemispherical fingertip", "unsupported")
    kin = TipKinematics(hand)
    J = kin.indices(contact)
    for j in range(k):
        if j != contact:
            shared = np.intersect1d(J, kin.indices(j))
            if shared.size:
                raise fail(f"its joint {hand.joint_names[int(shared[0])]} also moves contact {j} "
                           f"({hand.fingertips[j].name}): only a finger whose joints move no other fingertip can be "
                           "moved alone", "unsupported")
    q1_full = hand.joints(placement.q, "placement.q", "plan_transfer")
    qa, qb = q_release[J].copy(), q1_full[J].copy()
    for qq, what, tt in ((qa, "release", t0), (qb, "placement", t1)):
        j = np.flatnonzero((qq < lower[J] - 1e-12) | (qq > upper[J] + 1e-12))
        if j.size:
            jj = int(J[j[0]])
            raise fail(f"the {what} joints put {hand.joint_names[jj]} = {qq[j[0]]:.6g} rad outside its limits "
                       f"[{lower[jj]:.6g}, {upper[jj]:.6g}]", "joint-limit", tt)

    surface = obj.surface
    T0, T1 = motion.pose(t0), motion.pose(t1)
    full = q_release.copy()

    def centre_at(qf):
        full[J] = qf
        kin.update(full)
        return kin.centre(contact)

    c0, c1 = centre_at(qa), centre_at(qb)
    gap0, u0 = sphere_gap(surface, T0, c0, radius, surface.project(T0.rotation.T @ (c0 - T0.translation)))
    gap1, _ = sphere_gap(surface, T1, c1, radius, placement.u_object)
    for gap, what, tt in ((gap0, "at release", t0), (gap1, "at the placement", t1)):
        if abs(gap) > 1e-4:
            raise fail(f"the fingertip does not touch the object {what}: gap {gap:.3g} m", "touch", tt)
    c0_b, c1_b = T0.actInv(c0), T1.actInv(c1)

    n0 = T0.rotation @ surface.at(u0).frame[:, 2]
    n1 = T1.rotation @ surface.at(placement.u_object).frame[:, 2]
    dv = None
    if qdot_release is None:
        v0 = _end_velocity(kin, contact, J, full, qa, motion, t0, n0, vmax[J])
    else:  # start with the finger's velocities before release (module docstring)
        qd = hand.joints(qdot_release, "qdot_release", "plan_transfer")[J]
        full[J] = qa
        kin.update(full, jacobians=True)
        Jc = kin.centre_jacobian(contact)[:, J]
        v_o, w_o = (np.asarray(a, dtype=float) for a in motion.twist(t0))
        v_star = v_o + np.cross(w_o, c0 - T0.translation)
        Jp = np.linalg.pinv(Jc, rcond=1e-9)
        v0 = (np.eye(len(J)) - Jp @ Jc) @ qd
        dv = T0.rotation.T @ (Jc @ qd - v_star)
        nb = T0.rotation.T @ n0
        dv = dv - min(float(dv @ nb), 0.0) * nb  # never towards the object (a held contact has none)
    v1 = _end_velocity(kin, contact, J, full, qb, motion, t1, n1, vmax[J])
    K = max(2, int(math.ceil((t1 - t0) / dt - 1e-9)))
    times = t0 + (t1 - t0) * np.arange(K + 1) / K
    times[-1] = t1
    H = 1.25 * clearance if height is None else float(height)
    for _attempt in range(retries + 1):
        path = _Path(surface, motion, t0, t1, c0_b, c1_b, u0, placement.u_object, qa, qb, H, v0, v1)
        path.dv = dv
        qs, qds = _track(kin, contact, J, full, path, times, lower, upper, fail, [hand.joint_names[j] for j in J])
        tp = TransferPath(contact, J.copy(), t0, t1, math.nan, times, qs, qds)
        gaps, taus = _measure(tp, kin, contact, full, surface, motion, radius, path)
        move = (taus >= LIFT_END - 1e-12) & (taus <= DESCENT_START + 1e-12)
        min_clear = float(np.min(gaps[move]))
        if min_clear >= clearance:
            break
        H += 1.5 * (clearance - min_clear) + 1e-4
    else:
        raise fail(f"the fingertip comes within {min_clear:.3g} m of the object over the surface (clearance "
                   f"{clearance:g} m), even {H:.3g} m above it; a smaller clearance or another placement",
                   "clearance", float(times[0] + (t1 - t0) * taus[move][np.argmin(gaps[move])]))
    floor = min(gap0, gap1, 0.0) - 1e-9
    if np.min(gaps) < floor:
        i = int(np.argmin(gaps))
        raise fail(f"the fingertip enters the object on its path: distance {gaps[i]:.3g} m", "clearance",
                   t0 + (t1 - t0) * float(taus[i]))
    speed = np.abs(qds) / np.where((vmax[J] > 0) & np.isfinite(vmax[J]), vmax[J], np.inf)
    if np.max(speed) > 1.0:
        s, j = np.unravel_index(int(np.argmax(speed)), speed.shape)
        jj = int(J[j])
        raise fail(f"its path needs {abs(qds[s, j]):.3g} rad/s at joint {hand.joint_names[jj]} (limit "
                   f"{vmax[jj]:g} rad/s); give the finger more time or a nearer placement", "velocity",
                   float(times[s]))
    return TransferPath(contact, J.copy(), t0, t1, min_clear, times, qs, qds, float(np.min(gaps)), H,
                        t0 + LIFT_END * (t1 - t0), t0 + DESCENT_START * (t1 - t0))


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _end_velocity(kin: TipKinematics, i: int, J: np.ndarray, full: np.ndarray, qf, motion, t: float,
                  normal: np.ndarray, vmax) -> np.ndarray:
    r"""The null-space velocity of the joint reference at an end (joints ``qf`` at ``t``, the object's outward
    normal ``normal`` at the contact, palm frame): the one that makes the contact point slip least while the
    tip centre moves with the object.

    With the centre's velocity the object's material point's, :math:`J\dot q = v^*`,
    :math:`\dot q = J^+ v^* + N z`, the contact point :math:`c - r n` slips at
    :math:`r\, n \times (\omega_f - \omega_o)`; ``z`` minimises
    :math:`|[n]_\times (J_\omega (J^+ v^* + N z) - \omega_o)|` (least squares: a four-joint finger can cancel
    one of the two tangential components), scaled down to at most half the velocity limits. Returns
    :math:`N z` [rad/s].
    """
    full[J] = qf
    kin.update(full, jacobians=True)
    J6 = kin.centre_jacobian(i, angular=True)[:, J]
    Jc, Jw = J6[:3], J6[3:]
    T = motion.pose(t)
    v_o, w_o = (np.asarray(a, dtype=float) for a in motion.twist(t))
    v_star = v_o + np.cross(w_o, kin.centre(i) - T.translation)
    Jp = np.linalg.pinv(Jc, rcond=1e-9)
    N = np.eye(len(J)) - Jp @ Jc
    S = _skew(np.asarray(normal, dtype=float))
    z = np.linalg.lstsq(S @ Jw @ N, S @ (w_o - Jw @ Jp @ v_star), rcond=1e-6)[0]
    v = N @ z
    lim = np.where(np.isfinite(vmax) & (vmax > 0), 0.5 * vmax, np.inf)
    worst = float(np.max(np.abs(v) / lim))
    return v / worst if worst > 1.0 else v


def _solve(kin: TipKinematics, i: int, J: np.ndarray, full: np.ndarray, target, ref, start, lower, upper,
           iterations: int = 50):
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


def _track(kin, i, J, full, path: _Path, times, lower, upper, fail, names=None):
    """The samples' joints and velocities (central differences of the solves at ``t +- FD_STEP``)."""
    K = len(times) - 1
    qs = np.empty((K + 1, len(J)))
    qds = np.empty((K + 1, len(J)))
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
        def at(dt_, q=q, t=t):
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
        q_prev, v_prev, t_prev = q, v, t
    return qs, qds


def _measure(tp: TransferPath, kin, i, full, surface, motion, radius, path: _Path, per: int = 4):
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
