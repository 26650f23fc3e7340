"""Object motions: twist is the derivative of the pose, acceleration the derivative of the twist."""

import numpy as np
import pinocchio as pin
import pytest

from handplan.exceptions import ParameterError
from handplan.model.motion import ConstantTwist, TrapezoidRotation, Waypoints


def _fd_twist(motion, t, h=1e-6):
    """(v_origin, omega) by central differences of the pose (palm frame)."""
    Tp, Tm = motion.pose(t + h), motion.pose(t - h)
    v = (Tp.translation - Tm.translation) / (2 * h)
    # omega from R(t+h) R(t-h)^T = exp(2 h [omega])
    w = pin.log3(Tp.rotation @ Tm.rotation.T) / (2 * h)
    return v, w


def _fd_accel(motion, t, h=1e-5):
    (vp, wp), (vm, wm) = motion.twist(t + h), motion.twist(t - h)
    return (vp - vm) / (2 * h), (wp - wm) / (2 * h)


MOTIONS = {
    "trapezoid": TrapezoidRotation(axis=(1, 0.2, 0), peak=1.3, ramp=0.2, hold=0.3, centre=(0.01, 0.02, -0.03),
                                   initial=pin.SE3(pin.exp3(np.array([0.1, -0.2, 0.3])), np.array([0.05, 0, 0.02]))),
    "twist": ConstantTwist(linear=(0.01, -0.02, 0.03), angular=(0.4, -0.3, 0.9),
                           initial=pin.SE3(np.eye(3), np.array([0.1, 0.0, -0.05]))),
    "waypoints": Waypoints([0.0, 0.4, 1.0], [pin.SE3.Identity(),
                                              pin.SE3(pin.exp3(np.array([0.3, 0.1, 0])), np.array([0.01, 0.02, 0])),
                                              pin.SE3(pin.exp3(np.array([0.5, -0.4, 0.2])),
                                                      np.array([0.0, 0.05, 0.01]))]),
}


@pytest.mark.parametrize("name", MOTIONS)
@pytest.mark.parametrize("t", [0.05, 0.13, 0.31, 0.55, 0.77])
def test_twist_and_acceleration_are_derivatives(name, t):
    m = MOTIONS[name]
    v, w = m.twist(t)
    vf, wf = _fd_twist(m, t)
    np.testing.assert_allclose(v, vf, atol=1e-7)
    np.testing.assert_allclose(w, wf, atol=1e-7)
    a, al = m.accel(t)
    af, alf = _fd_accel(m, t)
    np.testing.assert_allclose(a, af, atol=1e-5)
    np.testing.assert_allclose(al, alf, atol=1e-5)


def test_trapezoid_profile_values():
    m = TrapezoidRotation()  # the paper-task defaults: 0 -> 1 rad/s in 0.25 s, hold 0.5 s, down in 0.25 s
    assert m.duration == pytest.approx(1.0)
    assert m.twist(0.125)[1][0] == pytest.approx(0.5)
    assert m.twist(0.5)[1][0] == pytest.approx(1.0)
    assert m.accel(0.1)[1][0] == pytest.approx(4.0)
    assert m.accel(0.9)[1][0] == pytest.approx(-4.0)
    # total angle 0.75 rad about x
    np.testing.assert_allclose(pin.log3(m.pose(1.0).rotation), [0.75, 0, 0], atol=1e-12)
    rep = TrapezoidRotation(repeat=True)
    np.testing.assert_allclose(pin.log3(rep.pose(2.0).rotation), [1.5, 0, 0], atol=1e-12)


def test_waypoints_pass_through_poses_and_stop_there():
    m = MOTIONS["waypoints"]
    for t, T in zip(m.times, m.poses):
        np.testing.assert_allclose(m.pose(t).homogeneous, T.homogeneous, atol=1e-12)
        v, w = m.twist(t)
        np.testing.assert_allclose(np.concatenate((v, w)), 0.0, atol=1e-12)


def test_bad_motions_are_clear_errors():
    with pytest.raises(ParameterError, match=r"TrapezoidRotation\(ramp\)"):
        TrapezoidRotation(ramp=0.0)
    with pytest.raises(ParameterError, match=r"TrapezoidRotation\(axis\)"):
        TrapezoidRotation(axis=(0, 0, 0))
    with pytest.raises(ParameterError, match=r"Waypoints\(times\).*increasing"):
        Waypoints([0.0, 0.5, 0.5], [pin.SE3.Identity()] * 3)
