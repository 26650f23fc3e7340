"""The hand model and the paper hand: URDF, Jacobians, the paper's initial contacts, model errors.

References: Pinocchio's forward kinematics (finite differences of positions and of rotations through
``pin.log3``), yourdfpy's independent URDF parser, the URDF build script, and the geometry of a sphere
touching a cylinder (Table 4 of the paper, read as in ``docs/paper-reproduction.md``'s table of choices).
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from handplan.exceptions import ContactLostError, ModelError
from handplan.geometry.contact import find_contacts
from handplan.geometry.surfaces import Cylinder, Sphere, Torus
from handplan.model.catalogue import PAPER_TIP_RADIUS, load_hand, paper_fingertips, paper_hand, urdf_dir
from handplan.model.hand import Fingertip, HandModel, distal_chart_rotation, sphere_fingertip
from handplan.model.objects import ObjectModel

PI = math.pi
REPO = Path(__file__).resolve().parents[1]
URDF = REPO / "urdf" / "paper_hand.urdf"
R_CYL, L_CYL, R_TIP = 0.0273, 0.15, 0.01

# Table 3, in [0, 2 pi) as printed; wrapped to (-pi, pi] below.
TABLE3 = [0.0, 0.5236, 4.9742, 5.4978, 0.0, 0.5236, 4.9742, 5.4978, 0.0, 5.7596, 1.3090, 0.7854]
# Table 4: object (eta, xi), fingertip (alpha, beta) for contacts 1, 2, 3.
TABLE4_OBJECT = [(0.0, 0.02), (0.0, -0.02), (PI, 0.0)]
TABLE4_FINGER = (0.0, PI / 2)


def wrap_pi(q):
    """Angles to (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(q, dtype=float)))


@pytest.fixture(scope="module")
def hand():
    return paper_hand()


@pytest.fixture(scope="module")
def cylinder():
    return ObjectModel(Cylinder(R_CYL, L_CYL), 0.1)


@pytest.fixture(scope="module")
def q_paper():
    return wrap_pi(TABLE3)


@pytest.fixture(scope="module")
def pin_model():
    model = pin.buildModelFromUrdf(str(URDF))
    return model, model.createData()


def cylinder_point(eta, xi):
    return np.array([xi, -R_CYL * math.sin(eta), R_CYL * math.cos(eta)])


def chart_placement(model, data, tip: Fingertip, q):
    """Chart frame of ``tip`` in the palm frame from Pinocchio's frame placement (not handplan's)."""
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    return data.oMf[model.getFrameId(tip.link)] * pin.SE3(tip.rotation, tip.centre)


# --- the URDF -------------------------------------------------------------------------------------

def test_paper_urdf_loads_in_pinocchio(hand, pin_model):
    model, _ = pin_model
    assert hand.urdf_path == URDF.resolve()
    assert urdf_dir() == URDF.parent.resolve()
    assert model.nq == model.nv == 12 and hand.nq == 12
    names = [f"finger{f}_joint{j}" for f in (1, 2, 3) for j in (1, 2, 3, 4)]
    assert hand.joint_names == names
    assert all(model.joints[i].shortname() == "JointModelRZ" for i in range(1, model.njoints))
    limits = np.array([PI / 2, PI, PI, PI] * 3)
    np.testing.assert_allclose(hand.upper, limits, atol=1e-9)
    np.testing.assert_allclose(hand.lower, -limits, atol=1e-9)
    np.testing.assert_allclose(hand.velocity_limit, 5.0)
    assert hand.urdf_sha256 == hashlib.sha256(URDF.read_bytes()).hexdigest()
    for f in (1, 2, 3):
        assert model.existFrame(f"finger{f}_tip")


def test_paper_urdf_loads_in_yourdfpy():
    robot = yourdfpy.URDF.load(str(URDF), load_meshes=False, build_scene_graph=True)
    joints = [j for j in robot.robot.joints if j.type != "fixed"]
    assert len(joints) == 12 and all(j.type == "revolute" for j in joints)
    assert len(robot.actuated_joint_names) == 12
    for j in joints:
        lim = PI / 2 if j.name.endswith("joint1") else PI
        assert j.limit.lower == pytest.approx(-lim, abs=1e-9) and j.limit.upper == pytest.approx(lim, abs=1e-9)
        assert j.limit.velocity == pytest.approx(5.0)
        np.testing.assert_allclose(j.axis, [0, 0, 1])
    # yourdfpy's forward kinematics agrees with Pinocchio's on the tip frames
    rng = np.random.default_rng(21)
    q = rng.uniform(-1, 1, 12)
    robot.update_cfg(dict(zip(robot.actuated_joint_names, q)))
    model = pin.buildModelFromUrdf(str(URDF))
    data = model.createData()
    order = [model.names[i] for i in range(1, model.njoints)]
    q_pin = np.array([q[robot.actuated_joint_names.index(n)] for n in order])
    pin.framesForwardKinematics(model, data, q_pin)
    for f in (1, 2, 3):
        T = robot.get_transform(f"finger{f}_tip", "palm")
        M = data.oMf[model.getFrameId(f"finger{f}_tip")]
        np.testing.assert_allclose(T[:3, 3], M.translation, atol=1e-12)
        np.testing.assert_allclose(T[:3, :3], M.rotation, atol=1e-12)


def test_build_script_regenerates_the_committed_urdf():
    spec = importlib.util.spec_from_file_location("build_paper_hand", REPO / "urdf" / "build_paper_hand.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.build().encode() == URDF.read_bytes()


# --- chart frames and Jacobians -------------------------------------------------------------------

def test_paper_fingertip_charts(hand, pin_model):
    """Chart y = -distal (the tip frame's x), z = flexion axis; the distal point is (alpha, beta) = (0, pi/2)."""
    model, data = pin_model
    q = np.random.default_rng(22).uniform(-1, 1, 12)
    hand.update(q)
    pin.framesForwardKinematics(model, data, q)
    for i, tip in enumerate(hand.fingertips):
        assert tip.name == ("finger I", "finger II", "finger III")[i]
        assert tip.radius == PAPER_TIP_RADIUS and tip.surface.beta_range == (0.0, PI)
        R, p = hand.chart_pose(i)
        M = data.oMf[model.getFrameId(tip.link)]
        np.testing.assert_allclose(p, M.translation, atol=1e-15)  # chart origin at the tip frame: the centre
        np.testing.assert_allclose(R[:, 1], -M.rotation[:, 0], atol=1e-15)
        np.testing.assert_allclose(R[:, 2], M.rotation[:, 2], atol=1e-15)
        distal = R @ tip.surface.point(TABLE4_FINGER) + p
        np.testing.assert_allclose(distal, M.translation + PAPER_TIP_RADIUS * M.rotation[:, 0], atol=1e-15)
    # the flexion axis (joints 2-4) is the palm x-axis when joint 1 is 0 (to the URDF's 12 digits of pi/2)
    hand.update(np.zeros(12))
    for i in range(3):
        np.testing.assert_allclose(hand.chart_pose(i)[0][:, 2], [1.0, 0.0, 0.0], atol=1e-10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_point_jacobian_matches_finite_differences_of_pinocchio_fk(hand, pin_model, seed):
    model, data = pin_model
    rng = np.random.default_rng(100 + seed)
    q = rng.uniform(-0.9 * hand.upper, 0.9 * hand.upper)
    h = 1e-6
    for i, tip in enumerate(hand.fingertips):
        u = np.array([rng.uniform(-1.2, 1.2), rng.uniform(0.1, PI - 0.1)])
        p_chart = tip.surface.point(u)
        hand.update(q)
        J = hand.point_jacobian(i, p_chart)
        assert J.shape == (6, 12)
        J_fd = np.zeros((6, 12))
        for j in range(12):
            e = np.zeros(12)
            e[j] = h
            Mp, Mm = chart_placement(model, data, tip, q + e), chart_placement(model, data, tip, q - e)
            J_fd[:3, j] = (Mp.act(p_chart) - Mm.act(p_chart)) / (2 * h)
            J_fd[3:, j] = pin.log3(Mp.rotation @ Mm.rotation.T) / (2 * h)  # palm-frame angular velocity
        np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-8)
        # only the finger's own four joints move its tip
        others = [j for j in range(12) if j // 4 != i]
        assert np.all(J[:, others] == 0)


def test_point_jacobian_of_a_custom_fingertip_with_offset_and_rotation(pin_model):
    """A fingertip whose chart is offset and rotated in its link (not the paper's defaults)."""
    model, data = pin_model
    rot = distal_chart_rotation([0.3, 1.0, 0.2], [0.0, 0.4, 1.0])
    tip = Fingertip("finger2_link3", Sphere.hemisphere(0.008), centre=(0.03, 0.004, -0.002), rotation=rot)
    hand = HandModel(URDF, [tip])
    rng = np.random.default_rng(23)
    q = rng.uniform(-1, 1, 12)
    p_chart = tip.surface.point((0.3, 1.1))
    hand.update(q)
    R, p = hand.chart_pose(0)
    M = chart_placement(model, data, tip, q)
    np.testing.assert_allclose(R, M.rotation, atol=1e-14)
    np.testing.assert_allclose(p, M.translation, atol=1e-15)
    J = hand.point_jacobian(0, p_chart)
    h = 1e-6
    for j in range(12):
        e = np.zeros(12)
        e[j] = h
        Mp, Mm = chart_placement(model, data, tip, q + e), chart_placement(model, data, tip, q - e)
        np.testing.assert_allclose(J[:3, j], (Mp.act(p_chart) - Mm.act(p_chart)) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(J[3:, j], pin.log3(Mp.rotation @ Mm.rotation.T) / (2 * h), atol=1e-8)


# --- the paper's initial grasp (Tables 3 and 4) ----------------------------------------------------

def test_table3_joints_put_the_tips_on_table4_contacts(hand, cylinder, q_paper):
    np.testing.assert_allclose(q_paper[[2, 3, 9]], [-1.3090, -0.7854, -0.5236], atol=2e-4)
    contacts = find_contacts(hand, q_paper, cylinder, np.eye(3), np.zeros(3), tolerance=1e-6)
    assert len(contacts) == 3
    for i, g in enumerate(contacts):
        expected = cylinder_point(*TABLE4_OBJECT[i])
        assert abs(g.contact.gap) < 1e-6
        np.testing.assert_allclose(g.point, expected, atol=1e-6)
        np.testing.assert_allclose(cylinder.surface.point(g.contact.u_object), expected, atol=1e-6)
        R, p = hand.chart_pose(i)
        tip = hand.fingertips[i].surface
        np.testing.assert_allclose(p + R @ tip.point(g.contact.u_finger), expected, atol=1e-6)
        np.testing.assert_allclose(tip.point(g.contact.u_finger), tip.point(TABLE4_FINGER), atol=1e-6)
        # both deviations at once (Table 3's joints are rounded to 1e-4 rad): the distal point itself
        np.testing.assert_allclose(p + R @ tip.point(TABLE4_FINGER), expected, atol=2e-6)
        # psi from the frames, computed here: x_f in L_o is (cos psi, -sin psi, 0)
        Lo = cylinder.surface.at(g.contact.u_object).frame
        xf = Lo.T @ (R @ tip.at(g.contact.u_finger).frame[:, 0])
        assert abs(xf[2]) < 1e-6
        assert g.contact.psi == pytest.approx(math.atan2(-xf[1], xf[0]), abs=1e-9)


def test_table3_tip_centres_are_one_tip_radius_off_the_cylinder(pin_model, q_paper):
    """Independently of the contact solve: each tip sphere's centre is at R + r from the axis, above
    (fingers I, II) or below (finger III) the axis, and its distal direction points at the axis."""
    model, data = pin_model
    pin.framesForwardKinematics(model, data, q_paper)
    for f, (eta, xi) in zip((1, 2, 3), TABLE4_OBJECT):
        M = data.oMf[model.getFrameId(f"finger{f}_tip")]
        c = M.translation
        outward = np.array([0.0, -math.sin(eta), math.cos(eta)])
        np.testing.assert_allclose(c, [xi, 0.0, 0.0] + (R_CYL + R_TIP) * outward, atol=1e-6)
        np.testing.assert_allclose(M.rotation[:, 0], -outward, atol=1e-4)  # distal direction: at the axis


def test_contact_lost_names_the_finger_and_the_gap(hand, cylinder, q_paper, pin_model):
    model, data = pin_model
    q = q_paper.copy()
    q[1] += 0.2  # finger I, joint 2
    with pytest.raises(ContactLostError, match=r"fingertip 0 \(finger I\) does not touch the object: "
                                               r"gap 0\.0\d+ m, tolerance 0\.0001 m") as err:
        find_contacts(hand, q, cylinder, np.eye(3), np.zeros(3))
    assert err.value.contact == 0 and err.value.finger == "finger I"
    # the gap of a sphere off a cylinder: distance of its centre from the axis minus R + r
    pin.framesForwardKinematics(model, data, q)
    c = data.oMf[model.getFrameId("finger1_tip")].translation
    assert err.value.gap == pytest.approx(math.hypot(c[1], c[2]) - R_CYL - R_TIP, abs=1e-9)
    assert err.value.gap > 0.01


def test_penetrating_fingertip_is_reported_as_such(hand, cylinder, q_paper, pin_model):
    """Finger I pressed into the cylinder, its tip's centre inside it: a ContactLostError saying so."""
    model, data = pin_model
    q = q_paper.copy()
    q[1] -= 0.2
    pin.framesForwardKinematics(model, data, q)
    c = data.oMf[model.getFrameId("finger1_tip")].translation
    assert math.hypot(c[1], c[2]) < R_CYL  # deep: the centre is inside the object
    with pytest.raises(ContactLostError,
                       match=r"fingertip 0 \(finger I\) penetrates the object: gap -0\.0\d+ m") as err:
        find_contacts(hand, q, cylinder, np.eye(3), np.zeros(3))
    assert err.value.gap == pytest.approx(math.hypot(c[1], c[2]) - R_CYL - R_TIP, abs=1e-9)


# --- model errors ---------------------------------------------------------------------------------

def test_missing_urdf(tmp_path):
    with pytest.raises(ModelError, match=r"URDF file not found: .*nothere\.urdf"):
        HandModel(tmp_path / "nothere.urdf", paper_fingertips())


def test_unparsable_urdf(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot")
    with pytest.raises(ModelError, match=r"cannot parse URDF .*bad\.urdf"):
        HandModel(bad, paper_fingertips())


def test_fingertip_link_not_in_urdf_suggests_close_names():
    with pytest.raises(ModelError, match=r"fingertip link 'finger1_tipp' is not in URDF paper_hand\.urdf; "
                                         r"did you mean 'finger1_tip'"):
        HandModel(URDF, [sphere_fingertip("finger1_tipp", 0.01)])
    with pytest.raises(ModelError, match=r"fingertip link 'thumb' is not in URDF paper_hand\.urdf$"):
        HandModel(URDF, [sphere_fingertip("thumb", 0.01)])


def test_other_hand_model_errors():
    with pytest.raises(ModelError, match="at least one fingertip"):
        HandModel(URDF, [])
    with pytest.raises(ModelError, match="unknown hand 'robotiq'; known hands: paper"):
        load_hand("robotiq")
    with pytest.raises(ModelError, match="not a rotation matrix"):
        Fingertip("finger1_tip", Sphere(0.01), rotation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ModelError, match="must not be parallel"):
        distal_chart_rotation([1.0, 0.0, 0.0], [2.0, 0.0, 0.0])


@pytest.mark.parametrize("kwargs, match", [
    (dict(mass=0.0), r"object mass must be a positive number \[kg\], got 0\.0"),
    (dict(mass=-0.1), "object mass must be a positive number"),
    (dict(mass=math.nan), "object mass must be a positive number"),
    (dict(mass=math.inf), "object mass must be a positive number"),
    (dict(mass=None), "object mass must be a positive number"),
    (dict(mass="heavy"), "object mass must be numbers"),
    (dict(mass=0.1, com=(0.0, 0.0)), "centre of mass must be 3 finite numbers"),
    (dict(mass=0.1, inertia=np.eye(2)), r"inertia must be a finite 3x3 matrix"),
    (dict(mass=0.1, inertia=np.diag([1.0, math.nan, 1.0])), r"inertia must be a finite 3x3 matrix"),
    (dict(mass=0.1, inertia=[[1e-4, 1e-5, 0], [0, 1e-4, 0], [0, 0, 1e-4]]), "inertia must be symmetric"),
    (dict(mass=0.1, inertia=np.diag([-1e-5, 1e-5, 1e-5])), "inertia is not physical"),
    (dict(mass=0.1, inertia=np.diag([0.0, 1e-5, 1e-5])), "inertia is not physical"),
    (dict(mass=0.1, inertia=np.diag([1e-5, 1e-5, 3e-5])), r"not physical .*triangle inequality"),
])
def test_non_physical_object(kwargs, match):
    with pytest.raises(ModelError, match=match):
        ObjectModel(Cylinder(R_CYL, L_CYL), **kwargs)


def test_object_inertia_defaults_and_unknown_solids():
    m = 0.1
    obj = ObjectModel(Cylinder(R_CYL, L_CYL), m)
    Iyy = m * (3 * R_CYL**2 + L_CYL**2) / 12
    np.testing.assert_allclose(obj.inertia, np.diag([m * R_CYL**2 / 2, Iyy, Iyy]), rtol=1e-15)
    np.testing.assert_allclose(ObjectModel(Sphere(0.05), 2.0).inertia, np.eye(3) * 2 * 2.0 * 0.05**2 / 5, rtol=1e-15)
    # a thin rod is physical (equality in the triangle inequality)
    ObjectModel(Cylinder(R_CYL, L_CYL), m, inertia=np.diag([1e-12, 1e-5, 1e-5]))
    # an explicit, rotated inertia is accepted
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    ObjectModel(Torus(0.05, 0.01), m, inertia=Rz @ np.diag([1e-5, 2e-5, 2.5e-5]) @ Rz.T)
    with pytest.raises(ModelError, match="torus surface is not known: give the object's inertia"):
        ObjectModel(Torus(0.05, 0.01), m)


def test_object_centre_of_mass_defaults_to_the_solid_centre():
    """The default inertia is about the uniform solid's centre, so the default com must be that centre."""
    np.testing.assert_array_equal(ObjectModel(Sphere(0.05, centre=(0.1, 0.0, -0.02)), 1.0).com, [0.1, 0.0, -0.02])
    np.testing.assert_array_equal(ObjectModel(Cylinder(R_CYL, L_CYL), 0.1).com, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(ObjectModel(Sphere(0.05, centre=(0.1, 0.0, 0.0)), 1.0, com=(0, 0, 0.01)).com,
                                  [0.0, 0.0, 0.01])
