r"""How firmly a plan holds the object: the grip figures saved with each step (``docs/method.md``, "Grip
margin and grip figures").

For a contact force :math:`F = (F_x, F_y, F_n)` in the object's contact frame (``F_n`` pushing along
:math:`-z_o`, ``docs/method.md``) and friction coefficient :math:`\mu`:

- the **normal force** :math:`F_n` [N]: how hard the fingertip presses; a contact with
  :math:`F_n \approx 0` is lost by the first disturbance that pulls it away;
- the **cone margin** [N], the Euclidean distance from :math:`F` to the boundary of the true friction
  cone :math:`|F_t| \le \mu F_n` (eq. 23's cone, not the planner's pyramid):

  .. math:: d_i = \frac{\mu F_{n,i} - |F_{t,i}|}{\sqrt{1 + \mu^2}},

  positive inside the cone, 0 on its edge (a sliding contact, or an unloaded one), negative outside: the
  smallest change of the contact's force [N] that takes it to the cone's edge, where it slips or unloads.
  Since the planner's inscribed pyramid lies inside the cone, :math:`d_i \ge \min_j n_j^T F_i` (the
  pyramid margin that :class:`handplan.step.limits.GripMarginLimit` bounds): a plan with
  ``limits.grip_margin = m`` has :math:`d_i \ge m` at every contact.

Per step the planner saves ``cone_margin`` (k,), ``min_normal_force`` and ``min_cone_margin`` (the
smallest over the contacts). :func:`grip_from_plan` recomputes them from a saved plan's palm-frame forces
and normals, for files written before they were saved.

Why there is no growth rate of a linearised motion: see ``docs/method.md`` (a rigid grasp of three
rolling contacts on held fingertips cannot move to first order, whatever its forces; a compliant one is
dominated by the contact stiffness, which the plan does not choose; neither tells a plan that drops from
one that holds, which the margins do).
"""

from __future__ import annotations

import math

import numpy as np


def cone_margin_local(force: np.ndarray, mu: float) -> np.ndarray:
    r"""Cone margins :math:`d_i = (\mu F_n - |F_t|)/\sqrt{1+\mu^2}` [N] of local contact forces.

    Args:
        force: ``(..., 3)`` forces ``(Fx, Fy, Fn)`` in the object's contact frames [N].
        mu: Friction coefficient (>= 0).

    Returns:
        ``(...)`` margins [N].
    """
    force = np.asarray(force, dtype=float)
    ft = np.hypot(force[..., 0], force[..., 1])
    return (mu * force[..., 2] - ft) / math.sqrt(1.0 + mu * mu)


def step_figures(force: np.ndarray, mu: float) -> dict:
    """The grip figures of one step from its local forces (k, 3) [N]: ``cone_margin`` (k,),
    ``min_normal_force`` and ``min_cone_margin`` [N] (``inf`` without contacts)."""
    force = np.asarray(force, dtype=float)
    d = cone_margin_local(force, mu)
    return {"cone_margin": d, "min_normal_force": float(np.min(force[:, 2], initial=math.inf)),
            "min_cone_margin": float(np.min(d, initial=math.inf))}


def grip_from_plan(contact_force: np.ndarray, object_normal: np.ndarray, mu: float) -> dict:
    r"""The grip figures of a saved plan, from its palm-frame forces and normals.

    :math:`F_n = -f\cdot n_o` (the force pushes against the outward normal), :math:`|F_t| =
    \sqrt{\max(0, |f|^2 - F_n^2)}`.

    Args:
        contact_force: ``(N, k, 3)`` force of each fingertip on the object, palm frame [N].
        object_normal: ``(N, k, 3)`` (or ``(N + 1, k, 3)``, the last row unused) outward unit normals.
        mu: Friction coefficient.

    Returns:
        ``normal_force`` (N, k), ``cone_margin`` (N, k), ``min_normal_force`` (N,), ``min_cone_margin``
        (N,) [N].
    """
    f = np.asarray(contact_force, dtype=float)
    n = np.asarray(object_normal, dtype=float)[:f.shape[0]]
    fn = -np.einsum("ikj,ikj->ik", f, n)
    ft = np.sqrt(np.maximum(0.0, np.einsum("ikj,ikj->ik", f, f) - fn * fn))
    d = (mu * fn - ft) / math.sqrt(1.0 + mu * mu)
    return {"normal_force": fn, "cone_margin": d, "min_normal_force": np.min(fn, axis=1, initial=math.inf),
            "min_cone_margin": np.min(d, axis=1, initial=math.inf)}


__all__ = ["cone_margin_local", "grip_from_plan", "step_figures"]
