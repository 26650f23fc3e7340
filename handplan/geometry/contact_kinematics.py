r"""Contact kinematics: contact frames, relative velocity (paper eq. 10) and Montana's equations (11-13).

Conventions (``docs/method.md``, checked numerically):

- At contact ``i`` the object's Gauss frame is :math:`L_o`, the fingertip's :math:`L_f`; origins coincide
  and :math:`z_f = -z_o`. The contact angle :math:`\psi` is defined by: :math:`x_f` in :math:`L_o` is
  :math:`(\cos\psi, -\sin\psi, 0)`, so that :math:`L_o^T L_f = A_\psi` (paper eq. 6, symmetric).
- :math:`(v, \omega)` is the velocity of the OBJECT relative to the FINGERTIP at the contact, in
  :math:`L_o`: :math:`v = L_o^T(\dot p_{o} - \dot p_{f})` (material points at the contact),
  :math:`\omega = L_o^T(\omega_o - \omega_f)`. ``(vx, vy)`` is slip, ``(wx, wy)`` rolling, ``wz`` spin.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from handplan.exceptions import SingularContactError
from handplan.geometry.surfaces import SurfacePoint


def a_psi(psi: float) -> np.ndarray:
    r""":math:`A_\psi` (paper eq. 6): maps :math:`L_f` coordinates to :math:`L_o` and back."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [-s, -c, 0.0], [0.0, 0.0, -1.0]])


def r_psi(psi: float) -> np.ndarray:
    r""":math:`R_\psi`, the upper-left 2x2 block of :math:`A_\psi`."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s], [-s, -c]])


def contact_angle(object_frame: np.ndarray, finger_frame: np.ndarray) -> float:
    r"""Contact angle :math:`\psi` from the two Gauss frames (columns x, y, n, same reference frame).

    :math:`x_f` in :math:`L_o` is :math:`(\cos\psi, -\sin\psi, 0)`, so
    :math:`\psi = \mathrm{atan2}(-y_o\cdot x_f,\ x_o\cdot x_f)`.
    """
    xf = finger_frame[:, 0]
    return math.atan2(-(object_frame[:, 1] @ xf), object_frame[:, 0] @ xf)


def finger_chart_pose(object_rotation: np.ndarray, object_position: np.ndarray, g_o: SurfacePoint,
                      g_f: SurfacePoint, psi: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Pose of the fingertip's chart frame that puts it in contact with the object at ``(g_o, g_f, psi)``.

    The fingertip's Gauss frame in the reference frame is :math:`R_o L_o A_\psi`; the chart frame's
    rotation is that times :math:`L_f^T` (``L_f`` in chart coordinates), and its origin puts the chart
    point ``c_f(u_f)`` on the object's contact point.

    Returns:
        ``(R, p)``: rotation (3, 3) and position (3,) of the chart frame in the reference frame.
    """
    Lo_w = object_rotation @ g_o.frame
    Lf_w = Lo_w @ a_psi(psi)
    R = Lf_w @ g_f.frame.T
    p_contact = object_position + object_rotation @ g_o.point
    return R, p_contact - R @ g_f.point


def relative_velocity(object_frame_world: np.ndarray, v_object_point: ArrayLike, v_finger_point: np.ndarray,
                      omega_object: ArrayLike, omega_finger: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Relative velocity of the object w.r.t. the fingertip at the contact (paper eq. 10).

    Args:
        object_frame_world: :math:`L_o` in the reference frame (3, 3).
        v_object_point: Velocity of the object's material point at the contact [m/s] (3,).
        v_finger_point: Velocity of the fingertip's material point at the contact [m/s] (3,).
        omega_object: Object angular velocity [rad/s] (3,).
        omega_finger: Fingertip angular velocity [rad/s] (3,).

    Returns:
        ``(v, w)`` in :math:`L_o`: :math:`v = L_o^T(\dot p_o - \dot p_f)`, :math:`w = L_o^T(\omega_o -
        \omega_f)`.
    """
    Lt = object_frame_world.T
    return Lt @ (np.asarray(v_object_point) - v_finger_point), Lt @ (np.asarray(omega_object) - omega_finger)


class ContactRates(NamedTuple):
    """Time derivatives of a contact's coordinates (Montana's equations).

    Attributes:
        du_object: :math:`\\dot u_o` (2,).
        du_finger: :math:`\\dot u_f` (2,).
        dpsi: :math:`\\dot\\psi` [rad/s].
    """

    du_object: np.ndarray
    du_finger: np.ndarray
    dpsi: float


def relative_curvature(g_o: SurfacePoint, g_f: SurfacePoint, psi: float, contact: int | None = None,
                       finger: str | None = None) -> np.ndarray:
    r"""Relative curvature form :math:`K_o + \tilde K_f`, :math:`\tilde K_f = R_\psi K_f R_\psi`.

    Raises:
        SingularContactError: If it is singular (two flat surfaces, a cylinder on a plane, a concave
            object as curved as the fingertip): the contact's evolution is then not unique.
    """
    R = r_psi(psi)
    return _checked(g_o.K + R @ g_f.K @ R, g_o, g_f, contact, finger)


def _checked(Krel: np.ndarray, g_o: SurfacePoint, g_f: SurfacePoint, contact: int | None,
             finger: str | None) -> np.ndarray:
    """``Krel``, after checking that its smallest singular value exceeds ``1e-9`` times the largest
    curvature entry of either surface (else :class:`SingularContactError`)."""
    (k00, k01), (k10, k11) = Krel.tolist()
    fro = math.sqrt(k00 * k00 + k01 * k01 + k10 * k10 + k11 * k11)
    if math.isfinite(fro) and fro > 0:  # finite forms (a NaN in K_o or K_f makes Krel NaN)
        (o00, o01), (o10, o11) = g_o.K.tolist()
        (f00, f01), (f10, f11) = g_f.K.tolist()
        scale = max(abs(o00), abs(o01), abs(o10), abs(o11), abs(f00), abs(f01), abs(f10), abs(f11), 1e-300)
        det = k00 * k11 - k01 * k10
        # s_min >= |det| / s_max >= |det| / |Krel|_F; the rounding of det is below 1e-15 |Krel|_F^2. A
        # form this far above the threshold needs no SVD: the SVD's test would pass (same decision).
        if abs(det) / fro - 1e-14 * fro > 2e-9 * scale:
            return Krel
    scale = max(np.abs(g_o.K).max(), np.abs(g_f.K).max(), 1e-300)
    s = np.linalg.svd(Krel, compute_uv=False)
    if not np.all(np.isfinite(s)) or s[-1] <= 1e-9 * scale:
        who = f"contact {contact}" if contact is not None else "the contact"
        if finger:
            who += f" ({finger})"
        raise SingularContactError(
            f"{who}: the relative curvature form K_o + R_psi K_f R_psi is singular (singular values "
            f"{s.tolist()} 1/m): the contact point's motion is not unique (flat-on-flat, line contact, or a "
            "concave object as curved as the fingertip); use a curved fingertip or object",
            contact=contact, finger=finger)
    return Krel


_solve1: Any  # a private gufunc of NumPy's (typed Any), or None
try:  # the gufunc behind numpy.linalg.solve for a vector right-hand side: the same LAPACK solve
    from numpy.linalg import _umath_linalg

    _solve1 = _umath_linalg.solve1
except (ImportError, AttributeError):  # pragma: no cover - a NumPy without it
    _solve1 = None


def _solve_fast(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``numpy.linalg.solve(A, b)`` for a regular 2x2 ``A``, without the wrapper's cost (about 4 us of 5)."""
    return _solve1(A, b, signature="dd->d")


def montana_rates(g_o: SurfacePoint, g_f: SurfacePoint, psi: float, v: np.ndarray, w: np.ndarray,
                  contact: int | None = None,
                  finger: str | None = None) -> ContactRates:
    r"""Montana's contact equations (paper eqs. 11-13, in the convention of ``docs/method.md``).

    .. math::
        \dot u_o &= M_o^{-1} (K_o + \tilde K_f)^{-1} ([-\omega_y, \omega_x]^T - \tilde K_f [v_x, v_y]^T) \\
        \dot u_f &= M_f^{-1} R_\psi (K_o + \tilde K_f)^{-1} ([-\omega_y, \omega_x]^T + K_o [v_x, v_y]^T) \\
        \dot\psi &= \omega_z + T_o M_o \dot u_o + T_f M_f \dot u_f

    Args:
        g_o, g_f: Object and fingertip geometry at the contact.
        psi: Contact angle [rad].
        v, w: Relative velocity (see :func:`relative_velocity`) [m/s], [rad/s].

    Raises:
        SingularContactError: If the relative curvature form is singular.
    """
    R = r_psi(psi)
    Kf = R @ g_f.K @ R
    Krel = _checked(g_o.K + Kf, g_o, g_f, contact, finger)  # relative_curvature, Kf made once
    rot = np.array([-w[1], w[0]])
    vt = np.array([v[0], v[1]])
    solve: Callable[[np.ndarray, np.ndarray], np.ndarray] = np.linalg.solve if _solve1 is None else _solve_fast
    for _ in range(2):
        du_o = solve(g_o.M, solve(Krel, rot - Kf @ vt))
        du_f = solve(g_f.M, R @ solve(Krel, rot + g_o.K @ vt))
        dpsi = float(w[2] + g_o.T @ (g_o.M @ du_o) + g_f.T @ (g_f.M @ du_f))
        if solve is np.linalg.solve or math.isfinite(dpsi + du_o[0] + du_o[1] + du_f[0] + du_f[1]):
            break
        # not finite: again through numpy.linalg.solve, which raises on a singular matrix (the metrics of
        # a regular chart point and the checked curvature form are regular: not expected)
        solve = np.linalg.solve
    return ContactRates(du_o, du_f, dpsi)
