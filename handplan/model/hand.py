r"""The hand model: a URDF loaded by Pinocchio, and fingertip surfaces placed in links.

A :class:`Fingertip` is a URDF link plus a surface chart placed in that link: the chart frame has its
origin at ``centre`` (the tip sphere's centre) and its axes given by ``rotation`` (columns: chart x, y,
z in the link frame). Every Jacobian comes from Pinocchio: the Jacobian of the fingertip's material
point at the contact is ``pin.getFrameJacobian`` of the placement ``jMf * chart * (I, c_f(u_f))``
relative to the link's parent joint, in ``LOCAL_WORLD_ALIGNED`` axes.
"""

from __future__ import annotations

import difflib
import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from handplan.exceptions import ModelError, ParameterError
from handplan.geometry.surfaces import Sphere, Surface
from handplan.model.urdf_safety import check_references

_EYE3 = np.eye(3)
_EYE3.setflags(write=False)


@dataclass(frozen=True)
class Fingertip:
    """A fingertip surface placed in a URDF link.

    Attributes:
        link: URDF link (Pinocchio body frame) carrying the fingertip.
        surface: The fingertip's chart, in the chart frame.
        centre: Origin of the chart frame in the link frame [m] (the tip sphere's centre) (3,).
        rotation: Chart frame axes (columns x, y, z) in the link frame (3, 3).
        name: Finger name used in messages and plots (default: the link name).
    """

    link: str
    surface: Surface
    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", np.asarray(self.centre, dtype=float).reshape(3))
        R = np.asarray(self.rotation, dtype=float).reshape(3, 3)
        if not (np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0):
            raise ModelError(f"fingertip '{self.link}': the chart rotation is not a rotation matrix: {R.tolist()}")
        object.__setattr__(self, "rotation", R)
        if not self.name:
            object.__setattr__(self, "name", self.link)

    @property
    def radius(self) -> float:
        """Radius of a spherical fingertip [m] (``nan`` for other shapes)."""
        return getattr(self.surface, "radius", math.nan)

    def meta(self) -> dict:
        """Description for the saved plan (``meta.fingertips`` in ``docs/result-format.md``)."""
        radius = None if math.isnan(self.radius) else self.radius  # JSON has no NaN (ellipsoid tips)
        return {"link": self.link, "name": self.name, "centre": self.centre.tolist(), "radius": radius,
                "rotation": self.rotation.reshape(-1).tolist(), "surface": self.surface.params()}


def sphere_fingertip(link: str, radius: float, centre: ArrayLike = (0.0, 0.0, 0.0), rotation: ArrayLike | None = None,
                     name: str = "") -> Fingertip:
    """A hemispherical fingertip whose distal point is the chart's ``(alpha, beta) = (0, pi/2)``.

    Args:
        link: URDF link.
        radius: Sphere radius [m].
        centre: Sphere centre in the link frame [m].
        rotation: Chart frame in the link frame; default: chart ``y = -x_link`` (the link's x is the
            distal direction) and chart ``z = z_link``.
    """
    if rotation is None:
        rotation = distal_chart_rotation([1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    return Fingertip(link, Sphere.hemisphere(radius), np.asarray(centre), np.asarray(rotation), name)


def distal_chart_rotation(distal: ArrayLike, pole: ArrayLike) -> np.ndarray:
    """Chart frame with ``y = -distal`` and ``z`` along ``pole`` (made orthogonal to ``distal``).

    The hemisphere chart's distal point ``(0, pi/2)`` then lies along ``distal`` and its poles along
    ``+-pole``.
    """
    d = np.asarray(distal, dtype=float)
    d = d / np.linalg.norm(d)
    z = np.asarray(pole, dtype=float)
    z = z - (z @ d) * d
    nz = np.linalg.norm(z)
    if nz < 1e-9:
        raise ModelError("the fingertip's pole axis must not be parallel to its distal direction")
    z = z / nz
    y = -d
    x = np.cross(y, z)
    return np.column_stack((x, y, z))


class HandModel:
    """A hand: a Pinocchio model from a URDF, and its fingertips.

    Args:
        urdf: Path to the URDF file.
        fingertips: One :class:`Fingertip` per contact, in contact order.
        package_dirs: Folders in which ``package://`` mesh paths are resolved.

    Raises:
        ModelError: Missing or unparsable URDF, a fingertip link that does not exist, or a hand
            without actuated joints.
    """

    def __init__(self, urdf: str | Path, fingertips: Sequence[Fingertip], package_dirs: Sequence[str] = ()) -> None:
        path = Path(urdf)
        if not path.is_file():
            raise ModelError(f"URDF file not found: {path}")
        check_references(path, package_dirs)  # size, structure, no file outside (handplan.model.urdf_safety)
        try:
            self.model = pin.buildModelFromUrdf(str(path))
        except Exception as err:  # Pinocchio raises ValueError/RuntimeError for bad files
            raise ModelError(f"cannot parse URDF {path}: {err}") from None
        if self.model.nv == 0:
            raise ModelError(f"URDF {path} has no actuated joints: nothing can move the fingertips")
        if self.model.nq != self.model.nv:
            raise ModelError(f"URDF {path}: only revolute/prismatic joints are supported (nq = {self.model.nq}, "
                             f"nv = {self.model.nv})")
        self.urdf_path = path.resolve()
        self.package_dirs = [str(p) for p in package_dirs]
        self.data = self.model.createData()
        self.fingertips = list(fingertips)
        if not self.fingertips:
            raise ModelError("a hand needs at least one fingertip")
        names = [self.model.frames[i].name for i in range(len(self.model.frames))]
        self._frame_ids = []
        self._joint_ids = []
        self._chart_in_joint = []
        for tip in self.fingertips:
            if not self.model.existFrame(tip.link):
                close = difflib.get_close_matches(tip.link, names, n=3)
                hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
                raise ModelError(f"fingertip link '{tip.link}' is not in URDF {path.name}{hint}")
            fid = self.model.getFrameId(tip.link)
            frame = self.model.frames[fid]
            self._frame_ids.append(fid)
            jid = frame.parentJoint if hasattr(frame, "parentJoint") else frame.parent
            self._joint_ids.append(jid)
            self._chart_in_joint.append(frame.placement * pin.SE3(tip.rotation, tip.centre))
        self.joint_names = [self.model.names[i] for i in range(1, self.model.njoints)]
        self.lower = np.array(self.model.lowerPositionLimit, dtype=float)
        self.upper = np.array(self.model.upperPositionLimit, dtype=float)
        self.velocity_limit = np.array(self.model.velocityLimit, dtype=float)
        self._q = None

    @property
    def nq(self) -> int:
        """Number of joints."""
        return self.model.nq

    def joints(self, q: ArrayLike, parameter: str = "q", owner: str = "HandModel") -> np.ndarray:
        """``q`` as a joint vector of this hand: ``nq`` finite numbers [rad], in :attr:`joint_names` order.

        The one check of a joint vector given from outside (the planner's ``q0``, the grasp's guess).

        Raises:
            ParameterError: Named ``owner(parameter)``, for another number of values or a non-finite one.
        """
        names = ", ".join(self.joint_names)
        try:
            q = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"needs {self.nq} joint angles [rad] (joints: {names}), got {q!r}", parameter,
                                 owner, q) from None
        if q.shape != (self.nq,):
            raise ParameterError(f"needs {self.nq} joint angles [rad] (joints: {names}), got {q.size}", parameter,
                                 owner, q.tolist())
        if not np.all(np.isfinite(q)):
            raise ParameterError(f"needs {self.nq} finite joint angles [rad] (joints: {names}), got {q.tolist()}",
                                 parameter, owner, q.tolist())
        return q

    @property
    def urdf_sha256(self) -> str:
        """sha256 of the URDF file."""
        return hashlib.sha256(self.urdf_path.read_bytes()).hexdigest()

    def update(self, q: ArrayLike) -> None:
        """Compute forward kinematics and joint Jacobians at ``q`` [rad]."""
        q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        self._q = q.copy()

    def chart_pose(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Rotation and position of fingertip ``i``'s chart frame in the palm frame (after :meth:`update`)."""
        M = self.data.oMi[self._joint_ids[i]] * self._chart_in_joint[i]
        return M.rotation.copy(), M.translation.copy()

    def point_jacobian(self, i: int, p_chart: ArrayLike) -> np.ndarray:
        r"""Jacobian of fingertip ``i``'s material point ``p_chart`` (chart frame) [m] (after :meth:`update`).

        Returns:
            (6, n): rows 0-2 map :math:`\dot q` to the point's velocity [m/s], rows 3-5 to the
            fingertip's angular velocity [rad/s], both in palm-frame axes (Pinocchio's
            ``LOCAL_WORLD_ALIGNED``).
        """
        placement = self._chart_in_joint[i] * pin.SE3(_EYE3, np.asarray(p_chart, dtype=float))
        return pin.getFrameJacobian(self.model, self.data, self._joint_ids[i], placement,
                                    pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)

    def meta(self) -> dict:
        """Description for the saved plan."""
        return {"path": str(self.urdf_path), "sha256": self.urdf_sha256}
