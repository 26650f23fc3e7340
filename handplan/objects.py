"""The manipulated object: its surface, mass, centre of mass and inertia."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .exceptions import ModelError
from .surfaces import Cylinder, Ellipsoid, Sphere, Surface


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
    raise ModelError(f"the inertia of a solid bounded by a {surface.name} surface is not known: give "
                     "object.inertia (3x3 about the centre of mass, body frame) [kg m^2]")


def _as_float_array(value, what: str) -> np.ndarray:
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

    def __post_init__(self):
        m = _as_float_array(self.mass, "object mass")
        m = float(m) if m.shape == () else math.nan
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
        return {**self.surface.params(), "mass": self.mass, "com": self.com.tolist(),
                "inertia": self.inertia.reshape(-1).tolist()}
