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
the forms above. Built-in shapes give the derivatives in closed form; :class:`GenericSurface` computes
them from any user function to near machine precision.
"""

from __future__ import annotations

import math
import warnings
from abc import ABC, abstractmethod
from typing import Callable, NamedTuple, Sequence

import numpy as np

from handplan.exceptions import SurfaceDomainError, SurfaceError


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


def geometry_from_derivatives(u, c, c_u, c_uu) -> SurfacePoint:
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


def _geometry(u, c, c_u, c_uu, normal_part) -> SurfacePoint:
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


def _normal_part(u, c_u, c_uu):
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


def normal_state(surface: "Surface", u) -> tuple:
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


def geometry_from_state(u, state) -> SurfacePoint:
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

    def domain_violation(self, u, tol: float = 0.0) -> str | None:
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

    def check(self, u, contact: int | None = None, tol: float = 1e-12) -> None:
        """Raise :class:`SurfaceDomainError` if ``u`` is outside the domain."""
        why = self.domain_violation(u, tol)
        if why is not None:
            where = f"contact {contact}: " if contact is not None else ""
            raise SurfaceDomainError(f"{where}{self.name}: {why}; the contact has left the surface's chart",
                                     surface=self.name, u=np.asarray(u), contact=contact)

    def at(self, u, contact: int | None = None) -> SurfacePoint:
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
            raise SurfaceDomainError(f"{'contact %d: ' % contact if contact is not None else ''}{self.name}: {err}",
                                     surface=self.name, u=u, contact=contact) from None

    def point(self, u) -> np.ndarray:
        """Position ``c(u)`` [m] in the body frame (no domain check)."""
        return self.derivatives(np.asarray(u, dtype=float))[0]

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items() if k != "shape")
        return f"{type(self).__name__}({args})"


def _c_uu_of(c11, c12, c22) -> np.ndarray:
    """:func:`_c_uu` from three 3-tuples of floats, in one array construction."""
    return np.array((((c11[0], c12[0]), (c12[0], c22[0])),
                     ((c11[1], c12[1]), (c12[1], c22[1])),
                     ((c11[2], c12[2]), (c12[2], c22[2]))))


def _c_uu(c11, c12, c22) -> np.ndarray:
    out = np.empty((3, 2, 2))
    out[:, 0, 0] = c11
    out[:, 0, 1] = out[:, 1, 0] = c12
    out[:, 1, 1] = c22
    return out


class Ellipsoid(Surface):
    r"""Ellipsoid with semi-axes ``(a, b, c)`` along the body axes, centred at ``centre``.

    Chart :math:`c(\alpha, \beta) = (a\cos\alpha\cos\beta,\ -b\cos\alpha\sin\beta,\ c\sin\alpha)` (outward
    normal; non-orthogonal unless ``a = b``). Singular at the poles :math:`\alpha = \pm\pi/2`.

    Args:
        axes: Semi-axes ``(a, b, c)`` [m].
        centre: Centre in the body frame [m].
        beta_range: Allowed range of :math:`\beta` [rad]; ``(0, pi)`` keeps the hemisphere
            :math:`-y \ge 0` (a fingertip), ``None`` the whole surface.
    """

    name = "ellipsoid"
    coordinate_names = ("alpha", "beta")
    coordinate_units = ("rad", "rad")

    def __init__(self, axes: Sequence[float], centre: Sequence[float] = (0.0, 0.0, 0.0),
                 beta_range: tuple[float, float] | None = None):
        axes = np.asarray(axes, dtype=float)
        if axes.shape != (3,) or not np.all(np.isfinite(axes)) or np.any(axes <= 0):
            raise SurfaceError(f"{self.name}: semi-axes must be 3 positive numbers [m], got {axes.tolist()}")
        self.axes = axes
        self.centre = np.asarray(centre, dtype=float)
        self.beta_range = beta_range
        b = (-math.inf, math.inf) if beta_range is None else (float(beta_range[0]), float(beta_range[1]))
        self.bounds = ((-math.pi / 2, math.pi / 2), b)
        self.open_bounds = ((True, True), (False, False))

    def params(self) -> dict:
        out = {"shape": self.name, "axes": self.axes.tolist(), "centre": self.centre.tolist()}
        if self.beta_range is not None:
            out["beta_range"] = list(self.beta_range)
        return out

    def derivatives(self, u):
        a, b = u.tolist() if isinstance(u, np.ndarray) else u
        A, B, C = self.axes.tolist()
        ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
        c = self.centre + np.array((A * ca * cb, -B * ca * sb, C * sa))
        c_u = np.array(((-A * sa * cb, -A * ca * sb),
                        (B * sa * sb, -B * ca * cb),
                        (C * ca, 0.0)))
        c11 = (-A * ca * cb, B * ca * sb, -C * sa)
        c12 = (A * sa * sb, B * sa * cb, 0.0)
        c22 = (-A * ca * cb, B * ca * sb, 0.0)
        return c, c_u, _c_uu_of(c11, c12, c22)

    def project(self, p):
        d = (np.asarray(p, dtype=float) - self.centre) / self.axes
        r = np.linalg.norm(d)
        if r < 1e-300:
            d, r = np.array([1.0, 0.0, 0.0]), 1.0
        alpha = math.asin(max(-1.0, min(1.0, d[2] / r)))
        beta = math.atan2(-d[1], d[0])
        if self.beta_range is not None:
            lo, hi = self.beta_range
            mid = 0.5 * (lo + hi)
            beta = mid + (beta - mid + math.pi) % (2 * math.pi) - math.pi
        lim = math.pi / 2 - 1e-6
        return np.array([max(-lim, min(lim, alpha)), beta])


class Sphere(Ellipsoid):
    r"""Sphere of radius ``r``: :math:`c(\alpha, \beta) = r(\cos\alpha\cos\beta, -\cos\alpha\sin\beta,
    \sin\alpha)`, with :math:`M = \mathrm{diag}(r, r\cos\alpha)`, :math:`K = I/r`,
    :math:`T = (0, -\tan\alpha/r)`. Singular at the poles :math:`\alpha = \pm\pi/2`.

    Use :meth:`hemisphere` for a fingertip: the half :math:`\beta \in [0, \pi]` around the distal point
    :math:`(\alpha, \beta) = (0, \pi/2)`, whose outward normal is the chart frame's :math:`-y`.
    """

    name = "sphere"

    def __init__(self, radius: float, centre: Sequence[float] = (0.0, 0.0, 0.0),
                 beta_range: tuple[float, float] | None = None):
        radius = float(radius)
        if not (math.isfinite(radius) and radius > 0):
            raise SurfaceError(f"sphere: the radius must be a positive number [m], got {radius}")
        super().__init__((radius, radius, radius), centre, beta_range)
        self.radius = radius

    @classmethod
    def hemisphere(cls, radius: float, centre: Sequence[float] = (0.0, 0.0, 0.0)) -> "Sphere":
        """The fingertip hemisphere ``beta in [0, pi]`` (centred on the chart frame's ``-y`` axis)."""
        s = cls(radius, centre, beta_range=(0.0, math.pi))
        s.name = "hemisphere"
        return s

    def params(self) -> dict:
        out = {"shape": self.name, "radius": self.radius, "centre": self.centre.tolist()}
        if self.beta_range is not None:
            out["beta_range"] = list(self.beta_range)
        return out


class Cylinder(Surface):
    r"""Lateral surface of a circular cylinder of radius ``R`` along the body x-axis.

    Chart :math:`c(\eta, \xi) = (\xi, -R\sin\eta, R\cos\eta)`: :math:`M = \mathrm{diag}(R, 1)`,
    :math:`K = \mathrm{diag}(1/R, 0)`, :math:`T = 0`. :math:`\eta = 0` is body +z, :math:`\eta = \pi` body -z.
    :math:`\xi \in [-L/2, L/2]`: the caps are not part of the chart.

    Args:
        radius: ``R`` [m].
        length: ``L`` [m].
    """

    name = "cylinder"
    coordinate_names = ("eta", "xi")
    coordinate_units = ("rad", "m")

    def __init__(self, radius: float, length: float):
        radius, length = float(radius), float(length)
        if not (math.isfinite(radius) and radius > 0):
            raise SurfaceError(f"cylinder: the radius must be a positive number [m], got {radius}")
        if not (math.isfinite(length) and length > 0):
            raise SurfaceError(f"cylinder: the length must be a positive number [m], got {length}")
        self.radius = radius
        self.length = length
        self.bounds = ((-math.inf, math.inf), (-length / 2, length / 2))

    def params(self) -> dict:
        return {"shape": self.name, "radius": self.radius, "length": self.length}

    def derivatives(self, u):
        eta, xi = u.tolist() if isinstance(u, np.ndarray) else u
        R = self.radius
        ce, se = math.cos(eta), math.sin(eta)
        c = np.array((xi, -R * se, R * ce), dtype=float)
        c_u = np.array(((0.0, 1.0), (-R * ce, 0.0), (-R * se, 0.0)))
        z = (0.0, 0.0, 0.0)
        return c, c_u, _c_uu_of((0.0, R * se, -R * ce), z, z)

    def project(self, p):
        p = np.asarray(p, dtype=float)
        h = self.length / 2
        return np.array([math.atan2(-p[1], p[2]), max(-h, min(h, p[0]))])


class Torus(Surface):
    r"""Torus about the body z-axis, major radius ``R``, tube radius ``r``.

    Chart :math:`c(\phi, \theta) = ((R + r\cos\theta)\cos\phi, (R + r\cos\theta)\sin\phi, r\sin\theta)`
    (outward normal). Curvatures :math:`1/r` along the tube and :math:`\cos\theta/(R + r\cos\theta)`
    around the axis: the inner half (:math:`\cos\theta < 0`) is a saddle.
    """

    name = "torus"
    coordinate_names = ("phi", "theta")
    coordinate_units = ("rad", "rad")

    def __init__(self, major_radius: float, minor_radius: float):
        R, r = float(major_radius), float(minor_radius)
        if not (math.isfinite(R) and math.isfinite(r) and r > 0 and R > r):
            raise SurfaceError(f"torus: need major radius > minor radius > 0 [m], got R = {R}, r = {r}")
        self.R, self.r = R, r

    def params(self) -> dict:
        return {"shape": self.name, "major_radius": self.R, "minor_radius": self.r}

    def derivatives(self, u):
        phi, th = u
        R, r = self.R, self.r
        cp, sp, ct, st = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th)
        rho = R + r * ct
        c = np.array([rho * cp, rho * sp, r * st])
        c_u = np.array([[-rho * sp, -r * st * cp],
                        [rho * cp, -r * st * sp],
                        [0.0, r * ct]])
        c11 = np.array([-rho * cp, -rho * sp, 0.0])
        c12 = np.array([r * st * sp, -r * st * cp, 0.0])
        c22 = np.array([-r * ct * cp, -r * ct * sp, -r * st])
        return c, c_u, _c_uu(c11, c12, c22)

    def project(self, p):
        p = np.asarray(p, dtype=float)
        phi = math.atan2(p[1], p[0])
        rho = math.hypot(p[0], p[1])
        return np.array([phi, math.atan2(p[2], rho - self.R)])


class Plane(Surface):
    r"""The plane ``z = 0`` of the body frame, outward normal +z: :math:`c(u) = (u_1, u_2, 0)`,
    :math:`M = I`, :math:`K = 0`, :math:`T = 0`.

    Args:
        size: ``(sx, sy)`` [m]: the chart covers ``|u1| <= sx/2``, ``|u2| <= sy/2``; ``None``: unbounded.
    """

    name = "plane"
    coordinate_names = ("x", "y")
    coordinate_units = ("m", "m")

    def __init__(self, size: Sequence[float] | None = None):
        self.size = None if size is None else (float(size[0]), float(size[1]))
        if self.size is not None:
            if not all(math.isfinite(s) and s > 0 for s in self.size):
                raise SurfaceError(f"plane: size must be 2 positive numbers [m], got {list(size)}")
            self.bounds = ((-self.size[0] / 2, self.size[0] / 2), (-self.size[1] / 2, self.size[1] / 2))

    def params(self) -> dict:
        return {"shape": self.name, "size": None if self.size is None else list(self.size)}

    def derivatives(self, u):
        c = np.array([u[0], u[1], 0.0])
        c_u = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
        return c, c_u, np.zeros((3, 2, 2))

    def project(self, p):
        p = np.asarray(p, dtype=float)
        u = p[:2].copy()
        for i in range(2):
            u[i] = min(max(u[i], self.bounds[i][0]), self.bounds[i][1])
        return u


# Sixth-order central-difference stencil for a first derivative.
_D1 = ((1, 45.0), (2, -9.0), (3, 1.0))


class GenericSurface(Surface):
    r"""A surface from any chart function ``c(u) -> (3,)`` in the body frame.

    Derivatives are numerical but accurate to near machine precision:

    - first derivatives by the complex step, :math:`c_{u_i} = \mathrm{Im}\, c(u + i h e_i)/h` with
      :math:`h = 10^{-30}` (no subtractive cancellation), when ``func`` accepts complex input (NumPy
      ufuncs do) and the complex step agrees with a finite difference at a few points of the domain
      (it does not through ``np.abs``, ``np.linalg.norm``...); otherwise a sixth-order central difference;
    - second derivatives by a sixth-order central difference of those first derivatives, with step
      ``5e-3 * scale[j]`` (error about ``1e-12`` relative for a chart that varies over ``scale``).

    Args:
        func: The chart, ``func(u) -> array_like (3,)``.
        bounds: ``((low1, high1), (low2, high2))``, ``+-inf`` allowed.
        open_bounds: Which bounds are excluded, same layout (default: all closed).
        scale: Natural scale of each coordinate (e.g. ``1`` [rad] for an angle, a length [m] for a
            length coordinate), used to choose the difference step.
        interior_point: A point inside the body (body frame). At construction the normal is checked to
            point away from it at a few points of the domain; ``None`` skips the check.
        name: Name used in messages.
        project: Optional ``project(p) -> u`` for the contact solve's initial guess; by default a
            coarse search over the (finite part of the) domain.

    Raises:
        SurfaceError: If the chart's normal points into the body (swap ``u1`` and ``u2`` to flip it),
            or ``func`` does not return 3 finite numbers.
    """

    name = "generic"

    def __init__(self, func: Callable, bounds, open_bounds=((False, False), (False, False)),
                 scale: Sequence[float] = (1.0, 1.0), interior_point: Sequence[float] | None = (0.0, 0.0, 0.0),
                 name: str = "generic", project: Callable | None = None):
        self.func = func
        self.bounds = tuple((float(lo), float(hi)) for lo, hi in bounds)
        self.open_bounds = tuple((bool(a), bool(b)) for a, b in open_bounds)
        self.scale = np.asarray(scale, dtype=float)
        self.name = name
        self._project = project
        u0 = self._sample_points()[0]
        val = np.asarray(func(u0))
        if val.shape != (3,) or not np.all(np.isfinite(val)):
            raise SurfaceError(f"{name}: the chart function must return 3 finite numbers, got {val!r}")
        try:
            with warnings.catch_warnings():  # a function that casts complex to real warns: it is not complex-safe
                warnings.simplefilter("ignore")
                z = np.asarray(func(u0 + 1e-30j * np.array([1.0, 0.0])))
            self._complex = np.iscomplexobj(z) and z.shape == (3,) and np.any(z.imag != 0)
        except (TypeError, ValueError):
            self._complex = False
        if self._complex:
            # A function can accept complex input and still not be complex-analytic (np.abs,
            # np.linalg.norm, np.real, conj): the complex step then silently gives wrong tangents.
            # Use it only where it agrees with the finite difference.
            for u in self._sample_points()[:3]:
                cs = self._first(u)
                self._complex = False
                fd = self._first(u)
                self._complex = True
                if not np.allclose(cs, fd, rtol=1e-6, atol=1e-6 * max(np.abs(fd).max(), 1e-300)):
                    self._complex = False
                    break
        if interior_point is not None:
            inside = np.asarray(interior_point, dtype=float)
            for u in self._sample_points():
                g = self.at(u)
                if g.frame[:, 2] @ (g.point - inside) < 0:
                    raise SurfaceError(
                        f"{name}: the chart's normal c_u1 x c_u2 points into the body at u = {u.tolist()} "
                        "(towards the interior point); swap u1 and u2 (or negate one) so that it points out")

    def _sample_points(self):
        pts = []
        for f1 in (0.5, 0.3, 0.7):
            for f2 in (0.5, 0.3, 0.7):
                u = []
                for (lo, hi), f in zip(self.bounds, (f1, f2)):
                    if math.isfinite(lo) and math.isfinite(hi):
                        u.append(lo + f * (hi - lo))
                    elif math.isfinite(lo):
                        u.append(lo + f)
                    elif math.isfinite(hi):
                        u.append(hi - f)
                    else:
                        u.append(f - 0.5)
                pts.append(np.array(u))
        return pts

    def params(self) -> dict:
        return {"shape": self.name, "bounds": [list(b) for b in self.bounds]}

    def _first(self, u):
        if self._complex:
            h = 1e-30
            cols = [np.asarray(self.func(u + 1j * h * e)).imag / h for e in np.eye(2)]
            return np.column_stack(cols)
        cols = []
        for i in range(2):
            hi = 5e-3 * self.scale[i]
            e = np.eye(2)[i] * hi
            d = sum(w * (np.asarray(self.func(u + k * e), dtype=float) - np.asarray(self.func(u - k * e), dtype=float))
                    for k, w in _D1)
            cols.append(d / (60.0 * hi))
        return np.column_stack(cols)

    def derivatives(self, u):
        u = np.asarray(u, dtype=float)
        c = np.asarray(self.func(u), dtype=float)
        c_u = self._first(u)
        c_uu = np.empty((3, 2, 2))
        for j in range(2):
            hj = 5e-3 * self.scale[j]
            e = np.eye(2)[j] * hj
            d = sum(w * (self._first(u + k * e) - self._first(u - k * e)) for k, w in _D1) / (60.0 * hj)
            c_uu[:, :, j] = d  # d/du_j of [c_u1 c_u2]
        c_uu = 0.5 * (c_uu + c_uu.transpose(0, 2, 1))
        return c, c_u, c_uu

    def project(self, p):
        if self._project is not None:
            return np.asarray(self._project(p), dtype=float)
        p = np.asarray(p, dtype=float)
        grids = []
        for i, (lo, hi) in enumerate(self.bounds):
            olo, ohi = self.open_bounds[i]
            lo_ = lo if math.isfinite(lo) else -math.pi
            hi_ = hi if math.isfinite(hi) else math.pi
            span = hi_ - lo_
            grids.append(np.linspace(lo_ + (0.02 * span if olo else 0.0), hi_ - (0.02 * span if ohi else 0.0), 41))
        best, best_d = None, math.inf
        for a in grids[0]:
            for b in grids[1]:
                d = np.sum((np.asarray(self.func(np.array([a, b])), dtype=float) - p) ** 2)
                if d < best_d:
                    best, best_d = np.array([a, b]), d
        return best


# ----------------------------------------------------------------------------------------------------
# shapes by name: the one table from a saved shape name (``Surface.params()["shape"]``) to its class
#: The built-in surface of each shape name (a hemisphere is a :class:`Sphere` with ``beta`` in [0, pi]).
SURFACE_CLASSES: dict = {"ellipsoid": Ellipsoid, "sphere": Sphere, "hemisphere": Sphere, "cylinder": Cylinder,
                         "torus": Torus, "plane": Plane}


def surface_class(shape: str | None) -> type:
    """The class of a built-in shape name; :class:`Surface` (coordinates ``u1``, ``u2``, units unknown)
    for any other name (a generic chart)."""
    return SURFACE_CLASSES.get(shape or "", Surface)


def coordinates(shape: str | None) -> tuple:
    """``((name1, unit1), (name2, unit2))`` of a shape's surface coordinates (:func:`surface_class`)."""
    cls = surface_class(shape)
    return tuple(zip(cls.coordinate_names, cls.coordinate_units))


def surface_from_params(params: dict) -> Surface:
    """The built-in surface that :meth:`Surface.params` describes (the inverse of ``params``: the
    ``object`` and ``fingertips[i].surface`` of a saved plan's meta).

    Raises:
        SurfaceError: For a shape that is not built in (a generic chart is a function, which a plan
            does not save), or parameters the shape's constructor refuses.
    """
    shape = params.get("shape")
    centre = params.get("centre") or (0.0, 0.0, 0.0)
    beta = params.get("beta_range")
    beta = None if beta is None else (float(beta[0]), float(beta[1]))
    try:
        if shape in ("sphere", "hemisphere"):
            out = Sphere(params["radius"], centre, beta)
            out.name = shape
            return out
        if shape == "ellipsoid":
            return Ellipsoid(params["axes"], centre, beta)
        if shape == "cylinder":
            return Cylinder(params["radius"], params["length"])
        if shape == "torus":
            return Torus(params["major_radius"], params["minor_radius"])
        if shape == "plane":
            return Plane(params.get("size"))
    except (KeyError, TypeError) as err:
        raise SurfaceError(f"{shape}: the saved parameters {params!r} lack or garble {err}") from None
    raise SurfaceError(f"a {shape!r} surface cannot be rebuilt from its parameters; built-in shapes: "
                       f"{', '.join(SURFACE_CLASSES)}")
