r"""Surfaces: charts ``c(u)`` of a body's boundary and their first- and second-order geometry.

A surface is a chart :math:`c(u),\ u = (u_1, u_2)`, in its body's frame, whose normal points OUT of the
body. At ``u`` (``docs/method.md``, paper section 4):

- Gauss frame: :math:`x = c_{u_1}/|c_{u_1}|`, :math:`n = c_{u_1}\times c_{u_2}/|c_{u_1}\times c_{u_2}|`,
  :math:`y = n\times x`, :math:`z = n`;
- metric :math:`M = [x\ y]^T [c_{u_1}\ c_{u_2}]` (2x2);
- curvature form :math:`K = [x\ y]^T [n_{u_1}\ n_{u_2}] M^{-1}` (2x2, symmetric);
- torsion form :math:`T = y^T [x_{u_1}\ x_{u_2}] M^{-1}` (1x2).

These formulas hold for non-orthogonal charts too. Every surface provides ``c``, its first derivatives
``c_u`` and second derivatives ``c_uu``; :func:`geometry_from_derivatives` turns them into the frame and
the forms above. Built-in shapes give the derivatives in closed form; :class:`handplan.geometry.surfaces.GenericSurface`
computes them from any user function to near machine precision (the shapes are in
:mod:`handplan.geometry.surfaces`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from handplan.exceptions import SurfaceDomainError

#: ``(c_u1, c_u2, |c_u1|, |N|, n, n_u)``: the first half of :func:`geometry_from_derivatives`.
NormalPart = tuple[np.ndarray, np.ndarray, float, float, np.ndarray, np.ndarray]
#: ``(c, c_u, c_uu, part)`` of :func:`normal_state`.
NormalState = tuple[np.ndarray, np.ndarray, np.ndarray, NormalPart]


class SurfacePoint(NamedTuple):
    """Geometry of a surface at one point, in the body's frame.

    Attributes:
        u: Surface coordinates (2,).
        point: Position ``c(u)`` [m] (3,).
        frame: Gauss frame, columns ``x, y, n`` (3, 3).
        c_u: Tangent vectors ``[c_u1 c_u2]`` (3, 2).
        n_u: Normal derivatives ``[n_u1 n_u2]`` (3, 2).
        M: Metric (2, 2).
        K: Curvature form (2, 2) [1/m].
        T: Torsion form (2,) [1/m].
    """

    u: np.ndarray
    point: np.ndarray
    frame: np.ndarray
    c_u: np.ndarray
    n_u: np.ndarray
    M: np.ndarray
    K: np.ndarray
    T: np.ndarray


def geometry_from_derivatives(u: ArrayLike, c: ArrayLike, c_u: np.ndarray, c_uu: np.ndarray) -> SurfacePoint:
    r"""Gauss frame, metric, curvature and torsion forms from a chart's derivatives.

    Args:
        u: Surface coordinates (2,).
        c: Point ``c(u)`` (3,).
        c_u: First derivatives, column j is :math:`\partial c/\partial u_j` (3, 2).
        c_uu: Second derivatives, ``c_uu[:, i, j]`` is :math:`\partial^2 c/\partial u_i \partial u_j`
            (3, 2, 2).

    Returns:
        The :class:`SurfacePoint`. With :math:`N = c_{u_1}\times c_{u_2}`,
        :math:`n_{u_j} = (I - nn^T)(c_{u_1u_j}\times c_{u_2} + c_{u_1}\times c_{u_2u_j})/|N|` and
        :math:`x_{u_j} = (I - xx^T) c_{u_1u_j}/|c_{u_1}|`.

    Raises:
        SurfaceDomainError: If the chart is singular at ``u`` (``c_u1 x c_u2 = 0``, e.g. a pole).
    """
    return _geometry(u, c, c_u, c_uu, _normal_part(u, c_u, c_uu))


def _geometry(u: ArrayLike, c: ArrayLike, c_u: np.ndarray, c_uu: np.ndarray, normal_part: NormalPart) -> SurfacePoint:
    """:func:`geometry_from_derivatives` given its first half, ``_normal_part(u, c_u, c_uu)``."""
    c1, _, l1, _, n, n_u = normal_part
    # Element-wise steps on floats (the same IEEE operations as on arrays); the dot and matrix products
    # stay NumPy's, on the same operands, so the values are bit for bit those of the array code.
    x = c1 / l1
    x0, x1, x2 = x.tolist()
    n0, n1, n2 = n.tolist()
    y = np.array((n1 * x2 - n2 * x1, n2 * x0 - n0 * x2, n0 * x1 - n1 * x0))  # n x x
    y0, y1, y2 = y.tolist()
    frame = np.array(((x0, y0, n0), (x1, y1, n1), (x2, y2, n2)))
    xy = frame[:, :2]
    M = xy.T @ c_u
    (m00, m01), (m10, m11) = M.tolist()
    det = m00 * m11 - m01 * m10
    Minv = np.array(((m11, -m01), (-m10, m00))) / det
    cols = []
    for j in range(2):
        d1 = c_uu[:, 0, j]
        xd = float(x @ d1)
        e0, e1, e2 = d1.tolist()
        cols.append(((e0 - x0 * xd) / l1, (e1 - x1 * xd) / l1, (e2 - x2 * xd) / l1))  # (I - x x^T) c_u1u_j / |c_u1|
    x_u = np.array(((cols[0][0], cols[1][0]), (cols[0][1], cols[1][1]), (cols[0][2], cols[1][2])))
    K = xy.T @ n_u @ Minv
    K = 0.5 * (K + K.T)  # symmetric in exact arithmetic; remove rounding asymmetry
    T = y @ x_u @ Minv
    return SurfacePoint(np.asarray(u, dtype=float), np.asarray(c, dtype=float), frame, c_u, n_u, M, K, T)


def _normal_part(u: ArrayLike, c_u: np.ndarray, c_uu: np.ndarray) -> NormalPart:
    """``(c_u1, c_u2, |c_u1|, |N|, n, n_u)`` of :func:`geometry_from_derivatives` (its first half).

    Raises:
        SurfaceDomainError: If the chart is singular at ``u``.
    """
    c1 = c_u[:, 0]
    c2 = c_u[:, 1]
    l1 = math.sqrt(c1 @ c1)
    (a1, a2), (b1, b2), (e1, e2) = c_u.tolist()
    N = np.array((b1 * e2 - e1 * b2, e1 * a2 - a1 * e2, a1 * b2 - b1 * a2))  # c_u1 x c_u2
    lN = math.sqrt(N @ N)
    if not (l1 > 1e-12 and lN > 1e-12 * max(l1 * math.sqrt(c2 @ c2), 1e-300)) or not math.isfinite(lN):
        raise SurfaceDomainError(f"the chart is singular at u = {np.asarray(u).tolist()} (a pole or a "
                                 "degenerate point): move the contact away from it", u=np.asarray(u))
    n = N / lN
    n0, n1, n2 = n.tolist()
    cuu = c_uu.tolist()
    cols = []
    for j in range(2):
        p0, p1, p2 = cuu[0][0][j], cuu[1][0][j], cuu[2][0][j]  # c_u1u_j
        q0, q1, q2 = cuu[0][1][j], cuu[1][1][j], cuu[2][1][j]  # c_u2u_j
        # dN = c_u1u_j x c_u2 + c_u1 x c_u2u_j
        dN = np.array(((p1 * e2 - p2 * b2) + (b1 * q2 - e1 * q1), (p2 * a2 - p0 * e2) + (e1 * q0 - a1 * q2),
                       (p0 * b2 - p1 * a2) + (a1 * q1 - b1 * q0)))
        nd = float(n @ dN)
        d0, d1, d2 = dN.tolist()
        cols.append(((d0 - n0 * nd) / lN, (d1 - n1 * nd) / lN, (d2 - n2 * nd) / lN))  # (I - n n^T) dN / |N|
    n_u = np.array(((cols[0][0], cols[1][0]), (cols[0][1], cols[1][1]), (cols[0][2], cols[1][2])))
    return c1, c2, l1, lN, n, n_u


def normal_state(surface: Surface, u: np.ndarray) -> NormalState:
    """``(c, c_u, c_uu, part)``: the chart's derivatives at ``u`` and the first half of
    :func:`geometry_from_derivatives` (``part[4]`` the unit normal ``n`` (3,), ``part[5]`` its derivatives
    ``n_u`` (3, 2)), without the frame's other axes and the forms: what the contact solve's iterations
    need (no domain check). The full
    geometry follows from them by :func:`geometry_from_state`, bit for bit the same as from ``u`` again.

    Raises:
        SurfaceDomainError: If the chart is singular at ``u``.
    """
    c, c_u, c_uu = surface.derivatives(u)
    return c, c_u, c_uu, _normal_part(u, c_u, c_uu)


def geometry_from_state(u: ArrayLike, state: NormalState) -> SurfacePoint:
    """:func:`geometry_from_derivatives` at ``u`` from :func:`normal_state`'s ``state`` at the same ``u``."""
    c, c_u, c_uu, part = state
    return _geometry(u, c, c_u, c_uu, part)


class Surface(ABC):
    """A chart of a body's boundary, in the body's frame, with outward normal.

    Subclasses implement :meth:`derivatives` (``c``, ``c_u``, ``c_uu``) and :meth:`project`, and set
    :attr:`bounds`: for each coordinate a pair ``(low, high)`` (``-inf``/``inf`` when unbounded) and
    :attr:`open_bounds`: whether each bound is excluded (a pole is an open bound).
    """

    #: Human-readable name used in messages.
    name: str = "surface"
    #: ((low1, high1), (low2, high2)).
    bounds: tuple = ((-math.inf, math.inf), (-math.inf, math.inf))
    #: ((open_low1, open_high1), (open_low2, open_high2)).
    open_bounds: tuple = ((False, False), (False, False))
    #: Names of the two coordinates, for messages.
    coordinate_names: tuple = ("u1", "u2")
    #: Units of the two coordinates (``"-"``: unknown), for figures.
    coordinate_units: tuple = ("-", "-")

    @abstractmethod
    def derivatives(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``(c, c_u, c_uu)`` at ``u``: shapes (3,), (3, 2), (3, 2, 2)."""

    @abstractmethod
    def project(self, p: np.ndarray) -> np.ndarray:
        """Surface coordinates of (approximately) the closest point of the surface to ``p`` (body frame).

        Used as the initial guess of the geometric contact solve; it needs not be exact.
        """

    def params(self) -> dict:
        """Parameters of the surface, for the saved plan's ``meta``."""
        return {"shape": self.name}

    def domain_violation(self, u: ArrayLike, tol: float = 0.0) -> str | None:
        """Describe how ``u`` violates the domain, or return ``None`` when it lies inside.

        Args:
            u: Surface coordinates (2,).
            tol: Slack allowed on closed bounds.
        """
        u = np.asarray(u, dtype=float)
        if u.shape != (2,):
            return f"surface coordinates must be 2 finite numbers, got {u.tolist()}"
        uu = u.tolist()
        if not (math.isfinite(uu[0]) and math.isfinite(uu[1])):
            return f"surface coordinates must be 2 finite numbers, got {uu}"
        for i in range(2):
            lo, hi = self.bounds[i]
            olo, ohi = self.open_bounds[i]
            ui = uu[i]
            name = self.coordinate_names[i]
            if (olo and ui <= lo) or (not olo and ui < lo - tol):
                return f"{name} = {ui:.6g} is below the chart's domain ({name} {'>' if olo else '>='} {lo:.6g})"
            if (ohi and ui >= hi) or (not ohi and ui > hi + tol):
                return f"{name} = {ui:.6g} is above the chart's domain ({name} {'<' if ohi else '<='} {hi:.6g})"
        return None

    def check(self, u: ArrayLike, contact: int | None = None, tol: float = 1e-12) -> None:
        """Raise :class:`SurfaceDomainError` if ``u`` is outside the domain."""
        why = self.domain_violation(u, tol)
        if why is not None:
            where = f"contact {contact}: " if contact is not None else ""
            raise SurfaceDomainError(f"{where}{self.name}: {why}; the contact has left the surface's chart",
                                     surface=self.name, u=np.asarray(u), contact=contact)

    def at(self, u: ArrayLike, contact: int | None = None) -> SurfacePoint:
        """Geometry at ``u`` (checked against the domain).

        Raises:
            SurfaceDomainError: If ``u`` is outside the domain or the chart is singular there.
        """
        u = np.asarray(u, dtype=float)
        self.check(u, contact)
        c, c_u, c_uu = self.derivatives(u)
        try:
            return geometry_from_derivatives(u, c, c_u, c_uu)
        except SurfaceDomainError as err:
            raise SurfaceDomainError(f"{f'contact {contact}: ' if contact is not None else ''}{self.name}: {err}",
                                     surface=self.name, u=u, contact=contact) from None

    def point(self, u: ArrayLike) -> np.ndarray:
        """Position ``c(u)`` [m] in the body frame (no domain check)."""
        return self.derivatives(np.asarray(u, dtype=float))[0]

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items() if k != "shape")
        return f"{type(self).__name__}({args})"
