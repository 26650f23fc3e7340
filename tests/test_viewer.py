"""The 3-D viewer: the exported page rendered by real headless Chromium, the animation against the plan.

References: the plan file itself (``handplan-result/1``), Pinocchio's forward kinematics of the URDF's
visual geometry computed here independently of the viewer, the URDF's material colours, and pixels
of Chromium screenshots (software WebGL).
"""

from __future__ import annotations

import base64
import colorsys
import math
import re
import shutil
import struct
import subprocess
import tempfile
import urllib.request
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from handplan.paper import paper_planner
from handplan.results import read_result, write_result
from handplan.viewer import (
    MODE_COLOURS,
    OBJECT_COLOUR,
    HandScene,
    LiveView,
    ViewerError,
    build_animation,
    export_html,
    external_urls,
    object_geometry,
    object_normal,
    recording_visualizer,
    resolve_urdf,
    scene_for_result,
    view,
)

REPO = Path(__file__).resolve().parents[1]
URDF = REPO / "urdf" / "paper_hand.urdf"
TIP, LINK = (0.95, 0.55, 0.10), (0.20, 0.35, 0.75)  # the URDF's "tip" and "link" materials
STEPS = 30
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
                  "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",  # no name resolves: offline
                  "--window-size=1024,768", "--virtual-time-budget=2000"]
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian package 'chromium')")


@pytest.fixture(scope="module")
def plan(tmp_path_factory) -> Path:
    """The paper's task, 30 steps: contacts I and II slide after the first steps."""
    out = tmp_path_factory.mktemp("plan") / "plan.npz"
    paper_planner("min-joint-velocity", "general").run(steps=STEPS, out=out)
    return out


@pytest.fixture(scope="module")
def result(plan):
    return read_result(plan)


# ----------------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------------
def screenshot(url: str, folder: Path, name: str) -> np.ndarray:
    """A screenshot (RGB in [0, 1]) of ``url`` by headless Chromium, with a fresh profile."""
    from PIL import Image

    profile = tempfile.mkdtemp(prefix="chromium-", dir=folder)
    png = folder / f"{name}.png"
    try:
        run = subprocess.run([CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--screenshot={png}", url],
                             capture_output=True, text=True, timeout=90)
    except subprocess.TimeoutExpired:
        pytest.fail(f"chromium did not finish the screenshot of {name} in 90 s")
    assert run.returncode == 0 and png.is_file(), f"chromium failed on {name}: {run.stderr[-2000:]}"
    return np.asarray(Image.open(png).convert("RGB"), dtype=float) / 255.0


def scene_pixels(img: np.ndarray) -> np.ndarray:
    """The picture without the legend (top left) and meshcat's controls bar (top right)."""
    img = img.copy()
    img[:130, :340] = 1.0
    img[:24, 760:] = 1.0
    return img


def count_colour(img: np.ndarray, rgb, hue_tol: float = 12.0, min_sat: float = 0.35, min_val: float = 0.2) -> int:
    """Pixels whose hue is within ``hue_tol`` degrees of ``rgb``'s (shading changes brightness, not hue)."""
    mx, mn = img.max(axis=2), img.min(axis=2)
    d = mx - mn
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    dd = np.where(d > 1e-6, d, 1.0)
    h = np.where(mx == r, ((g - b) / dd) % 6, np.where(mx == g, (b - r) / dd + 2, (r - g) / dd + 4)) * 60.0
    s = np.where(mx > 0, d / np.where(mx > 0, mx, 1.0), 0.0)
    target = colorsys.rgb_to_hsv(*rgb)[0] * 360.0
    dh = np.abs((h - target + 180.0) % 360.0 - 180.0)
    return int(((d > 1e-6) & (dh < hue_tol) & (s > min_sat) & (mx > min_val)).sum())


def page_commands(page: str) -> list[dict]:
    """The meshcat commands embedded in an exported page, decoded."""
    block = page[page.index("var commands = ["):]
    return [umsgpack.unpackb(base64.b64decode(s)) for s in re.findall(r'^"([A-Za-z0-9+/=]+)"', block, re.M)]


def track(clip, name):
    return clip.tracks[name]


def geometry_placements(result) -> tuple[list[str], np.ndarray]:
    """Palm-frame 4x4 placement of every visual geometry at every saved state, straight from Pinocchio."""
    model, vmodel = pin.buildModelsFromUrdf(str(URDF), package_dirs=[str(URDF.parent)],
                                            geometry_types=pin.GeometryType.VISUAL)
    data, vdata = model.createData(), pin.GeometryData(vmodel)
    idx = [model.joints[model.getJointId(n)].idx_q for n in result.meta["joint_names"]]
    out = []
    for q in result.q:
        full = pin.neutral(model)
        full[idx] = q
        pin.forwardKinematics(model, data, full)
        pin.updateGeometryPlacements(model, data, vmodel, vdata)
        out.append([vdata.oMg[i].homogeneous for i in range(len(vmodel.geometryObjects))])
    return [g.name for g in vmodel.geometryObjects], np.array(out)


def same_rotation(q_xyzw_a, q_xyzw_b, atol=1e-6) -> bool:
    return abs(abs(float(np.dot(q_xyzw_a, q_xyzw_b))) - 1.0) < atol


def write_stl(path: Path, size=(40.0, 8.0, 8.0)):
    """A binary STL box (millimetres) centred on its origin."""
    hx, hy, hz = (s / 2 for s in size)
    v = np.array([[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    with open(path, "wb") as f:
        f.write(b"handplan test box".ljust(80, b" "))
        f.write(struct.pack("<I", len(tris)))
        for t in tris:
            p = v[list(t)]
            n = np.cross(p[1] - p[0], p[2] - p[0])
            n = n / np.linalg.norm(n)
            f.write(struct.pack("<12fH", *n, *p.reshape(-1), 0))


MESH_URDF = """<?xml version="1.0"?>
<robot name="meshhand">
  <material name="tip"><color rgba="0.95 0.55 0.10 1"/></material>
  <link name="base"><visual><geometry><box size="0.05 0.01 0.05"/></geometry></visual></link>
  <link name="finger">
    <visual>
      <origin xyz="0.02 0 0"/>
      <geometry><mesh filename="package://meshhand/meshes/segment.stl" scale="0.001 0.001 0.001"/></geometry>
      <material name="tip"/>
    </visual>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="finger"/><origin xyz="0 0.01 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
</robot>
"""


@pytest.fixture
def mesh_hand(tmp_path) -> Path:
    """A one-joint hand whose finger is an STL mesh in millimetres, found through ``package://``."""
    pkg = tmp_path / "meshhand"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "urdf").mkdir()
    write_stl(pkg / "meshes" / "segment.stl")
    urdf = pkg / "urdf" / "meshhand.urdf"
    urdf.write_text(MESH_URDF)
    return urdf


# ----------------------------------------------------------------------------------------------------
# the animation against the plan
# ----------------------------------------------------------------------------------------------------
def test_animation_has_one_frame_per_state_at_the_saved_poses(result):
    vis = recording_visualizer()
    scene = scene_for_result(vis, result)
    anim = build_animation(scene, result)
    n_states = STEPS + 1
    assert len(result.t) == n_states
    fps = 1.0 / result.meta["dt"]
    clips = {path.lower(): clip for path, clip in anim.clips.items()}

    names, M = geometry_placements(result)
    assert len(names) == len(scene.link_paths)
    for j, name in enumerate(names):
        clip = clips[f"/meshcat/handplan/hand/visuals/{name}"]
        assert clip.fps == pytest.approx(fps)
        pos, quat = track(clip, "position"), track(clip, "quaternion")
        assert len(pos.frames) == len(quat.frames) == n_states
        np.testing.assert_allclose(np.array(pos.frames) / clip.fps, result.t - result.t[0], atol=1e-12)
        np.testing.assert_allclose(np.array(pos.values), M[:, j, :3, 3], atol=1e-9)
        for i in range(n_states):
            want = pin.Quaternion(M[i, j, :3, :3]).coeffs()  # x, y, z, w
            assert same_rotation(quat.values[i], want), (name, i)

    obj = clips["/meshcat/handplan/object"]
    np.testing.assert_allclose(np.array(track(obj, "position").values), result.object_pose[:, :3], atol=1e-12)
    for i in range(n_states):
        assert same_rotation(track(obj, "quaternion").values[i], result.object_pose[i, 3:]), i
    assert not np.allclose(result.object_pose[0, 3:], result.object_pose[-1, 3:])  # the object turned

    N, mode_names = result.n_steps, result.mode_names
    for c in range(result.n_contacts):
        contact = clips[f"/meshcat/handplan/contacts/c{c}"]
        np.testing.assert_allclose(np.array(track(contact, "position").values), result.contact_point[:, c], atol=1e-12)
        for i in range(n_states):  # the node's +y is the inward normal
            R = pin.Quaternion(*np.roll(track(contact, "quaternion").values[i], 1)).toRotationMatrix()
            np.testing.assert_allclose(R[:, 1], -result.object_normal[i, c], atol=1e-9)
        step = np.minimum(np.arange(n_states), N - 1)  # state i shows step i's force, mode and slip
        for m, name in enumerate(mode_names):
            shown = track(clips[f"/meshcat/handplan/contacts/c{c}/{name}"], "visible").values
            assert shown == [bool(result.mode[s, c] == m) for s in step], (c, name)
        force = clips[f"/meshcat/handplan/forces/c{c}"]
        shaft = clips[f"/meshcat/handplan/forces/c{c}/shaft"]
        head = clips[f"/meshcat/handplan/forces/c{c}/head"]
        for i in range(n_states):
            f = result.contact_force[step[i], c]
            length = np.linalg.norm(f) * scene.options.force_scale
            if length < 1e-5:
                assert track(force, "visible").values[i] is False
                continue
            assert track(force, "visible").values[i] is True
            np.testing.assert_allclose(track(force, "position").values[i], result.contact_point[i, c], atol=1e-12)
            R = pin.Quaternion(*np.roll(track(force, "quaternion").values[i], 1)).toRotationMatrix()
            np.testing.assert_allclose(R[:, 1], f / np.linalg.norm(f), atol=1e-9)
            shaft_len = track(shaft, "scale").values[i][1]
            head_len = 2 * (track(head, "position").values[i][1] - shaft_len)
            assert shaft_len + head_len == pytest.approx(length, rel=1e-9)
    # sliding shows: contacts I and II slide by the end, III rolls
    assert list(result.mode[-1]) == [mode_names.index("slide")] * 2 + [mode_names.index("roll")]


def test_exported_page_is_self_contained_and_holds_the_animation(result, plan, tmp_path):
    page = export_html(plan, tmp_path / "view.html").read_text(encoding="utf-8")
    assert external_urls(page) == []
    assert not re.search(r"<(script|link|img|iframe)\b[^>]*\b(src|href)\s*=", page, re.I)
    assert "MeshCat.Viewer" in page and "connect(" not in page.split("var viewer = ")[1]
    cmds = page_commands(page)
    anims = [c for c in cmds if c["type"] == "set_animation"]
    assert len(anims) == 1 and cmds[-1] is anims[0]  # after every object it moves
    clips = {a["path"]: a["clip"] for a in anims[0]["animations"]}
    obj = clips["/meshcat/handplan/object"]
    assert obj["fps"] == pytest.approx(1.0 / result.meta["dt"])
    pos = next(t for t in obj["tracks"] if t["name"] == ".position")
    assert [k["time"] / obj["fps"] for k in pos["keys"]] == pytest.approx(list(result.t - result.t[0]))
    np.testing.assert_allclose([k["value"] for k in pos["keys"]], result.object_pose[:, :3], atol=1e-12)
    objects = {c["path"] for c in cmds if c["type"] == "set_object"}
    assert "/meshcat/handplan/object/shape" in objects
    assert sum(p.startswith("/meshcat/handplan/hand/visuals/") for p in objects) == 28
    assert {f"/meshcat/handplan/paths/c{i}" for i in range(3)} <= objects
    # the camera is framed on the hand, not left at meshcat's 3 m default
    cam = next(c for c in cmds if c["type"] == "set_property" and c["path"] == "/Cameras/default/rotated/<object>"
               and c["property"] == "position")
    assert 0.05 < np.linalg.norm(cam["value"]) < 1.0
    # the cylinder (body x) is meshcat's y-axis cylinder turned: y goes to x
    geom, T, radius, _ = object_geometry(result.meta["object"])
    np.testing.assert_allclose(T[:3, :3] @ [0, 1, 0], [1, 0, 0], atol=1e-12)
    assert geom.height == pytest.approx(0.15) and geom.radiusTop == pytest.approx(0.0273)


@pytest.mark.slow  # three headless-Chromium screenshots: about 9 s
@needs_chromium
def test_chromium_renders_the_exported_page(plan, tmp_path):
    # played once (a looping animation keeps software WebGL drawing for the whole virtual-time budget)
    animated = export_html(plan, tmp_path / "animated.html", loop=False)
    first = export_html(plan, tmp_path / "first.html", frame=0)
    last = export_html(plan, tmp_path / "last.html", frame=-1)
    shots = {page.stem: screenshot(page.as_uri(), tmp_path, page.stem) for page in (animated, first, last)}
    for name, img in shots.items():
        px = scene_pixels(img)
        assert img.shape == (768, 1024, 3)
        assert px.std() > 0.1 and len(np.unique((px * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 500, name
        assert count_colour(px, TIP) > 1000, f"{name}: the fingertips' orange is missing"
        assert count_colour(px, LINK) > 8000, f"{name}: the links' blue is missing"
        assert count_colour(px, OBJECT_COLOUR) > 8000, f"{name}: the object's colour is missing"
    slide = MODE_COLOURS["slide"]
    # the final state's contacts I and II slide: the slide yellow; the first state's all roll: none. The
    # yellow (saturation 0.73) is near the fingertips' orange in hue: the orange's edges blended into the
    # teal object pass through yellow hues, but only at saturations below 0.5
    assert count_colour(scene_pixels(shots["last"]), slide, min_sat=0.5) > 200
    assert count_colour(scene_pixels(shots["first"]), slide, min_sat=0.5) < 20


def test_view_serves_the_scene_from_a_local_meshcat_server(plan, capsys, tmp_path):
    session = view(plan, open_browser=False, block=False)
    try:
        assert session.url in capsys.readouterr().out
        assert session.url.startswith("http://127.0.0.1:")
        page = urllib.request.urlopen(session.url, timeout=10).read().decode()
        assert 'src="main.min.js"' in page  # meshcat's own JavaScript, from the same local server
        assert len(urllib.request.urlopen(session.url + "main.min.js", timeout=10).read()) > 100_000
        served = session.vis.static_html()  # the server's copy of the scene, as a browser receives it
    finally:
        session.close()
    assert session.vis.window.server_proc.poll() is not None
    blobs = [umsgpack.unpackb(base64.b64decode(b))
             for b in re.findall(r"octet-binary;base64,([A-Za-z0-9+/=]+)", served)]
    exported = page_commands(export_html(plan, tmp_path / "view.html").read_text(encoding="utf-8"))

    def kinds(cmds):
        return sorted((c["type"], c.get("path", "")) for c in cmds if c["type"] != "set_property")

    assert kinds(blobs) == kinds(exported)  # the same objects, transforms and animation as the page


# ----------------------------------------------------------------------------------------------------
# while planning
# ----------------------------------------------------------------------------------------------------
def _transform(vis, path) -> np.ndarray:
    from meshcat.servers.tree import find_node
    node = find_node(vis.window.tree, [p for p in path.split("/") if p])
    return np.array(umsgpack.unpackb(node.transform)["matrix"]).reshape(4, 4).T


def _visible(vis, path) -> bool | None:
    from meshcat.servers.tree import find_node
    node = find_node(vis.window.tree, [p for p in path.split("/") if p])
    values = [umsgpack.unpackb(p) for p in node.properties]
    values = [v["value"] for v in values if v["property"] == "visible"]
    return values[-1] if values else None


def test_live_view_follows_the_planner():
    planner = paper_planner("min-joint-velocity", "general")
    vis = recording_visualizer()
    live = LiveView.for_planner(planner, vis=vis)
    steps = []
    res = planner.run(steps=20, on_step=lambda s, rec: (live.on_step(s, rec), steps.append(s)))
    assert steps == list(range(20))
    T = _transform(vis, "/meshcat/handplan/object")
    np.testing.assert_allclose(T[:3, 3], res.object_pose[-1, :3], atol=1e-12)
    assert same_rotation(pin.Quaternion(T[:3, :3]).coeffs(), res.object_pose[-1, 3:])
    for c in range(3):
        np.testing.assert_allclose(_transform(vis, f"/meshcat/handplan/contacts/c{c}")[:3, 3],
                                   res.contact_point[-1, c], atol=1e-7)
        mode = res.mode_names[int(res.mode[-1, c])]
        assert _visible(vis, f"/meshcat/handplan/contacts/c{c}/{mode}") is True
    names, M = geometry_placements(res)
    for j, name in enumerate(names):
        np.testing.assert_allclose(_transform(vis, f"/meshcat/handplan/hand/visuals/{name}"), M[-1, j], atol=1e-9)
    assert "slide" in [res.mode_names[int(m)] for m in res.mode[-1]]
    live.play(res)  # then the whole plan, animated: one frame per saved state
    anim = umsgpack.unpackb(vis.window.tree.animation)["animations"]
    obj = next(a["clip"] for a in anim if a["path"] == "/meshcat/handplan/object")
    assert len(next(t for t in obj["tracks"] if t["name"] == ".position")["keys"]) == len(res.t)


def test_live_view_update_with_the_plain_api(result):
    vis = recording_visualizer()
    meta = result.meta
    live = LiveView(URDF, meta["fingertips"], meta["object"], mu=meta["mu"], joint_names=meta["joint_names"], vis=vis)
    for i in (0, 10, 20):
        live.update(result.q[i], result.object_pose[i], result.contact_point[i], result.contact_force[i],
                    result.mode[i])
    np.testing.assert_allclose(_transform(vis, "/meshcat/handplan/contacts/c2")[:3, 3], result.contact_point[20, 2])
    # without normals, the cone's axis comes from the object's shape: the inward normal
    R = _transform(vis, "/meshcat/handplan/contacts/c2")[:3, :3]
    np.testing.assert_allclose(R[:, 1], -result.object_normal[20, 2], atol=1e-6)
    assert _visible(vis, "/meshcat/handplan/contacts/c0/slide") is True
    assert _visible(vis, "/meshcat/handplan/contacts/c0/roll") is False


# ----------------------------------------------------------------------------------------------------
# drawn from the saved records only
# ----------------------------------------------------------------------------------------------------
@pytest.fixture
def nothing_solved(monkeypatch):
    """Every contact solve, grasp solve, hand model and planner fails: the viewer may use none of them."""
    import handplan.geometry.contact
    import handplan.model.grasp
    import handplan.model.hand
    import handplan.planner

    def forbidden(*args, **kwargs):
        raise AssertionError("the viewer solved or planned something: it must draw the saved records only")

    for owner, name in [(handplan.geometry.contact, "solve_contact"), (handplan.geometry.contact, "solve_contact_from"),
                        (handplan.geometry.contact, "find_contacts"), (handplan.model.grasp, "solve_grasp"),
                        (handplan.model.hand.HandModel, "__init__"), (handplan.planner.Planner, "__init__")]:
        monkeypatch.setattr(owner, name, forbidden)


def animation_clips(page: str) -> dict:
    """The exported page's animation clips, by node path."""
    anim = next(c for c in page_commands(page) if c["type"] == "set_animation")
    return {a["path"]: a["clip"] for a in anim["animations"]}


def track_values(clip: dict, name: str) -> list:
    return [k["value"] for k in next(t for t in clip["tracks"] if t["name"] == f".{name}")["keys"]]


def test_the_viewer_draws_a_saved_plan_without_solving_anything(plan, result, tmp_path, nothing_solved):
    page = export_html(plan, tmp_path / "animated.html").read_text(encoding="utf-8")
    still = export_html(plan, tmp_path / "last.html", frame=-1).read_text(encoding="utf-8")
    assert "MeshCat.Viewer" in still
    clips = animation_clips(page)
    for c in range(result.n_contacts):  # the markers sit at the saved points, bit for bit
        np.testing.assert_array_equal(track_values(clips[f"/meshcat/handplan/contacts/c{c}"], "position"),
                                      result.contact_point[:, c])
    np.testing.assert_array_equal(track_values(clips["/meshcat/handplan/object"], "position"),
                                  result.object_pose[:, :3])
    # while planning: a view fed the plan's step records, as the planner's on_step hands them over
    vis = recording_visualizer()
    meta = result.meta
    live = LiveView(URDF, meta["fingertips"], meta["object"], mu=meta["mu"], joint_names=meta["joint_names"], vis=vis)
    for step in range(result.n_steps):
        live.on_step(step, {"q": result.q[step + 1], "object_pose": result.object_pose[step + 1],
                            "contact_point": result.contact_point[step + 1],
                            "contact_force": result.contact_force[step],
                            "mode": result.mode[step], "slip_velocity": result.slip_velocity[step]})
    for c in range(result.n_contacts):
        np.testing.assert_allclose(_transform(vis, f"/meshcat/handplan/contacts/c{c}")[:3, 3],
                                   result.contact_point[-1, c], rtol=0, atol=1e-15)
    with pytest.raises(ViewerError, match="record has no q, object_pose, contact_point"):
        live.on_step(1, {"qdot": result.qdot[1]})  # nothing to integrate or solve from: refused


def test_a_drawn_fingertip_touches_the_saved_contact_point(plan, result, tmp_path):
    """Reference: Pinocchio's forward kinematics of the URDF at the saved q and the fingertip centre and
    radius of meta.fingertips, computed here; the fingertip is the sphere the page draws at each frame."""
    page = export_html(plan, tmp_path / "view.html").read_text(encoding="utf-8")
    objects = {c["path"]: c["object"] for c in page_commands(page) if c["type"] == "set_object"}
    clips = animation_clips(page)
    model = pin.buildModelFromUrdf(str(URDF))
    data = model.createData()
    idx = [model.joints[model.getJointId(n)].idx_q for n in result.meta["joint_names"]]
    for c, tip in enumerate(result.meta["fingertips"]):
        node = f"/meshcat/handplan/hand/visuals/{tip['link']}_0"
        (sphere,) = objects[node]["geometries"]
        assert sphere["type"] == "SphereGeometry" and sphere["radius"] == pytest.approx(tip["radius"], abs=1e-12)
        offset = np.array(objects[node]["object"]["matrix"]).reshape(4, 4).T[:3, 3]  # the sphere in its node
        positions = track_values(clips[node], "position")
        rotations = track_values(clips[node], "quaternion")
        assert len(positions) == len(result.t)
        for i, q in enumerate(result.q):
            full = pin.neutral(model)
            full[idx] = q
            pin.framesForwardKinematics(model, data, full)
            centre = data.oMf[model.getFrameId(tip["link"])].act(np.asarray(tip["centre"], dtype=float))
            R = pin.Quaternion(*np.roll(rotations[i], 1)).toRotationMatrix()  # x, y, z, w -> w, x, y, z
            drawn = np.asarray(positions[i]) + R @ offset
            np.testing.assert_allclose(drawn, centre, rtol=0, atol=1e-9)
            # the drawn sphere's point facing the object along the saved outward normal, less the saved gap
            # (below 1 um: the plan's fingertip lies that far off the object's surface) is the saved point
            n = result.object_normal[i, c]
            touching = drawn - (tip["radius"] + result.gap[i, c]) * n
            np.testing.assert_allclose(touching, result.contact_point[i, c], rtol=0, atol=1e-9)


# ----------------------------------------------------------------------------------------------------
# other hands and objects
# ----------------------------------------------------------------------------------------------------
def _mesh_result(urdf: Path, out: Path) -> Path:
    N, k = 3, 1
    t = np.arange(N + 1) * 0.01
    pose = np.tile([0.03, 0.02, 0.0, 0.0, 0.0, 0.0, 1.0], (N + 1, 1))
    arrays = {"t": t, "q": np.linspace(0, 0.5, N + 1)[:, None], "object_pose": pose,
              "contact_point": np.tile([0.03, 0.005, 0.0], (N + 1, k, 1)),
              "object_normal": np.tile([0.0, -1.0, 0.0], (N + 1, k, 1)), "u_object": np.zeros((N + 1, k, 2)),
              "u_finger": np.zeros((N + 1, k, 2)), "psi": np.zeros((N + 1, k)), "gap": np.zeros((N + 1, k)),
              "qdot": np.full((N, 1), 0.5), "object_twist": np.zeros((N, 6)), "object_accel": np.zeros((N, 6)),
              "contact_force": np.tile([0.0, 0.5, 0.1], (N, k, 1)), "slip_velocity": np.zeros((N, k, 3)),
              "spin": np.zeros((N, k)), "mode": np.array([[0], [1], [1]]), "objective": np.zeros(N),
              "solve_time": np.zeros(N)}
    meta = {"urdf": {"path": urdf.name}, "joint_names": ["j1"], "dt": 0.01, "mu": 0.3,
            "mode_names": ["roll", "slide", "pure-roll"],
            "fingertips": [{"link": "finger", "name": "finger", "centre": [0, 0, 0], "radius": 0.005}],
            "object": {"shape": "sphere", "radius": 0.01, "centre": [0, 0, 0]}}
    return write_result(out, arrays, meta)


def test_a_mesh_hand_through_package_paths(mesh_hand, tmp_path):
    # the result sits beside the URDF and names it relatively
    plan = _mesh_result(mesh_hand, mesh_hand.parent / "plan.npz")
    assert resolve_urdf(read_result(plan).meta, plan) == mesh_hand.resolve()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a mesh that fails to load only warns in Pinocchio
        page = export_html(plan, tmp_path / "mesh.html").read_text(encoding="utf-8")
    cmds = page_commands(page)
    stl = [c for c in cmds if c["type"] == "set_object"
           and any(g.get("format") == "stl" for g in c["object"].get("geometries", []))]
    assert [c["path"] for c in stl] == ["/meshcat/handplan/hand/visuals/finger_0"]
    anim = next(c for c in cmds if c["type"] == "set_animation")["animations"]
    clip = next(a["clip"] for a in anim if a["path"] == "/meshcat/handplan/hand/visuals/finger_0")
    scale = next(t for t in clip["tracks"] if t["name"] == ".scale")
    assert [k["value"] for k in scale["keys"]] == [[0.001] * 3] * 4  # the URDF's mesh scale survives
    pos = next(t for t in clip["tracks"] if t["name"] == ".position")
    q = read_result(plan).q[:, 0]
    want = [[0.02 * math.cos(a), 0.01 + 0.02 * math.sin(a), 0.0] for a in q]  # joint at (0, 0.01), mesh 2 cm out
    np.testing.assert_allclose([k["value"] for k in pos["keys"]], want, atol=1e-12)
    assert external_urls(page) == []


def test_a_real_robot_hand_with_stl_meshes():
    share = Path(pin.__file__).parents[4] / "share" / "example-robot-data" / "robots"
    urdf = share / "allegro_hand_description" / "urdf" / "allegro_right_hand.urdf"
    if not urdf.is_file():
        pytest.skip(f"example-robot-data's Allegro hand is not installed ({urdf})")
    vis = recording_visualizer()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scene = HandScene(vis, urdf, [{"link": "link_3.0_tip"}], {"shape": "sphere", "radius": 0.03})
    assert len(scene.link_paths) > 15
    from meshcat.servers.tree import find_node
    for path in scene.link_paths:
        node = find_node(vis.window.tree, ["meshcat", *path.split("/")])
        assert node.object is not None and len(node.object) > 1000, path  # the STL data is in the scene
    centre, radius = scene.bounding_sphere(np.zeros(scene.model.nq), [0, 0, 0, 0, 0, 0, 1])
    assert 0.05 < radius < 0.5


@pytest.mark.parametrize("obj, point, normal", [
    ({"shape": "cylinder", "radius": 0.03, "length": 0.1}, [0.02, 0.0, -0.03], [0, 0, -1]),
    ({"shape": "sphere", "radius": 0.02, "centre": [0.0, 0.01, 0.0]}, [0.02, 0.01, 0.0], [1, 0, 0]),
    ({"shape": "ellipsoid", "axes": [0.03, 0.02, 0.01], "centre": [0, 0, 0]}, [0.0, 0.0, 0.01], [0, 0, 1]),
    ({"shape": "torus", "major_radius": 0.05, "minor_radius": 0.01}, [0.06, 0.0, 0.0], [1, 0, 0]),
    ({"shape": "plane", "size": [0.2, 0.1]}, [0.01, 0.02, 0.0], [0, 0, 1]),
])
def test_object_shapes(obj, point, normal):
    geom, T, radius, centre = object_geometry(obj)
    assert geom is not None and T.shape == (4, 4) and radius > 0
    np.testing.assert_allclose(object_normal(obj, point), normal, atol=1e-12)


def test_missing_urdf_is_a_clear_error(result, tmp_path):
    meta = dict(result.meta, urdf={"path": str(tmp_path / "nowhere" / "gone.urdf"), "sha256": "0"})
    with pytest.raises(ViewerError, match="gone.urdf was not found"):
        resolve_urdf(meta, tmp_path / "plan.npz")
    with pytest.raises(ViewerError, match="URDF file not found"):
        HandScene(recording_visualizer(), tmp_path / "gone.urdf", [], {"shape": "sphere", "radius": 0.01})


def test_a_missing_mesh_is_a_clear_error(mesh_hand):
    (mesh_hand.parents[1] / "meshes" / "segment.stl").unlink()
    from handplan.exceptions import HandplanError

    # the URDF's files are checked before anything is read (handplan.model.urdf_safety): a clear error naming it
    with pytest.raises(HandplanError, match="package://meshhand/meshes/segment.stl' not found"):
        HandScene(recording_visualizer(), mesh_hand, [], {"shape": "sphere", "radius": 0.01})


# ----------------------------------------------------------------------------------------------------
# every shipped scenario: first modes' colours, the object's marks, the framing
# ----------------------------------------------------------------------------------------------------
SHIPPED = [REPO / "handplan" / "scenario" / "data" / "paper.toml"] + sorted((REPO / "examples").glob("*.toml"))
SCENARIOS = [p for p in SHIPPED if "[grid]" not in p.read_text() and "[[cases]]" not in p.read_text()]  # not sweeps


@pytest.fixture(scope="module")
def shipped_plans(tmp_path_factory) -> dict:
    """Each shipped scenario planned for 6 steps, and the paper's task in pure rolling."""
    from handplan.scenario import build_planner, load_scenario

    d = tmp_path_factory.mktemp("shipped")
    out = {}
    for path in SCENARIOS:
        resolved, _ = load_scenario(path, {})
        out[path.stem] = build_planner(resolved).run(steps=6, out=d / f"{path.stem}.npz", on_stop="return").path
    out["pure-rolling"] = paper_planner("min-joint-velocity", "pure-rolling").run(steps=6, out=d / "pure.npz").path
    return out


def first_frame_modes(page: str, n_contacts: int, mode_names) -> list[str]:
    """The mode group shown by each contact at time 0, read from the page's commands: the static
    visibility, overridden by the animation's key at time 0."""
    cmds = page_commands(page)
    shown = {}
    for c in cmds:
        if c["type"] == "set_property" and c["property"] == "visible":
            shown[c["path"]] = c["value"]
    for c in cmds:
        if c["type"] == "set_animation":
            for a in c["animations"]:
                for t in a["clip"]["tracks"]:
                    if t["name"] == ".visible" and t["keys"] and t["keys"][0]["time"] == 0:
                        shown[a["path"]] = t["keys"][0]["value"]
    colours = {c["path"]: c["object"]["materials"][0]["color"] for c in cmds if c["type"] == "set_object"}
    out = []
    for i in range(n_contacts):
        on = [m for m in mode_names if shown.get(f"/meshcat/handplan/contacts/c{i}/{m}")]
        assert len(on) == 1, (i, on)
        colour = colours[f"/meshcat/handplan/contacts/c{i}/{on[0]}/point"]
        want = [m for m in mode_names if colour == (lambda rgb: (round(255 * rgb[0]) << 16) + (round(255 * rgb[1]) << 8)
                                                     + round(255 * rgb[2]))(MODE_COLOURS[m])]
        out.append(want[0])
    return out


def test_the_first_frame_shows_the_plans_first_modes(shipped_plans, tmp_path):
    seen = set()
    for name, path in shipped_plans.items():
        r = read_result(path)
        page = export_html(path, tmp_path / f"{name}.html").read_text(encoding="utf-8")
        want = [r.mode_names[m] for m in r.mode[0]]
        assert first_frame_modes(page, r.n_contacts, r.mode_names) == want, name
        seen |= set(want)
    assert seen == {"roll", "slide", "pure-roll"}  # every mode appears in some first frame


def test_the_object_carries_body_fixed_marks(result):
    vis = recording_visualizer()
    scene = scene_for_result(vis, result)
    cmds = vis.window.commands()
    decoded = [umsgpack.unpackb(c) for c in cmds]
    marks = {c["path"] for c in decoded if c["type"] == "set_object" and "/object/marks/" in c["path"]}
    assert {"/meshcat/handplan/object/marks/stripe", "/meshcat/handplan/object/marks/spoke_pos"} <= marks
    # they are children of the object node, which the animation turns about the cylinder's axis
    anim = build_animation(scene, result)
    assert "/meshcat/handplan/object" in {p.lower() for p in anim.clips}


def unframed_border(img: np.ndarray, width: int = 3) -> dict:
    """Pixels of the scene on the image's border strips (the background is light and grey: anything
    saturated or dark is the scene); the top strip skips the legend and meshcat's controls bar."""
    mx, mn = img.max(axis=2), img.min(axis=2)
    scene = (mx - mn > 0.12) | (mx < 0.6)
    h, w = scene.shape
    return {"bottom": int(scene[h - width:].sum()), "left": int(scene[:, :width].sum()),
            "right": int(scene[40:, w - width:].sum()), "top": int(scene[:width, 340:760].sum())}


@pytest.mark.slow  # a Chromium screenshot of two states of every shipped scenario: about 26 s
@needs_chromium
def test_every_shipped_scenario_is_framed(shipped_plans, tmp_path):
    for name, path in shipped_plans.items():
        if name == "pure-rolling":
            continue
        for frame in (0, -1):
            page = export_html(path, tmp_path / f"{name}_{frame}.html", frame=frame)
            img = screenshot(page.as_uri(), tmp_path, f"{name}_{frame}")
            assert count_colour(scene_pixels(img), OBJECT_COLOUR) > 8000, f"{name}: the object is not in view"
            border = unframed_border(img)
            assert not any(border.values()), f"{name} (state {frame}): the scene is cut at the border {border}"
            # the scene fills the view: its pixels span at least half the width or the height
            mx, mn = img.max(axis=2), img.min(axis=2)
            ys, xs = np.nonzero(((mx - mn > 0.12) | (mx < 0.6))[130:])
            assert np.ptp(xs) > 512 or np.ptp(ys) > 300, name
