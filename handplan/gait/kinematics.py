r"""The fingertip's kinematics for the gait (issue 17): forward kinematics and Jacobians of the tip
centres on a private ``pin.Data`` (:class:`TipKinematics`), a contact rolled ahead over the object's known
motion (:func:`roll_ahead`, what the placement scores), and the distance of a tip sphere to the object
(:func:`sphere_gap`, what the transfer measures). ``docs/gaiting-placement.md`` has the method and measures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from handplan.exceptions import HandplanError
from handplan.geometry.contact import solve_contact_from
from handplan.geometry.surfaces import Sphere, Surface
from handplan.model.hand import Fingertip, HandModel
from handplan.model.objects import ObjectModel


def domain_margin(surface: Surface, u: np.ndarray) -> float:
    """Distance of ``u`` to the edges of ``surface``'s chart (its own units; ``inf`` when unbounded)."""
    m = math.inf
    for j in range(2):
        lo, hi = surface.bounds[j]
        m = min(m, u[j] - lo, hi - u[j])
    return float(m)


class TipKinematics:
    """Forward kinematics and fingertip Jacobians of a hand on a private ``pin.Data`` (the hand's own
    state, :meth:`HandModel.update`, is left alone)."""

    def __init__(self, hand: HandModel) -> None:
        self.hand, self.model = hand, hand.model
        self.data = hand.model.createData()
        self.frames = [self.model.getFrameId(t.link) for t in hand.fingertips]
        self.joints = [self.model.frames[f].parentJoint for f in self.frames]
        # the tip sphere's centre as a frame placement relative to its parent joint (HandModel's chart)
        self._centre_in_joint = [self.model.frames[f].placement * pin.SE3(np.eye(3), np.asarray(t.centre, dtype=float))
                                 for f, t in zip(self.frames, hand.fingertips)]

    def update(self, q: ArrayLike, jacobians: bool = False) -> None:
        """Forward kinematics at ``q`` [rad] (and the joint Jacobians when ``jacobians``)."""
        q = np.asarray(q, dtype=float)
        if jacobians:
            pin.computeJointJacobians(self.model, self.data, q)
            pin.updateFramePlacements(self.model, self.data)
        else:
            pin.framesForwardKinematics(self.model, self.data, q)

    def centre(self, i: int) -> np.ndarray:
        """Fingertip ``i``'s chart origin (the tip sphere's centre) in the palm frame [m]."""
        tip = self.hand.fingertips[i]
        return self.data.oMf[self.frames[i]].act(np.asarray(tip.centre, dtype=float))

    def chart_pose(self, i: int) -> pin.SE3:
        """Fingertip ``i``'s chart frame in the palm frame."""
        tip = self.hand.fingertips[i]
        return self.data.oMf[self.frames[i]] * pin.SE3(tip.rotation, np.asarray(tip.centre, dtype=float))

    def centre_jacobian(self, i: int, angular: bool = False) -> np.ndarray:
        """(3, n): joint velocities to the tip centre's velocity [m/s], palm axes (Pinocchio's frame Jacobian,
        ``LOCAL_WORLD_ALIGNED``; after :meth:`update` with ``jacobians``); (6, n) with the tip's angular
        velocity [rad/s] below when ``angular``."""
        J = pin.getFrameJacobian(self.model, self.data, self.joints[i], self._centre_in_joint[i],
                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return J if angular else J[:3]

    def chain(self, i: int) -> list[int]:
        """Pinocchio joint ids supporting fingertip ``i`` (``model.supports``, root excluded), root to tip."""
        return [int(j) for j in self.model.supports[self.joints[i]] if j != 0]

    def indices(self, i: int) -> np.ndarray:
        """Indices into ``q`` of the joints of fingertip ``i``'s chain."""
        idx = []
        for j in self.chain(i):
            jm = self.model.joints[j]
            idx += list(range(jm.idx_q, jm.idx_q + jm.nq))
        return np.array(sorted(set(idx)), dtype=int)

    def reach(self, i: int) -> tuple[np.ndarray, float]:
        """The first joint of fingertip ``i``'s chain (palm frame [m]) and the chain's largest reach from it
        [m] (``inf`` when a joint is not revolute)."""
        chain = self.chain(i)
        pts = [self.data.oMi[j].translation for j in chain] + [self.centre(i)]
        if any("P" in self.model.joints[j].shortname().replace("JointModel", "") for j in chain):
            return pts[0], math.inf
        return pts[0], float(sum(np.linalg.norm(b - a) for a, b in zip(pts[:-1], pts[1:])))

    def reach_centre(self, i: int, q: np.ndarray, target: np.ndarray, idx: np.ndarray, lower: np.ndarray,
                     upper: np.ndarray, prefer: np.ndarray | None = None, iterations: int = 60,
                     tolerance: float = 1e-7) -> tuple[np.ndarray, float]:
        r"""Joints ``q`` with ``idx`` moved so that tip ``i``'s centre reaches ``target`` [m].

        Damped least-squares steps on Pinocchio's Jacobian :math:`J` (3 rows),
        :math:`\Delta q = J^T (J J^T + \lambda^2 I)^{-1} e`, :math:`\lambda = 10^{-3}` m, each clipped to the
        limits (the joints that a step would push past a limit are held there). With ``prefer`` (a unit
        vector, palm frame) the null space of :math:`J` turns the tip's distal direction ``d`` towards it:
        :math:`+ Z (J_\omega Z)^+ (\omega^* - J_\omega \Delta q_1)` (at most 0.3 rad a step), ``Z`` a basis
        of the null space of ``J`` (its SVD), :math:`\omega^*` the rotation vector that turns ``d`` onto
        ``prefer`` (the grasp IK's orientation preference, as a secondary task, after the centre is reached;
        dropped if it does not keep it reached). Returns the joints and the distance left [m].
        """
        if prefer is not None:  # reach first, then turn in the null space (kept only when it still reaches)
            q1, err1 = self.reach_centre(i, q, target, idx, lower, upper, None, iterations, tolerance)
            if err1 >= tolerance:
                return q1, err1
            q2, err2 = self._reach(i, q1, target, idx, lower, upper, prefer, iterations, tolerance)
            return (q2, err2) if err2 < tolerance else (q1, err1)
        return self._reach(i, q, target, idx, lower, upper, None, iterations, tolerance)

    def _reach(self, i: int, q: np.ndarray, target: np.ndarray, idx: np.ndarray, lower: np.ndarray, upper: np.ndarray,
               prefer: np.ndarray | None, iterations: int, tolerance: float) -> tuple[np.ndarray, float]:
        q = np.clip(np.asarray(q, dtype=float).copy(), lower, upper)
        err = math.inf
        n = len(idx)
        history = []
        for it in range(iterations):
            self.update(q, jacobians=True)
            e = target - self.centre(i)
            err = float(np.linalg.norm(e))
            history.append(err)
            if it >= 10 and err > 1e-4 and err > 0.9 * history[-6]:
                break  # stalled far from the target (a joint limit, out of reach)
            J6 = self.centre_jacobian(i, angular=True)[:, idx]
            w = np.zeros(3)
            if prefer is not None:  # the rotation vector that turns d onto prefer
                d = -self.chart_pose(i).rotation[:, 1]
                axis = np.cross(d, prefer)
                s_, c_ = float(np.linalg.norm(axis)), float(d @ prefer)
                w = axis * (math.atan2(s_, c_) / s_) if s_ > 1e-12 else np.zeros(3)
            free = np.ones(n, dtype=bool)
            for _inner in range(n):
                J, Jw = J6[:3, free], J6[3:, free]
                dq = np.zeros(n)
                step = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(3), e)
                if prefer is not None and J.shape[1] > 3:
                    # null space of J from its SVD; the secondary task by regularised least squares there
                    Z = np.linalg.svd(J)[2][3:].T
                    A = Jw @ Z
                    c = np.linalg.solve(A.T @ A + 1e-6 * np.eye(Z.shape[1]), A.T @ (w - Jw @ step))
                    sec = Z @ c
                    step = step + sec * min(1.0, 0.3 / max(float(np.max(np.abs(sec))), 1e-300))
                dq[free] = step
                x = q[idx] + dq
                out = free & (((x < lower[idx]) & (dq < 0)) | ((x > upper[idx]) & (dq > 0)))
                if not out.any():
                    break
                free &= ~out
                if not free.any():
                    break
            if err < tolerance and float(np.max(np.abs(dq))) < 1e-6:
                break
            q[idx] = np.clip(q[idx] + dq, lower[idx], upper[idx])
        return q, err


@dataclass(frozen=True)
class Roll:
    """A contact rolled ahead over the object's known motion (:func:`roll_ahead`).

    Attributes:
        joint_limit, rim: The smallest joint-limit and rim margins along the roll [rad] (as in the score).
        life: Time until a margin reaches 0 or a joint its speed limit [s] (the whole ``look`` when none).
        times: Sample times [s]; points: palm-frame contact points [m] (3,) and frames: the object's Gauss
            frames there (3, 3), one a sample; u_finger: the fingertip coordinates at the last sample.
    """

    joint_limit: float
    rim: float
    life: float
    times: list
    points: list
    frames: list
    u_finger: np.ndarray | None = None

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The contact's point and frame at the sample nearest ``t`` (the last one after its life)."""
        k = min(range(len(self.times)), key=lambda n: abs(self.times[n] - t))
        return self.points[k], self.frames[k]


def roll_ahead(kin: TipKinematics, i: int, obj: ObjectModel, motion: Any, t0: float, q: np.ndarray, idx: np.ndarray,
               lower: np.ndarray, upper: np.ndarray, vmax: np.ndarray, look: float, h: float = 0.04) -> Roll:
    r"""Contact ``i`` rolled over ``motion`` from ``t0`` for ``look`` seconds, the finger's joints ``q[idx]``
    moving so that it rolls without slipping (the planner's ``rolling`` mode): at each sample ``h`` apart,
    :math:`\dot q` is the least-norm solution of

    .. math:: (J_c - [p - c]_\times J_\omega)\,\dot q = v_o + \omega \times (p - p_o)

    (the tip's material point at the contact ``p`` moves with the object's; ``J_c``, ``J_\omega`` the tip
    centre's Jacobian; a joint the step would push past its limit held there), Euler steps of the joints,
    and the contact found again as the object's point nearest the tip centre. With the objective
    ``min-joint-velocity`` this is the planner's own step of that finger (the object's motion is given;
    checked on the Allegro turn: the same joint velocities to 1e-3 rad/s). Stops where the finger cannot
    follow (its joints at their limits), at the fingertip chart's rim or at a joint speed above ``vmax``."""
    tip = kin.hand.fingertips[i]
    tc = np.asarray(getattr(tip.surface, "centre", np.zeros(3)), dtype=float)
    q = np.asarray(q, dtype=float).copy()
    m_q = m_r = math.inf
    times, points, frames = [], [], []
    n_steps = max(1, int(math.ceil(look / h)))
    life = look
    for n in range(n_steps + 1):
        t = t0 + n * h
        kin.update(q, jacobians=True)
        c = kin.centre(i)
        T = motion.pose(t)
        R, p = np.asarray(T.rotation), np.asarray(T.translation)
        try:
            g = obj.surface.at(obj.surface.project(R.T @ (c - p)))
            point, frame = p + R @ g.point, R @ g.frame
            uf = tip.surface.project(kin.chart_pose(i).rotation.T @ (point - c) + tc)
        except HandplanError:
            life = n * h
            break
        mq = float(np.min(np.minimum(q[idx] - lower[idx], upper[idx] - q[idx]))) if len(idx) else math.inf
        mr = domain_margin(tip.surface, uf)
        m_q, m_r = min(m_q, max(mq, 0.0)), min(m_r, mr)
        times.append(t)
        points.append(point)
        frames.append(frame)
        if mq < -1e-9 or mr <= 0 or n == n_steps:
            life = min(look, n * h)
            break
        J6 = kin.centre_jacobian(i, angular=True)[:, idx]
        v_o, w = (np.asarray(a, dtype=float) for a in motion.twist(t))
        qd = _rolling_rates(J6[:3] - skew(point - c) @ J6[3:], v_o + np.cross(w, point - p), q[idx], lower[idx],
                            upper[idx], h)
        if qd is None or np.any(np.abs(qd) > vmax[idx]):
            life = n * h
            break
        q[idx] = np.clip(q[idx] + h * qd, lower[idx], upper[idx])
    return Roll(m_q, m_r, life, times, points, frames, uf)


def _rolling_rates(A: np.ndarray, b: np.ndarray, qi: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                   h: float) -> np.ndarray | None:
    """The least-norm joint velocities with ``A qdot = b`` whose Euler step ``h`` keeps within ``[lo, hi]``:
    a joint the step would push past its limit is held there (its column dropped, as the step QP's bounds
    do); ``None`` when the others cannot follow."""
    free = np.ones(len(qi), dtype=bool)
    while int(free.sum()) >= A.shape[0]:
        qd = np.zeros(len(qi))
        qd[free] = np.linalg.lstsq(A[:, free], b, rcond=1e-9)[0]
        x = qi + h * qd
        out = free & (((x < lo) & (qd < 0)) | ((x > hi) & (qd > 0)))
        if not out.any():
            return qd if float(np.linalg.norm(A @ qd - b)) <= 1e-6 * max(1.0, float(np.linalg.norm(b))) else None
        free &= ~out
    return None


def skew(v: np.ndarray) -> np.ndarray:
    """``[v]_x`` (3, 3): ``skew(v) @ w = v x w``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _facing_frame(direction: np.ndarray) -> np.ndarray:
    """A rotation whose ``-y`` axis is ``direction`` (a full sphere's chart point ``(0, pi/2)`` faces it)."""
    y = -np.asarray(direction, dtype=float)
    y = y / np.linalg.norm(y)
    a = np.array([1.0, 0.0, 0.0]) if abs(y[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    z = np.cross(a, y)
    z /= np.linalg.norm(z)
    x = np.cross(y, z)
    return np.column_stack((x, y, z))


def sphere_gap(surface: Surface, T: pin.SE3, centre: np.ndarray, radius: float,
               u_guess: ArrayLike) -> tuple[float, np.ndarray]:
    """The distance [m] between a sphere (``centre`` [m], palm frame; ``radius``) and the object's surface at
    pose ``T``, and the object coordinates of the nearest point: the geometric closest-point pair
    (:func:`handplan.geometry.contact.solve_contact_from`, a full sphere whose chart faces the object);
    when that solve fails, the distance from the centre to the object's point ``project`` gives, minus
    the radius."""
    R, p = np.asarray(T.rotation), np.asarray(T.translation)
    u_g = np.asarray(u_guess, dtype=float)
    try:
        n = R @ surface.at(u_g).frame[:, 2]
        g, _ = solve_contact_from(surface, R, p, Sphere(radius), _facing_frame(-n), centre,
                                  guess=(u_g, np.array([0.0, math.pi / 2])))
        return float(g.contact.gap), np.asarray(g.contact.u_object, dtype=float)
    except HandplanError:
        uo = surface.project(R.T @ (np.asarray(centre) - p))
        point = p + R @ surface.point(uo)
        outside = (np.asarray(centre) - point) @ (R @ surface.at(uo).frame[:, 2]) >= 0
        d = float(np.linalg.norm(np.asarray(centre) - point))
        return (d if outside else -d) - radius, np.asarray(uo, dtype=float)


def tip_radius(tip: Fingertip) -> float | None:
    s = tip.surface
    if isinstance(s, Sphere) or (hasattr(s, "axes") and np.allclose(s.axes, s.axes[0])):
        return float(getattr(s, "radius", s.axes[0]))
    return None


def end_velocity(kin: TipKinematics, i: int, J: np.ndarray, full: np.ndarray, qf: np.ndarray, motion: Any, t: float,
                 normal: np.ndarray, vmax: np.ndarray) -> np.ndarray:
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
    S = skew(np.asarray(normal, dtype=float))
    z = np.linalg.lstsq(S @ Jw @ N, S @ (w_o - Jw @ Jp @ v_star), rcond=1e-6)[0]
    v = N @ z
    lim = np.where(np.isfinite(vmax) & (vmax > 0), 0.5 * vmax, np.inf)
    worst = float(np.max(np.abs(v) / lim))
    return v / worst if worst > 1.0 else v


def short_way(surface: Surface, u0: np.ndarray, u1: np.ndarray) -> np.ndarray:
    """``u1 - u0``, an unbounded angle coordinate wrapped to ``(-pi, pi]``."""
    d = np.asarray(u1, dtype=float) - np.asarray(u0, dtype=float)
    for j in range(2):
        lo, hi = surface.bounds[j]
        if surface.coordinate_units[j] == "rad" and not (math.isfinite(lo) or math.isfinite(hi)):
            d[j] = (d[j] + math.pi) % (2 * math.pi) - math.pi
            if d[j] == -math.pi:
                d[j] = math.pi
    return d


__all__ = ["Roll", "TipKinematics", "domain_margin", "end_velocity", "roll_ahead", "short_way", "skew", "sphere_gap",
           "tip_radius"]
