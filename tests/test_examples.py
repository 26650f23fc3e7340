"""The scenarios shipped in ``examples/``: each one runs with ``handplan run`` and plans every step, and
its saved plan obeys the laws of the paper's task, recomputed from the file.

Each scenario is run once through the command line (``handplan run examples/<name>.toml -o ...``) and
read back with ``read_result``. The checks use only the file's arrays and ``meta`` plus the URDF named
in ``meta.urdf`` (loaded here with Pinocchio; its sha256 must match) for the fingertips' motion:

1. every step planned (no ``meta.stopped``, as many steps as requested);
2. force and moment balance about the centre of mass, with gravity and inertia [1e-8 N, N m];
3. friction cone [1e-9 N]; sliding contacts that slip: force on the cone's edge, opposed to the slip;
4. rolling contacts: slip measured from the two bodies' saved motion (finite differences) below
   1e-3 m/s and equal to the saved relative velocity to first order;
5. max |gap| <= 1e-6 m, saved and recomputed from the saved poses (tip sphere against the object);
6. joint, velocity and force limits.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import brentq

from handplan.cli import main
from handplan.results import read_result

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENARIOS = ["allegro_sphere", "allegro_cylinder", "paper_ellipsoid"]
SLIDE = 1
BALANCE_TOL = 1e-8
GAP_TOL = 1e-6


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    folder = tmp_path_factory.mktemp("examples")
    return {"folder": folder, "cache": {}}


def plan(plans, name):
    cache = plans["cache"]
    if name not in cache:
        out = plans["folder"] / f"{name}.npz"
        code = main(["run", str(EXAMPLES / f"{name}.toml"), "-o", str(out), "-q"])
        assert code == 0, f"handplan run examples/{name}.toml exited with {code}"
        r = read_result(out)
        urdf = Path(r.meta["urdf"]["path"])
        assert hashlib.sha256(urdf.read_bytes()).hexdigest() == r.meta["urdf"]["sha256"]
        model = pin.buildModelFromUrdf(str(urdf))
        assert list(model.names)[1:] == r.meta["joint_names"]
        cache[name] = (r, model)
    return cache[name]


def quat_matrix(q):
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def rotation_vector(R):
    c = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    th = math.acos(c)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2
    return v if th < 1e-12 else v * th / math.sin(th)


def link_poses(r, model):
    data = model.createData()
    fids = [model.getFrameId(tip["link"]) for tip in r.meta["fingertips"]]
    out = []
    for q in r.q:
        pin.framesForwardKinematics(model, data, q)
        out.append([data.oMf[f].copy() for f in fids])
    return out


def force_parts(r):
    n = r.object_normal[:-1]
    F = r.contact_force
    Fn = -np.einsum("ijk,ijk->ij", F, n)
    Ft = F + Fn[..., None] * n
    s = r.slip_velocity
    st = s - np.einsum("ijk,ijk->ij", s, n)[..., None] * n
    return Fn, Ft, st


def distance_to_object(o, x):
    """Signed distance from a body-frame point to the object's surface (the tips are outside)."""
    if o["shape"] == "sphere":
        return np.linalg.norm(x - np.array(o.get("centre", [0, 0, 0]))) - o["radius"]
    if o["shape"] == "cylinder":
        assert abs(x[0]) <= o["length"] / 2
        return math.hypot(x[1], x[2]) - o["radius"]
    assert o["shape"] == "ellipsoid"
    a = np.array(o["axes"], dtype=float)
    p = x - np.array(o.get("centre", [0, 0, 0]))
    assert np.sum((p / a) ** 2) > 1  # outside
    # closest point: a_i^2 p_i / (t + a_i^2) with t >= 0 the root of sum (a_i p_i / (t + a_i^2))^2 = 1
    t = brentq(lambda t: np.sum((a * p / (t + a * a)) ** 2) - 1, 0.0, 10 * np.linalg.norm(p) * a.max())
    return float(np.linalg.norm(p - a * a * p / (t + a * a)))


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_step_is_planned(plans, name):
    r, _ = plan(plans, name)
    assert "stopped" not in r.meta
    assert r.n_steps == r.meta["steps_requested"] >= 60
    assert np.all(np.isfinite(r.qdot)) and np.all(np.isfinite(r.contact_force))
    # the object followed the motion: it turned by peak * (ramp + hold) about the axis
    m = r.meta["scenario"]["motion"]
    R0, R1 = quat_matrix(r.object_pose[0, 3:]), quat_matrix(r.object_pose[-1, 3:])
    turn = rotation_vector(R1 @ R0.T)
    axis = np.array(m["axis"]) / np.linalg.norm(m["axis"])
    assert np.allclose(turn, m["peak"] * (m["ramp"] + m["hold"]) * axis, atol=1e-9)


@pytest.mark.parametrize("name", SCENARIOS)
def test_force_and_moment_balance(plans, name):
    r, _ = plan(plans, name)
    o = r.meta["object"]
    m, com = o["mass"], np.array(o["com"], dtype=float)
    I = np.array(o["inertia"], dtype=float).reshape(3, 3)
    g = np.array(r.meta["gravity"], dtype=float)
    worst_f = worst_m = 0.0
    for i in range(r.n_steps):
        p, R = r.object_pose[i, :3], quat_matrix(r.object_pose[i, 3:])
        rc = R @ com
        w = r.object_twist[i, 3:]
        a_o, alpha = r.object_accel[i, :3], r.object_accel[i, 3:]
        a_com = a_o + np.cross(alpha, rc) + np.cross(w, np.cross(w, rc))
        Iw = R @ I @ R.T
        F, X = r.contact_force[i], r.contact_point[i]
        worst_f = max(worst_f, np.abs(F.sum(axis=0) - m * (a_com - g)).max())
        worst_m = max(worst_m, np.abs(np.cross(X - (p + rc), F).sum(axis=0) - (Iw @ alpha + np.cross(w, Iw @ w))).max())
    assert worst_f <= BALANCE_TOL and worst_m <= BALANCE_TOL, (worst_f, worst_m)
    # not trivial: the contacts carry the weight
    assert np.abs(r.contact_force).sum(axis=(1, 2)).min() >= 0.9 * m * np.linalg.norm(g)


@pytest.mark.parametrize("name", SCENARIOS)
def test_friction_cone(plans, name):
    r, _ = plan(plans, name)
    mu = r.meta["mu"]
    Fn, Ft, st = force_parts(r)
    assert Fn.min() >= -1e-9
    assert (np.linalg.norm(Ft, axis=-1) - mu * Fn).max() <= 1e-9
    speed = np.linalg.norm(st, axis=-1)
    slipping = (r.mode == SLIDE) & (speed > 1e-9)
    if slipping.any():
        d = st[slipping] / speed[slipping][:, None]
        assert np.abs(np.linalg.norm(Ft[slipping], axis=-1) - mu * Fn[slipping]).max() <= 1e-6
        assert np.linalg.norm(Ft[slipping] + mu * Fn[slipping][:, None] * d, axis=-1).max() <= 1e-6


@pytest.mark.parametrize("name", SCENARIOS)
def test_rolling_contacts_do_not_slip(plans, name):
    r, model = plan(plans, name)
    dt = r.meta["dt"]
    poses = link_poses(r, model)
    N, k = r.n_steps, r.n_contacts
    slip, spin = np.zeros((N, k, 3)), np.zeros((N, k))
    for i in range(N):
        p0, R0 = r.object_pose[i, :3], quat_matrix(r.object_pose[i, 3:])
        p1, R1 = r.object_pose[i + 1, :3], quat_matrix(r.object_pose[i + 1, 3:])
        w_obj = rotation_vector(R1 @ R0.T) / dt
        for j in range(k):
            x, n = r.contact_point[i, j], r.object_normal[i, j]
            x_obj = p1 + R1 @ (R0.T @ (x - p0))
            x_tip = poses[i + 1][j].act(poses[i][j].actInv(x))
            d = (x_obj - x_tip) / dt
            slip[i, j] = d - (d @ n) * n
            spin[i, j] = (w_obj - rotation_vector(poses[i + 1][j].rotation @ poses[i][j].rotation.T) / dt) @ n
    rolling = r.mode != SLIDE
    assert rolling.any()
    speed = np.linalg.norm(slip, axis=-1)
    assert speed[rolling].max() < 1e-3, speed[rolling].max()   # surface speeds are ~0.03 m/s
    _, _, st = force_parts(r)
    assert np.linalg.norm(st[rolling], axis=-1).max() < 1e-9
    assert np.abs(slip - st).max() < 1e-4
    # the saved spin is the rate at the step's start; the measured one averages it over the step, during
    # which the fingers' non-parallel joints (the Allegro's abduction) turn the tip's angular velocity:
    # an O(dt) difference (measured: 2.4e-4 rad/s at most, spins up to 6e-3 rad/s)
    assert np.abs(spin - r.spin).max() < 1e-3


@pytest.mark.parametrize("name", SCENARIOS)
def test_gap(plans, name):
    r, model = plan(plans, name)
    assert np.abs(r.gap).max() <= GAP_TOL
    o = r.meta["object"]
    poses = link_poses(r, model)
    gaps = np.zeros(r.gap.shape)
    for i, row in enumerate(poses):
        p, R = r.object_pose[i, :3], quat_matrix(r.object_pose[i, 3:])
        for j, (M, tip) in enumerate(zip(row, r.meta["fingertips"])):
            centre = R.T @ (M.act(np.array(tip["centre"], dtype=float)) - p)
            gaps[i, j] = distance_to_object(o, centre) - tip["radius"]
    assert np.abs(gaps - r.gap).max() < 1e-9
    assert np.abs(gaps).max() <= GAP_TOL


@pytest.mark.parametrize("name", SCENARIOS)
def test_limits(plans, name):
    r, model = plan(plans, name)
    lim = r.meta["scenario"]["limits"]
    dt = r.meta["dt"]
    assert np.all(r.q >= model.lowerPositionLimit - 1e-9) and np.all(r.q <= model.upperPositionLimit + 1e-9)
    assert np.abs(r.qdot).max() <= lim["velocity"] + 1e-7
    dq = np.diff(np.vstack((np.zeros(r.qdot.shape[1]), r.qdot)), axis=0)
    assert np.abs(dq).max() <= lim["acceleration"] * dt + 1e-7
    Fn, _, _ = force_parts(r)
    assert Fn.max() <= lim["force_max"] + 1e-7 and Fn.min() >= lim["force_min"] - 1e-7


def test_the_ellipsoid_example_slides_and_the_allegro_ones_roll(plans):
    r, _ = plan(plans, "paper_ellipsoid")
    assert (r.mode == SLIDE).any() and (r.mode != SLIDE).any()
    for name in ("allegro_sphere", "allegro_cylinder"):
        r, _ = plan(plans, name)
        assert r.n_contacts == 4 and np.all(r.mode == 0)
        assert [f["name"] for f in r.meta["fingertips"]] == ["index", "middle", "ring", "thumb"]
