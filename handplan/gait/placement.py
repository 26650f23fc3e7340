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

**Along the motion to come** (given the object's motion and the touchdown time): the ``rolled`` best
candidates of the provisional score are rolled ahead for ``look`` seconds
(:func:`handplan.gait.kinematics.roll_ahead`, the planner's rolling kinematics of that finger), and
:math:`m_q, m_r` become their smallest values along the roll; the score adds
:math:`w_l\, l / T_{look}` (``l`` the time until the roll meets a limit, the rim or a speed limit) and
:math:`w_n \max(\min(\delta_n / \delta_{max}, 1), -1)`, :math:`\delta_n` the friction margin, at its
predicted release, of the set without the held contact predicted to fail first (rolled from the release,
the new contact at its rolled point): a placement that lets the next finger go.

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
from numpy.typing import ArrayLike

from handplan.exceptions import GraspError, HandplanError, ParameterError
from handplan.gait.errors import PlacementError
from handplan.gait.kinematics import Roll, TipKinematics, domain_margin, roll_ahead
from handplan.geometry.surfaces import Surface
from handplan.model.grasp import solve_grasp
from handplan.model.hand import HandModel
from handplan.model.motion import ObjectMotion
from handplan.model.objects import ObjectModel

#: Score weights and references: term -> (weight, reference). ``joint_limit`` [rad], ``rim`` [rad],
#: ``friction`` and ``next_friction``: their reference is ``force_max / facets`` [N] (``None`` here),
#: ``travel`` [rad], ``life``: its reference is the roll's ``look`` [s] (``None``).
WEIGHTS = {"joint_limit": (1.0, 0.5), "rim": (1.0, math.pi / 4), "friction": (1.0, None), "travel": (0.5, 1.0),
           "next_friction": (1.0, None), "life": (1.0, None), "support": (1.0, None)}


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


def _is_angle(surface: Surface, j: int) -> bool:
    return surface.coordinate_units[j] == "rad"


def candidate_grid(surface: Surface, n1: int = 9, n2: int = 16, margin: float = 0.08) -> list[np.ndarray]:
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


def friction_margin(points: Sequence[np.ndarray], frames: Sequence[np.ndarray], com: np.ndarray, mass: float,
                    gravity: ArrayLike, mu: float, facets: int = 8,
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
    # lambda = mu + delta with mu >= 0: the same optimum, as a programme with bounds and k rows (faster)
    n = k * facets
    c = np.zeros(n + 1)
    c[-1] = -1.0
    A_eq = np.hstack((G, G.sum(axis=1, keepdims=True)))
    A_ub = np.zeros((k, n + 1))
    for i in range(k):
        A_ub[i, i * facets:(i + 1) * facets] = 1.0
    A_ub[:, -1] = facets
    res = linprog(c, A_ub=A_ub, b_ub=np.full(k, float(force_max)), A_eq=A_eq, b_eq=-w,
                  bounds=[(0.0, None)] * n + [(None, None)], method="highs")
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


class _Search:
    """The context of one :func:`choose_placement` (its arguments and what is computed once from them)."""

    def __init__(self, hand: HandModel, obj: ObjectModel, T: pin.SE3, q: np.ndarray, contact: int,
                 held_u_object: dict, mu: float, gravity: np.ndarray, kw: dict) -> None:
        self.hand, self.obj, self.contact, self.mu, self.gravity = hand, obj, contact, mu, gravity
        self.q, self.tip, k = q, hand.fingertips[contact], len(hand.fingertips)
        self.lower = np.asarray(hand.lower if kw["lower"] is None else kw["lower"], dtype=float)
        self.upper = np.asarray(hand.upper if kw["upper"] is None else kw["upper"], dtype=float)
        self.kw, self.w = kw, {**WEIGHTS, **(kw["weights"] or {})}
        self.R, self.p = np.asarray(T.rotation), np.asarray(T.translation)
        self.kin = kin = TipKinematics(hand)
        kin.update(q)
        self.idx = kin.indices(contact)
        self.base, self.reach = kin.reach(contact)
        tip = self.tip
        self.radius = getattr(tip.surface, "radius", float(np.max(getattr(tip.surface, "axes", [0.0]))))
        self.others = [(kin.centre(j), getattr(hand.fingertips[j].surface, "radius", 0.0)) for j in range(k)
                       if j != contact]
        self.held = sorted(int(j) for j in held_u_object if int(j) != contact)
        gs = [obj.surface.at(np.asarray(held_u_object[j], dtype=float), contact=j) for j in self.held]
        self.held_pts = [self.p + self.R @ g.point for g in gs]
        self.held_frames = [self.R @ g.frame for g in gs]
        self.com = self.p + self.R @ obj.com
        self.f_ref = kw["force_max"] / kw["facets"] if self.w["friction"][1] is None else self.w["friction"][1]
        reach_j = np.full(len(self.idx), math.inf if kw["max_travel"] is None else float(kw["max_travel"]))
        v, dur = kw["velocity_limit"], kw["duration"]
        self.vmax = np.broadcast_to(np.asarray(hand.velocity_limit if v is None else v, dtype=float), (hand.nq,))
        if v is not None and dur is not None:
            vj = self.vmax[self.idx]
            reach_j = np.minimum(reach_j, np.where((vj > 0) & np.isfinite(vj), 0.8 * vj * float(dur) / 1.875, np.inf))
        self.reach_j = reach_j
        self.next = self._next_release() if kw["motion"] is not None else None

    def too_far(self, qn: np.ndarray) -> bool:
        return bool(len(self.idx)) and bool(np.any(np.abs(qn[self.idx] - self.q[self.idx]) > self.reach_j))

    def look(self) -> float:
        """How far ahead a new contact is rolled [s]: ``look``, or the other fingers' gaits (``k - 1``
        times the time away), or 1 s."""
        kw = self.kw
        if kw["look"] is not None:
            return float(kw["look"])
        return (len(self.hand.fingertips) - 1) * float(kw["duration"]) if kw["duration"] else 1.0

    def _next_release(self) -> tuple[int, float, dict] | None:
        """The held contact predicted to fail first after the touchdown (rolled from the release, at the
        given ``q``, over the time away and :meth:`look`), its time and the other held rolls:
        ``(contact, time, {contact: Roll})`` (``None`` without held contacts)."""
        kw = self.kw
        t1 = float(kw["time"])
        t0 = t1 - float(kw["duration"] or 0.0)
        rolls = {}
        for j in self.held:
            idx = self.kin.indices(j)
            rolls[j] = roll_ahead(self.kin, j, self.obj, kw["motion"], t0, self.q, idx, self.lower, self.upper,
                                  self.vmax, t1 - t0 + self.look())
        if not rolls:
            return None
        j = min(rolls, key=lambda j: (rolls[j].life, j))
        return j, t0 + rolls[j].life, rolls

    def margins(self, qn: np.ndarray, uf: np.ndarray, point: np.ndarray, frame: np.ndarray,
                dom: float) -> tuple[float, dict]:
        """The score and margins of a new contact at ``point`` (module docstring; rolled ahead when the
        motion is given)."""
        idx, w, lower, upper = self.idx, self.w, self.lower, self.upper
        m_q = float(np.min(np.minimum(qn[idx] - lower[idx], upper[idx] - qn[idx]))) if len(idx) else math.inf
        m_r = domain_margin(self.tip.surface, uf)
        delta = self._delta(self.held_pts + [point], self.held_frames + [frame], self.com)
        travel = float(np.max(np.abs(qn[idx] - self.q[idx]))) if len(idx) else 0.0
        out = {"joint_limit": m_q, "rim": m_r, "friction": delta, "travel": travel, "object_domain": dom}
        s_q, s_r, s_n = m_q, m_r, None
        if self.kw["motion"] is not None:
            roll = roll_ahead(self.kin, self.contact, self.obj, self.kw["motion"], float(self.kw["time"]), qn, idx,
                              lower, upper, self.vmax, self.look())
            s_q, s_r = roll.joint_limit, roll.rim
            out.update(rolled_joint_limit=s_q, rolled_rim=s_r, life=roll.life)
            if self.next is not None:
                j, t_n, rolls = self.next
                pts = [rolls[i].at(t_n) for i in self.held if i != j] + [roll.at(t_n)]
                com = self.kw["motion"].pose(t_n).act(np.asarray(self.obj.com, dtype=float))
                s_n = self._delta([a for a, _ in pts], [b for _, b in pts], com)
                out.update(next_release=j, next_time=t_n, next_friction=s_n)
        score = (w["joint_limit"][0] * min(s_q / w["joint_limit"][1], 1.0) + w["rim"][0] * min(s_r / w["rim"][1], 1.0)
                 + w["friction"][0] * self._clip(delta) - w["travel"][0] * min(travel / w["travel"][1], 1.0))
        life, look = out.get("life"), self.look()
        if s_n is not None:
            score += w["next_friction"][0] * self._clip(s_n)
            t_need = t_n + float(self.kw["duration"] or 0.0) - float(self.kw["time"])
            if w["support"][0] > 0 and s_n > 0 and 0 < t_need < look:
                # it lets the next one go: scored only until that one is back (then it may go itself)
                short = roll_ahead(self.kin, self.contact, self.obj, self.kw["motion"], float(self.kw["time"]), qn,
                                   idx, lower, upper, self.vmax, t_need)
                score += (w["joint_limit"][0] * (min(short.joint_limit / w["joint_limit"][1], 1.0)
                                                 - min(s_q / w["joint_limit"][1], 1.0))
                          + w["rim"][0] * (min(short.rim / w["rim"][1], 1.0) - min(s_r / w["rim"][1], 1.0))
                          + w["support"][0])
                life, look = short.life, t_need
                out["support"] = True
        if self.kw["motion"] is not None:
            score += w["life"][0] * life / look
        return float(score), out

    def _delta(self, points: list, frames: list, com: np.ndarray) -> float:
        kw = self.kw
        return friction_margin(points, frames, com, self.obj.mass, self.gravity, self.mu, kw["facets"],
                               kw["force_max"])

    def _clip(self, delta: float) -> float:
        return -1.0 if not math.isfinite(delta) else max(min(delta / self.f_ref, 1.0), -1.0)


def _pass1(s: _Search, candidates: list, rejected: dict) -> list:
    """Pass 1 (module docstring): filters, the tip centre reached, a provisional score at touchdown;
    ``(-score, n, u, q, point, frame, domain margin)``, best first."""
    surface, kin, contact, tip = s.obj.surface, s.kin, s.contact, s.tip
    q0 = np.clip(s.q, s.lower, s.upper)
    mid = q0.copy()
    lo, hi = np.where(np.isfinite(s.lower), s.lower, -math.pi), np.where(np.isfinite(s.upper), s.upper, math.pi)
    mid[s.idx] = 0.5 * (lo + hi)[s.idx]
    tc = np.asarray(getattr(tip.surface, "centre", np.zeros(3)))
    scored = []
    for n_c, u in enumerate(candidates):
        dom = domain_margin(surface, u)
        try:
            g = surface.at(u) if surface.domain_violation(u) is None and dom >= 1e-3 else None
        except HandplanError:
            g = None
        if g is None:
            rejected["domain"] += 1
            continue
        point, frame = s.p + s.R @ g.point, s.R @ g.frame
        normal = frame[:, 2]
        centre = point + s.radius * normal
        to_base = s.base - point
        if np.linalg.norm(centre - s.base) > s.reach + 1e-9:
            rejected["reach"] += 1
            continue
        if normal @ to_base < SIDE_COS * np.linalg.norm(to_base):
            rejected["side"] += 1
            continue
        for start in (q0, mid):
            qn, err = kin.reach_centre(contact, start, centre, s.idx, s.lower, s.upper, prefer=-normal)
            if err < 1e-7:
                break
        else:
            rejected["ik"] += 1
            continue
        if s.too_far(qn):
            rejected["travel"] += 1
            continue
        kin.update(qn)
        c_new = kin.centre(contact)
        if any(np.linalg.norm(c_new - c) < s.radius + r + s.kw["tip_gap"] for c, r in s.others):
            rejected["tip-spacing"] += 1
            continue
        uf = tip.surface.project(kin.chart_pose(contact).rotation.T @ (point - c_new) + tc)
        score, _ = s.margins(qn, uf, point, frame, dom) if s.kw["motion"] is None else _touchdown_score(s, qn, uf,
                                                                                                      point, frame, dom)
        scored.append((-score, n_c, u, qn, point, frame, dom))
    scored.sort(key=lambda e: (e[0], e[1]))
    return scored


def _touchdown_score(s: _Search, qn: np.ndarray, uf: np.ndarray, point: np.ndarray, frame: np.ndarray,
                     dom: float) -> tuple[float, dict]:
    """:meth:`_Search.margins` without the roll (pass 1's provisional score when the motion is given)."""
    motion, s.kw["motion"] = s.kw["motion"], None
    try:
        return s.margins(qn, uf, point, frame, dom)
    finally:
        s.kw["motion"] = motion


def _pass2(s: _Search, scored: list, rejected: dict) -> tuple | None:
    """Pass 2: the candidates in order through the grasp IK (polished to 1e-9 m, the contact on the tip's
    chart), scored again on its joints; the best of the first ``refine`` that pass, or ``None``."""
    sub = _subhand(s.hand, s.contact)
    kw = s.kw
    best, reached = None, 0
    for _, n_c, u, qn, point, frame, dom in scored:
        try:
            sol = solve_grasp(sub, s.obj, s.R, s.p, [u], q_guess=qn, lower=s.lower, upper=s.upper, starts=kw["starts"])
        except (GraspError, ParameterError):
            rejected["ik"] += 1
            continue
        qs = s.q.copy()
        qs[s.idx] = sol.q[s.idx]
        if s.too_far(qs):
            rejected["travel"] += 1
            continue
        uf = np.asarray(sol.u_finger[0], dtype=float)
        score, margins = s.margins(qs, uf, point, frame, dom)
        if best is None or (score, -n_c) > (best[0], -best[1]):
            best = (score, n_c, u, uf, qs, margins)
        reached += 1
        if reached >= kw["refine"]:
            break
    return best


def choose_placement(hand: HandModel, obj: ObjectModel, T: pin.SE3, q: np.ndarray, contact: int,
                     held_u_object: dict[int, np.ndarray], mu: float, gravity: np.ndarray,
                     candidates: Sequence[np.ndarray] | None = None, *, lower: ArrayLike | None = None,
                     upper: ArrayLike | None = None,
                     force_max: float = 10.0, facets: int = 8, tip_gap: float = 0.002, starts: int = 3,
                     refine: int = 3, max_travel: float | None = None, velocity_limit: ArrayLike | None = None,
                     duration: float | None = None, weights: dict | None = None,
                     object_motion: ObjectMotion | None = None,
                     touchdown_time: float | None = None, look: float | None = None, rolled: int = 8) -> Placement:
    """The best-scored reachable new contact for released contact ``contact`` (the module docstring).

    Args:
        hand, obj: The hand (sphere or ellipsoid tips: the grasp IK's) and the object.
        T: The object's pose at touchdown (palm frame).
        q: Joints at release [rad] (n,): the other fingers'; the released finger's are the IK's first guess
            and the reference of the travel.
        contact: Index of the released contact (fingertip).
        held_u_object: Object coordinates of the contacts that are held, ``{i: (2,)}``.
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
        velocity_limit, duration: The joint speed limits [rad/s] (scalar or (n,), default the URDF's) and the
            time the finger is away [s]: with both given each joint of the finger may change by at most
            ``0.8 * velocity_limit * duration / 1.875`` (a quintic move's peak speed is 1.875 times its
            mean; necessary for the transfer to keep to the limits, not sufficient).
        weights: :data:`WEIGHTS` overridden, ``{term: (weight, reference)}``.
        object_motion, touchdown_time: The object's motion (:class:`handplan.model.motion.ObjectMotion`) and
            the time [s] of the pose ``T``: with both, the margins are scored
            along the motion to come (:func:`roll_ahead`, ``look`` seconds; the ``rolled`` best provisional
            candidates), and the held contact that fails first is named and the friction margin of the set
            without it, at its predicted release, is scored (module docstring).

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
    name = hand.fingertips[contact].name
    candidates = candidate_grid(obj.surface) if candidates is None else candidates
    candidates = [np.asarray(u, dtype=float).reshape(2) for u in candidates]
    if not candidates:
        raise PlacementError("no candidate contacts were given; give object surface coordinates or None (a grid)",
                             contact=contact, finger=name, reason="no-candidates")
    motion, time = object_motion, touchdown_time
    if motion is not None and time is None:
        raise ParameterError("must be given with object_motion (the time of T [s])", "touchdown_time",
                             "choose_placement")
    kw = {"lower": lower, "upper": upper, "force_max": force_max, "facets": facets, "tip_gap": tip_gap,
          "starts": starts, "refine": refine, "max_travel": max_travel, "velocity_limit": velocity_limit,
          "duration": duration, "weights": weights, "motion": motion, "time": time, "look": look}
    s = _Search(hand, obj, T, q, contact, held_u_object, mu, gravity, kw)
    rejected = {"domain": 0, "reach": 0, "side": 0, "ik": 0, "tip-spacing": 0, "travel": 0}
    scored = _pass1(s, candidates, rejected)
    if motion is not None:  # the best provisional ones scored again along the motion to come
        head = [(-s.margins(e[3], _u_finger(s, e[3], e[4]), e[4], e[5], e[6])[0], *e[1:]) for e in scored[:rolled]]
        scored = sorted(head, key=lambda e: (e[0], e[1])) + scored[rolled:]
    best = _pass2(s, scored, rejected)
    if best is None:
        causes = ", ".join(f"{n} {c}" for n, c in rejected.items() if c)
        raise PlacementError(
            f"no new contact for fingertip {contact} ({name}) is reachable at the object's pose at touchdown: "
            f"{len(candidates)} candidates rejected ({causes}); give other candidates, release the finger at "
            "another time, or widen the joint limits", contact=contact, finger=name, reason="unreachable")
    score, _, u, uf, qn, margins = best
    margins.update(candidates=len(candidates), reachable=len(scored))
    return Placement(contact, u.copy(), uf, qn, float(score), margins)


def _u_finger(s: _Search, qn: np.ndarray, point: np.ndarray) -> np.ndarray:
    """The fingertip coordinates of the tip point nearest ``point`` at joints ``qn``."""
    s.kin.update(qn)
    tc = np.asarray(getattr(s.tip.surface, "centre", np.zeros(3)))
    return s.tip.surface.project(s.kin.chart_pose(s.contact).rotation.T @ (point - s.kin.centre(s.contact)) + tc)



__all__ = ["WEIGHTS", "Placement", "Roll", "candidate_grid", "choose_placement", "friction_margin", "roll_ahead"]
