r"""Limits of the step QP (paper eqs. 28-31).

A limit either bounds the joint velocities directly (:meth:`Limit.qdot_bounds`, merged into the QP's
box constraints) or returns rows ``(C, l, u)`` over the physical vector ``y`` of :mod:`handplan.step.state`
(:meth:`Limit.constraint`). Each belongs to a ``group`` used to diagnose infeasible steps.
"""

from __future__ import annotations

from abc import ABC
from collections.abc import Sequence
from typing import overload

import numpy as np
from numpy.typing import ArrayLike

from handplan.step.backends import INF
from handplan.step.state import StepState


class Limit(ABC):  # noqa: B024 - a base with two optional hooks, neither abstract on its own
    """A limit: override :meth:`qdot_bounds` or :meth:`constraint` (or both)."""

    #: Constraint group, for diagnosis ("joint limits", "velocity limits", ...).
    group = "limits"

    def qdot_bounds(self, state: StepState) -> tuple[np.ndarray, np.ndarray] | None:
        """``(lower, upper)`` on :math:`\\dot q` [rad/s], or ``None``."""
        return None

    def constraint(self, state: StepState) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """``(C, l, u)`` with ``l <= C y <= u``, or ``None``."""
        return None


class JointPositionLimit(Limit):
    r"""Joint positions reached over the step stay within limits (eq. 28):
    :math:`(q_{min} - q)/\Delta t \le \dot q \le (q_{max} - q)/\Delta t`.

    Args:
        lower, upper: Joint limits [rad] (n,).
    """

    group = "joint limits"

    def __init__(self, lower: ArrayLike, upper: ArrayLike) -> None:
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)

    def qdot_bounds(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        return (self.lower - state.q) / state.dt, (self.upper - state.q) / state.dt


class JointVelocityLimit(Limit):
    r""":math:`|\dot q| \le \dot q_{max}` (eq. 29).

    Args:
        limit: [rad/s], scalar or (n,).
    """

    group = "velocity limits"

    def __init__(self, limit: ArrayLike) -> None:
        self.limit = np.asarray(limit, dtype=float)

    def qdot_bounds(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        if self.limit.ndim == 0:
            return np.full(state.q.shape, -self.limit), np.full(state.q.shape, self.limit)
        v = np.broadcast_to(self.limit, state.q.shape)
        return -v, v.copy()


class JointAccelerationLimit(Limit):
    r""":math:`|\dot q - \dot q_{prev}| \le \ddot q_{max}\Delta t` (eq. 30), against the previous step
    (the hand starts at rest).

    Args:
        limit: [rad/s^2], scalar or (n,).
    """

    group = "acceleration limits"

    def __init__(self, limit: ArrayLike) -> None:
        self.limit = np.asarray(limit, dtype=float)

    def qdot_bounds(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        if self.limit.ndim == 0:
            d = self.limit * state.dt  # broadcast by the differences below
            return state.qdot_prev - d, state.qdot_prev + d
        d = np.broadcast_to(self.limit, state.q.shape) * state.dt
        return state.qdot_prev - d, state.qdot_prev + d


class NormalForceLimit(Limit):
    r""":math:`F_{min} \le F_{n,i} \le F_{max}` for every contact (eq. 31) [N]. A positive ``minimum``
    models a minimum grip."""

    group = "force bounds"

    def __init__(self, minimum: float = 0.0, maximum: float = 20.0) -> None:
        self.minimum = float(minimum)
        self.maximum = float(maximum)

    def constraint(self, state: StepState) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        C = np.zeros((state.k, state.ny))
        for i in range(state.k):
            C[i, state.normal_force_index(i)] = 1.0
        return C, np.full(state.k, self.minimum), np.full(state.k, self.maximum)


def pyramid_facet_normals(mu: float, facets: int) -> np.ndarray:
    r"""Unit inward facet normals of the inscribed friction pyramid, rows ``n_j`` (facets, 3).

    The pyramid's edges are :math:`g_j = (\mu\cos\theta_j, \mu\sin\theta_j, 1)`, :math:`\theta_j = 2\pi
    j/N` (on the true cone, eq. 26; :func:`handplan.step.joint_qp.pyramid_edges`), and facet ``j`` spans
    :math:`g_j, g_{j+1}`: :math:`n_j = g_j\times g_{j+1}/|g_j\times g_{j+1}|`, so that a force
    :math:`F = (F_x, F_y, F_n)` is in the pyramid iff :math:`n_j^T F \ge 0` for every ``j``, and
    :math:`n_j^T F` is its distance [N] from facet ``j``'s plane. In closed form, with the facet's middle
    angle :math:`\phi_j = \theta_j + \pi/N` and :math:`c = \cos(\pi/N)`:
    :math:`n_j = (-\cos\phi_j, -\sin\phi_j, \mu c)/\sqrt{1 + \mu^2c^2}`.

    Args:
        mu: Friction coefficient (> 0).
        facets: Number of facets ``N`` (>= 3).
    """
    th = 2 * np.pi * np.arange(facets) / facets
    G = np.vstack((mu * np.cos(th), mu * np.sin(th), np.ones(facets)))
    Nn = np.cross(G.T, np.roll(G, -1, axis=1).T)
    return Nn / np.linalg.norm(Nn, axis=1)[:, None]


class GripMarginLimit(Limit):
    r"""A grip margin: every contact's force at least ``margin`` [N] inside its friction pyramid,

    .. math:: n_j^T F_i \ge m \qquad \text{for every contact } i \text{ and facet } j,

    with :math:`n_j` the unit inward facet normals of the inscribed pyramid (:func:`pyramid_facet_normals`;
    the pyramid of eq. 26 shrunk by ``m``: the set is the pyramid moved along its axis by
    :math:`m/\sin\beta`, :math:`\sin\beta = \mu c/\sqrt{1+\mu^2c^2}`, :math:`c = \cos(\pi/N)`). It keeps
    each force a distance ``m`` from the edge of the friction set a rolling contact may use, and with it a
    normal force of at least :math:`m/\sin\beta` (2.38 m at :math:`\mu = 0.5`, ``N = 8``): a grasp that a
    small tangential disturbance does not make slip nor a small normal one unload.

    This is eq. (G) of ``docs/method.md``. The rows are the same for every contact mode: a sliding
    contact's force lies on the cone's edge (margin 0, eq. 23) and an unloaded one is zero, so with
    ``m > 0`` every contact must roll and carry load; sliding and unloaded assignments are infeasible
    (``docs/method.md``, "Grip margin and grip figures").

    Args:
        margin: ``m`` [N] (>= 0; 0 adds no rows).
        facets: ``N``, the facets of the pyramid the margin is measured from; pass the step QP's
            (``StepQP(facets)``, as the scenario does), so that (G) is measured from the pyramid the
            rolling forces are kept in.

    Raises:
        ParameterError: For a negative or non-finite margin, a facet count below 3, or (from
            :meth:`constraint`) a positive margin without friction (``mu = 0``: the cone is a ray, no
            force is inside it): ``GripMarginLimit(margin)``, ``GripMarginLimit(facets)``.
    """

    group = "grip margin"

    def __init__(self, margin: float, facets: int = 8) -> None:
        from handplan.exceptions import ParameterError

        margin = float(margin)
        if not (np.isfinite(margin) and margin >= 0):
            raise ParameterError(f"must be a finite number >= 0 [N], got {margin}", "margin", "GripMarginLimit",
                                 margin)
        if int(facets) != facets or facets < 3:
            raise ParameterError(f"must be an integer >= 3, got {facets}", "facets", "GripMarginLimit", facets)
        self.margin = margin
        self.facets = int(facets)
        self._normals: dict = {}

    def normals(self, mu: float) -> np.ndarray:
        """:func:`pyramid_facet_normals` of ``mu`` (cached)."""
        out = self._normals.get(mu)
        if out is None:
            out = self._normals[mu] = pyramid_facet_normals(mu, self.facets)
        return out

    def constraint(self, state: StepState) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        if self.margin == 0:
            return None
        if not state.mu > 0:
            from handplan.exceptions import ParameterError

            raise ParameterError(f"a grip margin of {self.margin:g} N needs friction (mu > 0): without it the "
                                 "friction cone is the normal's ray and no force is inside it", "margin",
                                 "GripMarginLimit", self.margin)
        Nn = self.normals(state.mu)
        N, k = Nn.shape[0], state.k
        C = np.zeros((k * N, state.ny))
        f0 = state.force_slice.start
        for i in range(k):
            C[i * N:(i + 1) * N, f0 + 3 * i:f0 + 3 * i + 3] = Nn
        return C, np.full(k * N, self.margin), np.full(k * N, INF)


class BoundGroups(Sequence):
    """Each joint's list of the groups of the limits that tighten its velocity bounds (``Prepared.qdot_groups``):
    a limit tightens joint ``j`` when its bound is above (below) the bounds of the limits before it. Worked
    out when first read: the step itself never reads them (the diagnosis may).

    Args:
        n: Number of joints.
        bounds: ``(group, lower, upper)`` of each limit that bounds the joint velocities, in order [rad/s].
    """

    __slots__ = ("_n", "_bounds", "_groups")

    def __init__(self, n: int, bounds: list) -> None:
        self._n = n
        self._bounds = bounds
        self._groups: list | None = None

    def _lists(self) -> list:
        if self._groups is None:
            n = self._n
            lo, hi = np.full(n, -INF), np.full(n, INF)
            groups: list = [[] for _ in range(n)]
            for group, bl, bu in self._bounds:
                for j, tighter in enumerate(((bl > lo) | (bu < hi)).tolist()):
                    if tighter:
                        groups[j].append(group)
                lo, hi = np.maximum(lo, bl), np.minimum(hi, bu)
            self._groups = groups
        return self._groups

    @overload
    def __getitem__(self, j: int) -> list[str]: ...
    @overload
    def __getitem__(self, j: slice) -> list[list[str]]: ...

    def __getitem__(self, j: int | slice) -> list[str] | list[list[str]]:
        return self._lists()[j]

    def __len__(self) -> int:
        return self._n

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sequence) and list(self) == list(other)

    def __repr__(self) -> str:
        return repr(self._lists())


def broadcast_joints(v: ArrayLike, n: int) -> np.ndarray:
    """``v`` as ``n`` floats, one a joint (a scalar broadcast; a view when it already is)."""
    a = np.asarray(v, dtype=float)
    return a if a.shape == (n,) else np.broadcast_to(a, (n,))
