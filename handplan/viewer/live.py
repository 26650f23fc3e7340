"""The scene drawn while planning (``handplan run --view``): :class:`LiveView`.

Each state drawn is one the planner recorded: the start as the planner holds it, then, after each step,
the step record it hands to ``on_step`` (its ``q``, ``object_pose`` and ``contact_point``, with the step's
forces, modes and slips). Nothing is integrated, solved or planned here.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import meshcat
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from handplan.exceptions import HandplanError
from handplan.plots.common import state_active
from handplan.viewer.base import ViewerError, ViewOptions
from handplan.viewer.scene import HandScene, _PerContact, build_animation, result_state
from handplan.viewer.server import start_visualizer

if TYPE_CHECKING:
    from handplan.planner import Planner
    from handplan.results import Result

#: The keys of a step record :meth:`LiveView.on_step` draws from (the planner's record has them all).
RECORD_STATE = ("q", "object_pose", "contact_point")


class LiveView:
    """The scene updated while planning (``handplan run --view``).

    Args:
        hand_urdf_path: The hand's URDF.
        fingertips_meta: One entry per contact (``[tip.meta() for tip in hand.fingertips]``).
        object_meta: ``obj.meta()``: the object's ``shape`` and parameters.
        mu: Friction coefficient (cones); ``None``: no cones.
        mode_names: Names of the mode indices (default roll, slide, pure-roll, free: the planner's).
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

    def __init__(self, hand_urdf_path: str | os.PathLike, fingertips_meta: Sequence[dict], object_meta: dict,
                 mu: float | None = None, mode_names: Sequence[str] | None = None,
                 joint_names: Sequence[str] | None = None, vis: meshcat.Visualizer | None = None,
                 zmq_url: str | None = None, open_browser: bool = False,
                 options: ViewOptions | None = None, trail: int = 2000, package_dirs: Sequence[str] = (),
                 every: int = 1, host: str = "127.0.0.1", port: int | None = None) -> None:
        self._own = vis is None
        self.every = max(1, int(every))
        self.vis = start_visualizer(zmq_url, host, port) if vis is None else vis
        self.scene = HandScene(self.vis, hand_urdf_path, fingertips_meta, object_meta, mu=mu, mode_names=mode_names,
                               joint_names=joint_names, options=options, package_dirs=package_dirs)
        self.url = getattr(self.vis.window, "web_url", None)
        self.trail = int(trail)
        self._points: list[np.ndarray] = []
        self._poses: list[np.ndarray] = []
        self._framed = False
        self._planner: Planner | None = None
        if self._own:
            print(f"handplan: live view at {self.url}", flush=True)
        if open_browser and self.url:
            self.vis.open()

    def update(self, q: ArrayLike, object_pose: ArrayLike, contact_points: _PerContact | None = None,
               forces: _PerContact | None = None, modes: _PerContact | None = None, normals: _PerContact | None = None,
               slips: _PerContact | None = None, active: _PerContact | None = None) -> None:
        """Show one state (see :meth:`HandScene.state` for the arguments); a released contact (``active``
        false, or the mode ``free``) draws nothing and leaves a gap in its path."""
        object_pose = np.asarray(object_pose, dtype=float)
        if not self._framed:
            self.scene.frame_camera(q, object_pose)
            self._framed = True
        self.scene.show(self.scene.state(q, object_pose, contact_points, normals, forces, modes, slips, active))
        if contact_points is not None:
            points = np.array(contact_points, dtype=float).reshape(self.scene.k, 3)
            for i in range(self.scene.k):
                if not self.scene.contact_held(i, modes, active):
                    points[i] = np.nan  # a gap in the drawn path
            self._points.append(points)
            self._poses.append(object_pose)
            self._points, self._poses = self._points[-self.trail:], self._poses[-self.trail:]
            if len(self._points) >= 2:
                self.scene.set_paths(np.array(self._points), np.array(self._poses))

    def reset(self) -> None:
        """Forget the drawn paths."""
        self._points, self._poses = [], []

    # -- the planner's callback -------------------------------------------------------------------------
    @classmethod
    def for_planner(cls, planner: Planner, **kw: Any) -> LiveView:
        """A live view of ``planner`` (a :class:`handplan.planner.Planner`), showing its initial state;
        pass :meth:`on_step` as ``planner.run(on_step=...)``."""
        hand = planner.hand
        live = cls(hand.urdf_path, [t.meta() for t in hand.fingertips], planner.obj.meta(), mu=planner.settings.mu,
                   joint_names=hand.joint_names, package_dirs=hand.package_dirs, **kw)
        live.attach(planner)
        return live

    def attach(self, planner: Planner) -> None:
        """Follow ``planner``: its start is drawn now, and again at step 0 of each run."""
        self._planner = planner
        self._start()

    def _start(self) -> None:
        # the start as the planner holds it, the state it saves as row 0: its q0, the contacts it found
        # when it was built (contacts0) and its motion's pose at t = 0; nothing is solved here
        p = self._planner
        if not (p is not None):  # attached
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(attached)")
        T = p.motion.pose(0.0)
        self.reset()
        self.update(p.q0, np.concatenate((T.translation, pin.Quaternion(T.rotation).coeffs())),
                    [c.point for c in p.contacts0], normals=[c.frame[:, 2] for c in p.contacts0])

    def on_step(self, step: int, record: dict) -> None:
        """The planner's ``on_step(step, record)`` callback: draws the state step ``step`` reached.

        The state is the record's ``q``, ``object_pose`` and ``contact_point`` (:data:`RECORD_STATE`, which
        the planner's record carries), with the step's ``contact_force``, ``mode`` and ``slip_velocity``;
        the cones' normals are ``object_normal`` when the record has it, else derived from the contact
        points and the object's shape (:meth:`HandScene.state`). At step 0 the paths restart (and the
        start is drawn again for a view made with :meth:`for_planner`).

        Raises:
            ViewerError: If the record lacks one of :data:`RECORD_STATE`.
        """
        if step == 0:
            if self._planner is not None:
                self._start()
            else:
                self.reset()
        if step % self.every and step != 0:
            return
        missing = [key for key in RECORD_STATE if key not in record]
        if missing:
            raise ViewerError(f"LiveView.on_step: step {step}'s record has no {', '.join(missing)}: the viewer "
                              "draws recorded states only")
        self.update(record["q"], record["object_pose"], record["contact_point"], forces=record.get("contact_force"),
                    modes=record.get("mode"), normals=record.get("object_normal"), slips=record.get("slip_velocity"),
                    active=record.get("active"))

    def play(self, result: Result, speed: float = 1.0, loop: bool = True) -> None:
        """Replace the live drawing by a finished plan (a :class:`handplan.results.Result`): its whole
        contact paths and its animation (:func:`build_animation`)."""
        self.scene.set_paths(result.contact_point, result.object_pose, state_active(result))
        self.scene.show(result_state(self.scene, result, len(result.t) - 1))
        self.vis.set_animation(build_animation(self.scene, result, speed), play=True,
                               repetitions=math.inf if loop else 1)

    def hold(self) -> None:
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

    def close(self) -> None:
        """Stop the meshcat server this view started."""
        proc = getattr(self.vis.window, "server_proc", None)
        if self._own and proc is not None and proc.poll() is None:
            proc.terminate()
            proc.wait()


__all__ = ["LiveView"]
