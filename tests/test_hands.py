"""Named hands from example-robot-data, fingertips read from any URDF, objects, the inverse-kinematics
grasp, and mode selection with four and six contacts.

References: the URDF text itself (read here with ``xml.etree``, independently of yourdfpy and
Pinocchio), Pinocchio's frame placements (``pin.framesForwardKinematics``, not handplan's chart code),
the geometric contact solve (``find_contacts``), numerical integration of solid inertias, and
exhaustive enumeration of the roll/slide assignments.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from handplan.exceptions import GraspError, ModelError, ParameterError, ScenarioError
from handplan.geometry.contact import find_contacts
from handplan.geometry.surfaces import Cylinder, Ellipsoid, GenericSurface, Sphere
from handplan.model.catalogue import (
    HANDS,
    allegro_hand,
    allegro_urdf,
    example_robot_data_dir,
    load_hand,
    resolve_package_uri,
    urdf_collision_sphere,
    urdf_fingertip,
    urdf_hand,
)
from handplan.model.grasp import _chain_joints, contact_targets, solve_grasp
from handplan.model.objects import ObjectModel, make_object, solid_inertia
from handplan.scenario import build_planner, resolve
from handplan.step.joint_qp import ROLL, SLIDE
from handplan.step.selection import ModeSelector
from handplan.step.split import SplitStep

PI = math.pi
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
IK_TOL = 1e-8


# --------------------------------------------------------------------------------------------------
# Helpers

def xml_tip_sphere(urdf: Path, link: str):
    """(centre, radius) of ``link``'s collision sphere, read from the URDF text."""
    root = ET.parse(urdf).getroot()
    el = next(l for l in root.findall("link") if l.get("name") == link)
    for col in el.findall("collision"):
        sph = col.find("geometry/sphere")
        if sph is not None:
            origin = col.find("origin")
            xyz = [0.0, 0.0, 0.0] if origin is None else [float(v) for v in origin.get("xyz", "0 0 0").split()]
            return np.array(xyz), float(sph.get("radius"))
    return None


def tip_centre_pinocchio(hand, i, q):
    """Tip sphere centre from Pinocchio's own frame placement (not handplan's chart composition)."""
    data = hand.model.createData()
    pin.framesForwardKinematics(hand.model, data, np.asarray(q, dtype=float))
    tip = hand.fingertips[i]
    return data.oMf[hand.model.getFrameId(tip.link)].act(tip.centre + tip.rotation @ tip.surface.centre)


def ring_hand_urdf(n=6, base_radius=0.1, tip_radius=0.008, links=(0.02, 0.03, 0.025), tip_offset=0.004) -> str:
    """``n`` copies of a three-joint finger (yaw, pitch, pitch) around the palm z-axis, pointing at the
    origin, alternately 12 mm above and below the palm plane. Each tip link sits ``tip_offset`` short of
    the finger's end; its collision sphere's origin is ``tip_offset`` along x (so the centre is read
    from the collision origin, not the link origin)."""
    out = ['<?xml version="1.0"?>', '<robot name="ring_hand">', '  <link name="palm"/>']
    inertial = ('<inertial><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" '
                'izz="1e-6"/></inertial>')
    for i in range(n):
        phi = 2 * PI * i / n
        z = 0.012 if i % 2 == 0 else -0.012
        f = f"f{i}"
        out.append(f'  <link name="{f}_base"/>')
        out.append(f'  <joint name="{f}_mount" type="fixed"><parent link="palm"/><child link="{f}_base"/>'
                   f'<origin xyz="{base_radius * math.cos(phi):.12g} {base_radius * math.sin(phi):.12g} {z}" '
                   f'rpy="0 0 {phi + PI:.15g}"/></joint>')
        parent = f"{f}_base"
        for j, (_length, axis) in enumerate(zip(links, ("0 0 1", "0 1 0", "0 1 0"))):
            link = f"{f}_l{j + 1}"
            origin = "0 0 0" if j == 0 else f"{links[j - 1]} 0 0"
            out.append(f'  <link name="{link}">{inertial}</link>')
            out.append(f'  <joint name="{f}_j{j + 1}" type="revolute"><parent link="{parent}"/><child link="{link}"/>'
                       f'<origin xyz="{origin}"/><axis xyz="{axis}"/>'
                       f'<limit lower="-1.6" upper="1.6" effort="1" velocity="5"/></joint>')
            parent = link
        out.append(f'  <link name="{f}_tip"><collision><origin xyz="{tip_offset} 0 0"/><geometry>'
                   f'<sphere radius="{tip_radius}"/></geometry></collision></link>')
        out.append(f'  <joint name="{f}_tipj" type="fixed"><parent link="{parent}"/><child link="{f}_tip"/>'
                   f'<origin xyz="{links[-1] - tip_offset} 0 0"/></joint>')
    out.append('</robot>')
    return "\n".join(out)


def ring_contacts(n=6, alpha=0.25):
    """One contact per finger on a sphere at the origin, facing its finger: (alpha, beta)."""
    return [[alpha if i % 2 == 0 else -alpha, -2 * PI * i / n] for i in range(n)]


@pytest.fixture(scope="module")
def ring_urdf(tmp_path_factory):
    path = tmp_path_factory.mktemp("ring") / "ring_hand.urdf"
    path.write_text(ring_hand_urdf())
    return path


@pytest.fixture(scope="module")
def allegro():
    return {side: allegro_hand(side) for side in ("right", "left")}


def assert_on_contacts(hand, q, obj, R, p, contacts, tol=IK_TOL):
    """Every fingertip touches the object at its requested contact, from the geometric contact solve."""
    targets = contact_targets(obj, R, p, contacts)
    found = find_contacts(hand, q, obj, R, p, tolerance=1e-6)
    worst = 0.0
    for i, (g, t) in enumerate(zip(found, targets)):
        tip = hand.fingertips[i]
        assert abs(g.contact.gap) <= tol, (tip.name, g.contact.gap)
        d = np.linalg.norm(g.point - t.point)
        worst = max(worst, d)
        assert d <= tol, (tip.name, d)
        # for a sphere tip: its centre is r along the outward normal from the contact point
        if isinstance(tip.surface, Sphere):
            c = tip_centre_pinocchio(hand, i, q)
            assert np.linalg.norm(c - (t.point + tip.radius * t.normal)) <= tol
        assert tip.surface.domain_violation(g.contact.u_finger) is None
    assert np.all(q >= hand.lower - 1e-12) and np.all(q <= hand.upper + 1e-12)
    return worst


# --------------------------------------------------------------------------------------------------
# Named hands from example-robot-data

def test_example_robot_data_found_from_the_installed_distribution():
    share = example_robot_data_dir()
    dist = importlib.metadata.distribution("example-robot-data")
    assert (share / "robots" / "allegro_hand_description").is_dir()
    assert share == Path(dist.locate_file("cmeel.prefix/share/example-robot-data")).resolve()


def test_registry_names():
    assert {"paper", "allegro_right", "allegro_left"} <= set(HANDS)
    with pytest.raises(ModelError, match="known hands: paper, allegro_right, allegro_left"):
        load_hand("shadow")


@pytest.mark.parametrize("side", ["right", "left"])
def test_allegro_fingers_and_tip_spheres_from_the_urdf(allegro, side):
    hand = allegro[side]
    urdf = allegro_urdf(side)
    assert hand.urdf_path == urdf.resolve() and hand.nq == 16 and hand.model.nv == 16
    assert [t.name for t in hand.fingertips] == ["index", "middle", "ring", "thumb"]
    assert [t.link for t in hand.fingertips] == ["link_3.0_tip", "link_7.0_tip", "link_11.0_tip", "link_15.0_tip"]
    chains = [set(np.array(hand.joint_names)[_chain_joints(hand, i)]) for i in range(4)]
    for chain, first in zip(chains, (0, 4, 8, 12)):
        assert chain == {f"joint_{first + j}.0" for j in range(4)}  # four joints, none shared
    for tip in hand.fingertips:
        centre, radius = xml_tip_sphere(urdf, tip.link)
        assert tip.radius == radius == 0.012
        assert np.array_equal(tip.centre, centre)
        assert isinstance(tip.surface, Sphere) and tip.surface.beta_range == (0.0, PI)
        # distal direction = tip link z (the chart's -y), flexion axis = link y (the chart's z)
        assert np.allclose(-tip.rotation[:, 1], [0, 0, 1]) and np.allclose(tip.rotation[:, 2], [0, 1, 0])
    # the joint limits are the URDF's
    root = ET.parse(urdf).getroot()
    lim = {j.get("name"): float(j.find("limit").get("upper")) for j in root.findall("joint")
           if j.get("type") == "revolute"}
    assert np.allclose(hand.upper, [lim[n] for n in hand.joint_names])


def test_allegro_left_is_the_right_mirrored(allegro):
    """Same joint values (abduction joints negated): every fingertip mirrored through the palm's xz plane."""
    r, l = allegro["right"], allegro["left"]
    assert r.joint_names == l.joint_names
    flip = np.array([-1.0 if n in ("joint_0.0", "joint_4.0", "joint_8.0") else 1.0 for n in r.joint_names])
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = r.lower + rng.uniform(0, 1, 16) * (r.upper - r.lower)
        for i in range(4):
            a = tip_centre_pinocchio(r, i, q)
            b = tip_centre_pinocchio(l, i, q * flip)
            assert np.allclose(a * [1, -1, 1], b, atol=1e-12)


@pytest.mark.parametrize("side", ["right", "left"])
def test_allegro_meshes_resolve(allegro, side):
    hand = allegro[side]
    root = ET.parse(hand.urdf_path).getroot()
    meshes = {m.get("filename") for m in root.iter("mesh")}
    assert len(meshes) >= 10 and all(m.startswith("package://example-robot-data/") for m in meshes)
    for uri in meshes:
        assert resolve_package_uri(uri, hand.package_dirs).is_file(), uri
    geom = pin.buildGeomFromUrdf(hand.model, str(hand.urdf_path), pin.GeometryType.VISUAL,
                                 package_dirs=hand.package_dirs)
    paths = [g.meshPath for g in geom.geometryObjects]
    assert len(paths) == 21 and all(os.path.isfile(p) for p in paths)


def test_package_uri_urdf_in_a_scenario_equals_the_named_hand(allegro):
    sc = resolve({"hand": {"urdf": "package://example-robot-data/robots/allegro_hand_description/urdf/allegro_right_hand.urdf",
                           "fingertips": [{"link": f"link_{j}.0_tip", "distal": [0, 0, 1], "pole": [0, 1, 0]}
                                          for j in (3, 7, 11, 15)]},
                  "object": {"shape": "sphere", "radius": 0.04, "mass": 0.05, "position": [0.11, 0, 0]},
                  "grasp": {"contacts": [[0.8, -2.7], [0.9, 3.1], [0.8, 2.6], [-0.9, -2.5]]}})
    hand = build_planner(sc, base_dir=".").hand
    named = allegro["right"]
    assert hand.urdf_path == named.urdf_path
    for a, b in zip(hand.fingertips, named.fingertips):
        assert a.link == b.link and a.radius == b.radius and np.array_equal(a.rotation, b.rotation)


# --------------------------------------------------------------------------------------------------
# Any URDF: fingertips from collision spheres, or given; ellipsoid tips

def test_fingertip_centre_and_radius_from_the_collision_sphere(ring_urdf):
    tip = urdf_fingertip(ring_urdf, "f2_tip", pole=(0, 1, 0))
    c, r = xml_tip_sphere(ring_urdf, "f2_tip")
    assert tip.radius == r == 0.008 and np.array_equal(tip.centre, c) and c[0] == 0.004
    assert urdf_collision_sphere(ring_urdf, "f2_l1") is None
    # given values win; a link without a sphere needs its radius
    assert urdf_fingertip(ring_urdf, "f2_tip", radius=0.01).radius == 0.01
    assert np.array_equal(urdf_fingertip(ring_urdf, "f2_l3", radius=0.01).centre, np.zeros(3))
    with pytest.raises(ModelError, match="'f2_l3': the link has no collision sphere"):
        urdf_fingertip(ring_urdf, "f2_l3")
    with pytest.raises(ModelError, match="did you mean"):
        urdf_collision_sphere(ring_urdf, "f2_tipp")


def scenario_for_ring(urdf, tips=None, **sections):
    tips = tips or [{"link": f"f{i}_tip", "pole": [0, 1, 0]} for i in range(6)]
    sc = {"hand": {"urdf": str(urdf), "fingertips": tips},
          "object": {"shape": "sphere", "radius": 0.03, "mass": 0.05},
          "grasp": {"contacts": ring_contacts()},
          "motion": {"type": "trapezoid", "axis": [0.0, 0.0, 1.0], "ramp": 0.1, "hold": 0.1},
          "contact": {"mu": 0.5}, "limits": {"force_max": 10.0},
          "planner": {"modes": "general", "steps": 6}}
    for key, value in sections.items():
        sc[key].update(value)
    return resolve(sc, source="test")


def test_scenario_fingertip_errors(ring_urdf, tmp_path):
    with pytest.raises(ScenarioError, match=r"hand.fingertips\[1\]'.*no collision sphere"):
        build_planner(scenario_for_ring(ring_urdf, [{"link": "f0_tip"}, {"link": "f1_l3"}],
                                        grasp={"contacts": ring_contacts()[:2]}), base_dir=tmp_path)
    with pytest.raises(ScenarioError, match="unknown key 'radious'; did you mean 'radius'"):
        build_planner(scenario_for_ring(ring_urdf, [{"link": "f0_tip", "radious": 0.01}]), base_dir=tmp_path)
    with pytest.raises(ScenarioError, match="not both"):
        build_planner(scenario_for_ring(ring_urdf, [{"link": "f0_tip", "radius": 0.01, "axes": [0.01, 0.01, 0.01]}]),
                      base_dir=tmp_path)
    # a relative URDF path is relative to the scenario's folder
    (tmp_path / "hand.urdf").write_text(ring_urdf.read_text())
    hand = build_planner(scenario_for_ring("hand.urdf"), base_dir=tmp_path).hand
    assert hand.urdf_path == (tmp_path / "hand.urdf").resolve() and len(hand.fingertips) == 6


def test_ellipsoid_fingertips_reach_and_plan(ring_urdf, tmp_path):
    axes = [0.009, 0.007, 0.006]  # across, along distal, along pole [m]
    tips = [{"link": f"f{i}_tip", "pole": [0, 1, 0], "axes": axes} for i in range(6)]
    sc = scenario_for_ring(ring_urdf, tips, planner={"modes": "rolling", "steps": 10})
    planner = build_planner(sc, base_dir=tmp_path)
    hand = planner.hand
    for tip in hand.fingertips:
        assert isinstance(tip.surface, Ellipsoid) and not isinstance(tip.surface, Sphere)
        assert np.array_equal(tip.surface.axes, axes) and tip.centre[0] == 0.004  # centre from the collision origin
    T0 = planner.motion.pose(0.0)
    assert_on_contacts(hand, planner.q0, planner.obj, T0.rotation, T0.translation, ring_contacts())
    result = planner.run(out=tmp_path / "ellipsoid-tips.npz")
    assert result.n_steps == 10 and not result.stopped and np.abs(result.gap).max() <= 1e-6


# --------------------------------------------------------------------------------------------------
# Objects

def test_uniform_solid_inertia_by_integration():
    """The default inertia is the uniform solid's: checked against a midpoint-rule integral."""
    n = 100
    cases = (("sphere", {"radius": 0.04}, (0.04, 0.04, 0.04), lambda x, y, z: x**2 + y**2 + z**2 <= 0.04**2),
             ("ellipsoid", {"axes": [0.03, 0.022, 0.06]}, (0.03, 0.022, 0.06),
              lambda x, y, z: (x / 0.03)**2 + (y / 0.022)**2 + (z / 0.06)**2 <= 1),
             ("cylinder", {"radius": 0.03, "length": 0.14}, (0.07, 0.03, 0.03),
              lambda x, y, z: (y**2 + z**2 <= 0.03**2) & (np.abs(x) <= 0.07)))
    for shape, params, half, inside in cases:
        g = [(np.arange(n) + 0.5) / n * 2 * h - h for h in half]
        X, Y, Z = np.meshgrid(*g, indexing="ij")
        m = inside(X, Y, Z)
        x, y, z = X[m], Y[m], Z[m]
        dm = 0.2 / m.sum()  # mass 0.2 kg
        I = dm * np.array([[np.sum(y * y + z * z), -np.sum(x * y), -np.sum(x * z)],
                           [-np.sum(x * y), np.sum(x * x + z * z), -np.sum(y * z)],
                           [-np.sum(x * z), -np.sum(y * z), np.sum(x * x + y * y)]])
        obj = make_object(shape, 0.2, **params)
        assert np.allclose(obj.inertia, I, rtol=2e-2, atol=1e-3 * np.abs(I).max()), (shape, obj.inertia, I)
        assert np.allclose(obj.com, 0.0) and np.allclose(obj.inertia, solid_inertia(obj.surface, 0.2))


def test_objects_mass_com_inertia_and_generic():
    obj = make_object("ellipsoid", 0.1, axes=[0.03, 0.02, 0.05], centre=[0.01, 0, 0])
    assert np.allclose(obj.com, [0.01, 0, 0])  # the solid's centre
    given = np.diag([1e-5, 2e-5, 2.5e-5])
    obj = make_object("sphere", 0.1, radius=0.03, com=[0.0, 0.0, 0.002], inertia=given)
    assert np.array_equal(obj.inertia, given) and np.array_equal(obj.com, [0, 0, 0.002])
    with pytest.raises(ModelError, match="needs its radius"):
        make_object("cylinder", 0.1, length=0.1)
    with pytest.raises(ModelError, match="unknown object shape 'cube'"):
        make_object("cube", 0.1)

    def chart(u):  # the sphere of radius 0.03, same chart as the built-in
        a, b = u
        return 0.03 * np.array([np.cos(a) * np.cos(b), -np.cos(a) * np.sin(b), np.sin(a)])

    with pytest.raises(ModelError, match="needs its inertia"):
        make_object("generic", 0.1, chart=chart, bounds=[[-1.5, 1.5], [-4, 4]])
    I = solid_inertia(Sphere(0.03), 0.1)
    gen = make_object("generic", 0.1, chart=chart, bounds=[[-1.5, 1.5], [-4, 4]], inertia=I)
    assert isinstance(gen.surface, GenericSurface) and np.array_equal(gen.inertia, I)
    # an object of the generic chart grasps like the built-in sphere
    built = make_object("sphere", 0.1, radius=0.03)
    for u in ([0.2, 0.5], [-0.4, 2.0]):
        a, b = gen.surface.at(u), built.surface.at(u)
        assert np.allclose(a.point, b.point, atol=1e-14) and np.allclose(a.frame, b.frame, atol=1e-9)
        assert np.allclose(a.K, b.K, rtol=1e-7)
    with pytest.raises(ModelError, match="cannot import the chart"):
        make_object("generic", 0.1, chart="no_such_module:chart", bounds=[[0, 1], [0, 1]], inertia=I)


# --------------------------------------------------------------------------------------------------
# Inverse kinematics

def test_ik_reproduces_the_paper_grasp():
    """Table 4's contacts give back Table 3's joints (to their 4-digit rounding)."""
    from handplan.paper import Q0

    hand = load_hand("paper")
    obj = ObjectModel(Cylinder(0.0273, 0.15), 0.1)
    contacts = [[0.0, 0.02], [0.0, -0.02], [PI, 0.0]]
    sol = solve_grasp(hand, obj, np.eye(3), np.zeros(3), contacts)
    assert np.abs(sol.q - np.array(Q0)).max() < 2e-4
    assert sol.distance.max() <= 1e-15
    assert np.allclose(sol.u_finger, [0.0, PI / 2], atol=2e-4)  # the distal point
    assert assert_on_contacts(hand, sol.q, obj, np.eye(3), np.zeros(3), contacts) <= IK_TOL


@pytest.mark.parametrize("name", ["allegro_sphere", "allegro_cylinder", "paper_ellipsoid"])
def test_ik_puts_the_fingertips_on_the_example_contacts(name, tmp_path):
    from handplan.scenario import load_scenario

    sc, _ = load_scenario(EXAMPLES / f"{name}.toml")
    planner = build_planner(sc)
    T0 = planner.motion.pose(0.0)
    worst = assert_on_contacts(planner.hand, planner.q0, planner.obj, T0.rotation, T0.translation,
                               sc["grasp"]["contacts"])
    assert worst <= IK_TOL
    # the contacts are on the front of the tips' hemispheres: distal direction within 45 deg of -n
    sol = solve_grasp(planner.hand, planner.obj, T0.rotation, T0.translation, sc["grasp"]["contacts"])
    assert np.array_equal(sol.q, planner.q0) and sol.tilt.max() < PI / 4


def test_ik_on_the_left_hand_and_from_a_guess(allegro):
    """The right hand's grasp mirrored onto the left hand gives the mirrored joints; a given guess is
    where the search starts."""
    from handplan.scenario import load_scenario

    sc, _ = load_scenario(EXAMPLES / "allegro_sphere.toml")
    mirrored = [[a, -b] for a, b in sc["grasp"]["contacts"]]  # palm y = body y: beta -> -beta
    R = pin.Quaternion(*[sc["object"]["orientation"][i] for i in (3, 0, 1, 2)]).matrix()
    obj = make_object("sphere", 0.05, radius=0.04)
    p = np.array(sc["object"]["position"])
    flip = np.array([-1.0 if n in ("joint_0.0", "joint_4.0", "joint_8.0") else 1.0
                     for n in allegro["left"].joint_names])
    right = solve_grasp(allegro["right"], obj, R, p, sc["grasp"]["contacts"])
    left = solve_grasp(allegro["left"], obj, R, p, mirrored)  # both from the middle of the limits
    assert assert_on_contacts(allegro["left"], left.q, obj, R, p, mirrored) <= IK_TOL
    assert np.allclose(left.q, right.q * flip, atol=1e-6)
    # a guess that already grasps is kept
    again = solve_grasp(allegro["right"], obj, R, p, sc["grasp"]["contacts"], q_guess=right.q)
    assert again.starts == 0 and np.allclose(again.q, right.q, atol=1e-12)
    assert assert_on_contacts(allegro["right"], again.q, obj, R, p, sc["grasp"]["contacts"]) <= IK_TOL


def test_ik_on_six_fingers(ring_urdf):
    hand = urdf_hand(ring_urdf, [{"link": f"f{i}_tip", "pole": [0, 1, 0]} for i in range(6)])
    obj = make_object("sphere", 0.05, radius=0.03)
    sol = solve_grasp(hand, obj, np.eye(3), np.zeros(3), ring_contacts())
    assert assert_on_contacts(hand, sol.q, obj, np.eye(3), np.zeros(3), ring_contacts()) <= IK_TOL


def test_unreachable_grasp_names_the_finger_and_the_distance(allegro):
    hand = allegro["right"]
    obj = make_object("sphere", 0.05, radius=0.04)
    from handplan.scenario import load_scenario

    sc, _ = load_scenario(EXAMPLES / "allegro_sphere.toml")
    R = pin.Quaternion(*[sc["object"]["orientation"][i] for i in (3, 0, 1, 2)]).matrix()
    far = np.array([0.20, 0.0, 0.0])  # out of the fingers' reach
    with pytest.raises(GraspError) as info:
        solve_grasp(hand, obj, R, far, sc["grasp"]["contacts"])
    err = info.value
    assert isinstance(err, ParameterError)
    assert (err.owner, err.parameter, err.field) == ("solve_grasp", "contacts", None)
    assert err.finger in ("index", "middle", "ring", "thumb") and err.distance > 0.01
    assert f"({err.finger}) cannot reach its contact" in str(err) and f"{err.distance:.3g} m left" in str(err)
    # through a scenario file too
    far_sc, _ = load_scenario(EXAMPLES / "allegro_sphere.toml", {"object.position": [0.2, 0.0, 0.0]})
    with pytest.raises(GraspError,
                       match=r"fingertip \d \((index|middle|ring|thumb)\) cannot reach its contact .* m left"):
        build_planner(far_sc)


def test_grasp_input_errors(allegro, ring_urdf, tmp_path):
    hand = allegro["right"]
    obj = make_object("cylinder", 0.05, radius=0.03, length=0.14)
    with pytest.raises(ParameterError, match="solve_grasp\\(contacts\\): needs one \\[u1, u2\\] per fingertip \\(4"):
        solve_grasp(hand, obj, np.eye(3), np.zeros(3), [[0.0, 0.0]])
    with pytest.raises(ParameterError, match=r"contact_targets\(contacts\[2\]\): .*xi = 0.1 is above"):
        solve_grasp(hand, obj, np.eye(3), np.zeros(3), [[0, 0], [0, 0], [0, 0.1], [0, 0]])
    sc = scenario_for_ring(ring_urdf)
    sc["grasp"]["contacts"] = None
    with pytest.raises(ScenarioError, match="give the initial joints \\(grasp.q\\) or the contacts"):
        build_planner(sc, base_dir=tmp_path)


# --------------------------------------------------------------------------------------------------
# Mode selection: exact enumeration with four contacts, local search with six

def _states(planner, steps):
    """The step preparations along the planner's own trajectory (its default selector)."""
    hand, obj, dt = planner.hand, planner.obj, planner.settings.dt
    q, qprev, T = planner.q0.copy(), np.zeros(hand.nq), planner.motion.pose(0.0)
    contacts = find_contacts(hand, q, obj, T.rotation, T.translation)
    for step in range(steps):
        t = step * dt
        T1 = planner.motion.pose(t + dt)
        xi = pin.log6(T1 * T.inverse()).vector / dt
        st, _ = planner._step_state(step, t, q, qprev, T, contacts, xi[:3], xi[3:], planner.motion.accel(t + dt / 2))
        yield planner.step_qp.prepare(st)
        rec, q, T, contacts = planner._one_step(step, t, q, qprev, T, contacts)
        qprev = rec["qdot"]


@pytest.mark.slow  # brute force: every mode assignment, checked at many steps
def test_four_contacts_enumerate_exactly(monkeypatch):
    """The Allegro cylinder in general mode: with four contacts the default selector (enumerate_max = 5)
    runs the branch and bound, not the local search; it bounds every one of the 15 sliding sets, and
    its answer is the best of all 16 assignments solved one by one without pruning (each with the same
    slip-direction search, started from the same directions)."""
    import copy
    import itertools

    from handplan.scenario import load_scenario

    sc, _ = load_scenario(EXAMPLES / "allegro_cylinder.toml", {"planner.modes": "general"})
    planner = build_planner(sc)
    sel_ = planner.selector
    assert sel_.enumerate_max == 5 and len(planner.hand.fingertips) == 4

    def no_local_search(*a, **k):
        raise AssertionError("four contacts must be enumerated")

    bounded = []
    relaxed = sel_._relaxed
    monkeypatch.setattr(sel_, "_local_search", no_local_search)
    monkeypatch.setattr(sel_, "_relaxed", lambda S: bounded.append(S) or relaxed(S))
    brute = ModeSelector(planner.step_qp, "general", enumerate_max=4)
    sliding_seen = False
    for step, prep in enumerate(_states(planner, 11)):
        if step % 5:
            continue
        directions = copy.deepcopy(sel_._last_dirs)
        bounded.clear()
        sel = sel_.select(prep)
        assert sorted(bounded) == sorted(S for r in range(1, 5) for S in itertools.combinations(range(4), r))
        brute._last_dirs, brute._count, brute._cands, brute._prep = directions, 0, {}, prep
        brute._split_now = SplitStep.separable(prep)
        if brute._split_now:
            brute.split.begin(prep)
        best = brute._exact((ROLL,) * 4, None)
        for S in bounded:
            rel = brute._relaxed(S)
            cand = brute._sliding_set(S, rel, None) if rel.status == "solved" else None
            if cand is not None and (best.status != "solved" or cand.objective < best.objective):
                best = cand
        assert sel.best.status == "solved"
        assert abs(sel.best.objective - best.objective) <= 1e-6 * (1 + abs(best.objective)), \
            (step, sel.best.modes, best.modes)
        assert sel.evaluated < brute._count  # the bounds pruned some
        sliding_seen |= SLIDE in sel.best.modes
    assert sliding_seen


@pytest.mark.slow  # brute force: all 2^6 mode assignments at many steps
def test_six_contacts_local_search_against_full_enumeration(ring_urdf, tmp_path):
    """Six fingers around a sphere: the default selector (enumerate_max = 5) searches locally; full
    enumeration (enumerate_max = 6) is a lower bound on the same states. Measured: within 0.3 %
    (the local search stops at one sliding finger while all six sliding is 0.27 % better in the first
    steps), equal afterwards, with 3-6 times fewer QPs."""
    planner = build_planner(scenario_for_ring(ring_urdf), base_dir=tmp_path)
    assert planner.selector.enumerate_max == 5
    full = ModeSelector(planner.step_qp, "general", enumerate_max=6)
    gaps, counts = [], []
    for step, prep in enumerate(_states(planner, 5)):
        if step % 2:
            continue
        local = planner.selector.select(prep)
        exact = full.select(prep)
        assert local.best.status == exact.best.status == "solved"
        assert local.best.objective >= exact.best.objective - 1e-9 * (1 + abs(exact.best.objective))
        gaps.append((local.best.objective - exact.best.objective) / exact.best.objective)
        counts.append((local.evaluated, exact.evaluated))
    print(f"six contacts: local search objective above full enumeration by {np.round(100 * np.array(gaps), 3)} %, "
          f"QPs (local, full): {counts}")
    assert max(gaps) < 5e-3
    assert all(a < b for a, b in counts)
