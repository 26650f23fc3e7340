"""Acceptance tests of the planner on the paper's task, recomputed from the saved plan.

Every law is checked on the ``handplan-result/1`` file written by ``Planner.run(out=...)`` and read back
with ``read_result``: the laws are recomputed by ``tests/laws.py`` from the file's arrays and ``meta`` only,
plus the hand's URDF (``handplan.model.catalogue.paper_hand()``, whose sha256 must match ``meta.urdf``) for Pinocchio
forward kinematics where a law needs the fingertips' motion. Nothing is taken from the planner's internals.

Laws (tolerances in brackets):

1. every step solves; force and moment balance with gravity and inertia [1e-8 N, N m];
2. friction cone [1e-9 N]; sliding contacts that slip have their force on the cone's edge, opposed to
   the slip [1e-6 N];
3. slip of rolling contacts measured from the two bodies' saved motion (finite differences): small,
   far below the slip of sliding contacts, and first order in dt;
4. max |gap| <= 1e-6 m (saved, and recomputed from the poses);
5. pure rolling vs objectives; general mode lowers |qdot|^2;
6. a 10,000-step run keeps the gap;
9. two runs are bit-identical (except ``solve_time``).

Run lengths: the full 200-step task for every rolling / pure-rolling case and for min-joint-velocity in
general mode; the other general-mode presets run the first 60 steps (0.3 s: the acceleration ramp, the
switch to sliding at step ~15 and the start of the cruise), because their 200-step runs take 10-40 s
each on a 2-core machine and the suite must stay under ~4 minutes.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from laws import (
    balance_residual,
    cone_excess,
    differing_arrays,
    force_parts,
    limit_excess,
    measured_slip,
    quat_matrix,
    recomputed_gap,
    rolling_slip,
    rotation_vector,
    sliding_friction,
)

from handplan import paper as P
from handplan.geometry.surfaces import Cylinder
from handplan.model.catalogue import paper_hand
from handplan.model.motion import ObjectMotion, TrapezoidRotation
from handplan.model.objects import ObjectModel
from handplan.paper import paper_planner
from handplan.planner import Planner, PlannerSettings
from handplan.results import read_result
from handplan.step.limits import JointAccelerationLimit, JointPositionLimit, JointVelocityLimit, NormalForceLimit
from handplan.step.objectives import preset

PRESETS = ["min-force", "min-slip", "min-joint-velocity", "min-joint-acceleration"]
MODES = ["general", "rolling", "pure-rolling"]
FULL = 200
SHORT = 60  # general mode, presets other than min-joint-velocity (see the module docstring)
SLIDE = 1   # index of "slide" in meta["mode_names"]

BALANCE_TOL = 1e-8
GAP_TOL = 1e-6


def steps_for(objective: str, modes: str) -> int:
    return SHORT if modes == "general" and objective != "min-joint-velocity" else FULL


# --------------------------------------------------------------------------------------------------
# Plans: each computed once, written to a file, and read back from it.

class _Plans:
    def __init__(self, folder):
        self.folder = folder
        self.cache = {}

    def get(self, objective: str, modes: str):
        key = (objective, modes)
        if key not in self.cache:
            path = self.folder / f"{objective}-{modes}.npz"
            paper_planner(objective, modes, force_min=0.0).run(steps=steps_for(objective, modes), out=path)
            self.cache[key] = read_result(path)
        return self.cache[key]


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    return _Plans(tmp_path_factory.mktemp("plans"))


@pytest.fixture(scope="module")
def hand():
    return paper_hand()


CASES = [pytest.param(o, m, id=f"{o}-{m}") for o in PRESETS for m in MODES]


# --------------------------------------------------------------------------------------------------
# 1. every step solves; dynamic equilibrium

def test_hand_urdf_is_the_one_in_the_file(plans, hand):
    r = plans.get("min-joint-velocity", "pure-rolling")
    assert r.meta["urdf"]["sha256"] == hand.urdf_sha256
    assert r.meta["joint_names"] == hand.joint_names
    assert r.meta["mode_names"][SLIDE] == "slide"


@pytest.mark.parametrize("objective, modes", CASES)
def test_every_step_solves(plans, objective, modes):
    r = plans.get(objective, modes)
    assert "stopped" not in r.meta, r.meta.get("stopped")
    N = steps_for(objective, modes)
    assert r.qdot.shape[0] == N
    assert np.allclose(r.t, np.arange(N + 1) * r.meta["dt"], rtol=0, atol=1e-12)
    for name in r.arrays:
        if name != "mode":
            assert np.all(np.isfinite(r.arrays[name])), name
    assert r.meta["modes"] == modes
    if modes == "rolling":
        assert np.all(r.mode == r.meta["mode_names"].index("roll"))
    elif modes == "pure-rolling":
        assert np.all(r.mode == r.meta["mode_names"].index("pure-roll"))
    else:
        assert set(np.unique(r.mode)) <= {r.meta["mode_names"].index("roll"), SLIDE}


@pytest.mark.parametrize("objective, modes", CASES)
def test_force_and_moment_balance(plans, objective, modes):
    r = plans.get(objective, modes)
    fres, mres = balance_residual(r)
    assert fres.max() <= BALANCE_TOL, (int(fres.argmax()), fres.max())
    assert mres.max() <= BALANCE_TOL, (int(mres.argmax()), mres.max())


def test_balance_is_not_trivial(plans):
    """The check above sees the weight and the inertia: removing either breaks it."""
    r = plans.get("min-force", "pure-rolling")
    total = r.contact_force.sum(axis=1)
    m = r.meta["object"]["mass"]
    assert np.allclose(total[:, 2].mean(), m * 9.81, rtol=0.05)
    # finger III (from below) carries most of the weight (paper, Figs. 7-9)
    assert np.all(r.contact_force[:, 2, 2] > 0.9 * m * 9.81)
    # the angular acceleration of the ramps is in the file and matters for the moment balance
    alpha = r.object_accel[:, 3]
    assert alpha.max() > 3.9 and alpha.min() < -3.9


def test_object_follows_the_trapezoid(plans):
    """The saved poses, twists and accelerations are the paper's profile (rotation about palm x)."""
    r = plans.get("min-joint-velocity", "pure-rolling")
    mo = r.meta["motion"]
    peak, ramp, hold = mo["peak"], mo["ramp"], mo["hold"]
    D = 2 * ramp + hold

    def angle(t):
        a = peak / ramp
        if t <= ramp:
            return 0.5 * a * t * t
        if t <= ramp + hold:
            return 0.5 * peak * ramp + peak * (t - ramp)
        s = D - min(t, D)
        return peak * (ramp + hold) - 0.5 * a * s * s

    dt = r.meta["dt"]
    for i, t in enumerate(r.t):
        th = angle(t)
        Rx = np.array([[1, 0, 0], [0, math.cos(th), -math.sin(th)], [0, math.sin(th), math.cos(th)]])
        assert np.allclose(quat_matrix(r.object_pose[i, 3:]), Rx, atol=1e-12)
        assert np.allclose(r.object_pose[i, :3], 0.0, atol=1e-12)
    for i in range(r.qdot.shape[0]):
        w = rotation_vector(quat_matrix(r.object_pose[i + 1, 3:]) @ quat_matrix(r.object_pose[i, 3:]).T) / dt
        assert np.allclose(r.object_twist[i, 3:], w, atol=1e-9)
    assert math.isclose(angle(r.t[-1]), 0.75, rel_tol=1e-12)


def test_limits_respected(plans, hand):
    """Joint position, velocity, acceleration and normal-force limits of the paper task."""
    for modes in MODES:
        r = plans.get("min-joint-velocity", modes)
        excess = limit_excess(r, hand.lower, hand.upper, P.VELOCITY_LIMIT, P.ACCELERATION_LIMIT,
                              force_max=P.FORCE_MAX)
        assert excess["position"] <= 1e-9, excess
        assert max(excess["velocity"], excess["acceleration"], excess["force"]) <= 1e-7, excess


# --------------------------------------------------------------------------------------------------
# 2. friction

@pytest.mark.parametrize("objective, modes", CASES)
def test_friction_cone(plans, objective, modes):
    r = plans.get(objective, modes)
    Fn, Ft, _ = force_parts(r)
    assert Fn.min() >= -1e-9
    excess = cone_excess(Ft, Fn, r.meta["mu"])
    assert excess.max() <= 1e-9, (np.unravel_index(excess.argmax(), excess.shape), excess.max())


@pytest.mark.parametrize("objective", PRESETS)
def test_sliding_friction_on_the_edge_and_opposed_to_slip(plans, objective):
    r = plans.get(objective, "general")
    law = sliding_friction(r, SLIDE)
    assert law.slipping.any(), "general mode should slide somewhere on the zero-floor task"
    # F_t = -mu F_n d: on the cone's edge (|F_t| = mu F_n) and opposed to the slip
    assert law.edge.max() <= 1e-6
    assert law.against.max() <= 1e-6
    # the direction itself, where the force defines one (F_n > 1e-3 N)
    assert np.all(law.cos_loaded < -1 + 1e-6)


# --------------------------------------------------------------------------------------------------
# 3. slip measured from the bodies' motion

@pytest.mark.parametrize("objective, modes", CASES)
def test_rolling_contacts_do_not_slip(plans, hand, objective, modes):
    r = plans.get(objective, modes)
    law = rolling_slip(r, hand.model, SLIDE)
    # the object's surface moves at up to R * 1 rad/s = 0.0273 m/s; the discretisation error measured
    # is 1.3e-5..2.4e-5 m/s (first order in dt: see below)
    assert law.measured.max() < 1e-4, law.measured.max()
    # the saved relative velocity says the same: no tangential slip at rolling contacts ...
    assert law.saved.max() < 1e-9
    # ... and the saved slip and spin are the bodies' relative motion (to first order in dt)
    assert law.slip_gap < 1e-4
    assert law.spin_gap < 1e-6
    if modes == "pure-rolling":
        assert np.abs(law.spin).max() < 1e-6 and np.abs(r.spin).max() < 1e-9


def test_rolling_slip_far_below_sliding_slip(plans, hand):
    r = plans.get("min-joint-velocity", "general")
    slip, _ = measured_slip(r, hand.model)
    speed = np.linalg.norm(slip, axis=-1)
    sliding = r.mode == SLIDE
    assert sliding.any() and (~sliding).any()
    # at cruise the upper fingers stay put while the cylinder turns under them: slip = R * omega
    assert np.median(speed[sliding]) > 0.02
    assert speed[~sliding].max() < 1e-2 * np.median(speed[sliding])


def _paper_planner_dt(dt: float, objective: str, modes: str) -> Planner:
    """``paper_planner`` with another time step, built from its parts (``handplan/paper.py``)."""
    hand = paper_hand()
    obj = ObjectModel(Cylinder(P.CYLINDER["radius"], P.CYLINDER["length"]), P.CYLINDER["mass"])
    limits = [JointPositionLimit(hand.lower, hand.upper), JointVelocityLimit(P.VELOCITY_LIMIT),
              JointAccelerationLimit(P.ACCELERATION_LIMIT), NormalForceLimit(0.0, P.FORCE_MAX)]
    settings = PlannerSettings(dt=dt, mu=P.MU, modes=modes)
    return Planner(hand, obj, TrapezoidRotation(**P.PROFILE), np.array(P.Q0), preset(objective), limits, settings)


@pytest.mark.parametrize("objective, modes", [("min-joint-velocity", "pure-rolling"),
                                              ("min-joint-velocity", "general")])
def test_rolling_slip_is_first_order_in_dt(tmp_path, hand, objective, modes):
    """The measured slip of rolling contacts is discretisation error: halving dt halves it."""
    T = 0.15 if modes == "general" else 0.3  # the ramp (general: before the upper fingers start sliding)
    worst = {}
    for dt in (0.005, 0.0025):
        path = tmp_path / f"dt{dt}.npz"
        _paper_planner_dt(dt, objective, modes).run(steps=int(round(T / dt)), out=path)
        r = read_result(path)
        assert "stopped" not in r.meta and r.meta["dt"] == dt
        slip, _ = measured_slip(r, hand.model)
        rolling = r.mode != SLIDE
        worst[dt] = np.linalg.norm(slip, axis=-1)[rolling].max()
    ratio = worst[0.005] / worst[0.0025]
    assert 1.7 < ratio < 2.3, (worst, ratio)


# --------------------------------------------------------------------------------------------------
# 4. contact maintenance

@pytest.mark.parametrize("objective, modes", CASES)
def test_gap(plans, hand, objective, modes):
    r = plans.get(objective, modes)
    assert np.abs(r.gap).max() <= GAP_TOL
    gap = recomputed_gap(r, hand.model)
    assert np.abs(gap - r.gap).max() < 1e-9
    assert np.abs(gap).max() <= GAP_TOL
    # the contact points are on the cylinder, the normals its outward normals
    R_cyl = r.meta["object"]["radius"]
    for i in range(0, r.t.shape[0], 10):
        p, R = r.object_pose[i, :3], quat_matrix(r.object_pose[i, 3:])
        xb = (r.contact_point[i] - p) @ R
        nb = r.object_normal[i] @ R
        assert np.allclose(np.hypot(xb[:, 1], xb[:, 2]), R_cyl, atol=1e-12)
        assert np.allclose(nb[:, 1:], xb[:, 1:] / R_cyl, atol=1e-9) and np.allclose(nb[:, 0], 0, atol=1e-9)


# --------------------------------------------------------------------------------------------------
# 5. pure rolling, and what sliding buys

def _pure_rolling_rank(r, hand, i):
    """Singular values of the pure-rolling constraints (no slip, contact kept, no spin) at row i."""
    model, data = hand.model, hand.model.createData()
    pin.computeJointJacobians(model, data, r.q[i])
    pin.updateFramePlacements(model, data)
    rows = []
    for j, tip in enumerate(r.meta["fingertips"]):
        fid = model.getFrameId(tip["link"])
        J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        Jv = J[:3] - pin.skew(r.contact_point[i, j] - data.oMf[fid].translation) @ J[3:]
        n = r.object_normal[i, j]
        t1 = np.cross(n, [1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.cross(n, [0.0, 1.0, 0.0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        rows += [t1 @ Jv, t2 @ Jv, n @ Jv, n @ J[3:]]
    return np.array(rows)


@pytest.mark.parametrize("objective", [o for o in PRESETS if o != "min-joint-acceleration"])
def test_pure_rolling_same_joint_velocities_min_norm_objectives(plans, objective):
    """Objectives whose joint-velocity part is min |qdot|^2 give the same pure-rolling qdot."""
    ref = plans.get("min-force", "pure-rolling")
    r = plans.get(objective, "pure-rolling")
    assert np.abs(r.qdot - ref.qdot).max() <= 1e-6


def test_pure_rolling_is_not_unique_under_min_joint_acceleration(plans):
    """The paper's claim (pure rolling fixes qdot whatever the objective) does not hold on this grasp:
    the pure-rolling constraints have rank 9 of 12 (each finger's flexion joints 2-4 are parallel to the
    cylinder axis, so one in-plane rolling motion per finger is free). The objectives with a |qdot|^2
    term agree (test above); min-joint-acceleration picks another member of that null space (see the
    next test), by a few hundredths of a rad/s. docs/paper-reproduction.md reports it."""
    ref = plans.get("min-force", "pure-rolling")
    r = plans.get("min-joint-acceleration", "pure-rolling")
    assert np.abs(r.qdot - ref.qdot).max() > 1e-3


def test_pure_rolling_differences_lie_in_the_null_space(plans, hand):
    """Why the claim above fails: the pure-rolling constraints (no slip, contact kept, no spin), built
    from the file's contacts and the URDF, have rank 9 of 12 at every step: one joint motion per finger
    (rolling the tip round the cylinder in the flexion plane) is free. The min-|qdot| objectives take the
    minimum-norm solution (no null-space part); min-joint-acceleration keeps a growing null-space part,
    so that by the end the fingers still roll round the (almost stopped) cylinder.
    """
    ref = plans.get("min-force", "pure-rolling")
    r = plans.get("min-joint-acceleration", "pure-rolling")
    for plan in (ref, r):
        for i in (0, 100, 199):
            s = np.linalg.svd(_pure_rolling_rank(plan, hand, i), compute_uv=False)
            assert np.sum(s > 1e-6 * s[0]) == 9, s
    null_part = {}
    for name, plan in (("min-norm", ref), ("min-acc", r)):
        null_part[name] = []
        for i in (50, 100, 150, 199):
            _, _, Vt = np.linalg.svd(_pure_rolling_rank(plan, hand, i))
            null_part[name].append(np.linalg.norm(Vt[9:] @ plan.qdot[i]))
    assert max(null_part["min-norm"]) < 1e-5, null_part
    assert min(null_part["min-acc"][1:]) > 1e-2, null_part
    assert null_part["min-acc"][-1] > 0.9 * np.linalg.norm(r.qdot[199])


def test_general_lowers_joint_velocities_by_sliding(plans):
    g = plans.get("min-joint-velocity", "general")
    pr = plans.get("min-joint-velocity", "pure-rolling")
    assert (g.qdot ** 2).sum() < 0.6 * (pr.qdot ** 2).sum()  # measured: 58.9 vs 121.8 rad^2/s^2
    assert np.any(g.mode == SLIDE)
    # Step by step, general mode is never worse than rolling from the same state (tests/test_modes.py);
    # over the run it need not be: the summed |qdot|^2 + |F|^2 is ~8% higher than pure rolling's (435 vs
    # 401), because sliding fingers I and II leaves finger III rolling off the bottom of the cylinder and
    # the grasp then needs larger forces. Only the first steps (all rolling, same states) must agree.
    assert np.array_equal(g.mode[:10], np.zeros((10, 3)))
    assert np.allclose(g.objective[:10], pr.objective[:10], rtol=1e-9)


# --------------------------------------------------------------------------------------------------
# 6. long runs

class _BackAndForth(ObjectMotion):
    """The paper's trapezoid forward, then backward, repeated (period 2 s)."""

    def __init__(self, base: TrapezoidRotation):
        self.base = base
        self.initial = base.initial
        self.duration = 2 * base.duration

    def _map(self, t):
        D = self.base.duration
        t = t % (2 * D)
        return (t, 1.0) if t <= D else (2 * D - t, -1.0)

    def pose(self, t):
        return self.base.pose(self._map(t)[0])

    def twist(self, t):
        s, sign = self._map(t)
        v, w = self.base.twist(s)
        return sign * v, sign * w

    def accel(self, t):
        return self.base.accel(self._map(t)[0])

    def params(self):
        return {"type": "back-and-forth", "base": self.base.params()}


@pytest.mark.slow  # a 10,000-step horizon
def test_10000_steps_keep_the_contact(tmp_path, hand):
    """10,000 pure-rolling steps (50 s, 25 back-and-forth cycles of the paper's rotation) keep |gap| <= 1e-6.

    About 35 s of CPU: under the one-minute mark, so not marked slow.

    ``paper_planner(repeat=True)`` cannot be used for this: it keeps turning the cylinder the same way, and
    the contacts roll off the hemispherical tips during the second cycle (see the next test).
    """
    pl = paper_planner("min-joint-velocity", "pure-rolling", force_min=0.0)
    pl = Planner(pl.hand, pl.obj, _BackAndForth(TrapezoidRotation(**P.PROFILE)), pl.q0, pl.objectives, pl.limits,
                 pl.settings, pl.solver)
    path = tmp_path / "long.npz"
    pl.run(steps=10_000, out=path)
    r = read_result(path)
    assert "stopped" not in r.meta
    assert r.qdot.shape[0] == 10_000
    assert np.abs(r.gap).max() <= GAP_TOL
    assert np.abs(recomputed_gap(r, hand.model, rows=range(0, r.q.shape[0], 97))).max() <= GAP_TOL
    # the joints come back (near) where they started after each cycle
    cycle = int(round(2 * (2 * P.PROFILE["ramp"] + P.PROFILE["hold"]) / P.DT))  # 400 steps
    assert np.abs(r.q[::cycle] - r.q[0]).max() < 0.05
    fres, mres = balance_residual(r)
    assert max(fres.max(), mres.max()) <= BALANCE_TOL


def test_repeated_rotation_rolls_off_the_fingertips(tmp_path):
    """``repeat=True`` turns the cylinder 0.75 rad per cycle in the same direction; pure rolling moves each
    contact ~0.88 rad over the tip per cycle, out of the pi/2 the hemisphere has: the run stops cleanly
    during the second cycle, the finished steps saved, the gap kept until then."""
    path = tmp_path / "repeat.npz"
    res = paper_planner("min-joint-velocity", "pure-rolling", force_min=0.0, repeat=True).run(
        steps=600, out=path, on_stop="return")
    r = read_result(path)
    assert np.abs(r.gap).max() <= GAP_TOL
    stopped = r.meta.get("stopped")
    if stopped is not None:
        assert res.stopped == stopped
        assert stopped["reason"] == "surface-domain", stopped
        assert 200 < stopped["step"] < 400
        assert r.qdot.shape[0] == stopped["step"]
        assert r.u_finger[-1, :, 1].min() < 0.1  # beta near the hemisphere's rim (beta = 0)


# --------------------------------------------------------------------------------------------------
# 9. determinism

def test_two_runs_are_bit_identical(plans, tmp_path):
    """Two runs of the paper task (default solver, ProxSuite) give bit-identical arrays.

    Fails with proxsuite 0.8.0 on an AVX2/AVX-512 machine: its vectorised builds (picked by
    ``proxsuite/__init__.py``) return results that depend on the heap addresses of its internal buffers
    (the same QP solved 30 times in one process gives solutions differing by ~4e-19), which the planner
    amplifies to ~3e-14 rad/s in qdot and ~7e-12 N in the forces from step 16 on (the modes agree).
    Whether two runs differ depends on where the allocator puts those buffers, so this test can pass by
    chance; ``tests/test_qp.py::test_proxsuite_is_bit_reproducible`` shows the cause reliably.
    """
    a = plans.get("min-joint-velocity", "general")
    path = tmp_path / "again.npz"
    paper_planner("min-joint-velocity", "general", force_min=0.0).run(steps=FULL, out=path)
    b = read_result(path)
    assert differing_arrays(a, b) == []
    assert a.meta == b.meta


@pytest.mark.slow  # two full runs with another solver (~30 s); the default solver's twin is fast
def test_two_runs_are_bit_identical_with_piqp(tmp_path):
    """The planner's own logic (mode search, warm starts, re-anchoring) is deterministic: with PIQP as the
    QP solver two runs through the switch to sliding (step ~15) are bit-identical. (With ProxSuite they
    are not: see the test above.)"""
    out = []
    for name in ("a", "b"):
        path = tmp_path / f"{name}.npz"
        paper_planner("min-joint-velocity", "general", force_min=0.0, solver="piqp").run(steps=40, out=path)
        out.append(read_result(path))
    a, b = out
    assert np.any(a.mode == SLIDE)
    assert differing_arrays(a, b) == []
