r"""The contact state, and the geometric contact between a fingertip and the object.

Given the object's pose and the fingertip chart's pose, the contact is the pair of surface points
:math:`(u_o, u_f)` whose normals are opposite and whose separation is along the normal:

.. math:: d \times n_o = 0, \qquad n_f + n_o = 0, \qquad d = p_f(u_f) - p_o(u_o),

solved by Gauss-Newton with the exact Jacobian (from ``c_u`` and the Weingarten derivatives ``n_u``).
The signed gap is :math:`n_o \cdot d` (negative: penetration) and :math:`\psi` is read from the frames.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .contact_kinematics import contact_angle
from ._vec import cross
from .exceptions import ContactError, ContactLostError, SurfaceDomainError
from .surfaces import Surface, SurfacePoint, geometry_from_derivatives, normal_geometry


class Contact(NamedTuple):
    """State of one contact.

    Attributes:
        u_object: Object surface coordinates (2,).
        u_finger: Fingertip surface coordinates (2,).
        psi: Contact angle [rad].
        gap: Signed distance between the surfaces [m] (negative: penetration).
    """

    u_object: np.ndarray
    u_finger: np.ndarray
    psi: float
    gap: float


class ContactGeometry(NamedTuple):
    """A contact with the geometry of both surfaces there.

    Attributes:
        contact: The :class:`Contact`.
        g_object: Object surface geometry (body frame).
        g_finger: Fingertip surface geometry (chart frame).
        frame: Object Gauss frame :math:`L_o` in the palm frame (3, 3).
        point: Contact point on the object, palm frame [m] (3,).
    """

    contact: Contact
    g_object: SurfacePoint
    g_finger: SurfacePoint
    frame: np.ndarray
    point: np.ndarray


def _geo(surface: Surface, u) -> SurfacePoint:
    c, c_u, c_uu = surface.derivatives(u)
    return geometry_from_derivatives(u, c, c_u, c_uu)


def solve_contact(obj: Surface, R_o, p_o, tip: Surface, R_c, p_c, guess=None, contact: int | None = None,
                  finger: str | None = None, max_iter: int = 40) -> ContactGeometry:
    """Geometric contact between the object surface ``obj`` at pose ``(R_o, p_o)`` and the fingertip
    surface ``tip`` whose chart frame is at ``(R_c, p_c)`` (palm frame).

    Args:
        guess: Initial ``(u_object, u_finger)``; default from the surfaces' ``project``.
        contact, finger: Used in error messages.

    Raises:
        ContactError: If the solve does not converge.
        SurfaceDomainError: If the contact lies outside a chart's domain.
    """
    return solve_contact_from(obj, R_o, p_o, tip, R_c, p_c, guess, contact, finger, max_iter)[0]


def solve_contact_from(obj: Surface, R_o, p_o, tip: Surface, R_c, p_c, guess=None, contact: int | None = None,
                       finger: str | None = None, max_iter: int = 40):
    """:func:`solve_contact`, and the surface points ``(c_o(u_o), c_f(u_f))`` of the starting coordinates
    (body and chart frames [m]; ``None`` when ``max_iter`` is 0): ``(ContactGeometry, points)``.

    Raises:
        ContactError: If the solve does not converge.
        SurfaceDomainError: If the contact lies outside a chart's domain.
    """
    R_o, p_o, R_c, p_c = (np.asarray(a, dtype=float) for a in (R_o, p_o, R_c, p_c))
    if guess is None:
        uo = obj.project(R_o.T @ (p_c - p_o))
        po0 = p_o + R_o @ obj.point(uo)
        uf = tip.project(R_c.T @ (po0 - p_c))
        no0 = R_o @ _geo(obj, uo).frame[:, 2]
        if (R_c @ _geo(tip, uf).frame[:, 2]) @ no0 > 0:
            # The chart origin is inside the object (deep penetration): the tip point nearest to the
            # object's surface faces the same way as the object. Start instead from the tip's point
            # farthest along -n_o, which faces the object.
            far = 1e3 * max(np.linalg.norm(po0 - p_c), 1e-3)
            uf = tip.project(R_c.T @ (-far * no0))
    else:
        uo, uf = (np.array(g, dtype=float) for g in guess)
    converged = False
    start = None
    for _ in range(max_iter):
        # the iterations need the normals and their derivatives, not the frames' other axes nor the forms
        po, no, co_u, no_u = normal_geometry(obj, uo)
        pf, nf, cf_u, nf_u = normal_geometry(tip, uf)
        if start is None:
            start = (po, pf)
        no = R_o @ no
        nf = R_c @ nf
        d = (p_c + R_c @ pf) - (p_o + R_o @ po)
        co_u, no_u = R_o @ co_u, R_o @ no_u
        cf_u, nf_u = R_c @ cf_u, R_c @ nf_u
        r = np.concatenate((cross(d, no), nf + no))
        J = np.zeros((6, 4))
        for j in range(2):
            J[:3, j] = -cross(co_u[:, j], no) + cross(d, no_u[:, j])
            J[:3, 2 + j] = cross(cf_u[:, j], no)
            J[3:, j] = no_u[:, j]
            J[3:, 2 + j] = nf_u[:, j]
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        uo = uo + step[:2]
        uf = uf + step[2:]
        if np.max(np.abs(step)) < 1e-14 * (1.0 + np.max(np.abs(np.concatenate((uo, uf))))):
            converged = True
            break
    if not converged:
        if not (np.all(np.isfinite(uo)) and np.all(np.isfinite(uf))) or np.max(np.abs(r)) > 1e-9:
            who = f"contact {contact}" + (f" ({finger})" if finger else "") if contact is not None else "the contact"
            raise ContactError(f"{who}: the geometric contact solve did not converge (residual "
                               f"{np.max(np.abs(r)):.3g}); is the fingertip near the object?",
                               contact=contact, finger=finger)
    obj.check(uo, contact, tol=1e-9)
    tip.check(uf, contact, tol=1e-9)
    go, gf = _geo(obj, uo), _geo(tip, uf)
    Lo = R_o @ go.frame
    Lf = R_c @ gf.frame
    po = p_o + R_o @ go.point
    d = (p_c + R_c @ gf.point) - po
    c = Contact(uo, uf, contact_angle(Lo, Lf), float(Lo[:, 2] @ d))
    return ContactGeometry(c, go, gf, Lo, po), start


def find_contacts(hand, q, obj, R_o, p_o, tolerance: float = 1e-4, guesses=None) -> list[ContactGeometry]:
    """The contacts of every fingertip of ``hand`` at joints ``q`` with ``obj`` at pose ``(R_o, p_o)``.

    Args:
        hand: :class:`handplan.hand.HandModel`.
        q: Joint positions [rad].
        obj: :class:`handplan.objects.ObjectModel`.
        tolerance: Largest allowed |gap| [m].
        guesses: Optional list of ``(u_object, u_finger)`` initial guesses.

    Raises:
        ContactLostError: If a fingertip's |gap| exceeds ``tolerance`` (names the finger and the gap).
    """
    hand.update(q)
    out = []
    for i, tip in enumerate(hand.fingertips):
        R_c, p_c = hand.chart_pose(i)
        g = solve_contact(obj.surface, R_o, p_o, tip.surface, R_c, p_c,
                          None if guesses is None else guesses[i], contact=i, finger=tip.name)
        gap = g.contact.gap
        if not math.isfinite(gap) or abs(gap) > tolerance:
            kind = "does not touch" if gap > 0 else "penetrates"
            raise ContactLostError(
                f"fingertip {i} ({tip.name}) {kind} the object: gap {gap:.6g} m, tolerance {tolerance:g} m; "
                "check the initial joints and the object's pose", contact=i, finger=tip.name, gap=gap)
        out.append(g)
    return out


__all__ = ["Contact", "ContactGeometry", "solve_contact", "find_contacts", "SurfaceDomainError"]
