r"""How the simulated hand executes a plan: the joint references and the force feedforward.

A real hand executes a force plan with joint servos on the planned joint angles :math:`q(t)`, the planned
joint velocities :math:`\dot q(t)` as velocity reference, and the planned contact forces as joint torques:

.. math::  \tau = k_p (q_{ref}(t) - q) + k_d (\dot q_{ref}(t) - \dot q) + \sum_c J_c(q_i)^T F_{c,i}

where :math:`F_{c,i}` is the force fingertip :math:`c` applies on the object in step :math:`i` and
:math:`J_c` the Jacobian of the fingertip's material point at the planned contact (Pinocchio's, through
:meth:`handplan.model.hand.HandModel.point_jacobian`, at the planned configuration: a feedforward, not a
feedback). :math:`q_{ref}` is the plan's states joined linearly (its slope is the plan's
:math:`\dot q`); the forces are constant over a step, as the plan's are. Before the motion the hand
holds :math:`q_0` with the first step's forces; after it, the last state with the last step's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from handplan.exceptions import SurfaceError
from handplan.geometry.surfaces import Sphere, surface_from_params
from handplan.model.hand import Fingertip, HandModel
from handplan.simulation.settings import SimulationError

if TYPE_CHECKING:
    from handplan.results import Result


def plan_hand(meta: dict, urdf: str | Path) -> HandModel:
    """The plan's hand in Pinocchio: its URDF and the fingertips of ``meta.fingertips``."""
    from handplan.model.catalogue import default_package_dirs

    tips = []
    for i, tip in enumerate(meta["fingertips"]):
        surface = tip.get("surface") or {}
        if not surface and tip.get("radius") is not None:  # a file without the tip's surface
            surface = Sphere.hemisphere(float(tip["radius"])).params()
        try:
            s = surface_from_params(surface)
        except SurfaceError:
            raise SimulationError(f"fingertip {i}: a {surface.get('shape')!r} tip has no simulated shape") from None
        rot = np.asarray(tip.get("rotation", np.eye(3).reshape(-1)), dtype=float).reshape(3, 3)
        centre = np.asarray(tip.get("centre", (0.0, 0.0, 0.0)))  # Fingertip makes it floats
        tips.append(Fingertip(tip["link"], s, centre, rot, tip.get("name", "")))
    return HandModel(urdf, tips, default_package_dirs(urdf))


def feedforward_torques(result: Result, hand: HandModel) -> np.ndarray:
    r"""Joint torques :math:`\sum_c J_c(q_i)^T F_{c,i}` of each step [N m], shape (N, n), plan joint order.

    Args:
        result: The plan (:class:`handplan.Result`).
        hand: Its hand (:func:`plan_hand`).
    """
    cols = _plan_columns(hand, result.joint_names)
    out = np.zeros((result.n_steps, result.n_joints))
    for i in range(result.n_steps):
        q = np.array(result.q[i], dtype=float)
        if cols is not None:  # plan order to Pinocchio's
            q = np.empty_like(q)
            q[cols] = result.q[i]
        hand.update(q)
        tau = np.zeros(hand.nq)
        for c in range(result.n_contacts):
            R, p = hand.chart_pose(c)
            p_chart = R.T @ (result.contact_point[i, c] - p)
            J = hand.point_jacobian(c, p_chart)[:3]
            tau += J.T @ result.contact_force[i, c]
        out[i] = tau if cols is None else tau[cols]
    return out


def _plan_columns(hand: HandModel, names: Sequence[str] | None) -> np.ndarray | None:
    """Pinocchio's velocity index of each plan joint (``None`` when the orders agree)."""
    if not names or list(names) == hand.joint_names:
        return None
    cols = []
    for name in names:
        if not hand.model.existJointName(name):
            raise SimulationError(f"the plan's joint '{name}' is not in {hand.urdf_path.name}")
        cols.append(hand.model.joints[hand.model.getJointId(name)].idx_v)
    return np.array(cols)


class Reference:
    """The joint references and feedforward of a plan at any time ``t`` [s] (0 at the motion's start;
    negative during the hold).

    Args:
        result: The plan.
        tau_ff: Feedforward torques of each step (:func:`feedforward_torques`), or ``None`` for none.
    """

    def __init__(self, result: Result, tau_ff: np.ndarray | None) -> None:
        self.q = np.asarray(result.q, dtype=float)
        self.qdot = np.asarray(result.qdot, dtype=float)
        self.dt = result.dt
        self.N = result.n_steps
        self.T = self.N * self.dt
        self.tau = np.zeros_like(self.qdot) if tau_ff is None else tau_ff

    def step(self, t: float) -> int:
        """Index of the plan step under way at ``t`` (0 before the motion, N-1 after it)."""
        return min(max(int(math.floor(t / self.dt + 1e-9)), 0), self.N - 1)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q_ref [rad], qdot_ref [rad/s], tau_ff [N m])`` at ``t``."""
        i = self.step(t)
        if t <= 0.0:
            return self.q[0], np.zeros_like(self.q[0]), self.tau[0]
        if t >= self.T:
            return self.q[-1], np.zeros_like(self.q[0]), self.tau[-1]
        s = (t - i * self.dt) / self.dt
        return (1.0 - s) * self.q[i] + s * self.q[i + 1], self.qdot[i], self.tau[i]
