"""The MuJoCo replay (``handplan simulate``, :mod:`handplan.simulation`).

Checked against what the replay's code does not compute itself: Pinocchio's forward kinematics (the
MuJoCo model comes from MuJoCo's own URDF import), the plan's object mass, inertia, gravity and
contact points, the plan's ``object_pose`` and contact forces read straight from the plan's arrays, and
MuJoCo's own state.
"""

from __future__ import annotations

import json
import sys

import mujoco
import numpy as np
import pytest
from laws import normal_force

import handplan
from handplan.cli import main
from handplan.results import read_result, write_result
from handplan.simulation import SimSettings, SimulationError, simulate
from handplan.simulation.drive import feedforward_torques, plan_hand
from handplan.simulation.model import build_model
from handplan.simulation.replay import initial_state

STEPS = 60  # 0.3 s of the paper's motion: the ramp up and the start of the constant rotation


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    """The paper's task, rolling min-force, with a 0.5 N floor and with none (floor 0)."""
    folder = tmp_path_factory.mktemp("plans")
    out = {}
    for key, floor in (("floor", 0.5), ("bare", 0.0)):
        out[key] = handplan.plan(steps=STEPS, out=folder / f"{key}.npz",
                                 overrides={"planner.objective": "min-force", "planner.modes": "rolling",
                                            "limits.force_min": floor})
    return out


def _angle_deg(qa, qb):
    return np.degrees(2 * np.arccos(min(1.0, abs(float(np.dot(qa, qb))))))


# --- the model ---------------------------------------------------------------------------------------

def test_fingertips_match_pinocchio_fk_over_random_q(plans):
    r = plans["floor"]
    sm = build_model(r.meta, SimSettings(), r.path)
    hand = plan_hand(r.meta, sm.urdf)
    data = mujoco.MjData(sm.model)
    rng = np.random.default_rng(15)
    for _ in range(25):
        q = rng.uniform(hand.lower, hand.upper)
        data.qpos[sm.qpos_adr] = q
        mujoco.mj_kinematics(sm.model, data)
        hand.update(q)
        for c, g in enumerate(sm.tip_geoms):
            R, p = hand.chart_pose(c)
            assert np.linalg.norm(data.geom_xpos[g] - p) < 1e-9
            # the tip geom's frame is the plan's chart frame
            assert np.abs(data.geom_xmat[g].reshape(3, 3) - R).max() < 1e-9
    radius = [t["radius"] for t in r.meta["fingertips"]]
    assert np.allclose(sm.model.geom_size[sm.tip_geoms, 0], radius, rtol=0, atol=1e-15)


def test_allegro_fingertips_match_pinocchio_fk():
    from handplan.model.catalogue import allegro_hand

    hand = allegro_hand("right")
    meta = {"urdf": hand.meta(), "fingertips": [t.meta() for t in hand.fingertips], "joint_names": hand.joint_names,
            "mu": 0.8, "gravity": [-9.81, 0.0, 0.0],
            "object": {"shape": "sphere", "radius": 0.04, "centre": [0.0, 0.0, 0.0], "mass": 0.05,
                       "com": [0.0, 0.0, 0.0], "inertia": list((0.4 * 0.05 * 0.04 ** 2 * np.eye(3)).reshape(-1))}}
    sm = build_model(meta, SimSettings())
    data = mujoco.MjData(sm.model)
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = rng.uniform(hand.lower, hand.upper)
        data.qpos[sm.qpos_adr] = q
        mujoco.mj_kinematics(sm.model, data)
        hand.update(q)
        for c, g in enumerate(sm.tip_geoms):
            assert np.linalg.norm(data.geom_xpos[g] - hand.chart_pose(c)[1]) < 1e-9
    assert np.allclose(sm.model.geom_size[sm.tip_geoms, 0], [t.radius for t in hand.fingertips])


def test_a_urdf_with_collision_meshes_builds(plans, tmp_path):
    """A URDF's collision meshes (``package://`` files MuJoCo cannot resolve) are left out of the model."""
    from handplan.model.catalogue import urdf_dir

    r = plans["floor"]
    text = (urdf_dir() / "paper_hand.urdf").read_text()
    text = text.replace('<collision>\n      <geometry><sphere radius="0.01"/></geometry>',
                        '<collision>\n      <geometry><mesh filename="package://nowhere/tip.stl"/></geometry>', 1)
    assert "package://nowhere" in text
    urdf = tmp_path / "mesh_hand.urdf"
    urdf.write_text(text)
    import hashlib

    meta = {**r.meta, "urdf": {"path": str(urdf), "sha256": hashlib.sha256(urdf.read_bytes()).hexdigest()}}
    sm = build_model(meta, SimSettings())
    assert sm.model.nmesh == 0 and len(sm.tip_geoms) == 3


def test_a_urdf_that_is_not_the_plans_is_refused(plans, tmp_path):
    r = plans["floor"]
    urdf = tmp_path / "other.urdf"
    urdf.write_text(open(r.meta["urdf"]["path"]).read() + "\n")
    with pytest.raises(SimulationError, match="sha256"):
        build_model({**r.meta, "urdf": {**r.meta["urdf"], "path": str(urdf)}}, SimSettings())


def test_object_mass_inertia_gravity_friction_are_the_plans(plans):
    r = plans["floor"]
    sm = build_model(r.meta, SimSettings(), r.path)
    m, b = sm.model, sm.object_body
    obj = r.meta["object"]
    assert m.body_mass[b] == pytest.approx(obj["mass"], rel=1e-12)
    assert np.allclose(m.body_ipos[b], obj["com"], atol=1e-15)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, m.body_iquat[b])
    R = R.reshape(3, 3)
    inertia = R @ np.diag(m.body_inertia[b]) @ R.T  # about the com, in the body frame
    assert np.allclose(inertia, np.reshape(obj["inertia"], (3, 3)), rtol=1e-9, atol=1e-15)
    assert np.allclose(m.opt.gravity, r.meta["gravity"])
    assert m.geom_friction[sm.object_geom, 0] == r.meta["mu"]
    assert m.geom_size[sm.object_geom, 0] == pytest.approx(obj["radius"])
    assert 2 * m.geom_size[sm.object_geom, 1] == pytest.approx(obj["length"])


def test_initial_contacts_sit_on_the_plans_contact_points(plans):
    r = plans["floor"]
    sm = build_model(r.meta, SimSettings(), r.path)
    data = mujoco.MjData(sm.model)
    initial_state(sm, data, r)
    # the object's pose is the plan's
    assert np.allclose(data.xpos[sm.object_body], r.object_pose[0, :3], atol=1e-15)
    for c, g in enumerate(sm.tip_geoms):
        points = np.zeros(6)
        dist = mujoco.mj_geomDistance(sm.model, data, g, sm.object_geom, 0.01, points)
        assert dist == pytest.approx(r.gap[0, c], abs=1e-9)
        on_object = points[3:]  # fromto: the point on geom1 (the tip), then on geom2 (the object)
        assert np.linalg.norm(on_object - r.contact_point[0, c]) < abs(r.gap[0, c]) + 1e-9


# --- the replay ----------------------------------------------------------------------------------------

def test_feedforward_replay_of_a_gripped_rolling_plan_tracks_the_object(plans):
    r = plans["floor"]
    sim = simulate(r)
    d = sim.summary_dict()
    assert not d["dropped"] and d["completed"]
    assert d["position_error_max_m"] < 1e-3 and d["orientation_error_max_deg"] < 1.0
    # against the plan's own arrays: the last pose, and the normal forces over the motion
    last = sim.object_pose[-1]
    assert np.linalg.norm(last[:3] - r.object_pose[-1, :3]) < 1e-3
    assert _angle_deg(last[3:], r.object_pose[-1, 3:]) < 1.0
    motion = sim.t >= 0
    planned = normal_force(r)[np.clip(np.arange(len(sim.t)) - sim.hold_samples, 0, r.n_steps - 1)]
    assert np.all(np.abs(sim.normal_force[motion] - planned[motion]) < 0.2 * planned[motion] + 0.02)
    # every planned-rolling contact rolls: the object turned (the plan's rotation), the tips did not slip
    assert _angle_deg(r.object_pose[0, 3:], r.object_pose[-1, 3:]) > 5.0
    assert np.max(sim.slip_speed[motion]) < 5e-3
    assert d["fingertip_overlap_max_m"] == 0.0


def test_position_only_replay_of_the_min_force_plan_drifts_more(plans):
    gripped = simulate(plans["floor"]).summary_dict()
    bare = simulate(plans["bare"], mode="position")
    d = bare.summary_dict()
    assert d["dropped"] and d["drop"]["message"]
    assert d["position_error_max_m"] > 10 * gripped["position_error_max_m"]
    # the reason: the plan's top fingers carry almost nothing (the near-zero grip of min-force)
    assert min(c["plan_normal_force_min_N"] for c in d["contacts"][:2]) < 0.05
    fed = simulate(plans["bare"]).drop  # fed forward, it drops too, and says where the plan's force was
    assert fed["reason"] == "contact-lost" and fed["finger"] in ("finger I", "finger II")
    assert fed["plan_normal_force_N"] < 0.05 and fed["time"] < 0  # in the hold, before any motion


def test_held_grasp_with_a_floor_holds_for_a_second_and_without_one_does_not(plans):
    """The issue's test: held at the initial configuration with the initial forces fed forward."""
    one_step = {}
    for key, r in plans.items():
        arrays = {name: np.asarray(a)[: (1 if name in ("qdot", "object_twist", "object_accel", "contact_force",
                                                        "slip_velocity", "spin", "mode", "objective", "solve_time",
                                                        "contact_drift", "qp_count") else 2)]
                  for name, a in r.arrays.items()}
        one_step[key] = handplan.Result(arrays, r.meta, r.path)
    held = simulate(one_step["floor"], hold=1.0)
    assert not held.dropped
    assert np.nanmax(held.position_error[held.t <= 0]) < 1e-3
    loose = simulate(one_step["bare"], hold=1.0)
    assert loose.dropped and np.nanmax(loose.position_error) > 1e-3


def test_feedforward_is_j_transpose_f_from_pinocchio(plans):
    import pinocchio as pin

    r = plans["floor"]
    hand = plan_hand(r.meta, build_model(r.meta, SimSettings(), r.path).urdf)
    tau = feedforward_torques(r, hand)
    # the same torque from Pinocchio's frame Jacobian of a frame placed at the contact point
    i = 10
    model = pin.buildModelFromUrdf(str(hand.urdf_path))
    data = model.createData()
    pin.computeJointJacobians(model, data, r.q[i])
    pin.updateFramePlacements(model, data)
    expect = np.zeros(model.nv)
    for c, tip in enumerate(r.meta["fingertips"]):
        frame = model.frames[model.getFrameId(tip["link"])]
        M = data.oMi[frame.parentJoint]
        local = M.inverse().act(r.contact_point[i, c])
        J = pin.getFrameJacobian(model, data, frame.parentJoint, pin.SE3(np.eye(3), local),
                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        expect += J.T @ r.contact_force[i, c]
    assert np.allclose(tau[i], expect, atol=1e-12)


# --- the command and the API ---------------------------------------------------------------------------

def test_json_has_the_keys_and_the_folder_the_files(plans, tmp_path, capsys):
    code = main(["simulate", str(plans["floor"].path), "--json", "-o", str(tmp_path / "sim")])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["exit_code"] == 0
    for key in ("position_error_max_m", "orientation_error_max_deg", "final_position_error_m",
                "final_orientation_error_deg", "dropped", "drop", "contacts", "settings"):
        assert key in out
    assert out["dropped"] is False and out["settings"]["mode"] == "feedforward"
    for name in ("sim_object_error.png", "sim_normal_force.png", "sim_slip.png", "simulation.npz", "summary.json"):
        assert (tmp_path / "sim" / name).is_file()
    saved = np.load(tmp_path / "sim" / "simulation.npz")
    assert saved["object_pose"].shape == (len(saved["t"]), 7)


def test_table_says_dropped_and_why(plans, capsys):
    code = main(["simulate", str(plans["bare"].path), "--mode", "position"])
    out = capsys.readouterr().out
    assert code == 0
    assert "DROPPED: " in out and "lost contact" in out and "the plan's force on it then" in out
    assert "position" in out.splitlines()[0]


def test_missing_file_is_one_line_and_exit_2(tmp_path, capsys):
    code = main(["simulate", str(tmp_path / "none.npz")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "none.npz" in err and "Traceback" not in err


def test_plan_without_forces_is_refused(plans, tmp_path, capsys):
    r = plans["floor"]
    arrays = dict(r.arrays)
    arrays["contact_force"] = np.zeros_like(arrays["contact_force"])
    path = write_result(tmp_path / "noforce.npz", arrays, {k: v for k, v in r.meta.items() if k != "format"})
    code = main(["simulate", str(path), "--json"])
    captured = capsys.readouterr()
    assert code == 2
    assert json.loads(captured.out)["exit_code"] == 2
    assert "no contact forces" in captured.err and captured.err.count("\n") == 1
    with pytest.raises(SimulationError, match="no contact forces"):
        simulate(read_result(path))


def test_missing_extra_gives_the_install_hint(plans, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now raises ImportError
    code = main(["simulate", str(plans["floor"].path)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip() == 'handplan: handplan simulate needs mujoco (not installed): pip install "handplan[sim]"'
    with pytest.raises(handplan.MissingExtraError, match=r"handplan\[sim\]"):
        handplan.simulate(plans["floor"])


def test_bad_setting_is_refused(plans, capsys):
    assert main(["simulate", str(plans["floor"].path), "--timestep", "0.003"]) == 2
    assert "solref" in capsys.readouterr().err
    with pytest.raises(SimulationError, match="mode"):
        handplan.simulate(plans["floor"], mode="torque")
    with pytest.raises(SimulationError, match="unknown simulation setting 'stiffness'"):
        handplan.simulate(plans["floor"], stiffness=3.0)


def test_python_api_takes_a_result_or_a_path(plans):
    r = plans["floor"]
    unsaved = handplan.Result(r.arrays, r.meta, None)
    sim = handplan.simulate(unsaved, mode="position", hold=0.05)
    assert isinstance(sim, handplan.simulation.Simulation)
    assert sim.settings.mode == "position" and sim.t[0] == pytest.approx(-0.05)
    assert sim.summary_dict()["plan"] is None
    by_path = handplan.simulate(str(r.path), settings=SimSettings(hold=0.05))
    assert by_path.summary_dict()["plan"] == str(r.path)
    assert "simulate" in handplan.__all__ and "MuJoCo replay" in by_path.table()


def test_side_by_side_page_of_plan_and_replay(plans, tmp_path, capsys):
    from handplan.viewer import export_replay_html, external_urls

    sim = simulate(plans["bare"], mode="position", hold=0.05)
    page = export_replay_html(sim, tmp_path / "replay.html", loop=False).read_text()
    assert not external_urls(page)
    assert "its MuJoCo replay" in page and "DROPPED" in page and "left: the plan" in page
    code = main(["simulate", str(plans["floor"].path), "--html", str(tmp_path / "cli.html"), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and str(tmp_path / "cli.html") in out["files"] and (tmp_path / "cli.html").is_file()


# --- finger gaiting: the full turn's first touchdown (docs/gaiting.md, "MuJoCo replay") -----------------

TURN_STEPS = 90  # examples/allegro_sphere_turn.toml: the index away from step 14, back at step 74 (t = 0.37 s)
# in the same step in which the middle finger is released


@pytest.fixture(scope="module")
def turn():
    return handplan.plan("examples/allegro_sphere_turn.toml", steps=TURN_STEPS)


def _tip_gap(sim, hand, c, j):
    """Fingertip ``c``'s distance to the ball at instant ``j`` [m]: Pinocchio's forward kinematics of
    MuJoCo's joint angles against MuJoCo's ball centre (the example's ball is centred on its body frame)."""
    hand.update(sim.q[j])
    centre = hand.chart_pose(c)[1]
    tip = sim.result.meta["fingertips"][c]["radius"]
    return float(np.linalg.norm(centre - sim.object_pose[j, :3])) - sim.result.meta["object"]["radius"] - tip


def test_the_turns_touchdown_lands_with_stiff_friction_and_misses_at_impratio_10(turn):
    """At ``impratio`` 10 MuJoCo's friction creeps (the ball 0.04 mm off the plan at the motion's start,
    0.1 mm at the touchdown), so the index, planned to land at zero relative velocity, stops 0.09 mm short of
    the ball while the middle finger lets go: the ball drops. At 100 the creep is ten times smaller and the
    index lands within 0.01 mm, pressing from the first instant."""
    hand = plan_hand(turn.meta, turn.meta["urdf"]["path"])
    assert list(turn.joint_names) == hand.joint_names
    assert turn.meta["object"]["centre"] == [0.0, 0.0, 0.0]
    stiff = simulate(turn, impratio=100.0)
    active = stiff.planned_active
    j = int(np.flatnonzero(active[1:, 0] & ~active[:-1, 0])[0]) + 1  # the index's touchdown
    assert stiff.t[j] == pytest.approx(0.37) and not active[j, 1]  # the middle released in the same step
    assert not stiff.dropped
    assert np.nanmax(stiff.position_error) < 1e-4 and np.nanmax(stiff.orientation_error) < 0.5
    assert abs(_tip_gap(stiff, hand, 0, j - 1)) < 2e-5
    assert np.all(stiff.normal_force[j:j + 4, 0] > 0.02)
    soft = simulate(turn, impratio=10.0)
    assert soft.drop["finger"] == "index" and soft.drop["time"] == pytest.approx(stiff.t[j])
    assert soft.position_error[j - 1] > 5e-5 > 2 * stiff.position_error[j - 1]
    assert _tip_gap(soft, hand, 0, j - 1) > 5e-5
    assert np.all(soft.normal_force[j:j + 4, 0] == 0.0)


def test_the_turn_without_a_grip_margin_drops_in_the_hold_even_with_stiff_friction():
    """Without ``limits.grip_margin`` the plan's forces lie on the friction cone's edge (0.2 N, the floor,
    on the index); MuJoCo's are 10 % lower, and the index lets go in the hold whatever the friction's
    stiffness (``impratio`` 100 here)."""
    from laws import force_parts

    bare = handplan.plan("examples/allegro_sphere_turn.toml", steps=5, overrides={"limits.grip_margin": 0.0})
    Fn, Ft, _ = force_parts(bare)
    assert Fn[0, 0] == pytest.approx(0.2, abs=1e-6)
    assert np.linalg.norm(Ft[0, 0]) / (bare.meta["mu"] * Fn[0, 0]) > 0.999  # on the cone's edge
    sim = simulate(bare, impratio=100.0)
    assert sim.drop["finger"] == "index" and sim.drop["time"] < 0
