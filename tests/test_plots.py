"""Figures (handplan.plots) and the paper reproduction (handplan.reproduce), from short plans.

The plans are short runs of the paper's task: 20 steps of min-force in general modes (its fingers I and
II start sliding at step 15, so every mode and the sliding friction ratio appear) and of pure rolling.
Files are checked as files: PNGs are decoded (PIL and matplotlib) and their size compared with the
module's figure size, SVGs parsed as XML; figures are checked for labelled axes with units, legends and
titles naming the case. ``reproduce`` runs end to end on a 10-step horizon.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from PIL import Image

from handplan import plots
from handplan.exceptions import HandplanError
from handplan.paper import paper_planner
from handplan.plots import PlotError
from handplan.reproduce import (
    CASES,
    REFERENCE_CASES,
    SWEEP_MU,
    claim_sliding_lowers,
    claim_unique,
    claim_weight,
    reproduce,
)
from handplan.results import Result, normal_force, read_result, sliding, sliding_share, sliding_share_per_contact

STEPS = 20
REPRO_STEPS = 10
PLAN_STEMS = (["object_velocity"] + [f"contact_force_finger_{f}" for f in ("I", "II", "III")]
              + [f"joint_velocity_finger_{f}" for f in ("I", "II", "III")]
              + ["contact_paths", "contact_modes", "slip", "friction_ratio", "gap_drift"])
COMPARISON_STEMS = [f"joint_velocity_finger_{f}" for f in ("I", "II", "III")] + [
    "contact_force_norm", "joint_velocity_cost", "sliding_share"]


# ----------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def plan_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("plans")
    general = paper_planner("min-force", "general").run(steps=STEPS, out=d / "min-force.npz")
    pure = paper_planner("min-force", "pure-rolling").run(steps=STEPS, out=d / "pure-rolling.npz")
    return general.path, pure.path


@pytest.fixture(scope="module")
def plans(plan_files):
    return [read_result(p) for p in plan_files]


@pytest.fixture(scope="module")
def figure_dir(plan_files, tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    written = plots.plot_results(plan_files, out)
    return out, written


def _png_ok(path: Path):
    with Image.open(path) as im:
        assert im.format == "PNG"
        assert im.size == plots.FIGURE_PIXELS
        im.verify()
    arr = mpimg.imread(path)
    assert arr.shape[:2] == (plots.FIGURE_PIXELS[1], plots.FIGURE_PIXELS[0])
    assert float(np.std(arr[..., :3])) > 0.01, f"{path.name} looks blank"


def _svg_ok(path: Path):
    root = ET.parse(path).getroot()
    assert root.tag.endswith("svg")
    assert root.get("width") and root.get("height")


# ----------------------------------------------------------------------------------------------------
def test_plan_folders_hold_every_figure_in_both_formats(figure_dir, plan_files):
    out, written = figure_dir
    assert all(p.exists() for p in written)
    for plan in plan_files:
        folder = out / plan.stem
        for stem in PLAN_STEMS:
            for fmt in ("png", "svg"):
                assert (folder / f"{stem}.{fmt}").is_file(), f"{folder.name}/{stem}.{fmt} missing"
    for stem in COMPARISON_STEMS:
        for fmt in ("png", "svg"):
            assert (out / "comparison" / f"{stem}.{fmt}").is_file()
    assert len(written) == 2 * (2 * len(PLAN_STEMS) + len(COMPARISON_STEMS))


def test_pngs_are_valid_images_of_the_figure_size(figure_dir):
    out, written = figure_dir
    pngs = [p for p in written if p.suffix == ".png"]
    assert pngs
    for p in pngs:
        _png_ok(p)


def test_svgs_parse_as_xml(figure_dir):
    out, written = figure_dir
    svgs = [p for p in written if p.suffix == ".svg"]
    assert svgs
    for p in svgs:
        _svg_ok(p)


def test_finger_colours_are_the_same_in_every_figure(figure_dir, plan_files):
    out, _ = figure_dir
    folder = out / plan_files[0].stem
    for stem in ("slip", "friction_ratio", "gap_drift", "contact_paths"):
        text = (folder / f"{stem}.svg").read_text().lower()
        for colour in plots.FINGER_COLOURS[:3]:
            assert colour.lower() in text, f"{stem}: finger colour {colour} not used"
    text = (out / "comparison" / "sliding_share.svg").read_text().lower()
    for colour in plots.FINGER_COLOURS[:3]:
        assert colour.lower() in text


def test_figures_have_units_legends_and_case_titles(plans):
    general, pure = plans
    for r, case in ((general, ("min-force", "general")), (pure, ("min-force", "pure-rolling"))):
        figs = plots.figures(r)
        assert list(figs) == PLAN_STEMS
        for stem, fig in figs.items():
            title = fig._suptitle.get_text()
            assert all(c in title for c in case), f"{stem}: title {title!r} does not name the case"
            axes = [a for a in fig.axes if a.get_visible()]
            assert any("[" in a.get_xlabel() for a in axes), f"{stem}: no x label with units"
            for a in axes:
                if stem != "contact_modes":
                    assert re.search(r"\[.+\]", a.get_ylabel()), f"{stem}: y label {a.get_ylabel()!r} lacks units"
            assert any(a.get_legend() is not None for a in axes) or fig.legends, f"{stem}: no legend"
        for i, name in enumerate(r.finger_names):
            assert name in figs[f"joint_velocity_finger_{plots.finger_slug(name, i)}"]._suptitle.get_text()


def test_label_overrides_the_case_name_and_stops_are_marked(plans, tmp_path):
    r = plans[0]
    meta = dict(r.meta, stopped={"step": 12, "time": 0.06, "reason": "infeasible"})
    stopped = Result(r.arrays, meta, None)
    fig = plots.fig_joint_velocities(stopped, 2, label="my case")
    title = fig._suptitle.get_text()
    assert "my case" in title and "stopped at step 12" in title
    paths = plots.save_figure(fig, tmp_path, "x_joint_velocity", formats="png")
    assert [p.name for p in paths] == ["x_joint_velocity.png"]
    _png_ok(paths[0])


def test_kinds_select_figures(plans, tmp_path):
    paths = plots.plot_result(plans[1], tmp_path, formats=("png",), kinds=["contact_modes"])
    assert [p.name for p in paths] == ["contact_modes.png"]
    assert list(plots.figures(plans[1], kinds="joint_velocity")) == [s for s in PLAN_STEMS if "joint" in s]
    with pytest.raises(PlotError, match="unknown figure kind"):
        plots.figures(plans[1], kinds=["bogus"])


def test_svg_output_is_reproducible(plans, tmp_path):
    fig = plots.fig_contact_modes(plans[0])
    a = plots.save_figure(fig, tmp_path / "a", "modes", ("svg",))[0].read_bytes()
    fig = plots.fig_contact_modes(plans[0])
    b = plots.save_figure(fig, tmp_path / "b", "modes", ("svg",))[0].read_bytes()
    assert a == b


def test_derived_quantities(plans):
    general, pure = plans
    ratio = plots.friction_ratio(general)
    slide = sliding(general)
    np.testing.assert_array_equal(slide, general.mode == general.mode_names.index("slide"))
    assert slide.any() and not slide[:, 2].any()
    # a sliding contact's force is on the cone's edge; a rolling one inside the inscribed pyramid
    loaded = np.isfinite(ratio)
    np.testing.assert_allclose(ratio[slide & loaded], 1.0, atol=1e-6)
    assert np.all(ratio[~slide & loaded] <= 1.0 + 1e-6)
    assert np.max(plots.tangential_slip(pure)) < 1e-6
    assert np.all(sliding_share_per_contact(pure) == 0) and sliding_share(pure) == 0.0
    assert sliding_share(general) == pytest.approx(float(np.mean(sliding_share_per_contact(general))), abs=1e-15)
    np.testing.assert_array_equal(normal_force(general), general.grip()["normal_force"])
    cost = plots.joint_velocity_cost(general)
    assert cost.shape == (general.n_steps + 1,) and np.all(np.diff(cost) >= 0)


def test_claim_measures_on_short_plans(plans):
    general, pure = plans
    w = claim_weight(general)
    assert w["verdict"] == "supported" and w["share_min"] > 0.5
    u = claim_unique(pure, pure)
    assert u["verdict"] == "supported" and u["max_abs"] == 0
    s = claim_sliding_lowers(general, pure)
    assert s["sliding_share"] > 0 and s["ratio"] < 1 and s["verdict"] == "supported"


def test_user_errors_raise_handplan_errors(plans, tmp_path):
    with pytest.raises(HandplanError, match="no such result file"):
        plots.plot_result(tmp_path / "missing.npz", tmp_path)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(HandplanError, match="not a readable"):
        plots.plot_results([bad], tmp_path)
    with pytest.raises(PlotError, match="unsupported figure format"):
        plots.plot_result(plans[0], tmp_path, formats=("png", "bmpx"))
    with pytest.raises(PlotError, match="expected a handplan Result"):
        plots.plot_result(42, tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(PlotError, match="not a folder"):
        plots.plot_result(plans[0], blocker)
    with pytest.raises(PlotError, match="no plans"):
        plots.plot_results([], tmp_path)
    with pytest.raises(PlotError, match="labels"):
        plots.plot_results(list(plans), tmp_path, labels=["one"])
    with pytest.raises(PlotError, match="out of range"):
        plots.fig_contact_forces(plans[0], 3)
    r = plans[0]
    empty = Result({k: (v[:1] if v.shape[0] == r.n_steps + 1 else v[:0]) for k, v in r.arrays.items()}, r.meta)
    with pytest.raises(PlotError, match="no steps"):
        plots.plot_result(empty, tmp_path)
    with pytest.raises(HandplanError, match="steps"):
        reproduce(tmp_path / "r", steps=0)


# ----------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    calls = []
    # PNG only, to keep the test short (SVG output is checked above on the same figure code)
    report = reproduce(out, steps=REPRO_STEPS, progress=lambda case, done, total: calls.append((case, done, total)),
                       formats=("png",), verbose=False)
    return out, report, calls


@pytest.mark.slow  # the paper's reproduction: every case, every figure
def test_reproduce_writes_plans_figures_and_report(reproduction):
    out, report, calls = reproduction
    assert report == out / "report.md" and report.is_file()
    for case in CASES:
        r = read_result(out / "plans" / f"{case.key}.npz")
        assert r.n_steps == REPRO_STEPS and r.meta["reproduce"]["case"] == case.key
        stems = [s for s in PLAN_STEMS if s.startswith("joint_velocity")] if case.key in REFERENCE_CASES else PLAN_STEMS
        for stem in stems:
            _png_ok(out / "figures" / case.key / f"{stem}.png")
    for mu in SWEEP_MU:
        if mu != 0.5:
            assert (out / "plans" / "sweep" / f"mu_{mu:g}.npz").is_file()
    _png_ok(out / "figures" / "friction_sweep.png")
    assert not list(out.rglob("*.svg"))
    assert {c for c, _, _ in calls} >= {case.key for case in CASES}
    assert all(total == REPRO_STEPS for _, _, total in calls)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == REPRO_STEPS and len(summary["claims"]) == 6


@pytest.mark.slow  # the paper's reproduction
def test_report_links_resolve_and_it_has_the_claims_and_choices(reproduction):
    out, report, _ = reproduction
    text = report.read_text()
    links = re.findall(r"!?\[[^\]]*\]\(([^)]+)\)", text)
    assert len(links) > 20
    for link in links:
        assert not Path(link).is_absolute()
        assert (out / link).is_file(), f"report links a missing file: {link}"
    for key in ("object_velocity", "contact_force_finger_III", "friction_sweep", "comparison/joint_velocity"):
        assert key in text
    section = text.split("## The paper's claims and handplan's numbers", 1)[1].split("\n## ", 1)[0]
    rows = [l for l in section.splitlines() if re.match(r"\| \d+ \|", l)]
    assert len(rows) == 6
    for row in rows:
        assert re.search(r"\*\*(supported|contradicted|not measured)\*\* \|$", row), row
        # every row's cells survive Markdown: the unescaped pipes are the 5 cell borders
        assert len(re.findall(r"(?<!\\)\|", row)) == 5, row
    assert "weight" in section and "inertia" in section and "unique" in section and "slide" in section
    assert "**not measured**" in section  # the 10-step horizon has no change of acceleration
    choices = text.split("## Choices the paper leaves open", 1)[1]
    for key in ("Hand construction", "Velocity profile", "Joint position limits", "Normal-force limits",
                "Norms", "8 facets", "Mode-selection ties"):
        assert key in choices, key
    sweep = text.split("## Friction sweep", 1)[1].split("\n## ", 1)[0]
    assert sum(1 for l in sweep.splitlines() if re.match(r"\| [0-9.]+ \| \d+ \|", l)) == len(SWEEP_MU)
    assert "Shortened horizon" in text


# ----------------------------------------------------------------------------------------------------
# what a reader sees: distinct plans, every finger's path, sweep axes without rounding noise
def _rgb_distance(a, b) -> float:
    from matplotlib.colors import to_rgb

    return float(np.linalg.norm(np.subtract(to_rgb(a), to_rgb(b))))


def test_comparison_plans_have_distinct_colours_and_styles(plans):
    results = [plans[0], plans[1]] * 3  # six plans
    labels = [f"plan {j}" for j in range(6)]
    figs = [plots.fig_compare_joint_velocities(results, labels, 0), plots.fig_compare_force_norm(results, labels),
            plots.fig_compare_joint_velocity_cost(results, labels)]
    for fig in figs:
        ax = fig.axes[0]
        lines = [line for line in ax.get_lines() if line.get_label() in labels]
        assert [line.get_label() for line in lines] == labels
        colours = [line.get_color() for line in lines]
        for i in range(6):
            for j in range(i):
                assert _rgb_distance(colours[i], colours[j]) > 0.25, (fig._suptitle.get_text(), i, j, colours)
        styles = [(line.get_linestyle(), line.get_marker()) for line in lines]
        assert len(set(styles)) == 6


def _pixels(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)


def test_contact_paths_show_every_finger_on_its_fingertip(plans):
    """The three fingertip paths share alpha = 0; still, removing any finger's fingertip path (its line
    and markers) changes the picture: none lies hidden under another."""
    r = plans[0]
    assert np.allclose(r.u_finger[:, :, 0], r.u_finger[0, 0, 0])  # they coincide in alpha
    fig = plots.fig_contact_paths(r)
    fig.draw_without_rendering()
    fig.set_layout_engine("none")
    full = _pixels(fig)
    for i, name in enumerate(r.finger_names):
        u = r.u_finger[:, i]
        mine = [line for ax in fig.axes for line in ax.get_lines()
                if line.get_color() == plots.finger_colour(i) and len(line.get_ydata())
                and np.all(np.isin(line.get_xdata(), u[:, 0])) and np.all(np.isin(line.get_ydata(), u[:, 1]))]
        assert mine, name
        for line in mine:
            line.set_visible(False)
        changed = int((np.abs(_pixels(fig) - full).sum(axis=2) > 150).sum())  # clearly changed, not edges
        for line in mine:
            line.set_visible(True)
        assert changed > 150, f"{name}'s path on its fingertip is hidden ({changed} pixels change without it)"
    assert fig.legends and {t.get_text() for t in fig.legends[0].get_texts()} >= set(r.finger_names)


def test_sweep_panels_are_not_zoomed_into_rounding_noise():
    from handplan.sweep import MIN_RELATIVE_SPAN, load_sweep, sweep_figure

    sweep = load_sweep(Path(__file__).resolve().parents[1] / "examples" / "sweep_mu.toml")
    base = 0.12345678901234567
    rows = [{"case_id": c.case_id, "success": True, "objective_total": base * (1 + 1e-15 * i),
             "qdot_sq_dt": base + (i % 3) * 2.8e-17, "force_sq_dt": 1.0 + 0.1 * i, "sliding_share": 0.2}
            for i, c in enumerate(sweep.cases)]
    fig = sweep_figure(sweep, rows, "contact.mu")
    fig.canvas.draw()
    for ax in fig.axes[:3]:
        lo, hi = ax.get_ylim()
        ys = np.concatenate([line.get_ydata() for line in ax.get_lines()])
        assert hi - lo >= 0.99 * MIN_RELATIVE_SPAN * np.max(np.abs(ys)), ax.get_ylabel()
        assert lo <= ys.min() and ys.max() <= hi
        texts = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
        assert texts and all(len(t.replace("\u2212", "-")) <= 7 for t in texts), (ax.get_ylabel(), texts)
        assert not ax.yaxis.get_offset_text().get_text()
