"""The 3-D viewer: a plan (``handplan-result/1``) or a running planner shown in meshcat.

The viewer draws records only. Each frame is a saved state: the hand at the saved joints ``q`` (the
plan's URDF's visual geometry through Pinocchio's forward kinematics and its meshcat visualiser), the
object at ``object_pose``, and per contact the saved ``contact_point``, ``object_normal`` (the friction
cone's axis), ``contact_force``, ``mode`` and ``slip_velocity``. Nothing is solved or planned again.

* the hand: its URDF's visual geometry (primitives and STL/OBJ/DAE meshes, ``package://`` paths
  resolved from the URDF's folder and its package folders, :mod:`handplan.viewer.urdf`) through
  Pinocchio's :class:`pinocchio.visualize.MeshcatVisualizer`, in the URDF's material colours;
* the object (cylinder, sphere, ellipsoid, torus or plane from ``meta["object"]``,
  :mod:`handplan.viewer.object`), translucent;
* per contact held (a released one, finger gaiting: not ``active`` in the plan, draws nothing, while its
  fingertip moves with the saved joints): a marker at the contact point and its friction cone
  (half-angle ``atan(mu)`` around the inward normal, apex at the contact, drawn inside the object) in
  the colour of the contact's mode (:data:`MODE_COLOURS`, the palette of :mod:`handplan.palette` that
  the figures use too); the contact force (BY the fingertip ON the object) as a dark arrow,
  :attr:`ViewOptions.force_scale` metres per newton; the slip velocity as a magenta arrow
  (:attr:`ViewOptions.slip_scale` metres per m/s); the path the contact traces, as a line strip in the
  palm (world) frame and another one fixed on the object's surface (it turns with the object), with a
  gap where the contact is released.

State ``i`` (time ``t[i]``) shows the joints, object pose and contacts saved at ``t[i]`` with the step
arrays (force, mode, slip) of the step that starts there, ``i``; the last state shows those of the last
step.

Three ways in:

* :func:`view` (``handplan view RESULT.npz``): a meshcat server (:mod:`handplan.viewer.server`: ZMQ and
  a local web server that serves meshcat's own JavaScript: nothing is fetched from the internet) with
  the scene and the animation; it prints the URL to open.
* :func:`export_html` (``handplan view RESULT.npz --html FILE.html``): the same scene and animation
  as one self-contained HTML file that opens offline (no server is started: the scene commands are
  recorded by :class:`SceneRecorder`, :mod:`handplan.viewer.html`).
* :class:`LiveView` (``handplan run --view``, :mod:`handplan.viewer.live`): the scene updated from the
  planner's step records while planning, ``planner.run(on_step=LiveView.for_planner(planner).on_step)``.

The animation holds one meshcat animation frame per saved state, at the saved times (played at real
time: ``fps = 1 / dt``), built with :class:`meshcat.animation.Animation` (:func:`build_animation`).

The modules: :mod:`handplan.viewer.base` (options, colours, errors), :mod:`handplan.viewer.object`,
:mod:`handplan.viewer.urdf`, :mod:`handplan.viewer.scene` (:class:`HandScene`, :func:`build_animation`),
:mod:`handplan.viewer.html`, :mod:`handplan.viewer.live`, :mod:`handplan.viewer.replay`
(:func:`export_replay_html`); every public name is importable from here.
"""

from __future__ import annotations

import html as html_lib
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import meshcat

from handplan.plots.common import FREE_MODE, contact_active, state_active
from handplan.results import Result, read_result
from handplan.viewer.base import (
    BACKGROUND,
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
    pose_matrix,
)
from handplan.viewer.html import (
    NAMESPACE_URLS,
    SceneRecorder,
    external_urls,
    meshcat_js,
    recording_visualizer,
    scene_html,
    write_page,
)
from handplan.viewer.live import LiveView
from handplan.viewer.object import object_box, object_geometry, object_markers, object_normal
from handplan.viewer.replay import export_replay_html
from handplan.viewer.scene import HandScene, NodeState, build_animation, result_state
from handplan.viewer.server import start_visualizer
from handplan.viewer.urdf import meta_package_dirs, package_dirs_for, resolve_urdf, trusted_package_dirs


def scene_for_result(vis: meshcat.Visualizer, result: Result, options: ViewOptions | None = None) -> HandScene:
    """Build a plan's scene on ``vis`` (paths drawn, camera framed, state 0 shown)."""
    meta = result.meta
    urdf = resolve_urdf(meta, result.path)
    scene = HandScene(vis, urdf, meta.get("fingertips", []), meta.get("object", {}),
                      mu=meta.get("mu"), mode_names=meta.get("mode_names"), joint_names=meta.get("joint_names"),
                      package_dirs=trusted_package_dirs(meta, result.path, urdf), options=options)
    scene.set_paths(result.contact_point, result.object_pose, state_active(result))
    scene.frame_camera(result.q[0], result.object_pose[0])
    scene.show(result_state(scene, result, 0))
    return scene


def _legend(result: Result, scene: HandScene, title: str) -> str:
    o = scene.options
    rows = [f"<b>{html_lib.escape(title)}</b>"]
    def swatch(m: str) -> str:
        rgb = ",".join(str(int(255 * c)) for c in MODE_COLOURS.get(m, OTHER_MODE_COLOUR))
        return f'<span class="sw" style="background:rgb({rgb})"></span>{html_lib.escape(m)}'

    # the modes' swatches, "free" (a released contact, drawn as nothing) only when the plan releases one
    released = result.n_steps > 0 and not contact_active(result).all()
    modes = " ".join(swatch(m) for m in scene.mode_names if m != FREE_MODE or released)
    rows.append(f"contact mode: {modes}")
    if released:
        rows.append("a released contact (free) draws no marker, cone or arrow")
    rows.append(f"force arrows {o.force_scale * 1000:g} mm/N, slip arrows {o.slip_scale * 1000:g} mm per m/s")
    if scene.mu is not None:
        rows.append(f"friction cones: &mu; = {scene.mu:g}")
    N = result.n_steps
    rows.append(f"{N} steps, dt = {result.meta.get('dt')} s, t = {result.t[0]:g} to {result.t[-1]:g} s")
    if result.stopped:
        reason = html_lib.escape(str(result.stopped.get("reason")))
        rows.append(f"stopped at step {result.stopped.get('step')}: {reason}")
    return '<div id="handplan-legend">' + "<br>".join(rows) + "</div>"


def export_html(result_path: str | os.PathLike, html_path: str | os.PathLike, options: ViewOptions | None = None,
                frame: int | None = None, loop: bool = True, speed: float = 1.0) -> Path:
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
    return write_page(page, html_path)


@dataclass
class ViewSession:
    """A plan served by a meshcat server (:func:`view`)."""

    vis: meshcat.Visualizer
    scene: HandScene | None  # None only for the session closed when its scene failed to build
    url: str

    def close(self) -> None:
        """Stop the meshcat server this session started."""
        proc = getattr(self.vis.window, "server_proc", None)
        if proc is not None and proc.poll() is None:
            proc.terminate()
            proc.wait()


def view(result_path: str | os.PathLike, open_browser: bool = True, block: bool = True, zmq_url: str | None = None,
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
    vis = start_visualizer(zmq_url, host, port)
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


__all__ = ["BACKGROUND", "BODY_PATH_COLOUR", "CAMERA_ASPECT", "CAMERA_FOV", "CONTACT_RENDER_ORDER", "FORCE_COLOUR",
           "HandScene", "LiveView", "MARKER_COLOUR", "MODE_COLOURS", "NAMESPACE_URLS", "NodeState", "OBJECT_COLOUR",
           "OTHER_MODE_COLOUR", "PATH_COLOUR", "ROOT", "SLIP_COLOUR", "SceneRecorder", "ViewOptions", "ViewSession",
           "ViewerError", "build_animation", "export_html", "export_replay_html", "external_urls", "meshcat_js",
           "meta_package_dirs", "object_box", "object_geometry", "object_markers", "object_normal",
           "package_dirs_for", "pose_matrix", "recording_visualizer", "resolve_urdf", "result_state",
           "scene_for_result", "scene_html", "trusted_package_dirs", "view"]
