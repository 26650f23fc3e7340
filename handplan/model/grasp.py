r"""The initial grasp from contacts: inverse kinematics on Pinocchio.

A grasp is given as one object surface point per fingertip, ``u_i`` (the object chart's coordinates).
With the object at pose ``(R_o, p_o)``, the contact point is :math:`p_i = p_o + R_o c(u_i)` and the
object's outward normal :math:`n_i = R_o\,n(u_i)`. Fingertip ``i`` touches the object there when its
surface point whose outward normal is :math:`m_i = -n_i` lies at :math:`p_i`:

.. math:: e_i(q) = p_{c,i}(q) + R_{c,i}(q)\, x_i\big(R_{c,i}(q)^T m_i\big) - p_i = 0,

where :math:`(R_{c,i}, p_{c,i})` is the fingertip chart's pose and :math:`x_i(m)` the point of the tip
surface with outward normal ``m`` (a sphere of radius ``r`` centred at ``c``: :math:`c + r m`, so
:math:`e_i` is the tip sphere centre minus :math:`p_i + r n_i`; a half-ellipsoid with semi-axes ``A``:
:math:`c + A^2 m/|A m|`). The Jacobian of :math:`e_i` is exact: Pinocchio's Jacobian of the tip's
material point at the contact plus, for an ellipsoid, the motion of the support point as the tip turns.

Solved in two stages, with scipy's bounded ``least_squares`` (the joints stay inside their limits):

1. a compromise between reaching (:math:`e_i`), an *orientation preference*: the tip's distal
   direction :math:`d_i(q)` against the object's normal, residual ``w_o (d_i - m_i)``, so the contact
   lands on the front of the fingertip's hemisphere and not on its rim, and a small pull ``w_r`` to the
   initial guess (a unique, repeatable answer);
2. reaching alone (:math:`e_i = 0`), from stage 1's joints, then Gauss-Newton polishing (minimum-norm
   steps on the joints that are off their limits) to machine precision.

Fingertips whose kinematic chains share no joint are solved separately, each from several starting
joints (the given guess, the middle of the limits, then a few fixed pseudo-random ones) until one
reaches its contacts; a guess that already reaches them (after polishing) is kept as it is. An unreachable
grasp raises :class:`handplan.exceptions.GraspError` naming the
finger and the distance left; so does a contact that lands outside the fingertip's chart (its back).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Literal, NamedTuple, cast, overload

import numpy as np
from numpy.typing import ArrayLike

from handplan.exceptions import GraspError, HandplanError, ModelError, ParameterError
from handplan.geometry.surfaces import Ellipsoid, Surface

if TYPE_CHECKING:
    from handplan.model.hand import Fingertip, HandModel
    from handplan.model.objects import ObjectModel

#: A residual and its Jacobian.
_Residual = tuple[np.ndarray, np.ndarray]
#: A search's best answer: ``((a tip off its chart, largest distance), x, distances [m], that tip or None)``.
_Best = tuple[tuple[bool, float], np.ndarray, list[float], "int | None"]


class ContactTarget(NamedTuple):
    """A requested contact on the object (palm frame).

    Attributes:
        u: Object surface coordinates (2,).
        point: Contact point [m] (3,).
        normal: The object's outward unit normal (3,).
    """

    u: np.ndarray
    point: np.ndarray
    normal: np.ndarray


class GraspSolution(NamedTuple):
    """The joints of a grasp and how well they reach it.

    Attributes:
        q: Joint positions [rad] (n,).
        distance: Per fingertip, the distance between its surface point of normal ``-n_i`` and the
            requested contact point [m] (k,).
        tilt: Per fingertip, the angle between its distal direction and ``-n_i`` [rad] (k,).
        u_finger: Per fingertip, the tip surface coordinates of the contact (k, 2).
        starts: Number of starting joints tried (0 when the guess already grasps: it is kept).
    """

    q: np.ndarray
    distance: np.ndarray
    tilt: np.ndarray
    u_finger: np.ndarray
    starts: int


def contact_targets(obj: ObjectModel | Surface, rotation: ArrayLike, position: ArrayLike,
                    contacts: Sequence[ArrayLike]) -> list[ContactTarget]:
    """The palm-frame contact points and normals of object surface coordinates ``contacts``.

    Args:
        obj: :class:`handplan.model.objects.ObjectModel` (or a bare surface).
        rotation, position: The object's pose (palm frame).
        contacts: ``[[u1, u2], ...]``.

    Raises:
        ParameterError: For coordinates that are not pairs of numbers or lie outside the object's chart
            (``contact_targets(contacts[i])``).
    """
    surface = cast(Surface, getattr(obj, "surface", obj))
    R, p = np.asarray(rotation, dtype=float), np.asarray(position, dtype=float)
    out = []
    for i, given in enumerate(contacts):
        try:
            u = np.asarray(given, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"must be 2 numbers (object surface coordinates), got {given!r}", "contacts",
                                 "contact_targets", given, key=i) from None
        if u.shape != (2,) or not np.all(np.isfinite(u)):
            raise ParameterError(f"must be 2 finite numbers (object surface coordinates), got {u.tolist()}",
                                 "contacts", "contact_targets", u.tolist(), key=i)
        why = surface.domain_violation(u)
        if why is not None:
            raise ParameterError(f"{surface.name}: {why}", "contacts", "contact_targets", u.tolist(), key=i)
        try:
            g = surface.at(u, contact=i)
        except HandplanError as err:
            raise ParameterError(str(err), "contacts", "contact_targets", u.tolist(), key=i) from None
        out.append(ContactTarget(u, p + R @ g.point, R @ g.frame[:, 2]))
    return out


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _tip_axes(tip: Fingertip) -> tuple[np.ndarray, np.ndarray]:
    s = tip.surface
    if not isinstance(s, Ellipsoid):
        raise ModelError(f"fingertip '{tip.name}': inverse kinematics needs a sphere or ellipsoid tip, "
                         f"not a {s.name} surface; give the joints instead (the planner's q0)")
    return np.asarray(s.axes, dtype=float), np.asarray(s.centre, dtype=float)


def _support(axes: np.ndarray, centre: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Point of the ellipsoid (chart frame) with outward normal ``m`` and its derivative d x / d m."""
    A2 = axes**2
    Am = axes * m
    nrm = math.sqrt(Am @ Am)
    x = centre + A2 * m / nrm
    D = np.diag(A2) / nrm - np.outer(A2 * m, A2 * m) / nrm**3
    return x, D


class _Finger:
    """Residuals of one fingertip."""

    def __init__(self, hand: HandModel, i: int, target: ContactTarget) -> None:
        self.hand, self.i, self.t = hand, i, target
        self.tip = hand.fingertips[i]
        self.axes, self.centre = _tip_axes(self.tip)
        self.m = -target.normal

    @overload
    def reach(self, with_jac: Literal[True] = ...) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...
    @overload
    def reach(self, with_jac: Literal[False]) -> tuple[np.ndarray, None, np.ndarray, None]: ...

    def reach(self, with_jac: bool = True) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray | None]:
        """``e_i``, its Jacobian (3, n), the distal direction and its Jacobian (3, n)."""
        R, pc = self.hand.chart_pose(self.i)
        mc = R.T @ self.m
        x, D = _support(self.axes, self.centre, mc)
        e = pc + R @ x - self.t.point
        d = -R[:, 1]
        if not with_jac:
            return e, None, d, None
        J = self.hand.point_jacobian(self.i, x)
        Jw = J[3:]
        Je = J[:3] + R @ D @ R.T @ _skew(self.m) @ Jw
        Jd = -_skew(d) @ Jw
        return e, Je, d, Jd


def _chain_joints(hand: HandModel, i: int) -> np.ndarray:
    """Joint-space indices that move fingertip ``i`` (its kinematic chain)."""
    model = hand.model
    jid = hand._joint_ids[i]
    idx = []
    for j in model.supports[jid]:
        if j == 0:
            continue
        jm = model.joints[j]
        idx += list(range(jm.idx_q, jm.idx_q + jm.nq))
    return np.array(sorted(set(idx)), dtype=int)


def _groups(hand: HandModel, k: int) -> list[tuple[list[int], np.ndarray]]:
    """Fingertips grouped by shared joints, with the union of their joints."""
    chains = [set(_chain_joints(hand, i).tolist()) for i in range(k)]
    groups: list[tuple[list[int], set[int]]] = []
    for i in range(k):
        merged = [g for g in groups if g[1] & chains[i]]
        tips, joints = [i], set(chains[i])
        for g in merged:
            tips += g[0]
            joints |= g[1]
            groups.remove(g)
        groups.append((sorted(tips), joints))
    return [(tips, np.array(sorted(joints), dtype=int)) for tips, joints in groups]


def solve_grasp(hand: HandModel, obj: ObjectModel | Surface, rotation: ArrayLike, position: ArrayLike,
                contacts: Sequence[ArrayLike], q_guess: ArrayLike | None = None, lower: ArrayLike | None = None,
                upper: ArrayLike | None = None,
                tolerance: float = 1e-9, orientation_weight: float = 0.02, regularisation: float = 1e-3,
                starts: int = 8) -> GraspSolution:
    """Joints that put every fingertip on its requested object contact.

    Args:
        hand: :class:`handplan.model.hand.HandModel` (sphere or ellipsoid tips).
        obj: :class:`handplan.model.objects.ObjectModel`.
        rotation, position: Object pose in the palm frame.
        contacts: Object surface coordinates, one ``[u1, u2]`` per fingertip, in fingertip order.
        q_guess: Starting joints [rad] (default: the middle of the limits); joints outside the
            fingertips' chains keep this value.
        lower, upper: Joint limits [rad] (default: the URDF's).
        tolerance: Largest distance left at any fingertip [m].
        orientation_weight: ``w_o`` [m], weight of the orientation preference in stage 1.
        regularisation: ``w_r`` [m/rad], pull to the starting joints in stage 1.
        starts: Largest number of starting joints tried per group of fingertips.

    Returns:
        The :class:`GraspSolution`.

    Raises:
        ParameterError: A tolerance that is not positive, a wrong number of contacts, coordinates outside
            the object's chart (:func:`contact_targets`), a guess that is not the hand's joint vector.
        GraspError: A fingertip that cannot reach its contact within the joint limits (the finger and
            the distance left are named), or whose contact falls outside the fingertip's chart.
    """
    k = len(hand.fingertips)
    if not tolerance > 0:
        raise ParameterError(f"must be positive [m], got {tolerance}", "tolerance", "solve_grasp", tolerance)
    if len(contacts) != k:
        raise ParameterError(f"needs one [u1, u2] per fingertip ({k}: "
                             f"{', '.join(t.name for t in hand.fingertips)}), got {len(contacts)}", "contacts",
                             "solve_grasp", list(contacts))
    targets = contact_targets(obj, rotation, position, contacts)
    low = np.asarray(hand.lower if lower is None else lower, dtype=float)
    up = np.asarray(hand.upper if upper is None else upper, dtype=float)
    lo = np.where(np.isfinite(low), low, -math.pi)
    hi = np.where(np.isfinite(up), up, math.pi)
    mid = 0.5 * (lo + hi)
    given = q_guess is not None
    guess = mid.copy() if q_guess is None else hand.joints(q_guess, "q_guess", "solve_grasp").copy()
    fingers = [_Finger(hand, i, t) for i, t in enumerate(targets)]
    q = np.clip(guess, low, up)
    search = _GroupSearch(hand, fingers, targets, guess, mid, lo, hi, low, up, given, tolerance,
                          orientation_weight, regularisation, starts)
    total = 0
    for tips, idx in _groups(hand, k):
        q, tried = search.solve(tips, idx, q)
        total += tried

    hand.update(q)
    dist, tilt, uf = np.empty(k), np.empty(k), np.empty((k, 2))
    for i, f in enumerate(fingers):
        e, _, d, _ = f.reach(with_jac=False)
        dist[i] = np.linalg.norm(e)
        tilt[i] = math.acos(max(-1.0, min(1.0, float(d @ f.m))))
        uf[i] = _tip_u(hand, f)
    return GraspSolution(q, dist, tilt, uf, total)


def _memo(cache: dict, f: Callable[..., _Residual], *args: Any
          ) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray]]:
    """``(fun, jac)`` of ``f(x, *args) = (residual, Jacobian)``, each evaluated once per ``x`` (``cache``
    holds the last)."""
    def fun(x: np.ndarray) -> np.ndarray:
        key = (f, x.tobytes())
        if key not in cache:
            cache.clear()
            cache[key] = f(x, *args)
        return cache[key][0]

    def jac(x: np.ndarray) -> np.ndarray:
        key = (f, x.tobytes())
        if key not in cache:
            cache.clear()
            cache[key] = f(x, *args)
        return cache[key][1]
    return fun, jac


class _GroupSearch:
    """The joints of one group of fingertips that share joints (:func:`solve_grasp`'s arguments): stage 1
    reaches with an orientation preference and a pull to the start, stage 2 reaches only, then a polish;
    from the guess, the middle of the limits and random starts (one generator across the groups)."""

    def __init__(self, hand: HandModel, fingers: list[_Finger], targets: list[ContactTarget], q_guess: np.ndarray,
                 mid: np.ndarray, lo: np.ndarray, hi: np.ndarray, lower: np.ndarray, upper: np.ndarray, given: bool,
                 tolerance: float, orientation_weight: float, regularisation: float, starts: int) -> None:
        self.hand, self.fingers, self.targets = hand, fingers, targets
        self.q_guess, self.mid, self.lo, self.hi, self.lower, self.upper = q_guess, mid, lo, hi, lower, upper
        self.given, self.tolerance, self.starts = given, tolerance, starts
        self.orientation_weight, self.regularisation = orientation_weight, regularisation
        self.rng = np.random.default_rng(12345)

    def solve(self, tips: list[int], idx: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, int]:
        """The joints ``q`` with this group's set, and the number of starting joints tried."""
        lower, upper = self.lower, self.upper
        fixed = idx[~(upper[idx] > lower[idx])]  # a joint whose limits coincide stays there
        q[fixed] = lower[fixed]
        idx = idx[upper[idx] > lower[idx]]
        lo_g, hi_g = lower[idx], upper[idx]
        span = hi_g - lo_g
        eps = np.minimum(1e-9 * np.maximum(span, 1.0), 0.25 * span)
        inner = (lo_g + eps, hi_g - eps)
        full, stage1, stage2 = self._stages(tips, idx, q)
        seeds = self._seeds(idx, inner)  # drawn also when no search follows (the generator goes on)
        best = self._kept(tips, idx, q, full, stage2, lo_g, hi_g)
        tried = 0
        if best is None:
            best, tried = self._search(tips, seeds, full, stage1, stage2, lo_g, hi_g, inner)
        (_, x, dist, bad) = best
        q = full(x)
        self._check(tips, q, dist, bad, tried)
        return q, tried

    def _stages(self, tips: list[int], idx: np.ndarray, q: np.ndarray
                ) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray, np.ndarray], _Residual],
                           Callable[[np.ndarray], _Residual]]:
        """``full(x)`` (the joints with the group's set to ``x``) and the two stages' residuals."""
        hand, fingers = self.hand, self.fingers
        orientation_weight, regularisation = self.orientation_weight, self.regularisation

        def full(x: np.ndarray, base: np.ndarray = q) -> np.ndarray:
            qq = base.copy()
            qq[idx] = x
            return qq

        def stage1(x: np.ndarray, x0: np.ndarray) -> _Residual:
            hand.update(full(x))
            res, jac = [], []
            for i in tips:
                e, Je, d, Jd = fingers[i].reach()
                res += [e, orientation_weight * (d - fingers[i].m)]
                jac += [Je[:, idx], orientation_weight * Jd[:, idx]]
            res.append(regularisation * (x - x0))
            jac.append(regularisation * np.eye(len(idx)))
            return np.concatenate(res), np.vstack(jac)

        def stage2(x: np.ndarray) -> _Residual:
            hand.update(full(x))
            res, jac = [], []
            for i in tips:
                e, Je, _, _ = fingers[i].reach()
                res.append(e)
                jac.append(Je[:, idx])
            return np.concatenate(res), np.vstack(jac)
        return full, stage1, stage2

    def _kept(self, tips: list[int], idx: np.ndarray, q: np.ndarray, full: Callable[[np.ndarray], np.ndarray],
              stage2: Callable[[np.ndarray], _Residual], lo_g: np.ndarray, hi_g: np.ndarray) -> _Best | None:
        """The answer without a search: a group that no joint moves, or a guess that already grasps (to
        1 um), polished; else ``None``."""
        hand, fingers, tolerance = self.hand, self.fingers, self.tolerance
        best: _Best | None = None
        if len(idx) == 0:  # nothing moves these fingertips: they are where they are
            hand.update(q)
            dist = [float(np.linalg.norm(fingers[i].reach(with_jac=False)[0])) for i in tips]
            bad = next((i for i in tips if _tip_domain(hand, fingers[i]) is not None), None)
            best = ((bad is not None, max(dist)), idx.astype(float), dist, bad)
        elif self.given:  # a guess that already grasps (to 1 um) is kept, polished
            x = np.clip(self.q_guess[idx], lo_g, hi_g)
            if max(np.linalg.norm(r) for r in np.split(stage2(x)[0], len(tips))) <= max(tolerance, 1e-6):
                x = _polish(stage2, x, lo_g, hi_g)
                hand.update(full(x))
                dist = [float(np.linalg.norm(fingers[i].reach(with_jac=False)[0])) for i in tips]
                if max(dist) <= tolerance and all(_tip_domain(hand, fingers[i]) is None for i in tips):
                    best = ((False, max(dist)), x, dist, None)
        return best

    def _seeds(self, idx: np.ndarray, inner: tuple[np.ndarray, np.ndarray]) -> list[np.ndarray]:
        """The starting joints: the guess, the middle of the limits, random ones."""
        inner_lo, inner_hi = inner
        seeds = [np.clip(self.q_guess[idx], inner_lo, inner_hi), np.clip(self.mid[idx], inner_lo, inner_hi)]
        slo, shi = np.maximum(inner_lo, self.lo[idx]), np.minimum(inner_hi, self.hi[idx])  # finite, for sampling
        while len(seeds) < max(self.starts, 2):
            seeds.append(slo + self.rng.uniform(0.1, 0.9, len(idx)) * (shi - slo))
        return seeds

    def _search(self, tips: list[int], seeds: list[np.ndarray], full: Callable[[np.ndarray], np.ndarray],
                stage1: Callable[[np.ndarray, np.ndarray], _Residual], stage2: Callable[[np.ndarray], _Residual],
                lo_g: np.ndarray, hi_g: np.ndarray, inner: tuple[np.ndarray, np.ndarray]) -> tuple[_Best, int]:
        """The best of the starts (stage 1, stage 2, polish): ``(score, x, distances, bad tip)`` and the
        number tried."""
        from scipy.optimize import least_squares

        hand, fingers, starts = self.hand, self.fingers, self.starts
        inner_lo, inner_hi = inner
        cache: dict = {}
        best: _Best | None = None
        tried = 0
        for x0 in seeds[:max(starts, 1)]:
            tried += 1
            f1, j1 = _memo(cache, stage1, x0)
            r1 = least_squares(f1, x0, jac=j1, bounds=(lo_g, hi_g), method="trf", xtol=1e-12, ftol=1e-12,
                               gtol=1e-12, max_nfev=200)
            x1 = np.clip(r1.x, inner_lo, inner_hi)
            f2, j2 = _memo(cache, lambda x: stage2(x))
            r2 = least_squares(f2, x1, jac=j2, bounds=(lo_g, hi_g), method="trf", xtol=1e-15, ftol=1e-15,
                               gtol=1e-15, max_nfev=100)
            x = _polish(stage2, r2.x, lo_g, hi_g)
            hand.update(full(x))
            dist, bad = [], None
            for i in tips:
                e, _, d, _ = fingers[i].reach(with_jac=False)
                dist.append(float(np.linalg.norm(e)))
                if bad is None and _tip_domain(hand, fingers[i]) is not None:
                    bad = i
            score = (bad is not None, max(dist), )
            if best is None or score < best[0]:
                best = (score, x, dist, bad)
            if bad is None and max(dist) <= self.tolerance:
                break
        if not (best is not None):  # seeds holds at least two starts (an invariant, for the type)
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(seeds holds at least two starts (an invariant, for the type))")
        return best, tried

    def _check(self, tips: list[int], q: np.ndarray, dist: list[float], bad: int | None, tried: int) -> None:
        """:class:`GraspError` for a fingertip left too far, or touching outside its tip surface."""
        hand, targets, tolerance = self.hand, self.targets, self.tolerance
        worst = int(np.argmax(dist))
        if dist[worst] > tolerance:
            i = tips[worst]
            name = hand.fingertips[i].name
            raise GraspError(
                f"fingertip {i} ({name}) cannot reach its contact {targets[i].u.tolist()} within the joint limits: "
                f"{dist[worst]:.3g} m left (tolerance {tolerance:g} m) after {tried} starting joints; move the "
                "contact or the object", contact=i, finger=name, distance=dist[worst],
                value=list(map(float, targets[i].u)))
        if bad is not None:
            hand.update(q)
            name = hand.fingertips[bad].name
            raise GraspError(f"fingertip {bad} ({name}) reaches its contact {targets[bad].u.tolist()} only with "
                             f"{_tip_domain(hand, self.fingers[bad])}: the object would touch the finger outside "
                             "its tip surface; move the contact", contact=bad, finger=name, distance=0.0,
                             value=list(map(float, targets[bad].u)))


def _polish(fun: Callable[[np.ndarray], _Residual], x: np.ndarray, lo: np.ndarray, hi: np.ndarray,
            iterations: int = 8) -> np.ndarray:
    """Gauss-Newton on the reaching residual, minimum-norm steps on the joints off their limits."""
    x = np.clip(np.asarray(x, dtype=float), lo, hi)
    r, J = fun(x)
    for _ in range(iterations):
        if np.max(np.abs(r)) < 1e-15:
            break
        free = np.ones(len(x), dtype=bool)
        for _inner in range(len(x) + 1):
            step = np.zeros(len(x))
            if free.any():
                step[free] = np.linalg.lstsq(J[:, free], -r, rcond=None)[0]
            xn = x + step
            out = (xn < lo) | (xn > hi)
            if not out.any():
                break
            free &= ~out
        xn = np.clip(x + step, lo, hi)
        rn, Jn = fun(xn)
        if np.linalg.norm(rn) >= np.linalg.norm(r):
            break
        x, r, J = xn, rn, Jn
    return x


def _tip_u(hand: HandModel, f: _Finger) -> np.ndarray:
    R, _ = hand.chart_pose(f.i)
    x, _ = _support(f.axes, f.centre, R.T @ f.m)
    return f.tip.surface.project(x)


def _tip_domain(hand: HandModel, f: _Finger, margin: float = 1e-3) -> str | None:
    """Why the contact lies outside the fingertip's chart (``None`` when inside, ``margin`` away from
    its bounds)."""
    s = f.tip.surface
    u = _tip_u(hand, f)
    for j in range(2):
        a, b = s.bounds[j]
        name = s.coordinate_names[j]
        if u[j] < a + margin:
            return f"{name} = {u[j]:.4g} on the tip (its chart needs {name} > {a:.4g})"
        if u[j] > b - margin:
            return f"{name} = {u[j]:.4g} on the tip (its chart needs {name} < {b:.4g})"
    return None


__all__ = ["ContactTarget", "GraspSolution", "contact_targets", "solve_grasp"]
