"""The scene: the hand, the object and the contacts drawn on a meshcat visualizer (:class:`HandScene`).

The hand is its URDF's visual geometry, placed by Pinocchio's forward kinematics at the joints it is
given (a plan's saved ``q``); the object is placed at the pose it is given (``object_pose``); each
contact's marker, cone and arrows at the contact point, normal, force, mode and slip it is given
(``contact_point``, ``object_normal``, ``contact_force``, ``mode``, ``slip_velocity``). A released contact
(finger gaiting: not ``active``, or in the mode ``free``) draws no marker, cone or arrow; its fingertip moves
with the joints as every link does. Nothing here solves for contacts: the scene draws the states it is
handed.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation
from numpy.typing import ArrayLike

from handplan.model.urdf_safety import confined_urdf_xml
from handplan.plots.common import FREE_MODE, contact_active
from handplan.results import Result
from handplan.viewer.base import (
    BODY_PATH_COLOUR,
    CAMERA_ASPECT,
    CAMERA_FOV,
    CONTACT_RENDER_ORDER,
    FORCE_COLOUR,
    MARKER_COLOUR,
    MODE_COLOURS,
    OBJECT_COLOUR,
    OTHER_MODE_COLOUR,
    PATH_COLOUR,
    ROOT,
    SLIP_COLOUR,
    ViewerError,
    ViewOptions,
    homogeneous,
    material,
    pose_matrix,
    rgb_int,
    rot_y_to,
)
from handplan.viewer.object import box_corners, object_box, object_geometry, object_markers, object_normal
from handplan.viewer.urdf import package_dirs_for

#: One row (a value, a vector) per contact: an array or a list.
_PerContact = Sequence | np.ndarray

#: The mode names of a scene not told them (the planner's ``MODE_NAMES``, saved codes 0-3).
DEFAULT_MODE_NAMES = ("roll", "slide", "pure-roll", FREE_MODE)


@dataclass
class NodeState:
    """The animated properties of one meshcat node: pose (palm frame or parent node), scale, visibility."""

    position: np.ndarray | None = None
    rotation: np.ndarray | None = None
    scale: np.ndarray | None = None
    visible: bool | None = None

    def matrix(self, with_scale: bool = True) -> np.ndarray:
        return homogeneous(self.rotation, self.position, self.scale if with_scale else None)


@dataclass
class _Arrow:
    path: str
    radius: float
    colour: tuple
    head_length: float = field(init=False)
    head_radius: float = field(init=False)

    def __post_init__(self) -> None:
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
        mode_names: ``meta["mode_names"]`` (default roll, slide, pure-roll, free: the planner's).
            The ``free`` mode (a released contact) has no marker or cone.
        joint_names: ``meta["joint_names"]``: the columns of ``q`` (default: the URDF model's order).
        package_dirs: Extra folders for ``package://`` paths (see :func:`package_dirs_for`).
        options: :class:`ViewOptions`.
        root: meshcat node under which the scene is drawn.

    Raises:
        ViewerError: If the URDF is missing or cannot be parsed, or a joint name is not in it.
    """

    def __init__(self, vis: meshcat.Visualizer, urdf: str | os.PathLike, fingertips: Sequence[dict], obj: dict,
                 mu: float | None = None, mode_names: Sequence[str] | None = None,
                 joint_names: Sequence[str] | None = None, package_dirs: Sequence[str] = (),
                 options: ViewOptions | None = None, root: str = ROOT) -> None:
        from pinocchio.visualize import MeshcatVisualizer

        self.vis = vis
        self.options = options or ViewOptions()
        self.root = root.strip("/")
        self.urdf = Path(urdf)
        if not self.urdf.is_file():
            raise ViewerError(f"URDF file not found: {self.urdf}")
        self.package_dirs = package_dirs_for(self.urdf, package_dirs)
        # every mesh path checked and made absolute first: Pinocchio reads only files inside the URDF's
        # folder or its package folders (handplan.model.urdf_safety), and resolves nothing itself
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
        self.mode_names = list(mode_names) if mode_names is not None else list(DEFAULT_MODE_NAMES)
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
    def _joint_map(self, joint_names: Sequence[str] | None) -> np.ndarray | None:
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

    def _build_environment(self) -> None:
        o = self.options
        if o.hide_grid:
            self.vis["/Grid"].set_property("visible", False)
            self.vis["/Axes"].set_property("visible", False)
        if o.background is not None:
            self.vis["/Background"].set_property("top_color", [float(c) for c in o.background[0]])
            self.vis["/Background"].set_property("bottom_color", [float(c) for c in o.background[1]])

    def _build_object(self) -> None:
        o = self.options
        geom, T, self.object_radius, self.object_centre = object_geometry(self.obj)
        if geom is not None:
            shape = self._node("object/shape")
            shape.set_object(geom, material(OBJECT_COLOUR, o.object_opacity, depthWrite=o.object_opacity >= 1.0))
            shape.set_transform(T)
        for name, mark, T in object_markers(self.obj):
            node = self._node(f"object/marks/{name}")
            node.set_object(mark, material(MARKER_COLOUR))
            node.set_transform(T)

    def _drawn_modes(self) -> list[str]:
        """The modes with a marker and a cone: all but ``free`` (a released contact draws nothing)."""
        return [m for m in self.mode_names if m != FREE_MODE]

    def _build_contacts(self) -> None:
        o = self.options
        self._arrows = {}
        for i in range(self.k):
            base = f"contacts/c{i}"
            for m in self._drawn_modes():
                colour = MODE_COLOURS.get(m, OTHER_MODE_COLOUR)
                grp = self._node(f"{base}/{m}")
                # the marker is drawn last and over everything (no depth test: three.js draws transparent
                # meshes by renderOrder, then depth), so the mode's colour is seen untinted, never hidden
                # inside the fingertip or behind the translucent object
                grp["point"].set_object(mg.Sphere(o.point_radius),
                                        material(colour, 1.0, transparent=True, depthTest=False))
                grp["point"].set_property("renderOrder", CONTACT_RENDER_ORDER + 1)
                if o.show_cones and self.mu is not None and self.mu > 0:
                    h = o.cone_height
                    # apex at the contact, opening along the node's +y (the inward normal)
                    grp["cone"].set_object(mg.Cylinder(h, radiusTop=h * self.mu, radiusBottom=0.0),
                                           material(colour, o.cone_opacity, depthWrite=False))
                    grp["cone"].set_transform(homogeneous(p=[0.0, h / 2, 0.0]))
                    grp["cone"].set_property("renderOrder", CONTACT_RENDER_ORDER)
            arrows = [_Arrow(f"forces/c{i}", o.arrow_radius, FORCE_COLOUR)]
            if o.show_slip:
                arrows.append(_Arrow(f"slips/c{i}", 0.75 * o.arrow_radius, SLIP_COLOUR))
            for a in arrows:
                node = self._node(a.path)
                node["shaft"].set_object(mg.Cylinder(1.0, a.radius), material(a.colour))
                node["head"].set_object(mg.Cylinder(a.head_length, radiusTop=0.0, radiusBottom=a.head_radius),
                                        material(a.colour))
                self._arrows[a.path] = a

    def set_paths(self, points: np.ndarray, object_poses: np.ndarray | None = None,
                  touching: np.ndarray | None = None) -> None:
        """Draw the paths the contacts trace: ``points`` (T, k, 3) in the palm frame, and, given the
        object's poses (T, 7), the same paths fixed on the object's surface. ``touching`` (T, k): false
        where a contact is released (finger gaiting); its path has a gap there, as at non-finite points."""
        if not self.options.show_paths:
            return
        points = np.array(points, dtype=float)
        if touching is not None:
            points[~np.asarray(touching, dtype=bool)] = np.nan
        for i in range(min(self.k, points.shape[1])):
            p = points[:, i, :]
            line = _path_line(p, PATH_COLOUR)
            if line is None:
                continue
            self._node(f"paths/c{i}").set_object(line)
            if object_poses is not None:
                body = []
                for pt, pose in zip(points[:, i, :], object_poses):
                    T = pose_matrix(pose)
                    body.append(T[:3, :3].T @ (pt - T[:3, 3]))
                line = _path_line(np.array(body), BODY_PATH_COLOUR)
                if line is not None:
                    self._node(f"object/paths/c{i}").set_object(line)

    # -- states ---------------------------------------------------------------------------------------
    def full_q(self, q: ArrayLike) -> np.ndarray:
        """The Pinocchio configuration of the plan's joints ``q`` (in ``joint_names`` order)."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if self._q_index is None:
            if q.shape != (self.model.nq,):
                raise ViewerError(f"q has {q.size} entries, the URDF model {self.model.nq}")
            return q
        full = pin.neutral(self.model)
        full[self._q_index] = q
        return full

    def link_placements(self, q: ArrayLike) -> list[np.ndarray]:
        """The 4x4 placement (no mesh scale) of every visual geometry at joints ``q``."""
        pin.forwardKinematics(self.model, self.data, self.full_q(q))
        pin.updateGeometryPlacements(self.model, self.data, self.visual_model, self.visual_data)
        return [self.visual_data.oMg[i].homogeneous.copy() for i in range(len(self.link_paths))]

    def _arrow_states(self, a: _Arrow, tail: ArrayLike | None, vec: ArrayLike | None, scale: float, out: dict) -> None:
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
        out[a.path] = NodeState(np.asarray(tail, dtype=float), rot_y_to(vec), visible=True)
        out[a.path + "/shaft"] = NodeState(np.array([0.0, shaft / 2, 0.0]), np.eye(3),
                                           np.array([1.0, max(shaft, 1e-6), 1.0]))
        out[a.path + "/head"] = NodeState(np.array([0.0, shaft + head / 2, 0.0]), np.eye(3), np.full(3, s))

    def state(self, q: ArrayLike, object_pose: ArrayLike, contact_points: _PerContact | None = None,
              normals: _PerContact | None = None, forces: _PerContact | None = None, modes: _PerContact | None = None,
              slips: _PerContact | None = None, active: _PerContact | None = None) -> dict[str, NodeState]:
        """Every animated node's state for one instant.

        Args:
            q: Joints [rad] (``joint_names`` order).
            object_pose: xyz + quaternion (x, y, z, w) in the palm frame.
            contact_points: (k, 3) palm frame; ``None``: no contacts drawn.
            normals: (k, 3) the object's outward normals; ``None``: computed from the object's shape.
            forces: (k, 3) contact forces on the object [N]; ``None``: no arrows.
            modes: (k,) indices into ``mode_names``; ``None``: the first mode.
            slips: (k, 3) slip velocities [m/s]; ``None``: no arrows.
            active: (k,) whether each contact is held; ``None``: all are. A released contact (not active,
                or in the mode ``free``) draws no marker, cone or arrow.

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
            if p is not None and not self.contact_held(i, modes, active):
                p = None  # released: nothing drawn at its closest point
            n = None
            if p is not None:
                if normals is not None and np.all(np.isfinite(normals[i])):
                    n = np.asarray(normals[i], dtype=float)
                else:
                    # not given (a live planner's step record carries no normals): derived from what is
                    # drawn, the contact point and the object's pose, and meta.object's shape; nothing is solved
                    nb = object_normal(self.obj, T_o[:3, :3].T @ (p - T_o[:3, 3]))
                    n = None if nb is None else T_o[:3, :3] @ nb
            base = f"contacts/c{i}"
            m = 0 if modes is None else modes[i]
            try:
                m = int(m)
            except (TypeError, ValueError):
                m = 0
            out[base] = NodeState(p if p is not None else np.zeros(3), rot_y_to(-n) if n is not None else np.eye(3),
                                  visible=p is not None)
            for j, name in enumerate(self.mode_names):  # the free mode's group: empty, always hidden
                shown = (j == m) or (j == 0 and not 0 <= m < len(self.mode_names))
                out[f"{base}/{name}"] = NodeState(visible=shown and name != FREE_MODE)
            f = None if forces is None or p is None else np.asarray(forces[i], dtype=float)
            self._arrow_states(self._arrows[f"forces/c{i}"], p, f, self.options.force_scale, out)
            if f"slips/c{i}" in self._arrows:
                s = None if slips is None or p is None else np.asarray(slips[i], dtype=float)
                self._arrow_states(self._arrows[f"slips/c{i}"], p, s, self.options.slip_scale, out)
        return out

    def contact_held(self, i: int, modes: Sequence | np.ndarray | None, active: Sequence | np.ndarray | None) -> bool:
        """Whether contact ``i`` is held: ``active[i]`` (true when not given) and not in the mode ``free``."""
        if active is not None and not bool(np.asarray(active).reshape(-1)[i]):
            return False
        if modes is None or FREE_MODE not in self.mode_names:
            return True
        try:
            return int(modes[i]) != self.mode_names.index(FREE_MODE)
        except (TypeError, ValueError):
            return True

    def show(self, state: dict[str, NodeState]) -> None:
        """Send a state to the visualizer (visibility only when it changed)."""
        for path, st in state.items():
            node = self.vis[path] if path.startswith(self.viz.viewerRootNodeName) else self._node(path)
            if st.position is not None:
                node.set_transform(st.matrix())
            if st.visible is not None and self._visible_cache.get(path) is not st.visible:
                node.set_property("visible", bool(st.visible))
                self._visible_cache[path] = bool(st.visible)

    def add_frame(self, animation: Animation, frame: float, state: dict[str, NodeState]) -> None:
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

    # -- camera ---------------------------------------------------------------------------------------
    def scene_points(self, q: ArrayLike, object_pose: ArrayLike) -> np.ndarray:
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
            pts.append(box_corners(lo, hi) @ M[:3, :3].T + M[:3, 3])
        T_o = pose_matrix(object_pose)
        lo, hi = object_box(self.obj)
        pts.append(box_corners(lo, hi) @ T_o[:3, :3].T + T_o[:3, 3])
        out = np.concatenate(pts)
        return out[np.all(np.isfinite(out), axis=1)]

    def bounding_sphere(self, q: ArrayLike, object_pose: ArrayLike) -> tuple[np.ndarray, float]:
        """Centre and radius [m] of a sphere holding the hand's visual geometry and the object."""
        pts = self.scene_points(q, object_pose)
        centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        return centre, max(float(np.max(np.linalg.norm(pts - centre, axis=1))), 1e-3)

    def frame_camera(self, q: ArrayLike, object_pose: ArrayLike, aspect: float = CAMERA_ASPECT) -> None:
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
        self.vis[self.root].set_transform(homogeneous(p=-c))
        self.vis["/Cameras/default"].set_transform(np.eye(4))
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(offset[0]), float(offset[2]), float(-offset[1])])
        self.vis["/Cameras/default/rotated/<object>"].set_property("zoom", 1.0)
        self.vis["/Cameras/default/rotated/<object>"].set_property("near", max(1e-3, 0.01 * dist))


def result_state(scene: HandScene, result: Result, i: int) -> dict[str, NodeState]:
    """State ``i`` of a plan: its saved state with the step arrays of step ``min(i, N - 1)``; a contact
    released in that step (its ``active`` flag false) draws no marker, cone or arrow."""
    N = result.n_steps
    j = min(i, N - 1) if N > 0 else None
    return scene.state(result.q[i], result.object_pose[i], result.contact_point[i], result.object_normal[i],
                       None if j is None else result.contact_force[j], None if j is None else result.mode[j],
                       None if j is None else result.slip_velocity[j],
                       None if j is None else contact_active(result)[j])


def build_animation(scene: HandScene, result: Result, speed: float = 1.0) -> Animation:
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


def _path_line(p: np.ndarray, colour: tuple[float, float, float]) -> mg.Object | None:
    """A contact path (T, 3) as a meshcat line: one strip, or segments between consecutive finite points
    when it has gaps (non-finite rows: a released contact); ``None`` for fewer than two joined points."""
    ok = np.all(np.isfinite(p), axis=1)
    material = mg.LineBasicMaterial(color=rgb_int(colour))
    pairs = ok[:-1] & ok[1:]
    if not pairs.any():
        return None
    if ok.all():
        return mg.Line(mg.PointsGeometry(p.T.astype(np.float32)), material)
    seg = np.stack((p[:-1][pairs], p[1:][pairs]), axis=1).reshape(-1, 3)
    return mg.LineSegments(mg.PointsGeometry(seg.T.astype(np.float32)), material)


__all__ = ["DEFAULT_MODE_NAMES", "HandScene", "NodeState", "build_animation", "result_state"]
