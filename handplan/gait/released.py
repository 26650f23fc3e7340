r"""A released finger during its transfer (finger gaiting): its record, its closest points to the object while
it is away, and its contact at touchdown.

A released fingertip's saved state rows are the closest-point pair of its surface and the object's (the
contact solve of :mod:`handplan.geometry.contact` from the last pair: normals opposite, the separation along
them), with ``gap`` its clearance [m], which must stay positive; at touchdown the contact is solved from the
placement's coordinates and must lie within the planner's ``contact_tolerance``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from handplan.exceptions import HandplanError
from handplan.gait.errors import GaitError
from handplan.gait.schedule import GaitRequest
from handplan.geometry.contact import Contact, ContactGeometry, solve_contact_from
from handplan.step.joint_qp import MODE_NAMES

if TYPE_CHECKING:
    from handplan.gait.placement import Placement
    from handplan.gait.transfer import TransferPath


def free_code() -> int:
    """The saved mode code of a released contact (``"free"`` in :data:`MODE_NAMES`)."""
    return MODE_NAMES.index("free")


@dataclass
class Away:
    """A released contact during its transfer.

    Attributes:
        request: What released it.
        path: Its finger's joint path.
        placement: Where it touches down.
        release_step, touchdown_step: ``s0`` (the first step without it) and ``s1`` (the state index where it
            touches the object again).
        record: Its entry of ``meta.gait`` (updated at touchdown).
        guess: The last closest-point coordinates ``(u_object, u_finger)``.
        min_gap: The smallest clearance saved so far [m].
    """

    request: GaitRequest
    path: TransferPath
    placement: Placement
    release_step: int
    touchdown_step: int
    record: dict
    guess: tuple
    min_gap: float = math.inf


def clearance_state(pl: Any, c: int, a: Away, T1: pin.SE3) -> ContactGeometry:
    """The closest-point pair of released fingertip ``c`` and the object at the new state; its gap must be
    positive (the fingertip outside the object)."""
    tip = pl.hand.fingertips[c]
    R_c, p_c = pl.hand.chart_pose(c)
    try:
        g, _ = solve_contact_from(pl.obj.surface, T1.rotation, T1.translation, tip.surface, R_c, p_c,
                                  guess=a.guess, contact=c, finger=tip.name)
    except HandplanError:
        g = sphere_closest(pl, c, a, T1, R_c, p_c)
    gap = g.contact.gap
    if not (math.isfinite(gap) and gap > 0):
        raise GaitError(f"the moving fingertip touches or enters the object during its transfer (gap {gap:.3g} m)",
                        contact=c, finger=tip.name, reason="clearance")
    a.guess = (g.contact.u_object, g.contact.u_finger)
    a.min_gap = min(a.min_gap, gap)
    return g


def sphere_closest(pl: Any, c: int, a: Away, T1: pin.SE3, R_c: np.ndarray, p_c: np.ndarray) -> ContactGeometry:
    """The closest points when the contact solve cannot give them (the nearest tip point off its chart):
    for a spherical tip, the object's point nearest the tip's centre, the tip's point kept."""
    tip = pl.hand.fingertips[c]
    radius = getattr(tip.surface, "radius", None)
    if radius is None:
        raise GaitError("the closest points of the moving fingertip and the object cannot be found", contact=c,
                        finger=tip.name, reason="clearance")
    centre = p_c + R_c @ np.asarray(getattr(tip.surface, "centre", np.zeros(3)), dtype=float)
    R, p = T1.rotation, T1.translation
    uo = pl.obj.surface.project(R.T @ (centre - p))
    go = pl.obj.surface.at(uo, contact=c)
    gf = tip.surface.at(a.guess[1], contact=c)
    point = p + R @ go.point
    gap = float(np.linalg.norm(centre - point) - radius)
    return ContactGeometry(Contact(np.asarray(uo, dtype=float), np.asarray(a.guess[1], dtype=float), 0.0, gap),
                           go, gf, R @ go.frame, point)


def touchdown(pl: Any, c: int, a: Away, T1: pin.SE3) -> ContactGeometry:
    """The contact of fingertip ``c`` at its touchdown, solved from the placement's coordinates."""
    tip = pl.hand.fingertips[c]
    R_c, p_c = pl.hand.chart_pose(c)
    g, _ = solve_contact_from(pl.obj.surface, T1.rotation, T1.translation, tip.surface, R_c, p_c,
                              guess=(a.placement.u_object, a.placement.u_finger), contact=c, finger=tip.name)
    gap = g.contact.gap
    tol = pl.settings.contact_tolerance
    if not (math.isfinite(gap) and abs(gap) <= tol):
        raise GaitError(f"does not touch the object at its touchdown: gap {gap:.3g} m (tolerance {tol:g} m)",
                        contact=c, finger=tip.name, reason="touchdown")
    a.record["min_gap"] = None if not math.isfinite(a.min_gap) else float(a.min_gap)
    a.record["touchdown_u_object"] = [float(x) for x in g.contact.u_object]
    return g


__all__ = ["Away", "clearance_state", "free_code", "sphere_closest", "touchdown"]
