r"""The step state: everything a step's QP pieces are computed from, frozen.

The step QP works on a vector of *physical* quantities

.. math:: y = (\dot q,\ F_1, \dots, F_k,\ v_{t,1}, \dots, v_{t,k},\ \omega_{z,1}, \dots, \omega_{z,k})

(joint velocities [rad/s]; contact forces ``(Fx, Fy, Fn)`` in the object's contact frame [N]; slip
``(vx, vy)`` [m/s]; spin ``wz`` [rad/s]). Objective terms return ``(H, g)`` and limits ``(C, l, u)`` in
this space; :mod:`handplan.step.joint_qp` maps them onto each mode assignment's decision variables.

At contact ``i`` the relative velocity of the object w.r.t. the fingertip (paper eq. 10, in the
object's contact frame :math:`L_o`) is affine in :math:`\dot q`:

.. math:: v_i = a_i - B_i\dot q, \qquad \omega_i = c_i - D_i\dot q,

with :math:`a_i = L_o^T(v_o + \omega_o\times(p_i - p_o))`, :math:`B_i = L_o^T J_{v,i}`,
:math:`c_i = L_o^T\omega_o`, :math:`D_i = L_o^T J_{\omega,i}` (``J`` from Pinocchio).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StepState:
    """State of one planning step.

    Attributes:
        step: Step index.
        t: Time at the start of the step [s].
        dt: Step duration [s].
        q: Joint positions [rad] (n,).
        qdot_prev: Joint velocities of the previous step [rad/s] (n,) (zero before the first step).
        a, B: Relative translational velocity ``v_i = a_i - B_i qdot`` [m/s]: (k, 3), (k, 3, n).
        c, D: Relative angular velocity ``w_i = c_i - D_i qdot`` [rad/s]: (k, 3), (k, 3, n).
        frames: Object contact frames ``L_o`` in the palm frame (k, 3, 3).
        points: Contact points, palm frame [m] (k, 3).
        gap: Signed gaps [m] (k,).
        wrench_map: ``W_i`` (k, 6, 3): the force and moment about the centre of mass (palm frame) of a
            local contact force ``(Fx, Fy, Fn)``.
        wrench: The wrench the contact forces must produce [N, N m] (6,) (paper eqs. 15-17 with inertia).
        mu: Friction coefficient.
    """

    step: int
    t: float
    dt: float
    q: np.ndarray
    qdot_prev: np.ndarray
    a: np.ndarray
    B: np.ndarray
    c: np.ndarray
    D: np.ndarray
    frames: np.ndarray
    points: np.ndarray
    gap: np.ndarray
    wrench_map: np.ndarray
    wrench: np.ndarray
    mu: float

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.q.shape[0]

    @property
    def k(self) -> int:
        """Number of contacts."""
        return self.gap.shape[0]

    @property
    def ny(self) -> int:
        """Size of the physical vector ``y``."""
        return self.n + 6 * self.k

    @property
    def qdot_slice(self) -> slice:
        return slice(0, self.n)

    @property
    def force_slice(self) -> slice:
        """All forces, ``(Fx, Fy, Fn)`` per contact."""
        return slice(self.n, self.n + 3 * self.k)

    @property
    def slip_slice(self) -> slice:
        """All slips, ``(vx, vy)`` per contact."""
        return slice(self.n + 3 * self.k, self.n + 5 * self.k)

    @property
    def spin_slice(self) -> slice:
        """All spins ``wz``."""
        return slice(self.n + 5 * self.k, self.n + 6 * self.k)

    def normal_force_index(self, i: int) -> int:
        """Index of ``Fn`` of contact ``i`` in ``y``."""
        return self.n + 3 * i + 2
