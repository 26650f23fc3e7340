"""The object as the viewer draws it: its meshcat shape, its bounding box, the marks that show it turn,
and its outward normal (from ``meta.object``: cylinder, sphere, hemisphere, ellipsoid, torus, plane)."""

from __future__ import annotations

import math
import warnings
from typing import Any

import meshcat.geometry as mg
import numpy as np
from numpy.typing import ArrayLike

from handplan.viewer.base import homogeneous


def _torus_mesh(R: float, r: float, n_major: int = 64, n_minor: int = 24) -> mg.TriangularMeshGeometry:
    phi = np.linspace(0, 2 * np.pi, n_major, endpoint=False)
    th = np.linspace(0, 2 * np.pi, n_minor, endpoint=False)
    P, T = np.meshgrid(phi, th, indexing="ij")
    rho = R + r * np.cos(T)
    verts = np.stack((rho * np.cos(P), rho * np.sin(P), r * np.sin(T)), axis=-1).reshape(-1, 3)
    faces = []
    for i in range(n_major):
        for j in range(n_minor):
            a, b = i * n_minor + j, ((i + 1) % n_major) * n_minor + j
            c, d = ((i + 1) % n_major) * n_minor + (j + 1) % n_minor, i * n_minor + (j + 1) % n_minor
            faces += [(a, b, c), (a, c, d)]
    return mg.TriangularMeshGeometry(verts, np.array(faces))


def object_geometry(obj: dict) -> tuple[Any, np.ndarray | None, float, np.ndarray]:
    """The object's meshcat geometry, its placement in the body frame and its bounding radius [m].

    Returns:
        ``(geometry, T_body_geometry, radius, centre)``, or ``(None, None, radius, centre)`` for a shape
        that cannot be drawn (a generic chart).
    """
    shape = obj.get("shape")
    centre = np.asarray(obj.get("centre", (0.0, 0.0, 0.0)), dtype=float)
    if shape == "cylinder":
        R, L = float(obj["radius"]), float(obj["length"])
        # meshcat cylinders are along their y axis; the object's axis is body x: Rz(-pi/2) takes y to x.
        Rz = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        return mg.Cylinder(L, R), homogeneous(Rz), math.hypot(R, L / 2), np.zeros(3)
    if shape in ("sphere", "hemisphere"):
        r = float(obj["radius"])
        return mg.Sphere(r), homogeneous(p=centre), r, centre
    if shape == "ellipsoid":
        axes = [float(a) for a in obj["axes"]]
        return mg.Ellipsoid(axes), homogeneous(p=centre), max(axes), centre
    if shape == "torus":
        R, r = float(obj["major_radius"]), float(obj["minor_radius"])
        return _torus_mesh(R, r), np.eye(4), R + r, np.zeros(3)
    if shape == "plane":
        size = obj.get("size") or (0.3, 0.3)
        sx, sy = float(size[0]), float(size[1])
        return mg.Box([sx, sy, 0.002]), homogeneous(p=[0.0, 0.0, -0.001]), math.hypot(sx, sy) / 2, np.zeros(3)
    bounds = obj.get("bounds")
    warnings.warn(f"the viewer cannot draw an object of shape {shape!r}: only its contacts are shown", stacklevel=2)
    radius = 0.05
    if bounds:
        try:
            radius = max(abs(float(v)) for b in bounds for v in b if math.isfinite(float(v)))
        except (TypeError, ValueError):
            pass
    return None, None, radius, np.zeros(3)


def box_corners(lo: ArrayLike, hi: ArrayLike) -> np.ndarray:
    """The 8 corners (8, 3) of the box ``[lo, hi]``."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    return np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])


def object_box(obj: dict) -> tuple[np.ndarray, np.ndarray]:
    """The object's bounding box in its body frame, ``(lo, hi)`` [m]."""
    shape = obj.get("shape")
    c = np.asarray(obj.get("centre", (0.0, 0.0, 0.0)), dtype=float)
    try:
        if shape == "cylinder":
            R, L = float(obj["radius"]), float(obj["length"])
            h = np.array([L / 2, R, R])
            return -h, h
        if shape in ("sphere", "hemisphere"):
            r = float(obj["radius"])
            return c - r, c + r
        if shape == "ellipsoid":
            a = np.abs(np.asarray(obj["axes"], dtype=float))
            return c - a, c + a
        if shape == "torus":
            R, r = float(obj["major_radius"]), float(obj["minor_radius"])
            h = np.array([R + r, R + r, r])
            return -h, h
        if shape == "plane":
            size = obj.get("size") or (0.3, 0.3)
            h = np.array([float(size[0]) / 2, float(size[1]) / 2, 0.001])
            return -h - [0, 0, 0.001], h - [0, 0, 0.001]
    except (KeyError, TypeError, ValueError):
        pass
    _, _, radius, centre = object_geometry(obj)
    return centre - radius, centre + radius


def object_markers(obj: dict) -> list:
    """Body-fixed marks on the object that show it turn (its spin about its own axis included):
    ``[(name, geometry, T_body_geometry)]``. A cylinder: a stripe along its length and a spoke on each
    end face; a sphere, hemisphere or ellipsoid: a band round one meridian and a dot where it crosses
    the body x axis; others: none."""
    shape = obj.get("shape")
    out = []
    if shape == "cylinder":
        R, L = float(obj["radius"]), float(obj["length"])
        w = max(0.08 * R, 1e-4)
        out.append(("stripe", mg.Box([L * 1.002, w, 0.02 * R]), homogeneous(p=[0.0, 0.0, R])))
        for side, x in (("spoke_pos", L / 2), ("spoke_neg", -L / 2)):
            out.append((side, mg.Box([0.02 * R, w, R]), homogeneous(p=[x, 0.0, R / 2])))
    elif shape in ("sphere", "hemisphere", "ellipsoid"):
        c = np.asarray(obj.get("centre", (0.0, 0.0, 0.0)), dtype=float)
        axes = (np.asarray(obj["axes"], dtype=float) if shape == "ellipsoid" else np.full(3, float(obj["radius"])))
        # a unit ring in the body x-z plane (a meridian through the x axis), scaled to the surface
        ring = _torus_mesh(1.0, 0.03, n_major=96, n_minor=8)
        Rx = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # torus plane xy -> xz
        out.append(("meridian", ring, homogeneous(np.diag(axes) @ Rx * 1.0, c)))
        dot = float(np.min(axes)) * 0.12
        out.append(("dot", mg.Sphere(dot), homogeneous(p=c + [axes[0], 0.0, 0.0])))
    return out


def object_normal(obj: dict, p_body: ArrayLike) -> np.ndarray | None:
    """Outward unit normal of the object's surface at (or nearest to) body point ``p_body``; ``None``
    for a shape whose normal is not known here."""
    p = np.asarray(p_body, dtype=float)
    shape = obj.get("shape")
    if shape == "cylinder":
        n = np.array([0.0, p[1], p[2]])
    elif shape in ("sphere", "hemisphere", "ellipsoid"):
        c = np.asarray(obj.get("centre", (0.0, 0.0, 0.0)), dtype=float)
        axes = np.asarray(obj.get("axes", [obj.get("radius", 1.0)] * 3), dtype=float)
        n = (p - c) / axes**2
    elif shape == "plane":
        n = np.array([0.0, 0.0, 1.0])
    elif shape == "torus":
        R = float(obj["major_radius"])
        rho = math.hypot(p[0], p[1])
        if rho < 1e-12:
            return None
        n = p - R * np.array([p[0] / rho, p[1] / rho, 0.0])
    else:
        return None
    norm = np.linalg.norm(n)
    return n / norm if norm > 1e-12 else None


__all__ = ["box_corners", "object_box", "object_geometry", "object_markers", "object_normal"]
