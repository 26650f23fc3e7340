r"""The built-in surfaces (ellipsoid, sphere, cylinder, torus, plane, and :class:`GenericSurface` of any
user chart) and the table of shape names.

The base class :class:`Surface`, its frame and forms (the Gauss frame, metric, curvature and torsion of a
chart, ``docs/method.md``) are in :mod:`handplan.geometry.surface_base`; every name of it is importable
from here too.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from handplan.exceptions import SurfaceError
from handplan.geometry.surface_base import (  # noqa: F401  (importable from here, as before)
    Surface,
    SurfacePoint,
    geometry_from_derivatives,
    geometry_from_state,
    normal_state,
)

_Vec3 = tuple[float, float, float]


def _c_uu_of(c11: _Vec3, c12: _Vec3, c22: _Vec3) -> np.ndarray:
    """:func:`_c_uu` from three 3-tuples of floats, in one array construction."""
    return np.array((((c11[0], c12[0]), (c12[0], c22[0])),
                     ((c11[1], c12[1]), (c12[1], c22[1])),
                     ((c11[2], c12[2]), (c12[2], c22[2]))))


def _c_uu(c11: np.ndarray, c12: np.ndarray, c22: np.ndarray) -> np.ndarray:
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
                 beta_range: tuple[float, float] | None = None) -> None:
        semi = np.asarray(axes, dtype=float)
        if semi.shape != (3,) or not np.all(np.isfinite(semi)) or np.any(semi <= 0):
            raise SurfaceError(f"{self.name}: semi-axes must be 3 positive numbers [m], got {semi.tolist()}")
        self.axes = semi
        self.centre = np.asarray(centre, dtype=float)
        self.beta_range = beta_range
        b = (-math.inf, math.inf) if beta_range is None else (float(beta_range[0]), float(beta_range[1]))
        self.bounds = ((-math.pi / 2, math.pi / 2), b)
        self.open_bounds = ((True, True), (False, False))

    def params(self) -> dict:
        out: dict = {"shape": self.name, "axes": self.axes.tolist(), "centre": self.centre.tolist()}
        if self.beta_range is not None:
            out["beta_range"] = list(self.beta_range)
        return out

    def derivatives(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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

    def project(self, p: ArrayLike) -> np.ndarray:
        d = (np.asarray(p, dtype=float) - self.centre) / self.axes
        r = float(np.linalg.norm(d))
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
                 beta_range: tuple[float, float] | None = None) -> None:
        radius = float(radius)
        if not (math.isfinite(radius) and radius > 0):
            raise SurfaceError(f"sphere: the radius must be a positive number [m], got {radius}")
        super().__init__((radius, radius, radius), centre, beta_range)
        self.radius = radius

    @classmethod
    def hemisphere(cls, radius: float, centre: Sequence[float] = (0.0, 0.0, 0.0)) -> Sphere:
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

    def __init__(self, radius: float, length: float) -> None:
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

    def derivatives(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        eta, xi = u.tolist() if isinstance(u, np.ndarray) else u
        R = self.radius
        ce, se = math.cos(eta), math.sin(eta)
        c = np.array((xi, -R * se, R * ce), dtype=float)
        c_u = np.array(((0.0, 1.0), (-R * ce, 0.0), (-R * se, 0.0)))
        z = (0.0, 0.0, 0.0)
        return c, c_u, _c_uu_of((0.0, R * se, -R * ce), z, z)

    def project(self, p: ArrayLike) -> np.ndarray:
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

    def __init__(self, major_radius: float, minor_radius: float) -> None:
        R, r = float(major_radius), float(minor_radius)
        if not (math.isfinite(R) and math.isfinite(r) and r > 0 and R > r):
            raise SurfaceError(f"torus: need major radius > minor radius > 0 [m], got R = {R}, r = {r}")
        self.R, self.r = R, r

    def params(self) -> dict:
        return {"shape": self.name, "major_radius": self.R, "minor_radius": self.r}

    def derivatives(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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

    def project(self, p: ArrayLike) -> np.ndarray:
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

    def __init__(self, size: Sequence[float] | None = None) -> None:
        self.size = None if size is None else (float(size[0]), float(size[1]))
        if self.size is not None:
            if not all(math.isfinite(s) and s > 0 for s in self.size):
                raise SurfaceError(f"plane: size must be 2 positive numbers [m], got {list(cast(Sequence, size))}")
            self.bounds = ((-self.size[0] / 2, self.size[0] / 2), (-self.size[1] / 2, self.size[1] / 2))

    def params(self) -> dict:
        return {"shape": self.name, "size": None if self.size is None else list(self.size)}

    def derivatives(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = np.array([u[0], u[1], 0.0])
        c_u = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
        return c, c_u, np.zeros((3, 2, 2))

    def project(self, p: ArrayLike) -> np.ndarray:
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

    def __init__(self, func: Callable, bounds: Sequence[tuple[float, float]],
                 open_bounds: Sequence[tuple[bool, bool]] = ((False, False), (False, False)),
                 scale: Sequence[float] = (1.0, 1.0), interior_point: Sequence[float] | None = (0.0, 0.0, 0.0),
                 name: str = "generic", project: Callable | None = None) -> None:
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
            self._complex: bool | np.bool_ = np.iscomplexobj(z) and z.shape == (3,) and np.any(z.imag != 0)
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

    def _sample_points(self) -> list[np.ndarray]:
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

    def _first(self, u: np.ndarray) -> np.ndarray:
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

    def derivatives(self, u: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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

    def project(self, p: ArrayLike) -> np.ndarray:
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
        return cast(np.ndarray, best)  # None only when func is NaN on the whole grid


# ----------------------------------------------------------------------------------------------------
# shapes by name: the one table from a saved shape name (``Surface.params()["shape"]``) to its class
#: The built-in surface of each shape name (a hemisphere is a :class:`Sphere` with ``beta`` in [0, pi]).
SURFACE_CLASSES: dict[str, type[Surface]] = {
    "ellipsoid": Ellipsoid, "sphere": Sphere, "hemisphere": Sphere, "cylinder": Cylinder, "torus": Torus,
    "plane": Plane}


def surface_class(shape: str | None) -> type[Surface]:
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
