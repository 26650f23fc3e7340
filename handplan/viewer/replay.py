"""A plan and its MuJoCo replay side by side in one offline page (``handplan simulate --html``):
:func:`export_replay_html`. Both drawings are of saved arrays: the plan's states on the left, the
replay's recorded ``q`` and ``object_pose`` on the right."""

from __future__ import annotations

import html as html_lib
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import meshcat
import numpy as np
from meshcat.animation import Animation

from handplan.plots.common import contact_active, state_active
from handplan.viewer.base import ROOT, ViewerError, ViewOptions, homogeneous
from handplan.viewer.html import recording_visualizer, write_page
from handplan.viewer.scene import HandScene
from handplan.viewer.urdf import resolve_urdf, trusted_package_dirs

if TYPE_CHECKING:
    from handplan.results import Result
    from handplan.simulation.metrics import Simulation


def export_replay_html(sim: Simulation, html_path: str | os.PathLike, options: ViewOptions | None = None,
                       loop: bool = True, speed: float = 1.0) -> Path:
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
    common: dict[str, Any] = dict(mode_names=meta.get("mode_names"), joint_names=meta.get("joint_names"),
                                  package_dirs=trusted_package_dirs(meta, result.path, urdf), options=options)
    plan = HandScene(vis, urdf, meta.get("fingertips", []), meta.get("object", {}), mu=meta.get("mu"),
                     root=f"{ROOT}/plan", **common)
    replay = HandScene(vis, urdf, meta.get("fingertips", []), meta.get("object", {}), mu=None,
                       root=f"{ROOT}/replay", **common)
    plan.set_paths(result.contact_point, result.object_pose, state_active(result))
    _side_by_side(vis, plan, result)
    anim = Animation(default_framerate=speed / result.dt)
    steps = sim.plan_step
    held = contact_active(result)  # a released contact: no marker, cone or arrow on the plan's side
    last = 0
    for s in range(len(sim.t)):
        i = min(max(s - sim.hold_samples, 0), result.n_steps)  # the plan's state (its first during the hold)
        last = s if sim.valid[s] else last
        plan.add_frame(anim, float(s), plan.state(result.q[i], result.object_pose[i], result.contact_point[i],
                                                  result.object_normal[i], result.contact_force[steps[s]],
                                                  result.mode[steps[s]], result.slip_velocity[steps[s]],
                                                  held[steps[s]]))
        replay.add_frame(anim, float(s), replay.state(sim.q[last], sim.object_pose[last]))
    vis.set_animation(anim, play=True, repetitions=math.inf if loop else 1)
    name = Path(result.path).name if result.path is not None else "the plan"
    title = f"handplan: {name} and its MuJoCo replay"
    return write_page(vis.window.get_scene(title=title, overlay=_legend(sim, title)), html_path)


def _side_by_side(vis: meshcat.Visualizer, plan: HandScene, result: Result) -> None:
    """The camera framed on the plan's first state, then the plan moved left and the replay right along
    the view's horizontal (each by 0.6 of the plan's width seen from the camera), the camera twice as far."""
    plan.frame_camera(result.q[0], result.object_pose[0])
    target, position = plan.camera["target"], plan.camera["position"]
    d = (position - target) / np.linalg.norm(position - target)
    right = np.cross(-d, [0.0, 0.0, 1.0])
    right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([1.0, 0.0, 0.0])
    pts = plan.scene_points(result.q[0], result.object_pose[0]) @ right
    half = 0.6 * float(pts.max() - pts.min())
    vis[f"{ROOT}/plan"].set_transform(homogeneous(p=-target - half * right))
    vis[f"{ROOT}/replay"].set_transform(homogeneous(p=-target + half * right))
    offset = 2.0 * (position - target)
    vis["/Cameras/default/rotated/<object>"].set_property("position", [float(offset[0]), float(offset[2]),
                                                                       float(-offset[1])])


def _legend(sim: Simulation, title: str) -> str:
    """The page's legend: what each side is, the replay's object error and whether it dropped the object."""
    d = sim.summary_dict()
    verdict = ("DROPPED: " + d["drop"]["message"]) if d["dropped"] else "not dropped"
    rows = [f"<b>{html_lib.escape(title)}</b>", "left: the plan; right: MuJoCo's replay "
            f"({html_lib.escape(d['mode'])}), the hold first ({sim.settings.hold:g} s)",
            f"object error: max {1e3 * d['position_error_max_m']:.3g} mm, {d['orientation_error_max_deg']:.3g} deg",
            html_lib.escape(verdict)]
    return '<div id="handplan-legend">' + "<br>".join(rows) + "</div>"


__all__ = ["export_replay_html"]
