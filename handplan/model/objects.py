"""The manipulated object: its surface, mass, centre of mass and inertia.

Shapes (:func:`make_object`): ``sphere`` (radius), ``cylinder`` (radius, length, along body x),
``ellipsoid`` (semi-axes along the body axes) and ``generic`` (any chart: a
:class:`handplan.geometry.surfaces.GenericSurface`, or a chart function and its bounds). The centre of mass
defaults to the centre of the uniform solid and the inertia to the uniform solid's (about that centre,
body axes: :func:`solid_inertia`); a generic surface bounds no solid handplan knows, so its inertia (and
usually its centre of mass) must be given.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from handplan.exceptions import HandplanError, ModelError
from handplan.geometry.surfaces import Cylinder, Ellipsoid, GenericSurface, Sphere, Surface

#: Object shapes :func:`make_object` builds.
SHAPES = ("sphere", "cylinder", "ellipsoid", "generic")


def solid_inertia(surface: Surface, mass: float) -> np.ndarray:
    """Inertia [kg m^2] about the centre of a uniform solid bounded by a built-in surface (body axes).

    Cylinder along x: ``Ixx = m R^2/2``, ``Iyy = Izz = m (3 R^2 + L^2)/12``; ellipsoid with semi-axes
    ``(a, b, c)``: ``Ixx = m (b^2 + c^2)/5`` and cyclically (a sphere: ``2 m r^2/5``).

    Raises:
        ModelError: For a surface whose solid is not known (give the inertia explicitly).
    """
    if isinstance(surface, Cylinder):
        R, L = surface.radius, surface.length
        return np.diag([mass * R**2 / 2, mass * (3 * R**2 + L**2) / 12, mass * (3 * R**2 + L**2) / 12])
    if isinstance(surface, Ellipsoid):
        a, b, c = surface.axes
        return np.diag([mass * (b**2 + c**2) / 5, mass * (a**2 + c**2) / 5, mass * (a**2 + b**2) / 5])
    raise ModelError(f"the inertia of a solid bounded by a {surface.name} surface is not known: give the "
                     "object's inertia (3x3 about the centre of mass, body frame) [kg m^2]")


def _as_float_array(value: Any, what: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{what} must be numbers, got {value!r}") from None


@dataclass(frozen=True)
class ObjectModel:
    """A rigid object.

    Attributes:
        surface: Its boundary chart, in the body frame.
        mass: Mass [kg].
        com: Centre of mass in the body frame [m] (3,); default: the centre of the uniform solid for a
            built-in ellipsoid or sphere (its ``centre``), else the body frame's origin.
        inertia: Inertia about the centre of mass, body axes [kg m^2] (3, 3).
    """

    surface: Surface
    mass: float
    com: np.ndarray | None = None
    inertia: np.ndarray | None = None

    def __post_init__(self) -> None:
        m_array = _as_float_array(self.mass, "object mass")
        m = float(m_array) if m_array.shape == () else math.nan
        if not (math.isfinite(m) and m > 0):
            raise ModelError(f"object mass must be a positive number [kg], got {self.mass}")
        object.__setattr__(self, "mass", m)
        if self.com is None:  # the uniform solid's centre: solid_inertia is about it
            com = np.array(self.surface.centre if isinstance(self.surface, Ellipsoid) else np.zeros(3), dtype=float)
        else:
            com = _as_float_array(self.com, "object centre of mass").reshape(-1)
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise ModelError(f"object centre of mass must be 3 finite numbers [m], got {com.tolist()}")
        object.__setattr__(self, "com", com)
        I = solid_inertia(self.surface, m) if self.inertia is None else _as_float_array(self.inertia, "object inertia")
        if I.shape != (3, 3) or not np.all(np.isfinite(I)):
            raise ModelError(f"object inertia must be a finite 3x3 matrix [kg m^2], got {np.asarray(I).tolist()}")
        if not np.allclose(I, I.T, atol=1e-12 * max(1.0, np.abs(I).max())):
            raise ModelError(f"object inertia must be symmetric, got {I.tolist()}")
        ev = np.linalg.eigvalsh(I)
        tol = 1e-12 * max(ev.max(), 1e-300)
        if ev.min() <= 0 or ev[0] + ev[1] < ev[2] - tol:
            raise ModelError(f"object inertia is not physical (principal moments {ev.tolist()} must be positive "
                             "and satisfy the triangle inequality)")
        object.__setattr__(self, "inertia", I)

    def meta(self) -> dict:
        """Description for the saved plan."""
        com, inertia = cast(np.ndarray, self.com), cast(np.ndarray, self.inertia)  # set by __post_init__
        return {**self.surface.params(), "mass": self.mass, "com": com.tolist(),
                "inertia": inertia.reshape(-1).tolist()}


def _chart_function(chart: str | Callable | Surface) -> Callable | Surface:
    """A chart given as a callable, a :class:`Surface`, or ``"module:attribute"`` naming either."""
    if isinstance(chart, str):
        mod, sep, attr = chart.partition(":")
        if not sep or not mod or not attr:
            raise ModelError(f"a generic object's chart is 'module:function', got {chart!r}")
        try:
            target = getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError) as err:
            raise ModelError(f"cannot import the chart {chart!r}: {err}") from None
        return target
    return chart


def make_object(shape: str, mass: float, *, radius: float | None = None, length: float | None = None,
                axes: Sequence[float] | None = None, centre: Sequence[float] | None = None,
                surface: Surface | None = None, chart: str | Callable | Surface | None = None,
                bounds: ArrayLike | None = None, com: ArrayLike | None = None,
                inertia: ArrayLike | None = None) -> ObjectModel:
    """An :class:`ObjectModel` of a named shape.

    Args:
        shape: ``"sphere"`` (``radius``), ``"cylinder"`` (``radius``, ``length``), ``"ellipsoid"``
            (``axes``) or ``"generic"`` (``surface``, or ``chart`` and ``bounds``).
        mass: Mass [kg].
        centre: Centre of a sphere or ellipsoid in the body frame [m] (default the origin).
        surface: A ready surface, used as it is (``shape = "generic"`` still requires the inertia).
        chart: Generic: ``c(u) -> (3,)`` in the body frame, a :class:`Surface`, or ``"module:function"``
            naming one (a function returning a :class:`Surface` when called without arguments is
            accepted too).
        bounds: Generic: ``[[low1, high1], [low2, high2]]`` of the chart's coordinates.
        com: Centre of mass, body frame [m] (default: the uniform solid's centre; generic: the origin).
        inertia: 3x3 inertia about the centre of mass, body axes [kg m^2] (default: the uniform solid;
            required for a generic surface).

    Raises:
        ModelError: A missing or invalid parameter (it is named), an unknown shape, or a generic
            surface without its inertia.
    """
    try:
        if surface is None:
            surface = _shape_surface(shape, radius, length, axes, centre, chart, bounds)
        if shape == "generic" and inertia is None:
            raise ModelError("a generic object needs its inertia (3x3 about the centre of mass, body axes) "
                             "[kg m^2]: handplan cannot compute the solid a chart bounds")
        # com: any array-like, ObjectModel.__post_init__ checks and converts it
        return ObjectModel(surface, mass, cast(Any, com),
                           None if inertia is None else _as_float_array(inertia, "object inertia"))
    except ModelError:
        raise
    except HandplanError as err:  # SurfaceError from a bad size or chart
        raise ModelError(str(err)) from None


def _shape_surface(shape: str, radius: float | None, length: float | None, axes: Sequence[float] | None,
                   centre: Sequence[float] | None, chart: str | Callable | Surface | None,
                   bounds: ArrayLike | None) -> Surface:
    def positive(name: str, v: float | None) -> float:
        if v is None:
            raise ModelError(f"a {shape} needs its {name} [m]")
        v = float(v)
        if not (math.isfinite(v) and v > 0):
            raise ModelError(f"the {shape}'s {name} must be a positive number [m], got {v}")
        return v

    c = (0.0, 0.0, 0.0) if centre is None else centre
    if shape == "sphere":
        return Sphere(positive("radius", radius), c)
    if shape == "cylinder":
        if centre is not None and np.any(np.asarray(centre, dtype=float) != 0):
            raise ModelError("a cylinder is centred on the body origin (move the body frame instead)")
        return Cylinder(positive("radius", radius), positive("length", length))
    if shape == "ellipsoid":
        if axes is None or len(axes) != 3:
            raise ModelError(f"an ellipsoid needs 3 semi-axes [m], got {axes!r}")
        return Ellipsoid([positive("semi-axis", a) for a in axes], c)
    if shape == "generic":
        if chart is None:
            raise ModelError("a generic object needs its chart (a function c(u) -> xyz in the body frame, "
                             "or a Surface)")
        target = _chart_function(chart)
        if isinstance(target, Surface):
            return target
        if bounds is None:
            try:  # a factory returning a Surface
                made = target()
            except TypeError:
                made = None
            if isinstance(made, Surface):
                return made
            raise ModelError("a generic object's chart function needs its bounds [[low1, high1], [low2, high2]]")
        b = np.asarray(bounds, dtype=float)
        if b.shape != (2, 2) or np.any(b[:, 0] >= b[:, 1]):
            raise ModelError(f"a generic chart's bounds are [[low1, high1], [low2, high2]], low < high; got {bounds!r}")
        return GenericSurface(target, [tuple(r) for r in b])
    raise ModelError(f"unknown object shape {shape!r}; shapes: {', '.join(SHAPES)}")
