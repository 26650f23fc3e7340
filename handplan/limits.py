r"""Limits of the step QP (paper eqs. 28-31).

A limit either bounds the joint velocities directly (:meth:`Limit.qdot_bounds`, merged into the QP's
box constraints) or returns rows ``(C, l, u)`` over the physical vector ``y`` of :mod:`handplan.state`
(:meth:`Limit.constraint`). Each belongs to a ``group`` used to diagnose infeasible steps.
"""

from __future__ import annotations

from abc import ABC

import numpy as np

from .state import StepState


class Limit(ABC):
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

    def __init__(self, lower, upper):
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)

    def qdot_bounds(self, state):
        return (self.lower - state.q) / state.dt, (self.upper - state.q) / state.dt


class JointVelocityLimit(Limit):
    r""":math:`|\dot q| \le \dot q_{max}` (eq. 29).

    Args:
        limit: [rad/s], scalar or (n,).
    """

    group = "velocity limits"

    def __init__(self, limit):
        self.limit = np.asarray(limit, dtype=float)

    def qdot_bounds(self, state):
        v = np.broadcast_to(self.limit, state.q.shape)
        return -v, v.copy()


class JointAccelerationLimit(Limit):
    r""":math:`|\dot q - \dot q_{prev}| \le \ddot q_{max}\Delta t` (eq. 30), against the previous step
    (the hand starts at rest).

    Args:
        limit: [rad/s^2], scalar or (n,).
    """

    group = "acceleration limits"

    def __init__(self, limit):
        self.limit = np.asarray(limit, dtype=float)

    def qdot_bounds(self, state):
        d = np.broadcast_to(self.limit, state.q.shape) * state.dt
        return state.qdot_prev - d, state.qdot_prev + d


class NormalForceLimit(Limit):
    r""":math:`F_{min} \le F_{n,i} \le F_{max}` for every contact (eq. 31) [N]. A positive ``minimum``
    models a minimum grip."""

    group = "force bounds"

    def __init__(self, minimum: float = 0.0, maximum: float = 20.0):
        self.minimum = float(minimum)
        self.maximum = float(maximum)

    def constraint(self, state):
        C = np.zeros((state.k, state.ny))
        for i in range(state.k):
            C[i, state.normal_force_index(i)] = 1.0
        return C, np.full(state.k, self.minimum), np.full(state.k, self.maximum)
