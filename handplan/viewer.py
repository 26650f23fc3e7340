"""The 3-D viewer: a plan (``handplan-result/1``) or a running planner shown in meshcat.

The scene is built on a meshcat :class:`meshcat.Visualizer`:

* the hand: its URDF's visual geometry (primitives and STL/OBJ/DAE meshes, ``package://`` paths
  resolved from the URDF's folder and its ancestors) through Pinocchio's
  :class:`pinocchio.visualize.MeshcatVisualizer`, in the URDF's material colours;
* the object (cylinder, sphere, ellipsoid, torus or plane from ``meta["object"]``), translucent;
* per contact: a marker at the contact point and its friction cone (half-angle ``atan(mu)`` around the
  inward normal, apex at the contact, drawn inside the object) in the colour of the contact's mode
  (:data:`MODE_COLOURS`: roll green, slide red, pure-roll yellow); the contact force (the force applied
  BY the fingertip ON the object) as a dark arrow from the contact point, :attr:`ViewOptions.force_scale`
  metres per newton; the slip velocity as a magenta arrow (:attr:`ViewOptions.slip_scale` metres per
  m/s); the path the contact traces, as a line strip in the palm (world) frame and another one fixed
  on the object's surface (it turns with the object).

State ``i`` (time ``t[i]``) shows the joints, object pose and contacts saved at ``t[i]`` with the step
arrays (force, mode, slip) of the step that starts there, ``i``; the last state shows those of the last
step.

Three ways in:

* :func:`view` (``handplan view RESULT.npz``): a meshcat server (ZMQ + a local web server that serves
  meshcat's own JavaScript: nothing is fetched from the internet) with the scene and the animation; it
  prints the URL to open.
* :func:`export_html` (``handplan view RESULT.npz --html FILE.html``): the same scene and animation
  as one self-contained HTML file that opens offline (no server is started: the scene commands are
  recorded by :class:`SceneRecorder`, which stands in for meshcat's server and writes the same page
  as meshcat's ``Visualizer.static_html()``).
* :class:`LiveView` (``handplan run --view``): the scene updated while planning,
  ``planner.run(on_step=LiveView.for_planner(planner).on_step)``.

The animation holds one meshcat animation frame per saved state, at the saved times (played at real
time: ``fps = 1 / dt``), built with :class:`meshcat.animation.Animation` (:func:`build_animation`).
"""

from __future__ import annotations

import base64
import hashlib
import html as html_lib
import math
import os
import re
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import umsgpack
from meshcat.animation import Animation
from meshcat.servers.tree import SceneTree, find_node, walk

from .exceptions import HandplanError
from .results import read_result
from .urdf_safety import confined_urdf_xml

#: Contact mode colours (RGB in [0, 1]), by mode name.
MODE_COLOURS = {"roll": (0.15, 0.75, 0.25), "slide": (0.90, 0.12, 0.12), "pure-roll": (0.95, 0.80, 0.10)}
#: Colour of a mode without an entry in :data:`MODE_COLOURS`.
OTHER_MODE_COLOUR = (0.6, 0.6, 0.6)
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
#: URLs that may appear in a page without being fetched: XML namespace names, and the template of the
#: websocket back to the serving host in meshcat's ``Viewer.connect()``, which an exported page never calls.
NAMESPACE_URLS = ("http://www.w3.org/", "ws://${location.host}")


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


# ----------------------------------------------------------------------------------------------------
# Recording meshcat commands without a server
# ----------------------------------------------------------------------------------------------------
class SceneRecorder:
    """Stands in for meshcat's ZMQ server: keeps the scene tree the commands build, as the server does.

    Use as the window of a :class:`meshcat.Visualizer` (:func:`recording_visualizer`); then
    ``vis.static_html()`` returns the self-contained page, as with a server.
    """

    def __init__(self):
        self.tree = SceneTree()
        self.web_url = None
        self.server_proc = None
        self.count = 0

    def send(self, command) -> None:
        data = command.lower()
        cmd = data["type"]
        path = [p for p in str(data.get("path", "")).split("/") if p]
        packed = umsgpack.packb(data)
        self.count += 1
        node = find_node(self.tree, path)
        if cmd == "set_transform":
            node.transform = packed
        elif cmd == "set_object":
            node.object = packed
            node.properties = []
        elif cmd == "set_property":
            node.properties.append(packed)
        elif cmd == "set_animation":
            node.animation = packed
        elif cmd == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            raise ViewerError(f"the scene recorder cannot record a '{cmd}' command")

    def commands(self) -> list[bytes]:
        """The msgpack commands that rebuild the scene: objects, properties, transforms, then animations."""
        out, animations = [], []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return out + animations

    def get_scene(self, title: str = "handplan", overlay: str = "") -> str:
        """The page: meshcat's JavaScript and the scene commands in one HTML document."""
        return scene_html(self.commands(), title=title, overlay=overlay)

    def get_image(self):
        raise ViewerError("a recorded scene has no browser to take an image from: use export_html and a browser")

    def open(self):
        raise ViewerError("a recorded scene has no server to open: use export_html")

    def wait(self):
        return "ok"

    def close(self):
        pass


def recording_visualizer() -> meshcat.Visualizer:
    """A meshcat visualizer whose commands are recorded (:class:`SceneRecorder`) instead of served."""
    return meshcat.Visualizer(window=SceneRecorder())


def meshcat_js() -> str:
    """meshcat's viewer JavaScript (``main.min.js``), shipped inside the meshcat package."""
    from meshcat.servers.zmqserver import VIEWER_ROOT
    return (Path(VIEWER_ROOT) / "main.min.js").read_text(encoding="utf-8")


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#handplan-legend {{ position: absolute; left: 8px; top: 8px; padding: 6px 9px; background: rgba(255,255,255,0.85);
  font: 12px/1.45 sans-serif; color: #222; border-radius: 4px; pointer-events: none; }}
#handplan-legend .sw {{ display: inline-block; width: 10px; height: 10px; margin-right: 4px; border-radius: 2px;
  vertical-align: -1px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{overlay}
<script>
{js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = [
{commands}
  ];
  for (var i = 0; i < commands.length; i++) {{
    var bin = atob(commands[i]);
    var bytes = new Uint8Array(bin.length);
    for (var j = 0; j < bin.length; j++) bytes[j] = bin.charCodeAt(j);
    viewer.handle_command_bytearray(bytes);
  }}
}})();
</script>
</body>
</html>
"""


def scene_html(commands: Iterable[bytes], title: str = "handplan", overlay: str = "") -> str:
    """One self-contained HTML page: meshcat's JavaScript and ``commands`` (msgpack), run in order."""
    js = meshcat_js().replace("</script", "<\\/script")
    cmds = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in commands)
    return _PAGE.format(title=html_lib.escape(title), overlay=overlay, js=js, commands=cmds)


_URL_RE = re.compile(r"""(?:https?|wss?|ftp):(?://|\\/\\/)[^\s"'<>()\\]*""", re.IGNORECASE)


def external_urls(page: str) -> list[str]:
    """URLs in ``page`` that a browser could fetch, besides those of :data:`NAMESPACE_URLS` (names, not
    fetched), and ``<script src>`` / ``<link href>`` / ``<img src>`` / ``<iframe src>`` references."""
    urls = {u for u in _URL_RE.findall(page) if not u.startswith(NAMESPACE_URLS)}
    refs = re.findall(r"""<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)\s*=\s*["']?([^"'\s>]+)""", page,
                      re.IGNORECASE)
    urls |= {u for u in refs if not u.startswith(("data:", "blob:", "#"))}
    return sorted(urls)


# ----------------------------------------------------------------------------------------------------
# Geometry helpers
# ----------------------------------------------------------------------------------------------------
def _rgb_int(rgb) -> int:
    r, g, b = (max(0, min(255, int(round(255 * float(c))))) for c in rgb[:3])
    return (r << 16) + (g << 8) + b


def _material(rgb, opacity: float = 1.0, **kw) -> mg.MeshPhongMaterial:
    kw.setdefault("transparent", opacity < 1.0)
    return mg.MeshPhongMaterial(color=_rgb_int(rgb), opacity=float(opacity), **kw)


def _homogeneous(R=None, p=None, scale=None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if scale is not None:
        T[:3, :3] = T[:3, :3] @ np.diag(np.asarray(scale, dtype=float))
    if p is not None:
        T[:3, 3] = p
    return T


def _rot_y_to(d) -> np.ndarray:
    """A rotation taking the +y axis to the unit vector ``d``."""
    d = np.asarray(d, dtype=float)
    n = np.linalg.norm(d)
    if not np.isfinite(n) or n < 1e-300:
        return np.eye(3)
    return pin.Quaternion.FromTwoVectors(np.array([0.0, 1.0, 0.0]), d / n).toRotationMatrix()


def _quat_xyzw(R) -> list:
    q = pin.Quaternion(np.asarray(R, dtype=float))
    q.normalize()
    return [float(q.x), float(q.y), float(q.z), float(q.w)]


def pose_matrix(pose) -> np.ndarray:
    """4x4 transform of a ``handplan-result/1`` pose: position xyz then quaternion x, y, z, w."""
    pose = np.asarray(pose, dtype=float)
    q = pin.Quaternion(pose[6], pose[3], pose[4], pose[5])
    q.normalize()
    return _homogeneous(q.toRotationMatrix(), pose[:3])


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


def object_geometry(obj: dict):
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
        return mg.Cylinder(L, R), _homogeneous(Rz), math.hypot(R, L / 2), np.zeros(3)
    if shape in ("sphere", "hemisphere"):
        r = float(obj["radius"])
        return mg.Sphere(r), _homogeneous(p=centre), r, centre
    if shape == "ellipsoid":
        axes = [float(a) for a in obj["axes"]]
        return mg.Ellipsoid(axes), _homogeneous(p=centre), max(axes), centre
    if shape == "torus":
        R, r = float(obj["major_radius"]), float(obj["minor_radius"])
        return _torus_mesh(R, r), np.eye(4), R + r, np.zeros(3)
    if shape == "plane":
        size = obj.get("size") or (0.3, 0.3)
        sx, sy = float(size[0]), float(size[1])
        return mg.Box([sx, sy, 0.002]), _homogeneous(p=[0.0, 0.0, -0.001]), math.hypot(sx, sy) / 2, np.zeros(3)
    bounds = obj.get("bounds")
    warnings.warn(f"the viewer cannot draw an object of shape {shape!r}: only its contacts are shown", stacklevel=2)
    radius = 0.05
    if bounds:
        try:
            radius = max(abs(float(v)) for b in bounds for v in b if math.isfinite(float(v)))
        except (TypeError, ValueError):
            pass
    return None, None, radius, np.zeros(3)


def _box_corners(lo, hi) -> np.ndarray:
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
        out.append(("stripe", mg.Box([L * 1.002, w, 0.02 * R]), _homogeneous(p=[0.0, 0.0, R])))
        for side, x in (("spoke_pos", L / 2), ("spoke_neg", -L / 2)):
            out.append((side, mg.Box([0.02 * R, w, R]), _homogeneous(p=[x, 0.0, R / 2])))
    elif shape in ("sphere", "hemisphere", "ellipsoid"):
        c = np.asarray(obj.get("centre", (0.0, 0.0, 0.0)), dtype=float)
        axes = (np.asarray(obj["axes"], dtype=float) if shape == "ellipsoid" else np.full(3, float(obj["radius"])))
        # a unit ring in the body x-z plane (a meridian through the x axis), scaled to the surface
        ring = _torus_mesh(1.0, 0.03, n_major=96, n_minor=8)
        Rx = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # torus plane xy -> xz
        out.append(("meridian", ring, _homogeneous(np.diag(axes) @ Rx * 1.0, c)))
        dot = float(np.min(axes)) * 0.12
        out.append(("dot", mg.Sphere(dot), _homogeneous(p=c + [axes[0], 0.0, 0.0])))
    return out


def object_normal(obj: dict, p_body) -> np.ndarray | None:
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


def package_dirs_for(urdf_path, extra: Sequence[str] = ()) -> list[str]:
    """The declared package folders of a URDF's ``package://`` mesh paths: ``extra``, the
    example-robot-data share folder (when installed) and ``ROS_PACKAGE_PATH``. A folder above the URDF
    named like the package is its package folder too (``package://PKG/...`` with the URDF in
    ``.../PKG/urdf/``). Meshes are read only from inside these, or the URDF's folder
    (:func:`handplan.urdf_safety.resolve_mesh`)."""
    dirs = [str(Path(e)) for e in extra]
    try:
        from .hands import example_robot_data_dir
        dirs.append(str(example_robot_data_dir().parent))
    except Exception:  # noqa: BLE001 - the defaults are a convenience (the hands extra may be missing)
        pass
    dirs += [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    return list(dict.fromkeys(dirs))


def meta_package_dirs(meta: dict) -> list[str]:
    """Package folders a plan names: ``meta.urdf.package_dirs`` or ``meta.scenario.hand.package_dirs``."""
    out = []
    urdf = meta.get("urdf")
    if isinstance(urdf, dict):
        out += list(urdf.get("package_dirs") or [])
    hand = (meta.get("scenario") or {}).get("hand")
    if isinstance(hand, dict):
        out += list(hand.get("package_dirs") or [])
    return [str(d) for d in out if isinstance(d, (str, os.PathLike))]


# ----------------------------------------------------------------------------------------------------
# The scene
# ----------------------------------------------------------------------------------------------------
@dataclass
class NodeState:
    """The animated properties of one meshcat node: pose (palm frame or parent node), scale, visibility."""

    position: np.ndarray | None = None
    rotation: np.ndarray | None = None
    scale: np.ndarray | None = None
    visible: bool | None = None

    def matrix(self, with_scale: bool = True) -> np.ndarray:
        return _homogeneous(self.rotation, self.position, self.scale if with_scale else None)


@dataclass
class _Arrow:
    path: str
    radius: float
    colour: tuple
    head_length: float = field(init=False)
    head_radius: float = field(init=False)

    def __post_init__(self):
        self.head_length = 6.0 * self.radius
        self.head_radius = 2.5 * self.radius


class HandScene:
    """The hand, the object and the contacts drawn on a meshcat visualizer.

    Args:
        vis: A :class:`meshcat.Visualizer` (served, or :func:`recording_visualizer`).
        urdf: The hand's URDF.
        fingertips: ``meta["fingertips"]``: one entry per contact (only their number and names are used).
        obj: ``meta["object"]``: ``shape`` and its parameters.
        mu: Friction coefficient (the cones' half-angle is ``atan(mu)``); ``None``: no cones.
        mode_names: ``meta["mode_names"]`` (default roll, slide, pure-roll).
        joint_names: ``meta["joint_names"]``: the columns of ``q`` (default: the URDF model's order).
        package_dirs: Extra folders for ``package://`` paths (see :func:`package_dirs_for`).
        options: :class:`ViewOptions`.
        root: meshcat node under which the scene is drawn.

    Raises:
        ViewerError: If the URDF is missing or cannot be parsed, or a joint name is not in it.
    """

    def __init__(self, vis: meshcat.Visualizer, urdf, fingertips: Sequence[dict], obj: dict, mu: float | None = None,
                 mode_names: Sequence[str] | None = None, joint_names: Sequence[str] | None = None,
                 package_dirs: Sequence[str] = (), options: ViewOptions | None = None, root: str = ROOT):
        from pinocchio.visualize import MeshcatVisualizer

        self.vis = vis
        self.options = options or ViewOptions()
        self.root = root.strip("/")
        self.urdf = Path(urdf)
        if not self.urdf.is_file():
            raise ViewerError(f"URDF file not found: {self.urdf}")
        self.package_dirs = package_dirs_for(self.urdf, package_dirs)
        # every mesh path checked and made absolute first: Pinocchio reads only files inside the URDF's
        # folder or its package folders (handplan.urdf_safety), and resolves nothing itself
        xml = confined_urdf_xml(self.urdf, self.package_dirs)
        try:
            self.model = pin.buildModelFromXML(xml)
            self.visual_model = pin.buildGeomFromUrdfString(self.model, xml, pin.GeometryType.VISUAL)
        except Exception as err:  # Pinocchio raises ValueError/RuntimeError
            raise ViewerError(f"cannot load the visual model of URDF {self.urdf}: {err}") from None
        self.data = self.model.createData()
        self.visual_data = pin.GeometryData(self.visual_model)
        self._q_index = self._joint_map(joint_names)
        self.fingertips = list(fingertips)
        self.k = len(self.fingertips)
        self.obj = dict(obj)
        self.mu = None if mu is None else float(mu)
        self.mode_names = list(mode_names) if mode_names is not None else ["roll", "slide", "pure-roll"]
        self._visible_cache: dict[str, bool] = {}

        self.vis[self.root].delete()  # a server may still hold an earlier scene
        self.viz = MeshcatVisualizer(self.model, None, self.visual_model, data=self.data,
                                     visual_data=self.visual_data)
        self.viz.initViewer(viewer=vis)
        self.viz.loadViewerModel(rootNodeName=f"{self.root}/hand")
        self.link_paths = [self.viz.getViewerNodeName(g, pin.GeometryType.VISUAL)
                           for g in self.visual_model.geometryObjects]
        self._link_scales = [np.asarray(g.meshScale, dtype=float) for g in self.visual_model.geometryObjects]
        self._build_environment()
        self._build_object()
        self._build_contacts()

    # -- construction ---------------------------------------------------------------------------------
    def _joint_map(self, joint_names):
        if joint_names is None:
            return None
        index = []
        for name in joint_names:
            if not self.model.existJointName(name):
                raise ViewerError(f"joint '{name}' of the plan is not in URDF {self.urdf.name}")
            j = self.model.joints[self.model.getJointId(name)]
            if j.nq != 1:
                raise ViewerError(f"joint '{name}' has {j.nq} position coordinates: only 1-dof joints are supported")
            index.append(j.idx_q)
        return np.array(index, dtype=int)

    def _node(self, path: str) -> meshcat.Visualizer:
        return self.vis[f"{self.root}/{path}"]

    def _build_environment(self):
        o = self.options
        if o.hide_grid:
            self.vis["/Grid"].set_property("visible", False)
            self.vis["/Axes"].set_property("visible", False)
        if o.background is not None:
            self.vis["/Background"].set_property("top_color", [float(c) for c in o.background[0]])
            self.vis["/Background"].set_property("bottom_color", [float(c) for c in o.background[1]])

    def _build_object(self):
        o = self.options
        geom, T, self.object_radius, self.object_centre = object_geometry(self.obj)
        if geom is not None:
            shape = self._node("object/shape")
            shape.set_object(geom, _material(OBJECT_COLOUR, o.object_opacity, depthWrite=o.object_opacity >= 1.0))
            shape.set_transform(T)
        for name, mark, T in object_markers(self.obj):
            node = self._node(f"object/marks/{name}")
            node.set_object(mark, _material(MARKER_COLOUR))
            node.set_transform(T)

    def _build_contacts(self):
        o = self.options
        self._arrows = {}
        for i in range(self.k):
            base = f"contacts/c{i}"
            for m in self.mode_names:
                colour = MODE_COLOURS.get(m, OTHER_MODE_COLOUR)
                grp = self._node(f"{base}/{m}")
                # the marker is drawn last and over everything (no depth test: three.js draws transparent
                # meshes by renderOrder, then depth), so the mode's colour is seen untinted, never hidden
                # inside the fingertip or behind the translucent object
                grp["point"].set_object(mg.Sphere(o.point_radius),
                                        _material(colour, 1.0, transparent=True, depthTest=False))
                grp["point"].set_property("renderOrder", CONTACT_RENDER_ORDER + 1)
                if o.show_cones and self.mu is not None and self.mu > 0:
                    h = o.cone_height
                    # apex at the contact, opening along the node's +y (the inward normal)
                    grp["cone"].set_object(mg.Cylinder(h, radiusTop=h * self.mu, radiusBottom=0.0),
                                           _material(colour, o.cone_opacity, depthWrite=False))
                    grp["cone"].set_transform(_homogeneous(p=[0.0, h / 2, 0.0]))
                    grp["cone"].set_property("renderOrder", CONTACT_RENDER_ORDER)
            arrows = [_Arrow(f"forces/c{i}", o.arrow_radius, FORCE_COLOUR)]
            if o.show_slip:
                arrows.append(_Arrow(f"slips/c{i}", 0.75 * o.arrow_radius, SLIP_COLOUR))
            for a in arrows:
                node = self._node(a.path)
                node["shaft"].set_object(mg.Cylinder(1.0, a.radius), _material(a.colour))
                node["head"].set_object(mg.Cylinder(a.head_length, radiusTop=0.0, radiusBottom=a.head_radius),
                                        _material(a.colour))
                self._arrows[a.path] = a

    def set_paths(self, points: np.ndarray, object_poses: np.ndarray | None = None):
        """Draw the paths the contacts trace: ``points`` (T, k, 3) in the palm frame, and, given the
        object's poses (T, 7), the same paths fixed on the object's surface."""
        if not self.options.show_paths:
            return
        points = np.asarray(points, dtype=float)
        for i in range(min(self.k, points.shape[1])):
            p = points[:, i, :]
            p = p[np.all(np.isfinite(p), axis=1)]
            if len(p) < 2:
                continue
            self._node(f"paths/c{i}").set_object(
                mg.Line(mg.PointsGeometry(p.T.astype(np.float32)), mg.LineBasicMaterial(color=_rgb_int(PATH_COLOUR))))
            if object_poses is not None:
                body = []
                for pt, pose in zip(points[:, i, :], object_poses):
                    T = pose_matrix(pose)
                    body.append(T[:3, :3].T @ (pt - T[:3, 3]))
                body = np.array(body)
                body = body[np.all(np.isfinite(body), axis=1)]
                self._node(f"object/paths/c{i}").set_object(
                    mg.Line(mg.PointsGeometry(body.T.astype(np.float32)),
                            mg.LineBasicMaterial(color=_rgb_int(BODY_PATH_COLOUR))))

    # -- states ---------------------------------------------------------------------------------------
    def full_q(self, q) -> np.ndarray:
        """The Pinocchio configuration of the plan's joints ``q`` (in ``joint_names`` order)."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if self._q_index is None:
            if q.shape != (self.model.nq,):
                raise ViewerError(f"q has {q.size} entries, the URDF model {self.model.nq}")
            return q
        full = pin.neutral(self.model)
        full[self._q_index] = q
        return full

    def link_placements(self, q) -> list[np.ndarray]:
        """The 4x4 placement (no mesh scale) of every visual geometry at joints ``q``."""
        pin.forwardKinematics(self.model, self.data, self.full_q(q))
        pin.updateGeometryPlacements(self.model, self.data, self.visual_model, self.visual_data)
        return [self.visual_data.oMg[i].homogeneous.copy() for i in range(len(self.link_paths))]

    def _arrow_states(self, a: _Arrow, tail, vec, scale: float, out: dict):
        length = float(np.linalg.norm(vec)) * scale if vec is not None else 0.0
        if vec is None or not np.isfinite(length) or length < 1e-5:
            out[a.path] = NodeState(np.asarray(tail, dtype=float) if tail is not None else np.zeros(3), np.eye(3),
                                    visible=False)
            out[a.path + "/shaft"] = NodeState(np.zeros(3), np.eye(3), np.array([1.0, 1e-6, 1.0]))
            out[a.path + "/head"] = NodeState(np.zeros(3), np.eye(3), np.full(3, 1e-3))
            return
        head = min(a.head_length, 0.5 * length)
        s = head / a.head_length
        shaft = length - head
        out[a.path] = NodeState(np.asarray(tail, dtype=float), _rot_y_to(vec), visible=True)
        out[a.path + "/shaft"] = NodeState(np.array([0.0, shaft / 2, 0.0]), np.eye(3),
                                           np.array([1.0, max(shaft, 1e-6), 1.0]))
        out[a.path + "/head"] = NodeState(np.array([0.0, shaft + head / 2, 0.0]), np.eye(3), np.full(3, s))

    def state(self, q, object_pose, contact_points=None, normals=None, forces=None, modes=None,
              slips=None) -> dict[str, NodeState]:
        """Every animated node's state for one instant.

        Args:
            q: Joints [rad] (``joint_names`` order).
            object_pose: xyz + quaternion (x, y, z, w) in the palm frame.
            contact_points: (k, 3) palm frame; ``None``: no contacts drawn.
            normals: (k, 3) the object's outward normals; ``None``: computed from the object's shape.
            forces: (k, 3) contact forces on the object [N]; ``None``: no arrows.
            modes: (k,) indices into ``mode_names``; ``None``: the first mode.
            slips: (k, 3) slip velocities [m/s]; ``None``: no arrows.

        Returns:
            ``{node path (under the root): NodeState}``.
        """
        out: dict[str, NodeState] = {}
        for path, M, scale in zip(self.link_paths, self.link_placements(q), self._link_scales):
            out[path] = NodeState(M[:3, 3], M[:3, :3], scale if not np.allclose(scale, 1.0) else None)
        T_o = pose_matrix(object_pose)
        out["object"] = NodeState(T_o[:3, 3], T_o[:3, :3])
        pts = None if contact_points is None else np.asarray(contact_points, dtype=float).reshape(-1, 3)
        for i in range(self.k):
            p = None if pts is None or i >= len(pts) or not np.all(np.isfinite(pts[i])) else pts[i]
            n = None
            if p is not None:
                if normals is not None and np.all(np.isfinite(normals[i])):
                    n = np.asarray(normals[i], dtype=float)
                else:
                    nb = object_normal(self.obj, T_o[:3, :3].T @ (p - T_o[:3, 3]))
                    n = None if nb is None else T_o[:3, :3] @ nb
            base = f"contacts/c{i}"
            m = 0 if modes is None else modes[i]
            try:
                m = int(m)
            except (TypeError, ValueError):
                m = 0
            out[base] = NodeState(p if p is not None else np.zeros(3), _rot_y_to(-n) if n is not None else np.eye(3),
                                  visible=p is not None)
            for j, name in enumerate(self.mode_names):
                out[f"{base}/{name}"] = NodeState(visible=(j == m) or (j == 0 and not 0 <= m < len(self.mode_names)))
            f = None if forces is None or p is None else np.asarray(forces[i], dtype=float)
            self._arrow_states(self._arrows[f"forces/c{i}"], p, f, self.options.force_scale, out)
            if f"slips/c{i}" in self._arrows:
                s = None if slips is None or p is None else np.asarray(slips[i], dtype=float)
                self._arrow_states(self._arrows[f"slips/c{i}"], p, s, self.options.slip_scale, out)
        return out

    def show(self, state: dict[str, NodeState]):
        """Send a state to the visualizer (visibility only when it changed)."""
        for path, st in state.items():
            node = self.vis[path] if path.startswith(self.viz.viewerRootNodeName) else self._node(path)
            if st.position is not None:
                node.set_transform(st.matrix())
            if st.visible is not None and self._visible_cache.get(path) is not st.visible:
                node.set_property("visible", bool(st.visible))
                self._visible_cache[path] = bool(st.visible)

    def add_frame(self, animation: Animation, frame: float, state: dict[str, NodeState]):
        """Record a state as animation frame ``frame`` (time ``frame / fps``)."""
        with animation.at_frame(self.vis, frame) as f:
            for path, st in state.items():
                node = f[path] if path.startswith(self.viz.viewerRootNodeName) else f[f"{self.root}/{path}"]
                if st.position is not None:
                    node.set_transform(st.matrix(with_scale=False))
                if st.scale is not None:
                    node.set_property("scale", "vector3", [float(v) for v in st.scale])
                if st.visible is not None:
                    node.set_property("visible", "boolean", bool(st.visible))

    def node_path(self, path: str) -> str:
        """The full meshcat path (``/meshcat/...``) of a key of :meth:`state`."""
        if path.startswith(self.viz.viewerRootNodeName):
            return self.vis[path].path.lower()
        return self.vis[f"{self.root}/{path}"].path.lower()

    # -- camera ---------------------------------------------------------------------------------------
    def scene_points(self, q, object_pose) -> np.ndarray:
        """Corners (M, 3) of the bounding boxes of the hand's visual geometries and of the object, palm
        frame: every point the camera must show."""
        pts = []
        for g, M in zip(self.visual_model.geometryObjects, self.link_placements(q)):
            scale = np.abs(np.asarray(g.meshScale, dtype=float))
            try:
                g.geometry.computeLocalAABB()
                box = g.geometry.aabb_local
                lo, hi = np.asarray(box.min_, dtype=float) * scale, np.asarray(box.max_, dtype=float) * scale
            except Exception:  # a geometry without a bounding box: its origin only
                lo = hi = np.zeros(3)
            pts.append(_box_corners(lo, hi) @ M[:3, :3].T + M[:3, 3])
        T_o = pose_matrix(object_pose)
        lo, hi = object_box(self.obj)
        pts.append(_box_corners(lo, hi) @ T_o[:3, :3].T + T_o[:3, 3])
        out = np.concatenate(pts)
        return out[np.all(np.isfinite(out), axis=1)]

    def bounding_sphere(self, q, object_pose) -> tuple[np.ndarray, float]:
        """Centre and radius [m] of a sphere holding the hand's visual geometry and the object."""
        pts = self.scene_points(q, object_pose)
        centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        return centre, max(float(np.max(np.linalg.norm(pts - centre, axis=1))), 1e-3)

    def frame_camera(self, q, object_pose, aspect: float = CAMERA_ASPECT):
        """Point meshcat's default camera at the hand and the object so that both fill the view.

        The camera looks from ``camera_direction`` (z up); its target is the centre of the scene's
        bounding boxes seen from there (the drawing, node :data:`ROOT`, is shifted by minus the target,
        as meshcat's camera turns about the scene's origin), and its distance the least at which every corner of those
        boxes lies inside ``camera_margin`` of the view's half-width and half-height (vertical field
        of view :data:`CAMERA_FOV`, width / height ``aspect``)."""
        pts = self.scene_points(q, object_pose)
        d = np.asarray(self.options.camera_direction, dtype=float)
        d = d / np.linalg.norm(d)
        world_up = np.array([0.0, 0.0, 1.0])
        right = np.cross(-d, world_up)
        if np.linalg.norm(right) < 1e-9:  # looking straight down or up: the palm y axis is up
            right = np.cross(-d, [0.0, 1.0, 0.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, -d)
        c = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        x, y = (pts - c) @ right, (pts - c) @ up
        c = c + right * 0.5 * (x.max() + x.min()) + up * 0.5 * (y.max() + y.min())
        rel = pts - c
        x, y, z = rel @ right, rel @ up, rel @ d  # z: towards the camera
        m = self.options.camera_margin
        tan_v = math.tan(math.radians(CAMERA_FOV) / 2) * m
        tan_h = tan_v * aspect
        # a point at depth D - z from the camera fits when |x| <= (D - z) tan_h and |y| <= (D - z) tan_v
        dist = float(np.max(np.maximum(z + np.abs(x) / tan_h, z + np.abs(y) / tan_v)))
        dist = max(dist, float(np.max(z)) + 1e-3, 1e-3)
        offset = d * dist
        self.camera = {"target": c, "position": c + offset}
        # meshcat's orbit controls look at the scene's origin (their target cannot be set from here):
        # the drawing is shifted by -c, so the origin is the target c. /Cameras/default's child "rotated"
        # turns three.js' y-up into z-up, so an offset (x, y, z) is (x, z, -y) in the camera's parent frame.
        self.vis[self.root].set_transform(_homogeneous(p=-c))
        self.vis["/Cameras/default"].set_transform(np.eye(4))
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(offset[0]), float(offset[2]), float(-offset[1])])
        self.vis["/Cameras/default/rotated/<object>"].set_property("zoom", 1.0)
        self.vis["/Cameras/default/rotated/<object>"].set_property("near", max(1e-3, 0.01 * dist))


# ----------------------------------------------------------------------------------------------------
# A plan
# ----------------------------------------------------------------------------------------------------
def resolve_urdf(meta: dict, result_path=None) -> Path:
    """The URDF of a plan: ``meta["urdf"]["path"]`` (absolute, or relative to the result file), else a
    URDF of the same name shipped with handplan. Warns when its sha256 differs from the plan's.

    Raises:
        ViewerError: If no such file exists.
    """
    info = meta.get("urdf") or {}
    raw = info.get("path") if isinstance(info, dict) else info
    if not raw:
        raise ViewerError("the plan's meta has no urdf.path: cannot draw the hand")
    if str(raw).startswith("package://"):
        from . import hands
        try:
            raw = str(hands.resolve_package_uri(str(raw), meta_package_dirs(meta)))
        except (AttributeError, HandplanError) as err:
            raise ViewerError(f"cannot find the plan's URDF {raw}: {err}") from None
    candidates = [Path(raw)]
    if not Path(raw).is_absolute() and result_path is not None:
        candidates.insert(0, Path(result_path).resolve().parent / raw)
    try:
        from .hands import urdf_dir
        candidates.append(urdf_dir() / Path(raw).name)
    except HandplanError:
        pass
    for c in candidates:
        if c.is_file():
            want = info.get("sha256") if isinstance(info, dict) else None
            if want and hashlib.sha256(c.read_bytes()).hexdigest() != want:
                warnings.warn(f"URDF {c} differs from the one the plan was made with (sha256 mismatch): the hand "
                              "may be drawn wrongly", stacklevel=2)
            return c.resolve()
    raise ViewerError(f"the plan's URDF {raw} was not found (looked in: {', '.join(str(c) for c in candidates)})")


def scene_for_result(vis: meshcat.Visualizer, result, options: ViewOptions | None = None) -> HandScene:
    """Build a plan's scene on ``vis`` (paths drawn, camera framed, state 0 shown)."""
    meta = result.meta
    urdf = resolve_urdf(meta, result.path)
    scene = HandScene(vis, urdf, meta.get("fingertips", []), meta.get("object", {}),
                      mu=meta.get("mu"), mode_names=meta.get("mode_names"), joint_names=meta.get("joint_names"),
                      package_dirs=trusted_package_dirs(meta, result.path, urdf), options=options)
    scene.set_paths(result.contact_point, result.object_pose)
    scene.frame_camera(result.q[0], result.object_pose[0])
    scene.show(result_state(scene, result, 0))
    return scene


def trusted_package_dirs(meta: dict, result_path, urdf) -> list[str]:
    """The package folders a plan's ``meta`` names (:func:`meta_package_dirs`) that lie inside the result
    file's folder or the URDF's: a plan is data from anywhere, and may not open the rest of the disk to
    its URDF's meshes (the others are ignored)."""
    bases = [Path(urdf).resolve().parent] + ([Path(result_path).resolve().parent] if result_path else [])
    out = []
    for d in meta_package_dirs(meta):
        real = Path(os.path.realpath(d))
        if any(real == b or b in real.parents for b in bases):
            out.append(str(real))
    return out


def result_state(scene: HandScene, result, i: int) -> dict[str, NodeState]:
    """State ``i`` of a plan: its saved state with the step arrays of step ``min(i, N - 1)``."""
    N = result.n_steps
    j = min(i, N - 1) if N > 0 else None
    return scene.state(result.q[i], result.object_pose[i], result.contact_point[i], result.object_normal[i],
                       None if j is None else result.contact_force[j], None if j is None else result.mode[j],
                       None if j is None else result.slip_velocity[j])


def build_animation(scene: HandScene, result, speed: float = 1.0) -> Animation:
    """The plan's animation: one frame per saved state (N+1), at ``frame = (t[i] - t[0]) * fps`` with
    ``fps = 1 / dt``, so that it plays at real time and each frame sits at its saved time.

    Args:
        speed: Playback speed (``fps = speed / dt``): 1 is real time, 0.1 ten times slower.
    """
    if not (math.isfinite(speed) and speed > 0):
        raise ViewerError(f"the playback speed must be a positive number, got {speed}")
    dt = float(result.meta.get("dt") or (np.diff(result.t).mean() if len(result.t) > 1 else 1.0))
    fps = 1.0 / dt
    # a clip's time is frame / framerate: (t[i] - t[0]) / speed
    anim = Animation(default_framerate=fps * speed)
    t = np.asarray(result.t, dtype=float)
    for i in range(len(t)):
        frame = float(round((t[i] - t[0]) * fps, 9))
        scene.add_frame(anim, frame, result_state(scene, result, i))
    return anim


def _legend(result, scene: HandScene, title: str) -> str:
    o = scene.options
    rows = [f"<b>{html_lib.escape(title)}</b>"]
    def swatch(m):
        rgb = ",".join(str(int(255 * c)) for c in MODE_COLOURS.get(m, OTHER_MODE_COLOUR))
        return f'<span class="sw" style="background:rgb({rgb})"></span>{html_lib.escape(m)}'

    modes = " ".join(swatch(m) for m in scene.mode_names)
    rows.append(f"contact mode: {modes}")
    rows.append(f"force arrows {o.force_scale * 1000:g} mm/N, slip arrows {o.slip_scale * 1000:g} mm per m/s")
    if scene.mu is not None:
        rows.append(f"friction cones: &mu; = {scene.mu:g}")
    N = result.n_steps
    rows.append(f"{N} steps, dt = {result.meta.get('dt')} s, t = {result.t[0]:g} to {result.t[-1]:g} s")
    if result.stopped:
        reason = html_lib.escape(str(result.stopped.get("reason")))
        rows.append(f"stopped at step {result.stopped.get('step')}: {reason}")
    return '<div id="handplan-legend">' + "<br>".join(rows) + "</div>"


def export_html(result_path, html_path, options: ViewOptions | None = None, frame: int | None = None,
                loop: bool = True, speed: float = 1.0) -> Path:
    """Write a plan's scene and animation as one self-contained HTML file that opens offline.

    Args:
        result_path: A ``handplan-result/1`` file.
        html_path: The page to write.
        options: :class:`ViewOptions`.
        frame: ``None``: the animation (one frame per saved state, real time); a state index: a still
            picture of that state (negative counts from the end), no animation.
        loop: Repeat the animation forever (else play it once).
        speed: Playback speed: 1 is real time (see :func:`build_animation`).

    Returns:
        The path written.

    Raises:
        ViewerError: If the plan's URDF is missing, or the page would need the web (it never should).
    """
    result = read_result(result_path)
    vis = recording_visualizer()
    scene = scene_for_result(vis, result, options)
    if frame is not None:
        n = len(result.t)
        i = frame + n if frame < 0 else frame
        if not 0 <= i < n:
            raise ViewerError(f"frame {frame} is not a state of the plan (it has {n} states: 0 to {n - 1})")
        scene.show(result_state(scene, result, i))
    else:
        vis.set_animation(build_animation(scene, result, speed), play=True, repetitions=math.inf if loop else 1)
    title = f"handplan: {Path(result_path).name}"
    page = vis.window.get_scene(title=title, overlay=_legend(result, scene, title))
    urls = external_urls(page)
    if urls:
        raise ViewerError(f"the page would fetch {urls}: refusing to write a page that needs the web")
    html_path = Path(html_path)
    html_path.parent.mkdir(parents=True, exist_ok=True)
    html_path.write_text(page, encoding="utf-8")
    return html_path


@dataclass
class ViewSession:
    """A plan served by a meshcat server (:func:`view`)."""

    vis: meshcat.Visualizer
    scene: HandScene
    url: str

    def close(self):
        """Stop the meshcat server this session started."""
        proc = getattr(self.vis.window, "server_proc", None)
        if proc is not None and proc.poll() is None:
            proc.terminate()
            proc.wait()


def _start_visualizer(zmq_url=None, host: str = "127.0.0.1", port: int | None = None) -> meshcat.Visualizer:
    """A visualizer on a new :mod:`handplan.meshcat_server` (web server on ``host:port``, 127.0.0.1 by
    default, a warning on stderr beyond it; it ends with this process), or on the server at ``zmq_url``."""
    import contextlib
    import io

    from .meshcat_server import exposure_warning, start_server

    server = None
    try:
        if zmq_url is None:
            server = start_server(host, port)
            zmq_url = server.zmq_url
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL: the caller says it once
            vis = meshcat.Visualizer(zmq_url=zmq_url)
    except Exception as err:  # zmq/tornado errors when the server cannot start
        if server is not None:
            server.stop()
        raise ViewerError(f"cannot start the meshcat server on {host}:{port or 7000}: {err}") from None
    if server is not None:
        vis.window.server_proc = server.proc
        vis.window.web_url = server.web_url
        warning = exposure_warning(host, int(server.web_url.rsplit(":", 1)[1].split("/")[0]))
        if warning:
            print(f"handplan: {warning}", file=sys.stderr, flush=True)
    return vis


def view(result_path, open_browser: bool = True, block: bool = True, zmq_url: str | None = None,
         options: ViewOptions | None = None, loop: bool = True, speed: float = 1.0, host: str = "127.0.0.1",
         port: int | None = None) -> ViewSession:
    """Serve a plan's scene and animation with meshcat (``handplan view RESULT.npz``).

    Starts a meshcat server (ZMQ, and a local web server for meshcat's own page: nothing is fetched
    from the internet), or uses the one at ``zmq_url``, and prints the URL to open.

    Args:
        result_path: A ``handplan-result/1`` file.
        open_browser: Open the URL in the default browser.
        block: Wait until Ctrl-C, then stop the server; else return at once (the server runs on).
        zmq_url: An already running meshcat server (``meshcat-server``), e.g. ``tcp://127.0.0.1:6000``.
        options: :class:`ViewOptions`.
        loop: Repeat the animation.
        speed: Playback speed: 1 is real time (see :func:`build_animation`).
        host: Address the web server listens on: 127.0.0.1 (this machine only, the default); another
            address (``0.0.0.0``: every interface) shows the plan to anyone who can reach it, with a warning.
        port: Its port (default: the first free one from 7000).

    Returns:
        The :class:`ViewSession` (``close()`` stops the server).
    """
    result = read_result(result_path)
    vis = _start_visualizer(zmq_url, host, port)
    try:
        scene = scene_for_result(vis, result, options)
        vis.set_animation(build_animation(scene, result, speed), play=True, repetitions=math.inf if loop else 1)
    except BaseException:
        ViewSession(vis, None, "").close()
        raise
    session = ViewSession(vis, scene, vis.url())
    print(f"handplan view: {Path(result_path).name} at {session.url}", flush=True)
    if open_browser:
        vis.open()
    if block:
        print("handplan view: press Ctrl-C to stop the server", flush=True)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt as err:  # Ctrl-C ends the view; SIGTERM, SIGHUP end the command (143, 129)
            if getattr(err, "name", "SIGINT") != "SIGINT":
                raise
        finally:
            session.close()
    return session


# ----------------------------------------------------------------------------------------------------
# While planning
# ----------------------------------------------------------------------------------------------------
class LiveView:
    """The scene updated while planning (``handplan run --view``).

    Args:
        hand_urdf_path: The hand's URDF.
        fingertips_meta: One entry per contact (``[tip.meta() for tip in hand.fingertips]``).
        object_meta: ``obj.meta()``: the object's ``shape`` and parameters.
        mu: Friction coefficient (cones); ``None``: no cones.
        mode_names: Names of the mode indices (default roll, slide, pure-roll).
        joint_names: Order of ``q`` (default: the URDF model's).
        vis: A meshcat visualizer to draw on; default: start a meshcat server (or connect to ``zmq_url``).
        zmq_url: An already running meshcat server.
        host, port: Where a started server's web page listens (127.0.0.1 by default; see :func:`view`).
        open_browser: Open the viewer's URL in the default browser.
        options: :class:`ViewOptions`.
        trail: Number of past contact points kept in the drawn paths.
        every: :meth:`on_step` draws every ``every``-th step (and step 0).

    Use :meth:`update` with each state, or :meth:`for_planner` and :meth:`on_step` as the planner's
    ``on_step`` callback; then :meth:`play` to replay the finished plan and :meth:`hold` to keep the
    server up until Ctrl-C.
    """

    def __init__(self, hand_urdf_path, fingertips_meta, object_meta, mu: float | None = None,
                 mode_names: Sequence[str] | None = None, joint_names: Sequence[str] | None = None,
                 vis: meshcat.Visualizer | None = None, zmq_url: str | None = None, open_browser: bool = False,
                 options: ViewOptions | None = None, trail: int = 2000, package_dirs: Sequence[str] = (),
                 every: int = 1, host: str = "127.0.0.1", port: int | None = None):
        self._own = vis is None
        self.every = max(1, int(every))
        self.vis = _start_visualizer(zmq_url, host, port) if vis is None else vis
        self.scene = HandScene(self.vis, hand_urdf_path, fingertips_meta, object_meta, mu=mu, mode_names=mode_names,
                               joint_names=joint_names, options=options, package_dirs=package_dirs)
        self.url = getattr(self.vis.window, "web_url", None)
        self.trail = int(trail)
        self._points: list[np.ndarray] = []
        self._poses: list[np.ndarray] = []
        self._framed = False
        self._planner = None
        if self._own:
            print(f"handplan: live view at {self.url}", flush=True)
        if open_browser and self.url:
            self.vis.open()

    def update(self, q, object_pose, contact_points=None, forces=None, modes=None, normals=None, slips=None):
        """Show one state (see :meth:`HandScene.state` for the arguments)."""
        object_pose = np.asarray(object_pose, dtype=float)
        if not self._framed:
            self.scene.frame_camera(q, object_pose)
            self._framed = True
        self.scene.show(self.scene.state(q, object_pose, contact_points, normals, forces, modes, slips))
        if contact_points is not None:
            self._points.append(np.asarray(contact_points, dtype=float).reshape(self.scene.k, 3))
            self._poses.append(object_pose)
            self._points, self._poses = self._points[-self.trail:], self._poses[-self.trail:]
            if len(self._points) >= 2:
                self.scene.set_paths(np.array(self._points), np.array(self._poses))

    def reset(self):
        """Forget the drawn paths."""
        self._points, self._poses = [], []

    # -- the planner's callback -------------------------------------------------------------------------
    @classmethod
    def for_planner(cls, planner, **kw) -> "LiveView":
        """A live view of ``planner`` (a :class:`handplan.planner.Planner`), showing its initial state;
        pass :meth:`on_step` as ``planner.run(on_step=...)``."""
        hand = planner.hand
        live = cls(hand.urdf_path, [t.meta() for t in hand.fingertips], planner.obj.meta(), mu=planner.settings.mu,
                   joint_names=hand.joint_names, package_dirs=hand.package_dirs, **kw)
        live.attach(planner)
        return live

    def attach(self, planner):
        """Follow ``planner``: :meth:`on_step` rebuilds each state from the step's record."""
        from .contact import find_contacts
        from .hand import HandModel

        self._planner = planner
        # a copy of the hand: solving the contacts must not touch the planner's kinematics data
        self._hand = HandModel(planner.hand.urdf_path, planner.hand.fingertips, planner.hand.package_dirs)
        self._find_contacts = find_contacts
        self._start()

    def _start(self):
        p = self._planner
        self._q = np.array(p.q0, dtype=float)
        T = p.motion.pose(0.0)
        self._guesses = [(c.contact.u_object, c.contact.u_finger) for c in p.contacts0]
        self.reset()
        self.update(self._q, self._pose(T), [c.point for c in p.contacts0],
                    normals=[c.frame[:, 2] for c in p.contacts0])

    @staticmethod
    def _pose(T) -> np.ndarray:
        return np.concatenate((T.translation, pin.Quaternion(T.rotation).coeffs()))

    def on_step(self, step: int, record: dict):
        """The planner's ``on_step(step, record)`` callback: draws the state after step ``step``.

        The joints are integrated from ``record["qdot"]`` as the planner does, the object's pose comes
        from the planner's motion, the contacts are solved on a copy of the hand (or taken from
        ``record["q"]``, ``record["object_pose"]``, ``record["contact_point"]`` when the record has them).
        The forces, modes and slips drawn are those of step ``step``.
        """
        p = self._planner
        if p is None:
            raise ViewerError("LiveView.on_step needs a planner: make the view with LiveView.for_planner(planner)")
        if step == 0:
            self._start()
        dt = p.settings.dt
        if "q" in record:
            q = np.asarray(record["q"], dtype=float)
        else:
            q = pin.integrate(p.hand.model, self._q, np.asarray(record["qdot"], dtype=float) * dt)
        self._q = q
        if step % self.every and step != 0:
            return
        if "object_pose" in record:
            pose = np.asarray(record["object_pose"], dtype=float)
            T = pin.XYZQUATToSE3(pose)
        else:
            T = p.motion.pose((step + 1) * dt)
            pose = self._pose(T)
        points = normals = None
        if "contact_point" in record:
            points = np.asarray(record["contact_point"], dtype=float)
            normals = record.get("object_normal")
        else:
            try:
                cs = self._find_contacts(self._hand, q, p.obj, T.rotation, T.translation, tolerance=math.inf,
                                         guesses=self._guesses)
                self._guesses = [(c.contact.u_object, c.contact.u_finger) for c in cs]
                points = np.array([c.point for c in cs])
                normals = np.array([c.frame[:, 2] for c in cs])
            except HandplanError:
                points = None
        self.update(q, pose, points, forces=record.get("contact_force"), modes=record.get("mode"),
                    normals=normals, slips=record.get("slip_velocity"))

    def play(self, result, speed: float = 1.0, loop: bool = True):
        """Replace the live drawing by a finished plan (a :class:`handplan.results.Result`): its whole
        contact paths and its animation (:func:`build_animation`)."""
        self.scene.set_paths(result.contact_point, result.object_pose)
        self.scene.show(result_state(self.scene, result, len(result.t) - 1))
        self.vis.set_animation(build_animation(self.scene, result, speed), play=True,
                               repetitions=math.inf if loop else 1)

    def hold(self):
        """Keep the meshcat server up until Ctrl-C, then stop it."""
        if self.url:  # the URL was printed when the view started
            print("handplan: the view stays up: press Ctrl-C to stop it", flush=True)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        finally:
            self.close()

    def close(self):
        """Stop the meshcat server this view started."""
        proc = getattr(self.vis.window, "server_proc", None)
        if self._own and proc is not None and proc.poll() is None:
            proc.terminate()
            proc.wait()


# ----------------------------------------------------------------------------------------------------
# A plan and its MuJoCo replay, side by side
# ----------------------------------------------------------------------------------------------------
def export_replay_html(sim, html_path, options: ViewOptions | None = None, loop: bool = True,
                       speed: float = 1.0) -> Path:
    """Write the plan (left) and its MuJoCo replay (right, :func:`handplan.simulate`) side by side as one
    self-contained HTML animation: the same hand and object, the plan's joints and object pose on the
    left with its contacts, forces and cones, MuJoCo's on the right, one frame per recorded instant
    (the hold first).

    Args:
        sim: A :class:`handplan.simulation.Simulation`.
        html_path: The page to write.
        options: :class:`ViewOptions` (the plan's drawing; the replay has no cones or arrows).
        loop: Repeat the animation forever.
        speed: Playback speed (1: real time).

    Returns:
        The path written.
    """
    if not (math.isfinite(speed) and speed > 0):
        raise ViewerError(f"the playback speed must be a positive number, got {speed}")
    result = sim.result
    meta = result.meta
    urdf = resolve_urdf(meta, result.path)
    vis = recording_visualizer()
    common = dict(mode_names=meta.get("mode_names"), joint_names=meta.get("joint_names"),
                  package_dirs=trusted_package_dirs(meta, result.path, urdf), options=options)
    plan = HandScene(vis, urdf, meta.get("fingertips", []), meta.get("object", {}), mu=meta.get("mu"),
                     root=f"{ROOT}/plan", **common)
    replay = HandScene(vis, urdf, meta.get("fingertips", []), meta.get("object", {}), mu=None,
                       root=f"{ROOT}/replay", **common)
    plan.set_paths(result.contact_point, result.object_pose)
    # the camera framed on the plan, then both drawings moved apart along the view's horizontal
    plan.frame_camera(result.q[0], result.object_pose[0])
    target, position = plan.camera["target"], plan.camera["position"]
    d = (position - target) / np.linalg.norm(position - target)
    right = np.cross(-d, [0.0, 0.0, 1.0])
    right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([1.0, 0.0, 0.0])
    pts = plan.scene_points(result.q[0], result.object_pose[0]) @ right
    half = 0.6 * float(pts.max() - pts.min())
    vis[f"{ROOT}/plan"].set_transform(_homogeneous(p=-target - half * right))
    vis[f"{ROOT}/replay"].set_transform(_homogeneous(p=-target + half * right))
    offset = 2.0 * (position - target)
    vis["/Cameras/default/rotated/<object>"].set_property("position", [float(offset[0]), float(offset[2]),
                                                                       float(-offset[1])])
    fps = speed / result.dt
    anim = Animation(default_framerate=fps)
    steps = sim.plan_step
    last = 0
    for s in range(len(sim.t)):
        i = min(max(s - sim.hold_samples, 0), result.n_steps)  # the plan's state (its first during the hold)
        last = s if sim.valid[s] else last
        plan.add_frame(anim, float(s), plan.state(result.q[i], result.object_pose[i], result.contact_point[i],
                                                  result.object_normal[i], result.contact_force[steps[s]],
                                                  result.mode[steps[s]], result.slip_velocity[steps[s]]))
        replay.add_frame(anim, float(s), replay.state(sim.q[last], sim.object_pose[last]))
    vis.set_animation(anim, play=True, repetitions=math.inf if loop else 1)
    d = sim.summary_dict()
    name = Path(result.path).name if result.path is not None else "the plan"
    title = f"handplan: {name} and its MuJoCo replay"
    verdict = ("DROPPED: " + d["drop"]["message"]) if d["dropped"] else "not dropped"
    rows = [f"<b>{html_lib.escape(title)}</b>", "left: the plan; right: MuJoCo's replay "
            f"({html_lib.escape(d['mode'])}), the hold first ({sim.settings.hold:g} s)",
            f"object error: max {1e3 * d['position_error_max_m']:.3g} mm, {d['orientation_error_max_deg']:.3g} deg",
            html_lib.escape(verdict)]
    page = vis.window.get_scene(title=title, overlay='<div id="handplan-legend">' + "<br>".join(rows) + "</div>")
    urls = external_urls(page)
    if urls:
        raise ViewerError(f"the page would fetch {urls}: refusing to write a page that needs the web")
    html_path = Path(html_path)
    html_path.parent.mkdir(parents=True, exist_ok=True)
    html_path.write_text(page, encoding="utf-8")
    return html_path


__all__ = ["HandScene", "LiveView", "MODE_COLOURS", "NodeState", "OBJECT_COLOUR", "SceneRecorder", "ViewOptions",
           "ViewSession", "ViewerError", "build_animation", "export_html", "export_replay_html", "external_urls",
           "meta_package_dirs",
           "object_geometry", "object_normal", "package_dirs_for", "pose_matrix", "recording_visualizer",
           "resolve_urdf", "result_state", "scene_for_result", "scene_html", "view"]
