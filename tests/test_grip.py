"""The grip margin (``limits.grip_margin``, :class:`handplan.step.limits.GripMarginLimit`) and the grip figures
saved with each step (``cone_margin``, ``min_normal_force``, ``min_cone_margin``; :mod:`handplan.results.stability`).

Plans are checked from the saved file with NumPy alone (``tests/laws.py``): each force is rotated into its contact frame
(the object's Gauss frame: ``x = c_u1/|c_u1|`` of the cylinder's chart, which is ``a x n`` with ``a`` the
body's axis, ``y = a``; ``docs/method.md``), and compared with the facets of a pyramid built here from
``meta.mu`` and ``meta.facets``.
"""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest
from laws import Plan, cone_margin, normal_force, pyramid_normals, quat_matrix

import handplan
from handplan.cli import main
from handplan.exceptions import ParameterError, ScenarioError
from handplan.results import ResultFormatError, read_result
from handplan.scenario import load_scenario
from handplan.step.limits import GripMarginLimit
from handplan.step.state import StepState

MARGIN = 0.1
MIN_FORCE = {"planner.objective": "min-force", "planner.modes": "rolling"}  # the whole task: 200 steps
NEW_ARRAYS = ("cone_margin", "min_normal_force", "min_cone_margin")


def local_forces(arrays: dict) -> np.ndarray:
    """Each step's forces (N, k, 3) in the cylinder's contact frames (Fx, Fy, Fn), from the palm frame."""
    f = arrays["contact_force"]
    n = arrays["object_normal"][:-1]
    axis = quat_matrix(arrays["object_pose"][:-1, 3:])[:, :, 0]  # R e_x
    a = np.broadcast_to(axis[:, None, :], n.shape)
    ex = np.cross(a, n)
    return np.stack((np.einsum("ikj,ikj->ik", f, ex), np.einsum("ikj,ikj->ik", f, a),
                     -np.einsum("ikj,ikj->ik", f, n)), axis=2)


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    """The paper's task, min-force, rolling: plain, with a 0.5 N floor, with a grip margin."""
    d = tmp_path_factory.mktemp("grip")
    out = {}
    cases = (("plain", {}), ("floor", {"limits.force_min": 0.5}), ("margin", {"limits.grip_margin": MARGIN}))
    for name, extra in cases:
        out[name] = handplan.plan(overrides={**MIN_FORCE, **extra}, out=d / f"{name}.npz")
        assert out[name].stopped is None
    return out


# ----------------------------------------------------------------------------------------------------
def _state(k: int = 2, n: int = 3, mu: float = 0.7) -> StepState:
    z3 = np.zeros((k, 3))
    return StepState(0, 0.0, 0.01, np.zeros(n), np.zeros(n), z3, np.zeros((k, 3, n)), z3, np.zeros((k, 3, n)),
                     np.tile(np.eye(3), (k, 1, 1)), z3, np.zeros(k), np.zeros((k, 6, 3)), np.zeros(6), mu)


@pytest.mark.parametrize("facets", [3, 8, 13])
def test_the_rows_are_the_pyramid_facets_moved_in_by_the_margin(facets):
    st = _state()
    C, l, u = GripMarginLimit(0.25, facets).constraint(st)
    assert C.shape == (st.k * facets, st.ny)
    assert np.all(l == 0.25) and np.all(u >= 1e19)
    want = pyramid_normals(st.mu, facets)
    th = 2 * math.pi * np.arange(facets) / facets
    edges = np.stack((st.mu * np.cos(th), st.mu * np.sin(th), np.ones(facets)), axis=1)
    for i in range(st.k):
        block = C[i * facets:(i + 1) * facets]
        f = st.force_slice.start + 3 * i
        assert not np.any(np.delete(block, np.s_[f:f + 3], axis=1))  # only contact i's force
        rows = block[:, f:f + 3]
        np.testing.assert_allclose(np.linalg.norm(rows, axis=1), 1.0, atol=1e-14)
        # the same set of planes: each row is one facet's inward normal (order free)
        for r in rows:
            assert np.min(np.linalg.norm(want - r, axis=1)) < 1e-13
            on = np.abs(edges @ r) < 1e-13  # the plane holds two neighbouring edges, the others inside
            assert on.sum() == 2 and np.all(edges[~on] @ r > 0)
    # a force on the axis is inside by Fn sin(beta); the rows say the same
    fn = 3.0
    F = np.zeros(st.ny)
    F[st.normal_force_index(0)] = fn
    c = st.mu * math.cos(math.pi / facets)
    np.testing.assert_allclose((C @ F)[:facets], fn * c / math.sqrt(1 + c * c), rtol=1e-13)


def test_zero_margin_adds_no_rows_and_no_friction_is_an_error():
    assert GripMarginLimit(0.0).constraint(_state()) is None
    with pytest.raises(ParameterError) as e:
        GripMarginLimit(0.1).constraint(_state(mu=0.0))
    assert (e.value.owner, e.value.parameter) == ("GripMarginLimit", "margin")
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(ParameterError) as e:
            GripMarginLimit(bad)
        assert (e.value.owner, e.value.parameter) == ("GripMarginLimit", "margin")


# ----------------------------------------------------------------------------------------------------
def test_every_force_of_the_saved_plan_is_the_margin_inside_each_facet(plans):
    saved = Plan(plans["margin"].path)
    arrays, meta = saved.arrays, saved.meta
    assert meta["scenario"]["limits"]["grip_margin"] == MARGIN
    F = local_forces(arrays)
    normals = pyramid_normals(meta["mu"], meta["facets"])
    inside = np.einsum("jc,ikc->ikj", normals, F)  # (N, k, facets): distance from each facet's plane [N]
    assert inside.min() >= MARGIN - 1e-8, inside.min()
    assert np.all(arrays["mode"] == meta["mode_names"].index("roll"))
    # the active margin is met, not exceeded everywhere (min-force presses no more than it must)
    assert inside.min() <= MARGIN + 1e-6
    # the frame is the object's Gauss frame: x = c_u1/|c_u1| of the chart c = (xi, -R sin eta, R cos eta) at the
    # saved u_object, rotated into the palm frame; the rotation keeps the forces' size
    eta = arrays["u_object"][:-1, :, 0]
    x_body = np.stack((np.zeros_like(eta), -np.cos(eta), -np.sin(eta)), axis=2)
    R = quat_matrix(arrays["object_pose"][:-1, 3:])
    x_palm = np.einsum("iab,ikb->ika", R, x_body)
    axis = R[:, :, 0][:, None, :]
    np.testing.assert_allclose(x_palm, np.cross(axis, arrays["object_normal"][:-1]), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(F, axis=2), np.linalg.norm(arrays["contact_force"], axis=2), rtol=1e-12)
    fn = F[..., 2]
    # the saved figures agree with the forces: cone margin (mu Fn - |Ft|)/sqrt(1 + mu^2) >= the facets' margin
    mu = meta["mu"]
    cone = cone_margin(F[..., :2], fn, mu)
    np.testing.assert_allclose(arrays["cone_margin"], cone, atol=1e-12)
    np.testing.assert_allclose(arrays["min_cone_margin"], cone.min(axis=1), atol=1e-12)
    np.testing.assert_allclose(arrays["min_normal_force"], fn.min(axis=1), atol=1e-12)
    assert np.all(cone >= inside.min(axis=2) - 1e-12)


def test_a_floor_or_a_margin_grips_the_top_fingers_harder_than_min_force(plans):
    top = {}
    for name, r in plans.items():
        fn = normal_force(Plan(r.path))
        top[name] = fn[:, :2].min()  # fingers I and II
    assert top["plain"] < 0.05  # the min-force plan barely touches with the top fingers (issue 15)
    assert top["floor"] >= 0.5 - 1e-9
    c = 0.5 * math.cos(math.pi / 8)
    assert top["margin"] >= MARGIN * math.sqrt(1 + c * c) / c - 1e-8  # the margin over sin(beta): 0.238 N
    assert top["floor"] > 10 * top["plain"] and top["margin"] > 10 * top["plain"]
    for name in plans:  # the weakest contact is a top finger in each plan
        assert plans[name].summary_dict()["min_normal_force"] == pytest.approx(top[name], abs=1e-12)
    s = plans["margin"].summary()
    assert "grip: smallest normal force" in s and "friction cone's edge" in s
    assert plans["margin"].summary_dict()["min_cone_margin"] >= MARGIN - 1e-8


def test_general_modes_with_a_margin_plan_rolling_and_the_joint_qp_agrees():
    """Sliding (on the cone's edge) and unloaded contacts cannot keep a margin: the general selection plans
    rolling; the joint QP (another solver) finds the same step as the split core."""
    over = {**MIN_FORCE, "planner.modes": "general", "limits.grip_margin": MARGIN,
            "planner.steps": 4}
    split = handplan.plan(overrides=over)
    assert np.all(split.mode == 0) and split.stopped is None
    assert split.min_cone_margin.min() >= MARGIN - 1e-8
    joint = handplan.plan(overrides={**over, "planner.solver": "daqp"})  # general too: it rejects the slides
    assert np.all(joint.mode == 0) and joint.stopped is None
    np.testing.assert_allclose(joint.contact_force, split.contact_force, atol=1e-6)
    np.testing.assert_allclose(joint.qdot, split.qdot, atol=1e-6)


# ----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("value, words", [
    (-0.1, "must be in [0, 100000] N"), ("'a lot'", "must be a finite number"), ("inf", "must be a finite number"),
    (9.0, "more than limits.force_max"),
])
def test_bad_grip_margins_are_rejected_naming_the_field(value, words, tmp_path, capsys):
    code = main(["run", "--steps", "1", "-q", "-o", str(tmp_path / "o.npz"), "--set", f"limits.grip_margin={value}"])
    err = capsys.readouterr().err
    assert code == 2 and "limits.grip_margin" in err and words in err, err
    assert len(err.strip().splitlines()) == 1, err


def test_a_margin_without_friction_is_rejected_naming_the_field():
    with pytest.raises(ScenarioError) as e:
        load_scenario(overrides={"contact.mu": 0.0, "limits.grip_margin": 0.05})
    assert e.value.field == "limits.grip_margin" and "friction" in str(e.value)
    resolved, _ = load_scenario(overrides={"contact.mu": 0.0})
    assert resolved["limits"]["grip_margin"] == 0.0


def test_the_typed_scenario_has_the_field():
    s = handplan.Scenario.load()
    assert s.limits.grip_margin == 0.0
    s.limits.grip_margin = 0.2
    assert "grip_margin = 0.2" in s.to_toml()


# ----------------------------------------------------------------------------------------------------
def _without(src, dst, drop=(), replace=None) -> None:
    """Copy a plan's .npz without some members (a file written before they were saved), or with one replaced."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            name = info.filename[:-4]
            if name in drop:
                continue
            data = zin.read(info)
            if replace and name in replace:
                import io

                buf = io.BytesIO()
                np.save(buf, replace[name])
                data = buf.getvalue()
            zout.writestr(info, data)


def test_a_plan_saved_before_the_grip_figures_reads_and_gets_them_recomputed(plans, tmp_path):
    src = plans["plain"].path
    old = tmp_path / "old.npz"
    _without(src, old, drop=NEW_ARRAYS)
    r = read_result(old)
    assert not any(k in r.arrays for k in NEW_ARRAYS)
    new = read_result(src)
    for key in NEW_ARRAYS:
        np.testing.assert_allclose(getattr(r, key), getattr(new, key), atol=1e-12)
    assert "grip: smallest normal force" in r.summary()
    from handplan import plots

    assert list(plots.figures(r, kinds=["grip"])) == ["grip"]


def test_a_damaged_grip_array_is_refused_naming_it(plans, tmp_path):
    src = plans["plain"].path
    arrays = Plan(src).arrays
    bad = tmp_path / "bad.npz"
    _without(src, bad, replace={"cone_margin": arrays["cone_margin"][:, :2]})
    with pytest.raises(ResultFormatError, match="cone_margin"):
        read_result(bad)
    nan = arrays["min_normal_force"].copy()
    nan[3] = np.nan
    _without(src, bad, replace={"min_normal_force": nan})
    with pytest.raises(ResultFormatError, match="min_normal_force"):
        read_result(bad)


def test_replayed_in_mujoco_the_margin_plan_holds_and_the_min_force_plan_drops(plans):
    """``handplan simulate`` (feedforward): the grip margin gives a plan the engine confirms (issue 15's
    targets: at most 2 mm and 3 degrees), the plain min-force plan (top fingers on the cone's edge at ~0 N)
    is dropped."""
    held = handplan.simulate(plans["margin"].path).summary_dict()
    assert not held["dropped"]
    assert held["position_error_max_m"] <= 2e-3 and held["orientation_error_max_deg"] <= 3.0
    assert handplan.simulate(plans["plain"].path).summary_dict()["dropped"]
