r"""Desired object motions: pose, twist and acceleration as functions of time.

Every motion gives, at time ``t`` [s], in the palm frame:

- :meth:`ObjectMotion.pose`: the object's body frame as a ``pin.SE3``;
- :meth:`ObjectMotion.twist`: ``(v, omega)``: velocity of the body origin [m/s], angular velocity [rad/s];
- :meth:`ObjectMotion.accel`: ``(a, alpha)``: acceleration of the body origin [m/s^2], angular
  acceleration [rad/s^2];

consistent with each other (``twist`` is the derivative of ``pose``, ``accel`` of ``twist``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from handplan.exceptions import ParameterError
from handplan.geometry._vec import cross


class ObjectMotion(ABC):
    """A desired object motion (see the module docstring)."""

    #: Initial pose of the object.
    initial: pin.SE3

    @abstractmethod
    def pose(self, t: float) -> pin.SE3:
        """Pose of the body frame at ``t``."""

    @abstractmethod
    def twist(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(v_origin, omega)`` at ``t`` [m/s], [rad/s]."""

    @abstractmethod
    def accel(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(a_origin, alpha)`` at ``t`` [m/s^2], [rad/s^2]."""

    #: Duration of one cycle of the motion [s] (``inf`` when it is not periodic).
    duration: float = math.inf

    def params(self) -> dict:
        """Description for the saved plan."""
        return {"type": type(self).__name__}


def unit_axis(axis: ArrayLike, parameter: str = "axis", owner: str = "TrapezoidRotation") -> np.ndarray:
    """``axis`` normalised: the one check of a rotation axis (the scenario layer calls it when a file is read).

    Raises:
        ParameterError: For anything but 3 finite numbers, or a vector of norm below 1e-12.
    """
    try:
        a = np.asarray(axis, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"must be 3 finite numbers, got {axis!r}", parameter, owner, axis) from None
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ParameterError(f"must be 3 finite numbers, got {a.tolist()}", parameter, owner, axis)
    if np.linalg.norm(a) < 1e-12:
        raise ParameterError(f"must be a non-zero vector, got {a.tolist()}", parameter, owner, axis)
    return a / np.linalg.norm(a)


class TrapezoidRotation(ObjectMotion):
    r"""Rotation about a fixed axis with a trapezoidal angular-velocity profile (the paper's Fig. 6).

    :math:`\dot\theta` ramps linearly from 0 to ``peak`` over ``ramp`` [s], holds for ``hold`` [s], and
    ramps down to 0 over ``ramp``: total angle ``peak * (ramp + hold)``. The axis passes through
    ``centre`` (palm frame). With ``repeat`` the profile loops (a long run repeats the cycle).

    Args:
        axis: Rotation axis (palm frame), normalised.
        peak: Peak angular velocity [rad/s] (its sign turns the other way).
        ramp: Duration of each ramp [s] (> 0).
        hold: Duration of the constant-speed phase [s] (>= 0).
        centre: A point of the axis [m].
        initial: Initial object pose (default identity).
        repeat: Loop the profile.
    """

    def __init__(self, axis: ArrayLike = (1.0, 0.0, 0.0), peak: float = 1.0, ramp: float = 0.25, hold: float = 0.5,
                 centre: ArrayLike = (0.0, 0.0, 0.0), initial: pin.SE3 | None = None, repeat: bool = False) -> None:
        self.axis = unit_axis(axis, "axis", "TrapezoidRotation")
        self.peak, self.ramp, self.hold = float(peak), float(ramp), float(hold)
        if not (math.isfinite(self.peak)):
            raise ParameterError(f"must be a finite number [rad/s], got {peak}", "peak", "TrapezoidRotation", peak)
        if not (math.isfinite(self.ramp) and self.ramp > 0):
            raise ParameterError(f"must be a positive duration [s], got {ramp}", "ramp", "TrapezoidRotation", ramp)
        if not (math.isfinite(self.hold) and self.hold >= 0):
            raise ParameterError(f"must be a non-negative duration [s], got {hold}", "hold", "TrapezoidRotation",
                                 hold)
        self.centre = np.asarray(centre, dtype=float)
        self.initial = pin.SE3.Identity() if initial is None else initial
        self.repeat = bool(repeat)
        self.duration = 2 * self.ramp + self.hold
        self.cycle_angle = self.peak * (self.ramp + self.hold)

    def params(self) -> dict:
        return {"type": "trapezoid", "axis": self.axis.tolist(), "peak": self.peak, "ramp": self.ramp,
                "hold": self.hold, "centre": self.centre.tolist(), "repeat": self.repeat}

    def _profile(self, t: float) -> tuple[float, float, float]:
        """Angle [rad], rate [rad/s] and acceleration [rad/s^2] at ``t``."""
        n = 0
        if self.repeat and t > self.duration:
            n = math.floor(t / self.duration)
            t = t - n * self.duration
        t = min(max(t, 0.0), self.duration)
        w, r, h = self.peak, self.ramp, self.hold
        a = w / r
        if t <= r:
            th, dth, ddth = 0.5 * a * t * t, a * t, a
        elif t <= r + h:
            th, dth, ddth = 0.5 * w * r + w * (t - r), w, 0.0
        else:
            s = self.duration - t
            th, dth, ddth = self.cycle_angle - 0.5 * a * s * s, a * s, -a
        if t >= self.duration:
            ddth = 0.0
        return th + n * self.cycle_angle, dth, ddth

    def pose(self, t: float) -> pin.SE3:
        th = self._profile(t)[0]
        R = pin.exp3(self.axis * th)
        p0 = self.initial.translation
        return pin.SE3(R @ self.initial.rotation, self.centre + R @ (p0 - self.centre))

    def twist(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        _, dth, _ = self._profile(t)
        w = self.axis * dth
        p = self.pose(t).translation
        return cross(w, p - self.centre), w

    def accel(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        _, dth, ddth = self._profile(t)
        w, al = self.axis * dth, self.axis * ddth
        r = self.pose(t).translation - self.centre
        return cross(al, r) + cross(w, cross(w, r)), al


class ConstantTwist(ObjectMotion):
    r"""A constant spatial twist: :math:`T(t) = \exp(t\,\xi_s)\,T_0`.

    Args:
        linear: Velocity of the body origin at ``t = 0`` [m/s] (palm frame).
        angular: Angular velocity [rad/s] (palm frame).
        initial: Initial pose.
    """

    def __init__(self, linear: ArrayLike = (0.0, 0.0, 0.0), angular: ArrayLike = (0.0, 0.0, 0.0),
                 initial: pin.SE3 | None = None) -> None:
        self.initial = pin.SE3.Identity() if initial is None else initial
        self.w = np.asarray(angular, dtype=float)
        v0 = np.asarray(linear, dtype=float)
        for name, vec in (("linear", v0), ("angular", self.w)):
            if vec.shape != (3,) or not np.all(np.isfinite(vec)):
                raise ParameterError(f"must be 3 finite numbers, got {vec.tolist()}", name, "ConstantTwist",
                                     vec.tolist())
        self.v0 = v0
        # spatial velocity (velocity of the point at the palm origin)
        self.vs = v0 - cross(self.w, self.initial.translation)

    def params(self) -> dict:
        return {"type": "twist", "linear": self.v0.tolist(), "angular": self.w.tolist()}

    def pose(self, t: float) -> pin.SE3:
        return pin.exp6(pin.Motion(self.vs * t, self.w * t)) * self.initial

    def twist(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        p = self.pose(t).translation
        return self.vs + cross(self.w, p), self.w.copy()

    def accel(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        v, w = self.twist(t)
        return cross(w, v), np.zeros(3)


def _quintic(tau: float) -> tuple[float, float, float]:
    """Smooth 0 -> 1 time scaling with zero velocity and acceleration at both ends."""
    tau = min(max(tau, 0.0), 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2
    dds = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return s, ds, dds


class Waypoints(ObjectMotion):
    r"""Timed waypoint poses, interpolated on SE(3).

    Between waypoints ``k`` and ``k+1``: :math:`T(t) = T_k \exp(s(\tau)\,\xi_k)`,
    :math:`\xi_k = \log(T_k^{-1} T_{k+1})` (body frame, Pinocchio's ``log6``/``exp6``), with the quintic
    time scaling :math:`s(\tau) = 10\tau^3 - 15\tau^4 + 6\tau^5`, so velocity and acceleration are zero at
    every waypoint and continuous everywhere.

    Args:
        times: Increasing times [s], the first one 0.
        poses: One ``pin.SE3`` per time.
    """

    def __init__(self, times: Sequence[float], poses: Sequence[pin.SE3]) -> None:
        ts = np.asarray(times, dtype=float)
        if ts.ndim != 1 or len(ts) < 2:
            raise ParameterError(f"needs at least 2 waypoint times, got {ts.tolist()}", "times", "Waypoints",
                                 ts.tolist())
        if len(poses) != len(ts):
            raise ParameterError(f"needs one pose per time ({len(ts)}), got {len(poses)}", "poses", "Waypoints")
        if not np.all(np.isfinite(ts)) or np.any(np.diff(ts) <= 0):
            raise ParameterError(f"waypoint times must be finite and strictly increasing, got {ts.tolist()}",
                                 "times", "Waypoints", ts.tolist())
        self.times = ts
        self.poses = list(poses)
        self.initial = self.poses[0]
        self.duration = float(ts[-1])
        self.xi = [pin.log6(self.poses[k].inverse() * self.poses[k + 1]).vector for k in range(len(ts) - 1)]

    def params(self) -> dict:
        return {"type": "waypoints", "times": self.times.tolist(),
                "poses": [np.concatenate((p.translation, pin.Quaternion(p.rotation).coeffs())).tolist()
                          for p in self.poses]}

    def _segment(self, t: float) -> tuple[int, float, float, float]:
        k = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2))
        T = self.times[k + 1] - self.times[k]
        s, ds, dds = _quintic((t - self.times[k]) / T)
        return k, s, ds / T, dds / T**2

    def pose(self, t: float) -> pin.SE3:
        k, s, _, _ = self._segment(t)
        return self.poses[k] * pin.exp6(s * self.xi[k])

    def twist(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        k, s, ds, _ = self._segment(t)
        R = self.pose(t).rotation
        # The body twist of T_k exp(s xi) is ds * xi (xi commutes with its own exponential).
        return R @ (ds * self.xi[k][:3]), R @ (ds * self.xi[k][3:])

    def accel(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        k, s, ds, dds = self._segment(t)
        R = self.pose(t).rotation
        vb, wb = self.xi[k][:3], self.xi[k][3:]
        # d/dt (R v_b ds) = R (ds^2 w_b x v_b + dds v_b); d/dt (R w_b ds) = R w_b dds.
        return R @ (ds * ds * cross(wb, vb) + dds * vb), R @ (dds * wb)
