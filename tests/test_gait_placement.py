"""choose_placement (handplan.gait.placement): the new contact is reached, within the limits, repeatably.

Everything is checked against Pinocchio's forward kinematics done here (the tip frame's placement and the
fingertip's chart), not against the numbers the placement computed.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from handplan.exceptions import ParameterError, PlanningError
from handplan.gait.errors import PlacementError
from handplan.gait.placement import candidate_grid, choose_placement, friction_margin
from handplan.geometry.contact import find_contacts
from handplan.scenario import build_planner, load_scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def allegro():
    sc, _ = load_scenario(EXAMPLES / "allegro_sphere.toml")
    return build_planner(sc)


@pytest.fixture(scope="module")
def paper():
    from handplan.paper import paper_planner

    return paper_planner()


def held_contacts(planner, t, released):
    T = planner.motion.pose(t)
    cs = find_contacts(planner.hand, planner.q0, planner.obj, T.rotation, T.translation, tolerance=1e-3)
    return {i: c.contact.u_object for i, c in enumerate(cs) if i != released}


def fk_tip(hand, q, i):
    """The fingertip's chart frame (palm frame), from Pinocchio's forward kinematics done here."""
    model = hand.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    tip = hand.fingertips[i]
    return data.oMf[model.getFrameId(tip.link)] * pin.SE3(tip.rotation, tip.centre)


def check_touches(planner, T, placement):
    """The fingertip's surface point u_finger is at the object's point u_object, normals opposed."""
    hand, obj = planner.hand, planner.obj
    tip = hand.fingertips[placement.contact]
    M = fk_tip(hand, placement.q, placement.contact)
    go = obj.surface.at(placement.u_object)
    gf = tip.surface.at(placement.u_finger)
    p_obj = T.act(go.point)
    n_obj = T.rotation @ go.frame[:, 2]
    p_tip = M.act(gf.point)
    n_tip = M.rotation @ gf.frame[:, 2]
    assert np.linalg.norm(p_tip - p_obj) < 1e-7
    assert n_tip @ n_obj < -1 + 1e-9
    # and the geometric contact solve of the whole hand finds it with no gap
    cs = find_contacts(hand, placement.q, obj, T.rotation, T.translation, tolerance=1e-3)
    assert abs(cs[placement.contact].contact.gap) < 1e-7


@pytest.mark.parametrize("released", [0, 3])
def test_allegro_placement_reaches_its_contact_within_the_limits(allegro, released):
    T = allegro.motion.pose(0.2)
    held = held_contacts(allegro, 0.2, released)
    pl = choose_placement(allegro.hand, allegro.obj, T, allegro.q0, released, held, 0.8, np.array([-9.81, 0, 0]))
    check_touches(allegro, T, pl)
    hand = allegro.hand
    assert np.all(pl.q >= hand.lower) and np.all(pl.q <= hand.upper)
    # only the released finger's chain moved
    chain = set()
    model = hand.model
    jid = model.frames[model.getFrameId(hand.fingertips[released].link)].parentJoint
    for j in model.supports[jid]:
        if j:
            chain |= set(range(model.joints[j].idx_q, model.joints[j].idx_q + model.joints[j].nq))
    others = [j for j in range(hand.nq) if j not in chain]
    assert np.array_equal(pl.q[others], allegro.q0[others])
    # the margins are what they say
    idx = sorted(chain)
    m_q = min(np.min(pl.q[idx] - hand.lower[idx]), np.min(hand.upper[idx] - pl.q[idx]))
    assert pl.margins["joint_limit"] == pytest.approx(m_q, abs=1e-12)
    a, b = pl.u_finger
    assert pl.margins["rim"] == pytest.approx(min(b, math.pi - b, math.pi / 2 - abs(a)), abs=1e-12)
    assert pl.margins["rim"] > 0.1 and pl.margins["friction"] > 0 and pl.score > 0


def test_placement_is_deterministic(allegro):
    T = allegro.motion.pose(0.3)
    held = held_contacts(allegro, 0.3, 1)
    args = (allegro.hand, allegro.obj, T, allegro.q0, 1, held, 0.8, np.array([-9.81, 0, 0]))
    a, b = choose_placement(*args), choose_placement(*args)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.u_object, b.u_object) and a.score == b.score
    assert a.margins == b.margins


def test_given_candidates_are_used(allegro):
    T = allegro.motion.pose(0.0)
    held = held_contacts(allegro, 0.0, 0)
    cands = [np.array([-0.40, -2.6]), np.array([-0.35, -2.4])]
    pl = choose_placement(allegro.hand, allegro.obj, T, allegro.q0, 0, held, 0.8, np.array([-9.81, 0, 0]),
                          candidates=cands)
    assert any(np.array_equal(pl.u_object, c) for c in cands)
    check_touches(allegro, T, pl)
    assert pl.margins["candidates"] == 2


def test_unreachable_placement_names_the_contact(allegro):
    T = allegro.motion.pose(0.0)
    held = held_contacts(allegro, 0.0, 2)
    far = pin.SE3(T.rotation, T.translation + np.array([0.15, 0.0, 0.0]))  # out of the fingers' reach
    with pytest.raises(PlacementError) as info:
        choose_placement(allegro.hand, allegro.obj, far, allegro.q0, 2, held, 0.8, np.array([-9.81, 0, 0]))
    err = info.value
    assert isinstance(err, PlanningError)
    assert err.contact == 2 and err.finger == "ring" and err.reason == "unreachable"
    assert str(err).startswith("contact 2 (ring): ") and "candidates rejected" in str(err)
    with pytest.raises(PlacementError, match="no candidate contacts"):
        choose_placement(allegro.hand, allegro.obj, T, allegro.q0, 2, held, 0.8, np.zeros(3), candidates=[])


def test_paper_hand_placement_on_the_cylinder(paper):
    T = paper.motion.pose(0.0)
    held = held_contacts(paper, 0.0, 2)
    assert sorted(held) == [0, 1]
    pl = choose_placement(paper.hand, paper.obj, T, paper.q0, 2, held, 0.5, np.array([0.0, 0.0, -9.81]),
                          force_max=20.0, candidates=candidate_grid(paper.obj.surface, 5, 8))
    check_touches(paper, T, pl)
    assert np.all(pl.q >= paper.hand.lower) and np.all(pl.q <= paper.hand.upper)


def test_friction_margin_against_hand_computed_values():
    """Two opposite contacts on the x axis, gravity along x: the far contact pushes m g more, so the
    largest uniform edge force is (f_max - m g) / N; without gravity f_max / N."""
    mu, N, fmax, m = 0.5, 8, 10.0, 0.3
    # contact 0 at +x (outward normal +x), contact 1 at -x; Gauss frames: columns x, y, n
    L0 = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=float)
    L1 = np.array([[0, 0, -1], [-1, 0, 0], [0, 1, 0]], dtype=float)
    assert np.isclose(np.linalg.det(L0), 1) and np.isclose(np.linalg.det(L1), 1)
    pts = [np.array([0.05, 0, 0]), np.array([-0.05, 0, 0])]
    d0 = friction_margin(pts, [L0, L1], np.zeros(3), m, np.zeros(3), mu, N, fmax)
    assert d0 == pytest.approx(fmax / N, rel=1e-9)
    g = np.array([9.81, 0, 0])  # pulls the object towards +x: contact 0 (at +x, pushing -x) holds it
    d1 = friction_margin(pts, [L0, L1], np.zeros(3), m, g, mu, N, fmax)
    assert d1 == pytest.approx((fmax - m * 9.81) / N, rel=1e-7)
    # a weight pulling the object away from a single contact is held only by pulling: -m g / N
    d2 = friction_margin(pts[:1], [L0], np.zeros(3), m, -g, mu, N, fmax)
    assert d2 == pytest.approx(-m * 9.81 / N, rel=1e-7)


@pytest.fixture(scope="module")
def planned(allegro):
    """The example planned without gaiting (rolling, min-joint-velocity) for 60 steps."""
    return allegro.run(steps=60)


@pytest.mark.parametrize("contact", [0, 2, 3])
def test_rolling_ahead_predicts_the_planners_own_rolling(allegro, planned, contact):
    """roll_ahead from the plan's state at step 20 (after the ramp) over 0.2 s lands where the planner's
    own steps took the finger (its joints and the fingertip coordinates at step 60), to the Euler error."""
    from handplan.gait.kinematics import TipKinematics, roll_ahead

    dt = allegro.settings.dt
    q, uf = np.asarray(planned.arrays["q"]), np.asarray(planned.arrays["u_finger"])
    kin = TipKinematics(allegro.hand)
    idx = kin.indices(contact)
    roll = roll_ahead(kin, contact, allegro.obj, allegro.motion, 20 * dt, q[20], idx, allegro.hand.lower,
                      allegro.hand.upper, np.full(allegro.hand.nq, 7.0), 0.2, h=dt)
    assert roll.life == pytest.approx(0.2) and len(roll.times) == 41
    assert np.max(np.abs(roll.u_finger - uf[60, contact])) < 5e-3
    assert np.max(np.abs(uf[60, contact] - uf[20, contact])) > 5 * np.max(np.abs(roll.u_finger - uf[60, contact]))
    cp = np.asarray(planned.arrays["contact_point"])
    assert np.linalg.norm(roll.points[-1] - cp[60, contact]) < 5e-4


def test_a_placement_scored_along_the_motion(allegro):
    """Given the motion and the touchdown time, the margins along the roll are at most those at touchdown,
    the life is within the look, and the held contact predicted to fail first is named."""
    T = allegro.motion.pose(0.3)
    held = held_contacts(allegro, 0.3, 0)
    pl = choose_placement(allegro.hand, allegro.obj, T, allegro.q0, 0, held, 0.8, np.array([-9.81, 0, 0]),
                          object_motion=allegro.motion, touchdown_time=0.3, duration=0.3, look=0.6)
    check_touches(allegro, T, pl)
    m = pl.margins
    assert m["rolled_rim"] <= m["rim"] + 1e-12 and m["rolled_joint_limit"] <= m["joint_limit"] + 1e-12
    assert 0 < m["life"] <= 0.6 + 1e-12 and m["next_release"] in held
    assert 0.0 <= m["next_time"] <= 0.9 + 1e-9 and math.isfinite(m["next_friction"])
    with pytest.raises(ParameterError, match="touchdown_time"):
        choose_placement(allegro.hand, allegro.obj, T, allegro.q0, 0, held, 0.8, np.zeros(3),
                         object_motion=allegro.motion)
