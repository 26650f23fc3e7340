r"""The contact state, and the geometric contact between a fingertip and the object.

Given the object's pose and the fingertip chart's pose, the contact is the pair of surface points
:math:`(u_o, u_f)` whose normals are opposite and whose separation is along the normal:

.. math:: d \times n_o = 0, \qquad n_f + n_o = 0, \qquad d = p_f(u_f) - p_o(u_o),

solved by Gauss-Newton with the exact Jacobian (from ``c_u`` and the Weingarten derivatives ``n_u``).
The signed gap is :math:`n_o \cdot d` (negative: penetration) and :math:`\psi` is read from the frames.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike

from handplan.exceptions import ContactError, ContactLostError, SurfaceDomainError
from handplan.geometry.contact_kinematics import contact_angle
from handplan.geometry.surface_base import NormalState
from handplan.geometry.surfaces import (
    Surface,
    SurfacePoint,
    geometry_from_derivatives,
    geometry_from_state,
    normal_state,
)

#: An initial ``(u_object, u_finger)`` of the contact solve (2,) each.
Guess = tuple[ArrayLike, ArrayLike] | Sequence[ArrayLike]
#: The last iterate of the contact solve: ``(u_o bytes, normal state of u_o, u_f bytes, normal state of u_f)``.
_Last = tuple[bytes, NormalState, bytes, NormalState]


class _Tip(Protocol):
    """What :func:`find_contacts` reads of a fingertip (:class:`handplan.model.hand.Fingertip` is one)."""

    @property
    def surface(self) -> Surface: ...
    @property
    def name(self) -> str: ...


class HandLike(Protocol):
    """What :func:`find_contacts` needs of a hand (:class:`handplan.model.hand.HandModel` is one; the
    geometry layer does not import the model layer)."""

    @property
    def fingertips(self) -> Sequence[_Tip]: ...
    def update(self, q: ArrayLike) -> None: ...
    def chart_pose(self, i: int) -> tuple[np.ndarray, np.ndarray]: ...


class BodyLike(Protocol):
    """What :func:`find_contacts` needs of an object (:class:`handplan.model.objects.ObjectModel` is one)."""

    @property
    def surface(self) -> Surface: ...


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


def _geo(surface: Surface, u: np.ndarray) -> SurfacePoint:
    c, c_u, c_uu = surface.derivatives(u)
    return geometry_from_derivatives(u, c, c_u, c_uu)


def solve_contact(obj: Surface, R_o: ArrayLike, p_o: ArrayLike, tip: Surface, R_c: ArrayLike, p_c: ArrayLike,
                  guess: Guess | None = None, contact: int | None = None, finger: str | None = None,
                  max_iter: int = 40) -> ContactGeometry:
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


def solve_contact_from(obj: Surface, R_o: ArrayLike, p_o: ArrayLike, tip: Surface, R_c: ArrayLike,
                       p_c: ArrayLike, guess: Guess | None = None, contact: int | None = None,
                       finger: str | None = None, max_iter: int = 40,
                       ) -> tuple[ContactGeometry, tuple[np.ndarray, np.ndarray] | None]:
    """:func:`solve_contact`, and the surface points ``(c_o(u_o), c_f(u_f))`` of the starting coordinates
    (body and chart frames [m]; ``None`` when ``max_iter`` is 0): ``(ContactGeometry, points)``.

    Raises:
        ContactError: If the solve does not converge.
        SurfaceDomainError: If the contact lies outside a chart's domain.
    """
    R_o, p_o, R_c, p_c = (np.asarray(a, dtype=float) for a in (R_o, p_o, R_c, p_c))
    if guess is None:
        uo, uf = _default_guess(obj, R_o, p_o, tip, R_c, p_c)
    else:
        uo, uf = (np.array(g, dtype=float) for g in guess)
    converged = False
    start: tuple[np.ndarray, np.ndarray] | None = None
    last: _Last | None = None
    for _ in range(max_iter):
        # the iterations need the normals and their derivatives, not the frames' other axes nor the forms
        so, sf = normal_state(obj, uo), normal_state(tip, uf)
        last = (uo.tobytes(), so, uf.tobytes(), sf)
        po, pf, r, J = _newton_system(R_o, p_o, R_c, p_c, so, sf)
        if start is None:
            start = (po, pf)
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        s0, s1, s2, s3 = step.tolist()
        o0, o1 = uo.tolist()
        q0, q1 = uf.tolist()
        if (max(abs(s0), abs(s1), abs(s2), abs(s3)) < 1e-14 * (1.0 + max(abs(o0), abs(o1), abs(q0), abs(q1)))
                and not any(map(math.isnan, (s0, s1, s2, s3, o0, o1, q0, q1)))):  # a NaN never converges
            # The contact is this iterate, whose normal states the geometry below reuses: the step left is
            # below the tolerance, and after Newton's quadratic convergence the iterate's error is about
            # that step's size.
            converged = True
            break
        uo = uo + step[:2]
        uf = uf + step[2:]
    if not converged:
        if not (np.all(np.isfinite(uo)) and np.all(np.isfinite(uf))) or np.max(np.abs(r)) > 1e-9:
            who = f"contact {contact}" + (f" ({finger})" if finger else "") if contact is not None else "the contact"
            raise ContactError(f"{who}: the geometric contact solve did not converge (residual "
                               f"{np.max(np.abs(r)):.3g}); is the fingertip near the object?",
                               contact=contact, finger=finger)
    obj.check(uo, contact, tol=1e-9)
    tip.check(uf, contact, tol=1e-9)
    return _contact_at(obj, R_o, p_o, tip, R_c, p_c, uo, uf, last), start


def _default_guess(obj: Surface, R_o: np.ndarray, p_o: np.ndarray, tip: Surface, R_c: np.ndarray,
                   p_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The starting ``(u_object, u_finger)`` from the surfaces' ``project``."""
    uo = obj.project(R_o.T @ (p_c - p_o))
    po0 = p_o + R_o @ obj.point(uo)
    uf = tip.project(R_c.T @ (po0 - p_c))
    no0 = R_o @ _geo(obj, uo).frame[:, 2]
    if (R_c @ _geo(tip, uf).frame[:, 2]) @ no0 > 0:
        # The chart origin is inside the object (deep penetration): the tip point nearest to the
        # object's surface faces the same way as the object. Start instead from the tip's point
        # farthest along -n_o, which faces the object.
        far = 1e3 * max(float(np.linalg.norm(po0 - p_c)), 1e-3)
        uf = tip.project(R_c.T @ (-far * no0))
    return uo, uf


def _newton_system(R_o: np.ndarray, p_o: np.ndarray, R_c: np.ndarray, p_c: np.ndarray, so: NormalState,
                   sf: NormalState) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The surface points (body and chart frames), the residual ``(d x n_o, n_f + n_o)`` and its Jacobian
    in ``(u_o, u_f)`` of the contact solve, from the normal states of both surfaces."""
    po, co_u, no, no_u = np.asarray(so[0], dtype=float), so[1], so[3][4], so[3][5]
    pf, cf_u, nf, nf_u = np.asarray(sf[0], dtype=float), sf[1], sf[3][4], sf[3][5]
    no = R_o @ no
    nf = R_c @ nf
    d = (p_c + R_c @ pf) - (p_o + R_o @ po)
    co_u, no_u = R_o @ co_u, R_o @ no_u
    cf_u, nf_u = R_c @ cf_u, R_c @ nf_u
    # residual and Jacobian on floats (each entry the same products and sums as with 3-vectors)
    n0, n1, n2 = no.tolist()
    d0, d1, d2 = d.tolist()
    f0, f1, f2 = nf.tolist()
    r = np.array((d1 * n2 - d2 * n1, d2 * n0 - d0 * n2, d0 * n1 - d1 * n0, f0 + n0, f1 + n1, f2 + n2))
    (a0, a1), (a2, a3), (a4, a5) = co_u.tolist()  # rows: components; columns: u_1, u_2
    (w0, w1), (w2, w3), (w4, w5) = no_u.tolist()
    (c0, c1), (c2, c3), (c4, c5) = cf_u.tolist()
    (m0, m1), (m2, m3), (m4, m5) = nf_u.tolist()
    # column j: -(c_o,uj x n_o) + d x n_o,uj ; c_f,uj x n_o ; n_o,uj ; n_f,uj
    J = np.array((
        (-(a2 * n2 - a4 * n1) + (d1 * w4 - d2 * w2), -(a3 * n2 - a5 * n1) + (d1 * w5 - d2 * w3),
         c2 * n2 - c4 * n1, c3 * n2 - c5 * n1),
        (-(a4 * n0 - a0 * n2) + (d2 * w0 - d0 * w4), -(a5 * n0 - a1 * n2) + (d2 * w1 - d0 * w5),
         c4 * n0 - c0 * n2, c5 * n0 - c1 * n2),
        (-(a0 * n1 - a2 * n0) + (d0 * w2 - d1 * w0), -(a1 * n1 - a3 * n0) + (d0 * w3 - d1 * w1),
         c0 * n1 - c2 * n0, c1 * n1 - c3 * n0),
        (w0, w1, m0, m1), (w2, w3, m2, m3), (w4, w5, m4, m5)))
    return po, pf, r, J


def _contact_at(obj: Surface, R_o: np.ndarray, p_o: np.ndarray, tip: Surface, R_c: np.ndarray, p_c: np.ndarray,
                uo: np.ndarray, uf: np.ndarray, last: _Last | None) -> ContactGeometry:
    """The contact geometry at the solved coordinates."""
    # A converged solve ends at its last iterate (the step left below the tolerance is not taken), whose
    # derivatives and normals are reused (the same values as computing them again).
    if last is not None and last[0] == uo.tobytes():
        go = geometry_from_state(uo, last[1])
    else:
        go = _geo(obj, uo)
    if last is not None and last[2] == uf.tobytes():
        gf = geometry_from_state(uf, last[3])
    else:
        gf = _geo(tip, uf)
    Lo = R_o @ go.frame
    Lf = R_c @ gf.frame
    po = p_o + R_o @ go.point
    d = (p_c + R_c @ gf.point) - po
    c = Contact(uo, uf, contact_angle(Lo, Lf), float(Lo[:, 2] @ d))
    return ContactGeometry(c, go, gf, Lo, po)


def find_contacts(hand: HandLike, q: ArrayLike, obj: BodyLike, R_o: ArrayLike, p_o: ArrayLike,
                  tolerance: float = 1e-4, guesses: Sequence[Guess] | None = None) -> list[ContactGeometry]:
    """The contacts of every fingertip of ``hand`` at joints ``q`` with ``obj`` at pose ``(R_o, p_o)``.

    Args:
        hand: :class:`handplan.model.hand.HandModel`.
        q: Joint positions [rad].
        obj: :class:`handplan.model.objects.ObjectModel`.
        tolerance: Largest allowed ``|gap|`` [m].
        guesses: Optional list of ``(u_object, u_finger)`` initial guesses.

    Raises:
        ContactLostError: If a fingertip's ``|gap|`` exceeds ``tolerance`` (names the finger and the gap).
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
