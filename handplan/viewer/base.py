"""What every part of the viewer shares: its error, its options, its colours and the pose helpers.

The contact modes' colours come from :mod:`handplan.palette`, the palette the figures use too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from handplan.exceptions import HandplanError
from handplan.palette import MODE_COLOURS as _MODE_HEX
from handplan.palette import OTHER_MODE_COLOUR as _OTHER_HEX
from handplan.palette import rgb as _hex_rgb

#: Contact mode colours (RGB in [0, 1]), by mode name: :data:`handplan.palette.MODE_COLOURS`.
MODE_COLOURS = {name: _hex_rgb(colour) for name, colour in _MODE_HEX.items()}
#: Colour of a mode without an entry in :data:`MODE_COLOURS` (:data:`handplan.palette.OTHER_MODE_COLOUR`).
OTHER_MODE_COLOUR = _hex_rgb(_OTHER_HEX)
#: The object's colour.
OBJECT_COLOUR = (0.15, 0.62, 0.68)
#: Colour of the body-fixed marks that show the object turn (:func:`object_markers`).
MARKER_COLOUR = (0.10, 0.16, 0.45)
FORCE_COLOUR = (0.08, 0.08, 0.10)
SLIP_COLOUR = (0.85, 0.15, 0.85)
PATH_COLOUR = (0.10, 0.10, 0.10)
BODY_PATH_COLOUR = (0.55, 0.10, 0.45)
#: Background gradient, top then bottom (RGB in [0, 1], as meshcat's viewer scales them by 255).
BACKGROUND = ([1.0, 1.0, 1.0], [0.86, 0.88, 0.91])
#: The default camera's vertical field of view [deg] (meshcat's PerspectiveCamera).
CAMERA_FOV = 75.0
#: Width / height of the view the camera is framed for (a 1024 x 768 window).
CAMERA_ASPECT = 4 / 3
#: three.js ``renderOrder`` of the friction cones (the contact markers: one more): after the translucent
#: object (order 0), so their colours are drawn over it.
CONTACT_RENDER_ORDER = 1
#: The meshcat node under which handplan draws.
ROOT = "handplan"


class ViewerError(HandplanError):
    """The viewer cannot show a plan (URDF missing, unreadable geometry, an HTML page that needs the web)."""


@dataclass
class ViewOptions:
    """How the scene is drawn (lengths in metres).

    Attributes:
        force_scale: Arrow length per newton of contact force [m/N].
        slip_scale: Arrow length per m/s of slip velocity [m per m/s].
        cone_height: Height of the friction cones [m].
        point_radius: Radius of the contact markers [m].
        arrow_radius: Radius of the arrows' shafts [m].
        object_opacity: Opacity of the object (0-1).
        cone_opacity: Opacity of the friction cones (0-1).
        show_cones, show_slip, show_paths: Draw the friction cones, slip arrows, contact paths.
        camera_direction: From the scene's centre towards the camera, palm frame (normalised here).
        camera_margin: Share of the view's half-width and half-height the scene may fill (below 1: a border).
        background: Background gradient, top and bottom colours (RGB in [0, 1]), or ``None`` for meshcat's.
        hide_grid: Hide meshcat's 20 m grid and 0.5 m axes (they dwarf a hand).
    """

    force_scale: float = 0.02
    slip_scale: float = 2.0
    cone_height: float = 0.018
    point_radius: float = 0.003
    arrow_radius: float = 0.0008
    object_opacity: float = 0.55
    cone_opacity: float = 0.50
    show_cones: bool = True
    show_slip: bool = True
    show_paths: bool = True
    camera_direction: Sequence[float] = (0.9, -0.3, 0.6)
    camera_margin: float = 0.9
    background: tuple | None = BACKGROUND
    hide_grid: bool = True


def rgb_int(rgb: Sequence[float] | np.ndarray) -> int:
    """An RGB colour in [0, 1] as three.js' integer ``0xRRGGBB``."""
    r, g, b = (max(0, min(255, int(round(255 * float(c))))) for c in rgb[:3])
    return (r << 16) + (g << 8) + b


def material(rgb: Sequence[float] | np.ndarray, opacity: float = 1.0, **kw: Any) -> mg.MeshPhongMaterial:
    """A Phong material of colour ``rgb`` (transparent below opacity 1)."""
    kw.setdefault("transparent", opacity < 1.0)
    return mg.MeshPhongMaterial(color=rgb_int(rgb), opacity=float(opacity), **kw)


def homogeneous(R: ArrayLike | None = None, p: ArrayLike | None = None, scale: ArrayLike | None = None) -> np.ndarray:
    """The 4x4 transform of rotation ``R``, translation ``p`` and per-axis ``scale`` (each optional)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if scale is not None:
        T[:3, :3] = T[:3, :3] @ np.diag(np.asarray(scale, dtype=float))
    if p is not None:
        T[:3, 3] = p
    return T


def rot_y_to(d: ArrayLike) -> np.ndarray:
    """A rotation taking the +y axis to the unit vector ``d``."""
    d = np.asarray(d, dtype=float)
    n = np.linalg.norm(d)
    if not np.isfinite(n) or n < 1e-300:
        return np.eye(3)
    return pin.Quaternion.FromTwoVectors(np.array([0.0, 1.0, 0.0]), d / n).toRotationMatrix()


def pose_matrix(pose: ArrayLike) -> np.ndarray:
    """4x4 transform of a ``handplan-result/1`` pose: position xyz then quaternion x, y, z, w."""
    pose = np.asarray(pose, dtype=float)
    q = pin.Quaternion(pose[6], pose[3], pose[4], pose[5])
    q.normalize()
    return homogeneous(q.toRotationMatrix(), pose[:3])


__all__ = ["BACKGROUND", "MODE_COLOURS", "OBJECT_COLOUR", "OTHER_MODE_COLOUR", "ROOT", "ViewOptions", "ViewerError",
           "homogeneous", "material", "pose_matrix", "rgb_int", "rot_y_to"]
