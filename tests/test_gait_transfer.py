"""plan_transfer (handplan.gait.transfer): a released finger's free-space path, checked from outside.

The fingertip's distance to the ball is recomputed here from Pinocchio's forward kinematics and the ball's
centre and radius (not from the path's own numbers); velocities are checked by finite differences.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from handplan.exceptions import PlanningError
from handplan.gait.errors import TransferError
from handplan.gait.placement import choose_placement
from handplan.gait.transfer import plan_transfer
from handplan.geometry.contact import find_contacts
from handplan.model.motion import ConstantTwist
from handplan.scenario import build_planner, load_scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
GRAVITY = np.array([-9.81, 0.0, 0.0])


@pytest.fixture(scope="module")
def allegro():
    """The example's hand, ball and grasp, the ball turning at 1 rad/s about palm z through its centre from
    t = 0 (so the fingertips move at release too)."""
    sc, _ = load_scenario(EXAMPLES / "allegro_sphere.toml")
    pl = build_planner(sc)
    motion = ConstantTwist(linear=(0.0, 0.0, 0.0), angular=(0.0, 0.0, 1.0), initial=pl.motion.pose(0.0))
    return pl, motion


def transfer_of(allegro, contact, t1=0.25, **kw):
    pl, motion = allegro
    hand, obj, q0 = pl.hand, pl.obj, pl.q0
    T0 = motion.pose(0.0)
    cs = find_contacts(hand, q0, obj, T0.rotation, T0.translation)
    held = {i: c.contact.u_object for i, c in enumerate(cs) if i != contact}
    place = choose_placement(hand, obj, motion.pose(t1), q0, contact, held, 0.8, GRAVITY)
    return place, plan_transfer(hand, obj, motion, contact, q0, 0.0, t1, place, **kw)


def tip_centre(hand, q, i):
    model = hand.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    tip = hand.fingertips[i]
    return data.oMf[model.getFrameId(tip.link)].act(tip.centre)


def full_q(q0, path, t):
    q = q0.copy()
    q[path.joints] = path.q(t)
    return q


def distance_to_ball(pl, motion, path, t):
    """|tip centre - ball centre| - R - r from forward kinematics done here."""
    q = full_q(pl.q0, path, t)
    c = tip_centre(pl.hand, q, path.contact)
    T = motion.pose(t)
    ball = T.act(pl.obj.surface.centre)
    return np.linalg.norm(c - ball) - pl.obj.surface.radius - pl.hand.fingertips[path.contact].radius


@pytest.mark.parametrize("contact", [0, 3])
def test_allegro_transfer_keeps_its_clearance_and_limits(allegro, contact):
    pl, motion = allegro
    hand = pl.hand
    place, path = transfer_of(allegro, contact)
    ts = np.linspace(path.t0, path.t1, 401)
    # the finger's chain, from Pinocchio's supports
    model = hand.model
    jid = model.frames[model.getFrameId(hand.fingertips[contact].link)].parentJoint
    chain = sorted(model.joints[j].idx_q for j in model.supports[jid] if j)
    assert path.joints.tolist() == chain
    # ends: the release joints and the placement's, exactly
    assert np.array_equal(path.q(path.t0), pl.q0[path.joints])
    assert np.array_equal(path.q(path.t1), place.q[path.joints])
    # within the joint limits all along
    qs = np.array([path.q(t) for t in ts])
    assert np.all(qs >= hand.lower[path.joints] - 1e-12) and np.all(qs <= hand.upper[path.joints] + 1e-12)
    # distance to the ball, recomputed: never negative, >= clearance between lift-off and descent
    d = np.array([distance_to_ball(pl, motion, path, t) for t in ts])
    assert d.min() >= -1e-9
    over = (ts >= path.lift_end) & (ts <= path.descent_start)
    assert over.sum() > 100 and d[over].min() >= 0.002 - 1e-9
    assert path.min_clearance == pytest.approx(d[over].min(), abs=1e-6)
    assert abs(d[0]) < 1e-9 and abs(d[-1]) < 1e-9
    # it really moved: the fingertip went somewhere else on the ball
    assert np.linalg.norm(place.u_object - find_contacts(hand, pl.q0, pl.obj, motion.pose(0).rotation,
                                                         motion.pose(0).translation)[contact].contact.u_object) > 0.05


def test_qdot_is_the_derivative_of_q(allegro):
    _, path = transfer_of(allegro, 0)
    _, again = transfer_of(allegro, 0)  # deterministic
    assert np.array_equal(path.q_samples, again.q_samples) and np.array_equal(path.qdot_samples, again.qdot_samples)
    h = 1e-6
    for t in np.linspace(path.t0 + 2 * h, path.t1 - 2 * h, 97):
        fd = (path.q(t + h) - path.q(t - h)) / (2 * h)
        assert np.allclose(path.qdot(t), fd, atol=1e-5)
    # and q is the integral of qdot (trapezoid on a fine grid)
    ts = np.linspace(path.t0, path.t1, 4001)
    v = np.array([path.qdot(t) for t in ts])
    integral = np.trapezoid(v, ts, axis=0) if hasattr(np, "trapezoid") else np.trapz(v, ts, axis=0)
    assert np.allclose(path.q(path.t1) - path.q(path.t0), integral, atol=1e-6)


def test_relative_velocity_vanishes_at_lift_off_and_touchdown(allegro):
    """The tip centre's velocity minus the velocity of the ball's material point under it, both by finite
    differences of forward kinematics and of the motion: ~0 at the ends, not in between."""
    pl, motion = allegro
    _, path = transfer_of(allegro, 0)
    h = 1e-5

    def relative(t, back):
        ta, tb = (t - h, t) if back else (t, t + h)
        ca, cb = (tip_centre(pl.hand, full_q(pl.q0, path, s), 0) for s in (ta, tb))
        b = motion.pose(t).actInv(tip_centre(pl.hand, full_q(pl.q0, path, t), 0))  # the material point
        return ((cb - ca) - (motion.pose(tb).act(b) - motion.pose(ta).act(b))) / h

    assert np.linalg.norm(relative(path.t0, back=False)) < 1e-4
    assert np.linalg.norm(relative(path.t1, back=True)) < 1e-4
    mid = 0.5 * (path.t0 + path.t1)
    assert np.linalg.norm(relative(mid, back=False)) > 0.02
    # and the tip moves with the ball: the ball's surface speed there is about 4-5 cm/s
    c = tip_centre(pl.hand, full_q(pl.q0, path, path.t1), 0)
    v_ball = np.cross(motion.w, c - motion.pose(path.t1).translation)
    assert np.linalg.norm(v_ball) > 0.01


def test_paper_hand_transfer(allegro):
    from handplan.paper import paper_planner

    pl = paper_planner()
    hand, obj, motion, q0 = pl.hand, pl.obj, pl.motion, pl.q0
    T0 = motion.pose(0.0)
    cs = find_contacts(hand, q0, obj, T0.rotation, T0.translation)
    held = {i: c.contact.u_object for i, c in enumerate(cs) if i != 2}
    cands = [np.array([cs[2].contact.u_object[0] - 0.3, 0.01])]
    place = choose_placement(hand, obj, motion.pose(0.3), q0, 2, held, 0.5, np.array([0, 0, -9.81]),
                             force_max=20.0, candidates=cands)
    path = plan_transfer(hand, obj, motion, 2, q0, 0.0, 0.3, place)
    assert np.array_equal(path.q(0.3), place.q[path.joints])
    assert path.min_clearance >= 0.002 and path.min_gap >= -1e-6
    # the hemispherical tip lands with the placement's fingertip coordinates
    T1 = motion.pose(0.3)
    q1 = q0.copy()
    q1[path.joints] = path.q(0.3)
    got = find_contacts(hand, q1, obj, T1.rotation, T1.translation, tolerance=1e-6)[2].contact
    assert np.allclose(got.u_finger, place.u_finger, atol=1e-6) and np.allclose(got.u_object, place.u_object,
                                                                                atol=1e-6)


def test_too_fast_and_unsupported_transfers_are_refused(allegro):
    with pytest.raises(TransferError) as info:
        transfer_of(allegro, 0, t1=0.02)
    err = info.value
    assert isinstance(err, PlanningError) and err.contact == 0 and err.finger == "index"
    assert err.reason == "velocity" and "rad/s at joint" in str(err) and err.time is not None

    from handplan.model.catalogue import allegro_urdf, ellipsoid_fingertip
    from handplan.model.hand import HandModel

    pl, motion = allegro
    hand = HandModel(allegro_urdf(), [ellipsoid_fingertip("link_3.0_tip", (0.012, 0.012, 0.016), name="index")])
    place, _ = transfer_of(allegro, 0)
    with pytest.raises(TransferError, match="not a sphere") as info:
        plan_transfer(hand, pl.obj, motion, 0, pl.q0, 0.0, 0.25, place)
    assert info.value.reason == "unsupported"


def test_the_path_starts_with_the_joint_velocities_before_release(allegro):
    """Given the finger's joint velocities of a rolling contact (the contact point moving with the ball,
    built here from Pinocchio's Jacobian), the path starts with them: no jump at release."""
    pl, motion = allegro
    hand, obj, q0 = pl.hand, pl.obj, pl.q0
    T0 = motion.pose(0.0)
    cs = find_contacts(hand, q0, obj, T0.rotation, T0.translation)
    held = {i: c.contact.u_object for i, c in enumerate(cs) if i != 0}
    place = choose_placement(hand, obj, motion.pose(0.25), q0, 0, held, 0.8, GRAVITY)
    model, data = hand.model, hand.model.createData()
    pin.computeJointJacobians(model, data, q0)
    pin.updateFramePlacements(model, data)
    tip = hand.fingertips[0]
    fid = model.getFrameId(tip.link)
    point = cs[0].point  # the contact point, as a point of the tip link
    placement = pin.SE3(np.eye(3), data.oMf[fid].actInv(point))
    frame = model.frames[fid]
    Jp = pin.getFrameJacobian(model, data, frame.parentJoint, frame.placement * placement,
                              pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    J = np.arange(4)  # the index finger's joints
    v_point = np.cross(motion.w, point - T0.translation)
    A = Jp[:, J]
    qd = np.zeros(hand.nq)
    qd[J] = np.linalg.pinv(A) @ v_point + 0.3 * (np.eye(4) - np.linalg.pinv(A) @ A) @ np.ones(4)
    assert np.linalg.norm(Jp @ qd - v_point) < 1e-12  # rolling: the contact point does not slip
    path = plan_transfer(hand, obj, motion, 0, q0, 0.0, 0.25, place, qdot_release=qd)
    assert np.allclose(path.qdot(0.0), qd[J], atol=1e-5)
    assert np.array_equal(path.q(0.25), place.q[J]) and path.min_clearance >= 0.002
    d = np.array([distance_to_ball(pl, motion, path, t) for t in np.linspace(0.0, 0.25, 201)])
    assert d.min() >= -1e-9


def test_a_placement_within_the_transfers_speed(allegro):
    """With a velocity limit and the time away, the placement keeps each joint's change within
    0.8 v T / 1.875 (a necessary condition for the transfer to keep to the limit, not a sufficient one)."""
    pl, motion = allegro
    hand, obj, q0 = pl.hand, pl.obj, pl.q0
    T0 = motion.pose(0.0)
    cs = find_contacts(hand, q0, obj, T0.rotation, T0.translation)
    held = {i: c.contact.u_object for i, c in enumerate(cs) if i != 3}
    v, T = 3.0, 0.2
    bound = 0.8 * v * T / 1.875
    free = choose_placement(hand, obj, motion.pose(T), q0, 3, held, 0.8, GRAVITY)
    assert free.margins["travel"] > bound  # the favourite is too far for that speed
    near = choose_placement(hand, obj, motion.pose(T), q0, 3, held, 0.8, GRAVITY, velocity_limit=v, duration=T)
    assert near.margins["travel"] <= bound and np.max(np.abs(near.q - q0)) <= bound
    assert not np.array_equal(near.u_object, free.u_object)


def test_the_steps_accelerations_along_the_path_are_checked(allegro):
    """With the steps' acceleration limit, the joint velocities a step takes along the path,
    (q(t + dt) - q(t)) / dt recomputed here on the steps' grid, change by at most a dt a step from the
    velocities before the release; a limit the path cannot keep is refused before any step is planned."""
    pl, motion = allegro
    hand, obj, q0 = pl.hand, pl.obj, pl.q0
    T0 = motion.pose(0.0)
    cs = find_contacts(hand, q0, obj, T0.rotation, T0.translation)
    held = {i: c.contact.u_object for i, c in enumerate(cs) if i != 0}
    place = choose_placement(hand, obj, motion.pose(0.3), q0, 0, held, 0.8, GRAVITY)
    dt, a = 0.005, 200.0
    path = plan_transfer(hand, obj, motion, 0, q0, 0.0, 0.3, place, dt=dt, acceleration_limit=a,
                         qdot_release=np.zeros(hand.nq))
    qs = np.array([path.q(k * dt) for k in range(61)])
    v = np.vstack((np.zeros(len(path.joints)), np.diff(qs, axis=0) / dt))
    assert np.max(np.abs(np.diff(v, axis=0))) <= a * dt * (1 + 1e-9)
    with pytest.raises(TransferError) as info:
        plan_transfer(hand, obj, motion, 0, q0, 0.0, 0.3, place, dt=dt, acceleration_limit=1.0,
                      qdot_release=np.zeros(hand.nq))
    assert info.value.reason == "transfer-limits" and "rad/s^2" in str(info.value)


def test_a_rolling_touchdown_lands_with_the_contact_point_at_rest(allegro):
    """touchdown="rolling": at t1 the fingertip's material point at the contact moves with the ball's
    (recomputed here from Pinocchio's Jacobian of that point and the path's qdot), while the tip centre
    does not (a rolling finger turns relative to the ball); the path still ends at the placement."""
    pl, motion = allegro
    hand, obj, q0 = pl.hand, pl.obj, pl.q0
    T0 = motion.pose(0.0)
    cs = find_contacts(hand, q0, obj, T0.rotation, T0.translation)
    held = {i: c.contact.u_object for i, c in enumerate(cs) if i != 0}
    place = choose_placement(hand, obj, motion.pose(0.3), q0, 0, held, 0.8, GRAVITY)
    path = plan_transfer(hand, obj, motion, 0, q0, 0.0, 0.3, place, touchdown="rolling")
    assert np.array_equal(path.q(0.3), place.q[path.joints])
    q1 = full_q(q0, path, 0.3)
    qd = np.zeros(hand.nq)
    qd[path.joints] = path.qdot(0.3)
    model, data = hand.model, hand.model.createData()
    pin.computeJointJacobians(model, data, q1)
    pin.updateFramePlacements(model, data)
    fid = model.getFrameId(hand.fingertips[0].link)
    T1 = motion.pose(0.3)
    p = T1.act(obj.surface.at(place.u_object).point)
    frame = model.frames[fid]
    local = pin.SE3(np.eye(3), data.oMf[fid].actInv(p))
    Jp = pin.getFrameJacobian(model, data, frame.parentJoint, frame.placement * local,
                              pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    v_ball = np.cross(motion.w, p - T1.translation)
    assert np.linalg.norm(Jp @ qd - v_ball) < 1e-4 * np.linalg.norm(v_ball)
    c = tip_centre(hand, q1, 0)
    centre = frame.placement * pin.SE3(np.eye(3), hand.fingertips[0].centre)
    Jc = pin.getFrameJacobian(model, data, frame.parentJoint, centre, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    assert np.linalg.norm(Jc @ qd - np.cross(motion.w, c - T1.translation)) > 1e-3
