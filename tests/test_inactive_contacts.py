"""Readers of a plan with a released contact (finger gaiting, issue 17): the figures, the viewer, the sweep
table and the MuJoCo replay's measures skip or mask the steps a contact is not held.

The gait-like plan is a real plan (the paper's task, 30 steps) with contact 1 released over steps 10-19 as
``docs/result-format.md`` writes it: ``active`` false, zero force, slip and spin, mode ``free``, and the
state rows in between moved off the object (a positive gap). What is checked is recomputed here from those
arrays, not taken from the code under test.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import handplan
from handplan.results import Result

STEPS = 30
C = 1  # the released contact
OFF = slice(10, 20)  # its released steps
LIFT = 0.004  # how far its fingertip is off the object between release and touchdown [m]


@pytest.fixture(scope="module")
def plain() -> Result:
    return handplan.plan(None, steps=STEPS)


def gait_like(r: Result) -> Result:
    """``r`` with contact ``C`` released over steps ``OFF`` (the format of docs/result-format.md)."""
    a = {k: np.array(v, copy=True) for k, v in r.arrays.items()}
    meta = json_copy(r.meta)
    names = list(meta["mode_names"])
    if "free" not in names:
        names.append("free")
        meta["mode_names"] = names
    N, k = r.n_steps, r.n_contacts
    active = np.ones((N, k), dtype=bool)
    active[OFF, C] = False
    a["active"] = active
    a["contact_force"][OFF, C] = 0.0
    a["slip_velocity"][OFF, C] = 0.0
    a["spin"][OFF, C] = 0.0
    a["mode"][OFF, C] = names.index("free")
    # states strictly between release (t[10]) and touchdown (t[20]): the fingertip off the object
    a["gap"][11:20, C] = LIFT
    a["contact_point"][11:20, C] += LIFT * a["object_normal"][11:20, C]
    # the step's smallest normal force and cone margin over the held contacts (the planner's)
    Fn = -np.einsum("skj,skj->sk", a["contact_force"], a["object_normal"][:-1])
    if "cone_margin" in a:
        a["cone_margin"][OFF, C] = 0.0
        a["min_cone_margin"] = np.where(active, a["cone_margin"], np.inf).min(axis=1)
    if "min_normal_force" in a:
        a["min_normal_force"] = np.where(active, Fn, np.inf).min(axis=1)
    meta["gait"] = [{"contact": C, "finger": r.finger_names[C], "release_step": 10, "touchdown_step": 20,
                     "u_object": [0.0, 0.0], "u_finger": [0.0, 0.0], "reason": "schedule", "clearance": LIFT}]
    return dataclasses.replace(r, arrays=a, meta=meta)


def json_copy(meta: dict) -> dict:
    import json

    return json.loads(json.dumps(meta))


@pytest.fixture(scope="module")
def gait(plain) -> Result:
    return gait_like(plain)


def step_held(g: Result) -> np.ndarray:
    held = np.ones((g.n_steps, g.n_contacts), dtype=bool)
    held[OFF, C] = False
    return held


# ----------------------------------------------------------------------------------------------------
# the figures
def line_rows(line) -> np.ndarray:
    return np.asarray(line.get_ydata(), dtype=float)


def step_lines(fig, n_rows: int) -> list:
    """The lines of a figure holding one value per state time (step data drawn as a staircase)."""
    return [ln for ax in fig.axes for ln in ax.get_lines() if len(ln.get_ydata()) == n_rows]


def test_the_forces_of_a_released_contact_are_gaps_not_zeros(gait):
    from handplan.plots import fig_contact_forces

    N = gait.n_steps
    fig = fig_contact_forces(gait, C)
    lines = step_lines(fig, N + 1)
    assert len(lines) == 3  # Fx, Fy, Fz
    for c, ln in enumerate(lines):
        y = line_rows(ln)
        assert np.all(np.isnan(y[OFF])), c
        held = np.r_[0:10, 20:N]
        np.testing.assert_array_equal(y[held], gait.contact_force[held, C, c])
    # a held finger's figure has no gap
    other = step_lines(fig_contact_forces(gait, 0), N + 1)
    assert not any(np.isnan(line_rows(ln)).any() for ln in other)
    # the released span is shaded from release to touchdown
    spans = [p for p in fig.axes[0].patches if p.get_label().startswith("released")]
    assert len(spans) == 1
    x = np.asarray(spans[0].get_path().transformed(spans[0].get_patch_transform()).vertices)[:, 0]
    assert min(x) == pytest.approx(gait.t[10]) and max(x) == pytest.approx(gait.t[20])


def test_every_contact_figure_masks_the_released_samples(gait):
    from handplan.plots import fig_friction_ratio, fig_gap_drift, fig_grip, fig_slip

    N = gait.n_steps
    for fig_fn in (fig_slip, fig_friction_ratio, fig_grip):
        fig = fig_fn(gait)
        for ax in fig.axes:
            mine = [ln for ln in ax.get_lines() if ln.get_label() == gait.finger_names[C]]
            assert mine, (fig_fn.__name__, ax.get_ylabel())
            for ln in mine:
                y = line_rows(ln)
                assert len(y) == N + 1 and np.all(np.isnan(y[OFF])), (fig_fn.__name__, ax.get_ylabel())
                assert np.isfinite(y[:10]).all() or fig_fn is fig_friction_ratio
    # the gap: the states strictly inside the released span (a clearance there) are gaps
    fig = fig_gap_drift(gait)
    gap = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == gait.finger_names[C]][0]
    y = line_rows(gap)
    assert np.all(np.isnan(y[11:20])) and np.isfinite(y[[10, 20]]).all()
    np.testing.assert_array_equal(y[:11], gait.gap[:11, C])
    # the grip's numbers drawn are the file's normal force where held
    fig = fig_grip(gait)
    Fn = -np.einsum("sj,sj->s", gait.contact_force[:, C], gait.object_normal[:-1, C])
    y = line_rows([ln for ln in fig.axes[0].get_lines() if ln.get_label() == gait.finger_names[C]][0])
    np.testing.assert_allclose(y[:10], Fn[:10], rtol=0, atol=1e-12)


def test_the_contact_paths_have_a_gap_from_release_to_touchdown(gait):
    from handplan.plots import fig_contact_paths

    fig = fig_contact_paths(gait)
    top, bottom = fig.axes[C], fig.axes[gait.n_contacts + C]
    path = [ln for ln in top.get_lines() if len(ln.get_xdata()) == gait.n_steps + 1][0]
    x = np.asarray(path.get_xdata(), dtype=float)
    assert np.all(np.isnan(x[11:20])) and np.isfinite(x[:11]).all() and np.isfinite(x[20:]).all()
    markers = {ln.get_marker() for ln in top.get_lines()} | {ln.get_marker() for ln in bottom.get_lines()}
    assert {"^", "v"} <= markers  # release and touchdown


def test_the_modes_timeline_shows_free_and_lists_only_the_modes_used(gait, plain):
    from handplan.plots import fig_contact_modes
    from handplan.plots.common import active_sliding_share

    fig = fig_contact_modes(gait)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    used = {gait.mode_names[m] for m in np.unique(gait.mode)}
    assert "free" in labels and set(labels) == used
    plain_labels = [t.get_text() for t in fig_contact_modes(plain).axes[0].get_legend().get_texts()]
    assert "free" not in plain_labels
    # the sliding share in the title: of the held contact-steps, recomputed here
    slide = gait.mode == gait.mode_names.index("slide")
    held = step_held(gait)
    share = slide[held].sum() / held.sum()
    assert active_sliding_share(gait) == pytest.approx(share, abs=1e-15)
    assert f"{100 * share:.1f} % of held contact-steps" in fig._suptitle.get_text()


def test_a_plan_without_released_contacts_draws_as_before(plain):
    from handplan.plots import contact_active, figures, gait_count
    from handplan.results import sliding_share

    assert contact_active(plain).all() and gait_count(plain) == 0
    from handplan.plots.common import active_sliding_share

    assert active_sliding_share(plain) == sliding_share(plain)
    for stem, fig in figures(plain).items():
        for ax in fig.axes:
            for ln in ax.get_lines():
                y = np.asarray(ln.get_ydata(), dtype=float)
                if len(y) == plain.n_steps + 1 and "friction" not in stem:
                    assert np.isfinite(y).all(), stem
            assert not [ln for ln in ax.get_lines() if ln.get_label() in ("release", "touchdown")], stem


def test_the_comparison_figures_mask_and_share_over_held_steps(gait, plain):
    from handplan.plots import fig_compare_force_norm, fig_compare_sliding

    fig = fig_compare_force_norm([plain, gait], ["plain", "gait"])
    y = line_rows([ln for ln in fig.axes[C].get_lines() if ln.get_label() == "gait"][0])
    assert np.all(np.isnan(y[OFF]))
    fig = fig_compare_sliding([plain, gait], ["plain", "gait"])
    heights = [b.get_height() for b in fig.axes[0].containers[C]]
    slide = gait.mode[:, C] == gait.mode_names.index("slide")
    held = step_held(gait)[:, C]
    assert heights[1] == pytest.approx(100 * slide[held].mean())


# ----------------------------------------------------------------------------------------------------
# the viewer
def test_the_viewer_draws_no_marker_cone_or_force_on_a_released_contact(gait):
    from handplan.viewer import recording_visualizer, result_state, scene_for_result

    scene = scene_for_result(recording_visualizer(), gait)
    assert "free" in scene.mode_names
    for i in range(gait.n_steps + 1):
        st = result_state(scene, gait, i)
        step = min(i, gait.n_steps - 1)
        released = not step_held(gait)[step, C]
        assert st[f"contacts/c{C}"].visible is (not released), i
        assert st[f"forces/c{C}"].visible is (not released and bool(np.linalg.norm(gait.contact_force[step, C]) > 0))
        assert st[f"slips/c{C}"].visible is False or not released
        assert st["contacts/c0"].visible is True and st["contacts/c2"].visible is True
        assert st[f"contacts/c{C}/free"].visible is False  # the free mode's group is empty and hidden
    # the released fingertip moves with q as usual: its links' placements are the plan's forward kinematics
    a, b = result_state(scene, gait, 12), result_state(scene, gait, 18)
    moved = [p for p in scene.link_paths if not np.allclose(a[p].position, b[p].position)]
    assert moved


def test_the_viewer_legend_lists_free_only_when_a_contact_is_released(gait, plain):
    from handplan.viewer import _legend, recording_visualizer, scene_for_result

    for r, want in ((gait, True), (plain, False)):
        scene = scene_for_result(recording_visualizer(), r)
        assert ("</span>free" in _legend(r, scene, "t")) is want


def test_the_paths_have_a_gap_where_a_contact_is_released(gait, plain):
    import umsgpack

    from handplan.viewer import recording_visualizer, scene_for_result

    def path_objects(r):
        vis = recording_visualizer()
        scene_for_result(vis, r)
        return {c["path"]: c["object"] for c in map(umsgpack.unpackb, vis.window.commands())
                if c["type"] == "set_object" and "/paths/c" in c["path"]}

    gapped, whole = path_objects(gait), path_objects(plain)
    kind = {p: o["object"]["type"] for p, o in gapped.items()}
    assert kind["/meshcat/handplan/paths/c1"] == "LineSegments"
    assert kind["/meshcat/handplan/paths/c0"] == "Line"
    assert {o["object"]["type"] for o in whole.values()} == {"Line"}


# ----------------------------------------------------------------------------------------------------
# the sweep table
def test_the_sweep_rows_numbers_are_over_the_held_contacts(gait, plain):
    from handplan.sweep.case import METRIC_COLUMNS, _metrics

    assert {"gaits", "min_normal_force", "min_cone_margin"} <= set(METRIC_COLUMNS)
    row = _metrics(gait)
    held = step_held(gait)
    slide = gait.mode == gait.mode_names.index("slide")
    Fn = -np.einsum("skj,skj->sk", gait.contact_force, gait.object_normal[:-1])
    F = gait.contact_force
    n = gait.object_normal[:-1]
    Ft = np.linalg.norm(F + Fn[..., None] * n, axis=2)
    margin = (float(gait.meta["mu"]) * Fn - Ft) / np.sqrt(1 + float(gait.meta["mu"]) ** 2)  # distance to the edge
    touching = np.ones(gait.gap.shape, dtype=bool)
    touching[11:20, C] = False
    assert row["sliding_share"] == pytest.approx(slide[held].sum() / held.sum(), abs=1e-15)
    assert row["min_normal_force"] == pytest.approx(Fn[held].min(), abs=1e-12)
    assert row["min_cone_margin"] == pytest.approx(margin[held].min(), abs=1e-9)
    assert row["max_abs_gap"] == pytest.approx(np.abs(gait.gap[touching]).max(), abs=0)
    assert row["max_abs_gap"] < LIFT  # the released fingertip's clearance is not a gap
    assert row["gaits"] == 1
    # the force of the released contact is zero there, so the plan's min over all contacts would be 0
    assert Fn[OFF, C].max() == 0.0 and row["min_normal_force"] > 0.0
    base = _metrics(plain)
    assert base["gaits"] == 0
    assert base["max_abs_gap"] == float(np.max(np.abs(plain.gap)))
    from handplan.results import sliding_share

    assert base["sliding_share"] == sliding_share(plain)


# ----------------------------------------------------------------------------------------------------
# the MuJoCo replay's measures
def fake_replay(r: Result, released_touch: bool, drop_time: float = 0.02):
    """A replay record of ``r`` that follows the plan exactly (MuJoCo's normal forces are the plan's), so
    contact ``C``'s force is zero exactly where ``r`` releases it: what a lifted finger reads."""
    from handplan.simulation import SimSettings
    from handplan.simulation.metrics import Simulation

    hold = 4
    K = hold + r.n_steps + 1
    t = (np.arange(K) - hold) * r.dt
    step = np.clip(np.arange(K) - hold, 0, r.n_steps - 1)
    Fn = -np.einsum("skj,skj->sk", r.contact_force, r.object_normal[:-1])[step]
    Fn = np.maximum(Fn, 1e-3)  # every tip pushes a little (MuJoCo's contacts)...
    lifted = (step >= OFF.start) & (step < OFF.stop) & (np.arange(K) >= hold)
    Fn[lifted, C] = 0.5 if released_touch else 0.0  # ...but the one the plan lifts
    poses = np.concatenate((np.repeat(r.object_pose[:1], hold, axis=0), r.object_pose))
    zeros = np.zeros((K, r.n_contacts))
    return Simulation(result=r, settings=SimSettings(drop_time=drop_time, hold=hold * r.dt), t=t,
                      object_pose=poses, plan_pose=poses, normal_force=Fn, slip_speed=zeros, penetration=zeros,
                      q=np.repeat(r.q[:1], K, axis=0), fingertip_overlap=np.zeros(K)), lifted


def test_a_released_finger_off_the_object_is_not_a_drop(gait, plain):
    sim, lifted = fake_replay(gait, released_touch=False)
    assert lifted.sum() * gait.dt > sim.settings.drop_time  # long enough to count as a loss if it were held
    np.testing.assert_array_equal(sim.planned_active[:, C], ~lifted)
    assert sim.lost_contacts() == [] and not sim.dropped
    d = {c["finger"]: c for c in sim.contact_summary()}[gait.finger_names[C]]
    motion = sim.t >= -1e-12
    assert d["held_share"] == pytest.approx((motion & ~lifted).sum() / motion.sum())
    assert d["contact_share"] == 1.0  # touching whenever held
    assert d["touch_when_released_share"] == 0.0
    assert d["normal_force_error_max_N"] <= 1e-3 + 1e-12  # the released steps are not compared
    # the plan's smallest force on it: over its held steps only (0 N while released would hide the grip)
    Fn = -np.einsum("sj,sj->s", gait.contact_force[:, C], gait.object_normal[:-1, C])
    assert d["plan_normal_force_min_N"] == pytest.approx(np.delete(Fn, np.r_[OFF]).min(), abs=1e-12)
    assert "held" in sim.table() and "touch if released" in sim.table()
    # the same readings against a plan that holds the contact: a drop, of that finger, at the release
    sim_held, _ = fake_replay(plain, released_touch=False)
    assert sim_held.dropped and sim_held.drop["contact"] == C
    assert sim_held.drop["time"] == pytest.approx(gait.t[10])
    assert "touch if released" not in sim_held.table()  # the columns only for a plan with gaits
    # a released tip that still touches is reported, not hidden
    sim, _ = fake_replay(gait, released_touch=True)
    d = {c["finger"]: c for c in sim.contact_summary()}[gait.finger_names[C]]
    assert d["touch_when_released_share"] == 1.0 and not sim.dropped


def test_the_mujoco_replay_of_a_plan_with_a_released_finger(gait, tmp_path):
    pytest.importorskip("mujoco")
    from handplan.simulation import SimSettings, simulate
    from handplan.simulation.drive import feedforward_torques, plan_hand
    from handplan.simulation.model import build_model

    # the feedforward of the released finger's joints is its zero force's: J^T 0
    sm = build_model(gait.meta, SimSettings(), gait.path)
    hand = plan_hand(gait.meta, sm.urdf)
    tau = feedforward_torques(gait, hand)
    tau_without = feedforward_torques(dataclasses.replace(
        gait, arrays={**gait.arrays, "contact_force": np.where(step_held(gait)[..., None], gait.contact_force, 0.0)}),
        hand)
    np.testing.assert_array_equal(tau, tau_without)
    sim = simulate(gait)
    held = sim.planned_active
    assert not held[sim.hold_samples + 10: sim.hold_samples + 20, C].any() and held[:, [0, 2]].all()
    for loss in sim.lost_contacts():  # a loss is counted only where the plan holds the contact
        if loss["contact"] == C:
            k = int(np.argmin(np.abs(sim.t - loss["start"])))
            assert held[k, C]
    if sim.dropped and sim.drop.get("contact") == C:
        k = int(np.argmin(np.abs(sim.t - sim.drop["time"])))
        assert held[k, C]
    saved = np.load(sim.save(tmp_path / "sim.npz"))
    np.testing.assert_array_equal(saved["planned_active"], held)
