"""Finger gaiting (issue 17): a released and re-placed finger, the laws recomputed from the saved file with
the active flags, the look-ahead, a hand-given schedule that would drop the object, old files.

The fast tests use a scripted transfer (:class:`Bump`: the finger lifts along the contact normal and comes
back to its joints at release, where the sphere, turning about its centre, presents a new material point),
so they test the planner's side alone; the ones marked slow use handplan's own placement and transfer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import laws
import numpy as np
import pytest

import handplan.gait.runner as runner_module
from handplan import Scenario
from handplan.gait.schedule import GaitRequest, GaitSettings, check_independent, finger_joints
from handplan.results import read_result

ALLEGRO = "examples/allegro_sphere.toml"


class _Placement(NamedTuple):
    contact: int
    u_object: np.ndarray
    u_finger: np.ndarray
    q: np.ndarray
    score: float = 0.0
    margins: dict = {}


@dataclass(frozen=True)
class Bump:
    """A scripted transfer: ``q(t) = q0 + sin^2(pi tau) dq``, ``dq`` lifting the tip ``height`` along the normal."""

    contact: int
    joints: np.ndarray
    t0: float
    t1: float
    q0: np.ndarray
    dq: np.ndarray
    min_clearance: float

    def _tau(self, t):
        return min(max((t - self.t0) / (self.t1 - self.t0), 0.0), 1.0)

    def q(self, t):
        return self.q0 + math.sin(math.pi * self._tau(t)) ** 2 * self.dq

    def qdot(self, t):
        return math.pi / (self.t1 - self.t0) * math.sin(2 * math.pi * self._tau(t)) * self.dq


def scripted(height=0.005):
    """``(place, transfer)`` stand-ins with D2's signatures: touch down where the finger left."""
    left = {}

    def place(hand, obj, T, q, contact, held, mu, gravity, candidates=None):
        hand.update(q)
        R_c, p_c = hand.chart_pose(contact)
        # the tip point nearest the (turned) object, whose surface does not move: where it leaves
        from handplan.geometry.contact import solve_contact

        g = solve_contact(obj.surface, T.rotation, T.translation, hand.fingertips[contact].surface, R_c, p_c,
                          guess=left.get(contact))
        return _Placement(contact, g.contact.u_object, g.contact.u_finger, q.copy())

    def transfer(hand, obj, motion, contact, q_release, t0, t1, placement, clearance=0.002, dt=0.005):
        J_idx = finger_joints(hand, contact)
        hand.update(q_release)
        _, p_c = hand.chart_pose(contact)
        T = motion.pose(t0)
        n = p_c - (T.translation + T.rotation @ obj.com)
        n /= np.linalg.norm(n)
        J = hand.point_jacobian(contact, np.zeros(3))[:3][:, J_idx]
        dq = np.linalg.pinv(J) @ (n * height)
        return Bump(contact, J_idx, t0, t1, q_release[J_idx].copy(), dq, 0.9 * height)

    return place, transfer


def _planner(steps, gait, place=None, transfer=None, overrides=None):
    s = Scenario.load(ALLEGRO).with_overrides({"planner.steps": steps, **(overrides or {})})
    p = s.build_planner()
    p.gait = gait
    if place is not None:
        p.gait_place, p.gait_transfer = place, transfer
    return p


@pytest.fixture(scope="module")
def released(tmp_path_factory):
    """The Allegro example with the index finger released at t = 0.1 s for 0.1 s (scripted transfer), saved."""
    place, transfer = scripted()
    p = _planner(60, GaitSettings(schedule=(GaitRequest(time=0.1, contact=0, duration=0.1),)), place, transfer)
    path = tmp_path_factory.mktemp("gait") / "released.npz"
    r = p.run(out=path)
    return r, laws.Plan(path), p


def test_a_released_finger_is_out_of_the_step_and_back(released):
    r, plan, _ = released
    assert r.stopped is None and r.n_steps == 60
    active = laws.active_flags(plan)
    assert not active[20:40, 0].any() and active[:20].all() and active[40:].all() and active[:, 1:].all()
    free = plan.meta["mode_names"].index("free")
    assert np.array_equal(plan.mode == free, ~active)
    (g,) = r.gaits
    assert (g["contact"], g["finger"], g["release_step"], g["touchdown_step"], g["reason"]) == (0, "index", 20, 40,
                                                                                                "schedule")
    # it touches down on another material point of the turned sphere
    assert np.linalg.norm(np.subtract(g["touchdown_u_object"], g["release_u_object"])) > 1e-2


def test_the_laws_hold_with_the_held_contacts_only(released):
    """Recomputed from the saved file: equilibrium of the held contacts' forces against gravity and inertia,
    no force on the released finger, the friction cone, the gap law on the contacts only."""
    _, plan, _ = released
    fres, mres = laws.balance_residual(plan)
    assert fres.max() < 1e-8 and mres.max() < 1e-8
    assert laws.released_force(plan) == 0.0
    Fn, Ft, _ = laws.force_parts(plan)
    held = laws.active_flags(plan)
    assert np.all(laws.cone_excess(Ft, Fn, plan.meta["mu"])[held] <= 1e-9)
    assert np.all(Fn[held] >= 0.2 - 1e-9)  # limits.force_min of the example, on every held contact
    model = laws.urdf_model(plan)
    gaps = laws.recomputed_gap(plan, model)
    contacts = laws.contact_states(plan)
    assert np.abs(gaps[contacts]).max() < 1e-6
    assert np.abs(plan.gap[contacts]).max() < 1e-6


def test_the_moving_fingertip_never_enters_the_object(released):
    """Its distance from the object's surface by Pinocchio's forward kinematics (tip sphere against the
    sphere), at every state while it is away: positive, and the saved clearance."""
    _, plan, _ = released
    model = laws.urdf_model(plan)
    clear = laws.clearance(plan, model)
    assert clear.size == 19 and clear.min() > 0
    free = ~laws.contact_states(plan)
    assert np.allclose(plan.gap[free], clear, atol=1e-9)
    assert clear.max() > 0.004  # it did lift off (5 mm along the normal)


def test_the_released_finger_follows_its_path_and_the_limits_hold(released):
    r, plan, p = released
    J = finger_joints(p.hand, 0)
    _, transfer = scripted()
    path = transfer(p.hand, p.obj, p.motion, 0, plan.q[20], 0.1, 0.2, None)
    for s in range(20, 41):
        assert np.allclose(plan.q[s, J], path.q(s * 0.005), atol=1e-12)
    lim = r.meta["scenario"]["limits"]
    ex = laws.limit_excess(plan, p.hand.lower, p.hand.upper, lim["velocity"], lim["acceleration"])
    assert ex["position"] <= 1e-12 and ex["velocity"] <= 1e-9 and ex["acceleration"] <= 1e-9


def test_the_result_file_reads_with_active_and_without(released, tmp_path):
    r, plan, _ = released
    back = read_result(r.path)
    assert back.active.dtype == bool and np.array_equal(back.active, laws.active_flags(plan))
    assert back.gaits == r.gaits
    assert back.summary_dict()["min_normal_force"] >= 0.2 - 1e-9  # over the held contacts
    # an old file: no 'active', no 'free' mode
    arrays = {k: v for k, v in plan.arrays.items() if k != "active"}
    no_gait = {k: v[:20] if v.shape[:1] == (60,) else v[:21] if v.shape[:1] == (61,) else v for k, v in arrays.items()}
    meta = dict(plan.meta, mode_names=["roll", "slide", "pure-roll"])
    meta.pop("gait", None)
    import json

    old = tmp_path / "old.npz"
    np.savez(old, **no_gait, meta=np.array(json.dumps(meta)))
    r_old = read_result(old)
    assert r_old.active.shape == (20, 4) and r_old.active.all() and r_old.gaits == []
    assert r_old.state_active.all()


def test_a_file_whose_flags_disagree_with_its_modes_is_refused(released, tmp_path):
    from handplan.results import ResultFormatError

    r, plan, _ = released
    import json

    arrays = dict(plan.arrays)
    arrays["active"] = np.ones_like(arrays["active"])
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays, meta=np.array(json.dumps(plan.meta)))
    with pytest.raises(ResultFormatError, match="'free'"):
        read_result(bad)


def test_no_gait_plans_are_those_without_gaiting():
    """Gaiting allowed (the look-ahead on, releasing on a failing step only) but never needed: the plan is
    the one without it, bit for bit."""
    a = _planner(30, None).run()
    b = _planner(30, GaitSettings(mode="auto", horizon=0.0)).run()
    assert laws.differing_arrays(a, b) == []
    assert b.gaits == [] and b.active.all()


def test_a_release_that_drops_the_object_is_a_schedule_error():
    """Without the thumb the three fingers on the ball's far side cannot hold it: refused at the release's
    first step, naming the step and the finger."""
    place, transfer = scripted()
    p = _planner(40, GaitSettings(schedule=(GaitRequest(time=0.05, contact=3, duration=0.1),)), place, transfer)
    r = p.run(on_stop="return")
    s = r.stopped
    assert s["reason"] == "gait-schedule" and s["step"] == 10 and s["finger"] == "thumb"
    assert s["message"].startswith("step 10 (t = 0.05 s): contact 3 (thumb): the hand-given release of thumb")
    assert r.n_steps == 10


def test_the_cli_refuses_a_dropping_schedule_with_exit_2(tmp_path, monkeypatch, capsys):
    from handplan.cli import main

    place, transfer = scripted()
    monkeypatch.setattr(runner_module, "default_place", place)
    monkeypatch.setattr(runner_module, "default_transfer", transfer)
    text = open(ALLEGRO, encoding="utf-8").read()
    text += '\n[[gait.schedule]]\ntime = 0.05\nfinger = "thumb"\nduration = 0.1\n'
    scen = tmp_path / "drop.toml"
    scen.write_text(text, encoding="utf-8")
    code = main(["run", str(scen), "--steps", "30", "-o", str(tmp_path / "drop.npz"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "step 10" in err and "thumb" in err and "gait.schedule[0]" in err


def test_a_finger_whose_joints_move_another_contact_cannot_be_released():
    from handplan.gait.errors import GaitError
    from handplan.model.catalogue import load_hand
    from handplan.model.hand import HandModel, sphere_fingertip

    hand = load_hand("allegro_right")
    tips = [hand.fingertips[0], sphere_fingertip("link_2.0", 0.01, name="index middle phalanx")]
    shared = HandModel(hand.urdf_path, tips, hand.package_dirs)
    assert finger_joints(shared, 1).tolist() == [0, 1, 2]
    with pytest.raises(GaitError, match="joint_0.0 also moves contact 0"):
        check_independent(shared, 1)
    assert len(check_independent(hand, 0)) == 4  # the Allegro hand's fingers are independent chains


@pytest.mark.slow
def test_the_look_ahead_releases_the_index_before_the_limit_that_stops_the_example(tmp_path):
    """The Allegro example with its motion repeated stops at step 157 (joint_0.0 at its lower limit). With
    the look-ahead on (handplan's placement and transfer) the index finger is released before that step,
    placed again, and the plan goes on past it; the laws hold on the saved file."""
    s = Scenario.load(ALLEGRO).with_overrides({"motion.repeat": True, "planner.steps": 220, "gait.mode": "auto",
                                               "gait.duration": 0.3})
    path = tmp_path / "ahead.npz"
    r = s.build_planner().run(out=path, on_stop="return")
    assert r.n_steps > 157, r.stopped
    index = [g for g in r.gaits if g["contact"] == 0]
    assert index and index[0]["release_step"] < 157 and index[0]["touchdown_step"] is not None
    assert index[0]["reason"] in ("joint-limit", "rim")
    plan = laws.Plan(path)
    fres, mres = laws.balance_residual(plan)
    assert fres.max() < 1e-8 and mres.max() < 1e-8
    assert laws.released_force(plan) == 0.0
    model = laws.urdf_model(plan)
    assert np.abs(laws.recomputed_gap(plan, model)[laws.contact_states(plan)]).max() < 1e-6
    assert laws.clearance(plan, model).min() > 0
    lim = r.meta["scenario"]["limits"]
    hand = s.build_planner().hand
    ex = laws.limit_excess(plan, hand.lower, hand.upper, lim["velocity"], lim["acceleration"])
    assert ex["position"] <= 1e-9 and ex["velocity"] <= 1e-9 and ex["acceleration"] <= 1e-9


@pytest.mark.slow
def test_the_full_turn_keeps_the_laws(tmp_path):
    """examples/allegro_sphere_turn.toml (2 pi about palm z, the look-ahead on) planned to the end: every
    one of its 1277 steps, the thumb released too; the laws from the saved file, and at least 2 mm between
    a moving fingertip and the ball over the middle 40 % of every transfer (forward kinematics done here)."""
    s = Scenario.load("examples/allegro_sphere_turn.toml")
    path = tmp_path / "turn.npz"
    r = s.build_planner().run(out=path, on_stop="return")
    assert r.stopped is None and r.n_steps == 1277, r.stopped
    assert any(g["finger"] == "thumb" and g["touchdown_step"] is not None for g in r.gaits)
    plan = laws.Plan(path)
    fres, mres = laws.balance_residual(plan)
    assert fres.max() < 1e-8 and mres.max() < 1e-8
    assert laws.released_force(plan) == 0.0
    Fn, Ft, _ = laws.force_parts(plan)
    active = laws.active_flags(plan)
    assert laws.cone_excess(Ft, Fn, s.build_planner().settings.mu)[active].max() <= 1e-12
    model = laws.urdf_model(plan)
    assert np.abs(laws.recomputed_gap(plan, model)[laws.contact_states(plan)]).max() < 1e-6
    assert laws.clearance(plan, model).min() > 0
    for g in r.gaits:
        if g["touchdown_step"] is None:
            continue
        s0, s1 = g["release_step"], g["touchdown_step"]
        rows = list(range(s0 + int(math.ceil(0.3 * (s1 - s0))), s0 + int(0.7 * (s1 - s0)) + 1))
        assert laws.recomputed_gap(plan, model, rows)[rows, g["contact"]].min() >= 0.002 - 1e-8, g
    lim = r.meta["scenario"]["limits"]
    hand = s.build_planner().hand
    ex = laws.limit_excess(plan, hand.lower, hand.upper, lim["velocity"], lim["acceleration"])
    assert ex["position"] <= 1e-9 and ex["velocity"] <= 1e-9 and ex["acceleration"] <= 1e-9
