r"""Where to place a released finger again: a new contact on the object chosen for margin (issue 17).

:func:`choose_placement` takes candidate object surface points ``u`` (given, or a grid over the object
chart's coordinates: :func:`candidate_grid`), at the object's pose at touchdown ``T = (R, p)``, and for
each one:

1. cheap filters: the chart's domain (a margin from its edges and poles), the finger's reach (the
   contact's tip centre within the sum of the chain's link lengths from its first joint) and the
   side (the object's outward normal there does not face away from the finger's base);
2. the joints of the released finger's chain by the grasp IK (:func:`handplan.model.grasp.solve_grasp`
   on a hand of that one fingertip, so only its chain moves; the other joints keep the given ``q``),
   rejected when unreachable within the joint limits or touching outside the fingertip's chart;
3. rejected when its tip sphere comes within ``tip_gap`` of another fingertip's (at the given ``q``);
4. scored by three margins, each made dimensionless by a reference and saturated:

.. math::

    S = w_q \min(m_q / r_q, 1) + w_r \min(m_r / r_r, 1) + w_f \max(\min(\delta / \delta_{max}, 1), -1)
        - w_t \min(d_q / r_t, 1)

- :math:`m_q` [rad]: the joint-limit margin, :math:`\min_j \min(q_j - q_j^{lo}, q_j^{hi} - q_j)` over the
  finger's chain (reference :math:`r_q` = 0.5 rad);
- :math:`m_r` [rad]: the rim margin, the distance of the contact's fingertip coordinates ``u_finger`` to
  the edges of the fingertip chart's domain (for a hemisphere tip
  :math:`\min(\beta, \pi - \beta, \pi/2 - |\alpha|)`: its rim and its chart's poles; reference
  :math:`r_r = \pi/4`);
- :math:`\delta` [N]: the friction margin of the new contact set (the held contacts and the new one),
  the largest uniform edge force of the inscribed friction pyramids that holds the object against
  gravity (:func:`friction_margin`, a linear programme), with :math:`\delta_{max} = f_{max}/N` (all of
  every contact's force spread equally over its ``N`` edges at the force bound);
- :math:`d_q` [rad]: the travel, :math:`\max_j |q_j - q_j^{given}|` over the finger's chain: how far its
  joints must move from the given ones (at release, the transfer's amplitude; reference :math:`r_t` = 1 rad).

The weights are :data:`WEIGHTS` (1 for the margins, 0.5 for the travel). The largest score wins; ties go
to the earliest candidate, and nothing is random (the grasp IK's starts are seeded), so the choice is
deterministic.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from handplan.exceptions import GraspError, HandplanError, ParameterError
from handplan.gait.errors import PlacementError
from handplan.model.grasp import solve_grasp
from handplan.model.hand import HandModel
from handplan.model.objects import ObjectModel

#: Score weights and references: term -> (weight, reference). ``joint_limit`` [rad], ``rim`` [rad],
#: ``friction``: its reference is ``force_max / facets`` [N] (``None`` here), ``travel`` [rad].
WEIGHTS = {"joint_limit": (1.0, 0.5), "rim": (1.0, math.pi / 4), "friction": (1.0, None), "travel": (0.5, 1.0)}


@dataclass(frozen=True)
class Placement:
    """A new contact for a released finger.

    Attributes:
        contact: Fingertip / contact index ``i``.
        u_object: Object surface coordinates of the new contact (2,).
        u_finger: Fingertip surface coordinates there (2,).
        q: Joint vector at touchdown [rad] (n,): the finger's chain from the IK, the other joints as given.
        score: :math:`S` of the module docstring (larger is better).
        margins: ``{"joint_limit": [rad], "rim": [rad] (fingertip chart), "friction": [N],
            "travel": [rad], "object_domain": [chart units] (distance of ``u_object`` to the object chart's
            edges),
            "candidates": number tried by the IK, "reachable": number reached}``.
    """

    contact: int
    u_object: np.ndarray
    u_finger: np.ndarray
    q: np.ndarray
    score: float
    margins: dict = field(default_factory=dict)


def _is_angle(surface, j: int) -> bool:
    return surface.coordinate_units[j] == "rad"


def _domain_margin(surface, u) -> float:
    """Distance of ``u`` to the edges of ``surface``'s chart (its own units; ``inf`` when unbounded)."""
    m = math.inf
    for j in range(2):
        lo, hi = surface.bounds[j]
        m = min(m, u[j] - lo, hi - u[j])
    return float(m)


def candidate_grid(surface, n1: int = 9, n2: int = 16, margin: float = 0.08) -> list[np.ndarray]:
    """A grid over ``surface``'s chart coordinates: ``n1`` values of the first coordinate, ``n2`` of the
    second (row-major, first coordinate outer).

    A bounded coordinate takes evenly spaced values from ``low + margin*span`` to ``high - margin*span``;
    an unbounded angle (``rad``, e.g. a sphere's ``beta``, a cylinder's ``eta``) takes ``n`` values
    ``-pi + 2 pi k / n``.

    Raises:
        PlacementError: ``reason="no-candidates"`` for an unbounded coordinate that is not an angle (a
            plane without a size, a user chart): give the candidates.
    """
    axes = []
    for j, n in ((0, n1), (1, n2)):
        lo, hi = surface.bounds[j]
        name = surface.coordinate_names[j]
        if math.isfinite(lo) and math.isfinite(hi):
            span = hi - lo
            axes.append(np.linspace(lo + margin * span, hi - margin * span, n))
        elif _is_angle(surface, j):
            axes.append(-math.pi + 2 * math.pi * np.arange(n) / n)
        else:
            raise PlacementError(f"the object's chart ({surface.name}) has an unbounded coordinate {name}: no grid "
                                 "of candidates over it; give the candidates (object surface coordinates)",
                                 reason="no-candidates")
    return [np.array([a, b]) for a in axes[0] for b in axes[1]]


def _edges(frame: np.ndarray, mu: float, facets: int) -> np.ndarray:
    """Palm-frame edges (3, N) of the inscribed friction pyramid of a contact with Gauss frame ``frame``
    (columns x, y, n_o): the force on the object ``L_o (mu cos th_j, mu sin th_j, -1)``."""
    th = 2 * math.pi * np.arange(facets) / facets
    local = np.vstack((mu * np.cos(th), mu * np.sin(th), -np.ones(facets)))
    return frame @ local


def friction_margin(points, frames, com, mass: float, gravity, mu: float, facets: int = 8,
                    force_max: float = 10.0) -> float:
    r"""The largest uniform edge force :math:`\delta` [N] with which contacts hold an object against gravity.

    Contact ``i`` at ``points[i]`` (palm frame [m]) with Gauss frame ``frames[i]`` (columns ``x, y, n_o``,
    ``n_o`` the object's outward normal) pushes on the object with a force in the inscribed friction
    pyramid, :math:`f_i = \sum_j \lambda_{ij} g_{ij}`, :math:`g_{ij} = L_i(\mu\cos\theta_j, \mu\sin\theta_j,
    -1)`, :math:`\theta_j = 2\pi j/N` (``docs/conventions.md``, "Contact forces and the friction law").
    The linear programme (scipy's HiGHS)

    .. math::

        \max_{\lambda, \delta} \delta \quad\text{s.t.}\quad
        \sum_i \begin{pmatrix} I \\ [p_i - c]_\times \end{pmatrix} f_i = -\begin{pmatrix} m g \\ 0
        \end{pmatrix},\qquad \lambda_{ij} \ge \delta,\qquad \sum_j \lambda_{ij} \le f_{max}

    (quasi-static: equilibrium with gravity at the centre of mass ``c``; each normal force
    :math:`\sum_j \lambda_{ij}` at most ``force_max``). :math:`\delta > 0`: every contact's force lies
    strictly inside its pyramid, with a normal force of at least :math:`N\delta`; :math:`\delta \le 0`: the
    contacts hold the object only with a force on a pyramid's edge (``0``) or pulling (``< 0``);
    ``-inf`` when no contact forces balance gravity at all (e.g. two point contacts against a torque about
    the line through them). At most :math:`f_{max}/N`.
    """
    from scipy.optimize import linprog

    k = len(points)
    com = np.asarray(com, dtype=float)
    scale = max(max(float(np.linalg.norm(np.asarray(p) - com)) for p in points), 1e-6)  # moment rows in N
    G = np.zeros((6, k * facets))
    for i, (p, L) in enumerate(zip(points, frames)):
        E = _edges(np.asarray(L, dtype=float), mu, facets)
        r = (np.asarray(p, dtype=float) - com) / scale
        G[:3, i * facets:(i + 1) * facets] = E
        G[3:, i * facets:(i + 1) * facets] = np.cross(r, E.T).T
    w = np.concatenate((mass * np.asarray(gravity, dtype=float), np.zeros(3)))
    n = k * facets
    c = np.zeros(n + 1)
    c[-1] = -1.0
    A_eq = np.hstack((G, np.zeros((6, 1))))
    A_ub = np.zeros((n + k, n + 1))
    A_ub[:n, :n] = -np.eye(n)
    A_ub[:n, -1] = 1.0
    for i in range(k):
        A_ub[n + i, i * facets:(i + 1) * facets] = 1.0
    b_ub = np.concatenate((np.zeros(n), np.full(k, float(force_max))))
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=-w, bounds=[(None, None)] * (n + 1), method="highs")
    if res.status != 0:
        return -math.inf
    return float(res.x[-1])


#: The side filter: a candidate is skipped when the angle between the object's outward normal there and the
#: direction to the finger's first joint has a cosine below this (the finger would reach round the object).
SIDE_COS = -0.5

# a hand of one fingertip per (hand, contact), for the grasp IK of that finger's chain only
_SUBHANDS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _subhand(hand: HandModel, i: int) -> HandModel:
    per = _SUBHANDS.setdefault(hand, {})
    if i not in per:
        per[i] = HandModel(hand.urdf_path, [hand.fingertips[i]], hand.package_dirs)
    return per[i]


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

    def update(self, q, jacobians: bool = False) -> None:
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

    def reach_centre(self, i: int, q, target, idx, lower, upper, prefer=None, iterations: int = 60,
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

    def _reach(self, i, q, target, idx, lower, upper, prefer, iterations, tolerance):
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


def choose_placement(hand: HandModel, obj: ObjectModel, T: pin.SE3, q: np.ndarray, contact: int,
                     held_u_object: dict[int, np.ndarray], mu: float, gravity: np.ndarray,
                     candidates: Sequence[np.ndarray] | None = None, *, lower=None, upper=None,
                     force_max: float = 10.0, facets: int = 8, tip_gap: float = 0.002, starts: int = 3,
                     refine: int = 3, max_travel: float | None = None, velocity_limit=None,
                     duration: float | None = None, weights: dict | None = None) -> Placement:
    """The best-scored reachable new contact for released contact ``contact`` (the module docstring).

    Args:
        hand, obj: The hand (sphere or ellipsoid tips: the grasp IK's) and the object.
        T: The object's pose at touchdown (palm frame).
        q: Joints at touchdown [rad] (n,): the other fingers' (their prediction); the released finger's
            are the IK's first guess.
        contact: Index of the released contact (fingertip).
        held_u_object: Object coordinates of the contacts held at touchdown, ``{i: (2,)}``.
        mu: Friction coefficient.
        gravity: Gravity in the palm frame [m/s^2] (3,).
        candidates: Object surface coordinates to try, in order (default :func:`candidate_grid`).
        lower, upper: Joint limits [rad] (default the hand's).
        force_max: Largest normal force of the friction margin's programme [N].
        facets: Edges ``N`` of the inscribed friction pyramids.
        tip_gap: Smallest distance between the new fingertip's surface and another's [m].
        starts: Starting joints of the grasp IK per candidate.
        refine: How many of the best provisional candidates go through the grasp IK (pass 2).
        max_travel: Largest joint change of the finger from the given ``q`` [rad] (``None``: any).
        velocity_limit, duration: With both, the joint speed limits [rad/s] (scalar or (n,)) and the time
            the finger is away [s]: each joint of the finger may change by at most
            ``0.8 * velocity_limit * duration / 1.875`` (a quintic move's peak speed is 1.875 times its mean;
            0.8 leaves room for the path's shape). A necessary condition for the transfer to keep to the
            limits, not a sufficient one: the finger also follows the object, and lifts and descends (on the
            Allegro ball at 1 rad/s the transfer's peak joint speed was 2-4 times ``travel / duration``).
        weights: :data:`WEIGHTS` overridden, ``{term: (weight, reference)}``.

    Raises:
        PlacementError: ``reason="unreachable"`` when no candidate passes (the message counts the
            rejections by cause), ``"no-candidates"`` for an empty list or a chart without a grid.
        ParameterError: A contact index or joint vector that does not fit the hand.
    """
    k = len(hand.fingertips)
    if not (isinstance(contact, (int, np.integer)) and 0 <= contact < k):
        raise ParameterError(f"must be a fingertip index 0..{k - 1}, got {contact!r}", "contact", "choose_placement",
                             contact)
    contact = int(contact)
    q = hand.joints(q, "q", "choose_placement").copy()
    tip = hand.fingertips[contact]
    name = tip.name
    lower = np.asarray(hand.lower if lower is None else lower, dtype=float)
    upper = np.asarray(hand.upper if upper is None else upper, dtype=float)
    w = dict(WEIGHTS)
    w.update(weights or {})
    surface = obj.surface
    R, p = np.asarray(T.rotation), np.asarray(T.translation)
    if candidates is None:
        candidates = candidate_grid(surface)
    candidates = [np.asarray(u, dtype=float).reshape(2) for u in candidates]
    if not candidates:
        raise PlacementError("no candidate contacts were given; give object surface coordinates or None (a grid)",
                             contact=contact, finger=name, reason="no-candidates")

    kin = TipKinematics(hand)
    kin.update(q)
    idx = kin.indices(contact)
    base, reach = kin.reach(contact)
    radius = getattr(tip.surface, "radius", float(np.max(getattr(tip.surface, "axes", [0.0]))))
    others = [(j, kin.centre(j), getattr(hand.fingertips[j].surface, "radius", 0.0)) for j in range(k) if j != contact]
    held = sorted(int(j) for j in held_u_object if int(j) != contact)
    held_pts, held_frames = [], []
    for j in held:
        g = surface.at(np.asarray(held_u_object[j], dtype=float), contact=j)
        held_pts.append(p + R @ g.point)
        held_frames.append(R @ g.frame)
    com = p + R @ obj.com
    sub = _subhand(hand, contact)
    q0 = np.clip(q, lower, upper)
    mid = q0.copy()
    mid[idx] = 0.5 * (np.where(np.isfinite(lower), lower, -math.pi) + np.where(np.isfinite(upper), upper, math.pi))[idx]
    f_ref = force_max / facets if w["friction"][1] is None else w["friction"][1]
    reach_j = np.full(len(idx), math.inf if max_travel is None else float(max_travel))
    if velocity_limit is not None and duration is not None:
        v = np.broadcast_to(np.asarray(velocity_limit, dtype=float), (hand.nq,))[idx]
        reach_j = np.minimum(reach_j, np.where((v > 0) & np.isfinite(v), 0.8 * v * float(duration) / 1.875, np.inf))

    def too_far(qn) -> bool:
        return bool(len(idx)) and bool(np.any(np.abs(qn[idx] - q[idx]) > reach_j))

    def margins_of(qn, uf, point, frame, dom):
        m_q = float(np.min(np.minimum(qn[idx] - lower[idx], upper[idx] - qn[idx]))) if len(idx) else math.inf
        m_r = _domain_margin(tip.surface, uf)
        delta = friction_margin(held_pts + [point], held_frames + [frame], com, obj.mass, gravity, mu, facets,
                                force_max)
        s_f = -1.0 if not math.isfinite(delta) else max(min(delta / f_ref, 1.0), -1.0)
        travel = float(np.max(np.abs(qn[idx] - q[idx]))) if len(idx) else 0.0
        score = (w["joint_limit"][0] * min(m_q / w["joint_limit"][1], 1.0)
                 + w["rim"][0] * min(m_r / w["rim"][1], 1.0) + w["friction"][0] * s_f
                 - w["travel"][0] * min(travel / w["travel"][1], 1.0))
        return float(score), {"joint_limit": m_q, "rim": m_r, "friction": delta, "travel": travel,
                              "object_domain": dom}

    # pass 1: filters, the tip centre reached by damped least squares (with the orientation preference), a
    # provisional score
    rejected = {"domain": 0, "reach": 0, "side": 0, "ik": 0, "tip-spacing": 0, "travel": 0}
    scored = []
    for n_c, u in enumerate(candidates):
        dom = _domain_margin(surface, u)
        if surface.domain_violation(u) is not None or dom < 1e-3:
            rejected["domain"] += 1
            continue
        try:
            g = surface.at(u)
        except HandplanError:
            rejected["domain"] += 1
            continue
        point, normal, frame = p + R @ g.point, R @ g.frame[:, 2], R @ g.frame
        centre = point + radius * normal
        if np.linalg.norm(centre - base) > reach + 1e-9:
            rejected["reach"] += 1
            continue
        to_base = base - point
        if normal @ to_base < SIDE_COS * np.linalg.norm(to_base):
            rejected["side"] += 1
            continue
        for start in (q0, mid):
            qn, err = kin.reach_centre(contact, start, centre, idx, lower, upper, prefer=-normal)
            if err < 1e-7:
                break
        else:
            rejected["ik"] += 1
            continue
        if too_far(qn):
            rejected["travel"] += 1
            continue
        kin.update(qn)
        c_new = kin.centre(contact)
        if any(np.linalg.norm(c_new - c) < radius + r + tip_gap for _, c, r in others):
            rejected["tip-spacing"] += 1
            continue
        Rc = kin.chart_pose(contact).rotation
        uf = tip.surface.project(Rc.T @ (point - c_new) + np.asarray(getattr(tip.surface, "centre", np.zeros(3))))
        score, margins = margins_of(qn, uf, point, frame, dom)
        scored.append((-score, n_c, u, qn, point, frame, dom))
    # pass 2: the best ones, in order, through the grasp IK (polish to 1e-9 m, the contact on the tip's
    # chart), scored again on its answer; the first `refine` that pass decide
    scored.sort(key=lambda s: (s[0], s[1]))
    best = None
    reached = 0
    for _, n_c, u, qn, point, frame, dom in scored:
        try:
            sol = solve_grasp(sub, obj, R, p, [u], q_guess=qn, lower=lower, upper=upper, starts=starts)
        except (GraspError, ParameterError):
            rejected["ik"] += 1
            continue
        qs = q.copy()
        qs[idx] = sol.q[idx]
        if too_far(qs):
            rejected["travel"] += 1
            continue
        score, margins = margins_of(qs, np.asarray(sol.u_finger[0], dtype=float), point, frame, dom)
        if best is None or (score, -n_c) > (best[0], -best[1]):
            best = (score, n_c, u, np.asarray(sol.u_finger[0], dtype=float), qs, margins)
        reached += 1
        if reached >= refine:
            break
    if best is None:
        causes = ", ".join(f"{n} {c}" for n, c in rejected.items() if c)
        raise PlacementError(
            f"no new contact for fingertip {contact} ({name}) is reachable at the object's pose at touchdown: "
            f"{len(candidates)} candidates rejected ({causes}); give other candidates, release the finger at "
            "another time, or widen the joint limits", contact=contact, finger=name, reason="unreachable")
    score, _, u, uf, qn, margins = best
    margins.update(candidates=len(candidates), reachable=len(scored))
    return Placement(contact, u.copy(), uf, qn, float(score), margins)


__all__ = ["WEIGHTS", "Placement", "candidate_grid", "choose_placement", "friction_margin"]
