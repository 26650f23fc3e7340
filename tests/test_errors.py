"""Bad input through the ``handplan`` command: each gives its exit code and one clear line on stderr.

A table of bad scenario files (written to ``tmp_path``), ``--set`` overrides, bad URDFs, bad output
paths and bad result files for ``handplan plot`` / ``view``, each with the fragments its message must
contain. Exit codes: 2 bad input, 3 planning failure (``handplan.cli``). Every case runs through
``handplan.cli.main`` (stderr captured); a few run in a real ``python -m handplan`` subprocess to show
that no traceback reaches the user.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from handplan.cli import main
from handplan.scenario import DEFAULT_SCENARIO

PAPER = DEFAULT_SCENARIO.read_text()
ROOT = Path(__file__).resolve().parents[1]
PAPER_URDF = ROOT / "urdf" / "paper_hand.urdf"
QUICK = ["--steps", "2", "--modes", "rolling", "-q"]


def paper_with(old: str, new: str) -> str:
    """The paper's scenario with one piece of text replaced (which must be there)."""
    assert old in PAPER, old
    return PAPER.replace(old, new, 1)


def without_section(name: str) -> str:
    """The paper's scenario without the section ``[name]``."""
    lines, out, skip = PAPER.splitlines(), [], False
    for line in lines:
        if line.startswith("["):
            skip = line.strip() == f"[{name}]"
        if not skip:
            out.append(line)
    return "\n".join(out) + "\n"


def urdf_hand_scenario(urdf: str, tips=("finger1_tip", "finger2_tip", "finger3_tip")) -> str:
    """The paper's scenario with the hand given as a URDF and fingertips."""
    body = PAPER.split("[object]", 1)[1]
    hand = f'[hand]\nurdf = "{urdf}"\n' + "".join(f'[[hand.fingertips]]\nlink = "{t}"\nradius = 0.01\n' for t in tips)
    return hand + "\n[object]" + body


NO_JOINT_URDF = """<robot name="rigid">
  <link name="palm"/><link name="tip"/>
  <joint name="fixed" type="fixed"><parent link="palm"/><child link="tip"/></joint>
</robot>
"""

GHOST_JOINT_URDF = """<robot name="ghost">
  <link name="palm"/><link name="finger1_tip"/>
  <joint name="j1" type="revolute"><parent link="palm"/><child link="finger1_tip"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="finger1_tip"/><child link="nowhere"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""

JOINT_LOWER_2 = "[0.0, 0.0]"

# (id, kind, payload, extra argv, fragments, exit code)
#   kind "file": payload is the scenario text, written to tmp_path/s.toml, run with QUICK + extra
#   kind "set":  payload is a list of --set items on the paper's scenario, run with QUICK + extra
#   kind "argv": payload is a function(tmp_path) -> argv
# "{file}" in a fragment is the scenario's path.
CASES = [
    # --- types, finite numbers (TOML has nan and inf literals) ---------------------------------------
    ("nan-radius", "file", paper_with("radius = 0.0273", "radius = nan"), [],
     ["{file}", "object.radius", "finite number", "nan"], 2),
    ("inf-mass", "file", paper_with("mass = 0.1", "mass = inf"), [], ["{file}", "object.mass", "finite", "inf"], 2),
    ("minus-inf-mu", "file", paper_with("mu = 0.5", "mu = -inf"), [], ["contact.mu", "finite", "-inf"], 2),
    ("string-radius", "file", paper_with("radius = 0.0273", 'radius = "big"'), [],
     ["object.radius", "finite number", "'big'"], 2),
    ("bool-mass", "file", paper_with("mass = 0.1", "mass = true"), [], ["object.mass", "finite number", "True"], 2),
    ("date-length", "file", paper_with("length = 0.15", "length = 2024-01-01"), [], ["object.length", "finite"], 2),
    ("float-facets", "file", paper_with("facets = 8", "facets = 8.5"), [], ["contact.facets", "integer", "8.5"], 2),
    ("list-mass", "file", paper_with("mass = 0.1", "mass = [0.1]"), [], ["object.mass", "[0.1]"], 2),
    ("nan-in-grasp", "set", ["grasp.q=[nan, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]"], [], ["grasp.q", "finite", "nan"], 2),
    # --- ranges and units ---------------------------------------------------------------------------
    ("negative-radius", "file", paper_with("radius = 0.0273", "radius = -0.01"), [],
     ["{file}", "object.radius", "positive", "-0.01"], 2),
    ("zero-length", "file", paper_with("length = 0.15", "length = 0.0"), [], ["object.length", "positive", "got 0"], 2),
    ("negative-mu", "file", paper_with("mu = 0.5", "mu = -0.2"), [], ["{file}", "contact.mu", "-0.2"], 2),
    ("huge-radius", "set", ["object.radius=1e308"], [], ["object.radius", "at most 10 m", "1e+308"], 2),
    ("zero-dt", "set", ["planner.dt=0"], [], ["planner.dt", "got 0"], 2),
    ("tiny-dt", "set", ["planner.dt=1e-300"], [], ["planner.dt", "1e-300"], 2),
    ("zero-velocity-limit", "set", ["limits.velocity=0"], [], ["limits.velocity", "positive"], 2),
    ("huge-peak", "set", ["motion.peak=1e308"], [], ["motion.peak", "rad/s", "1e+308"], 2),
    ("huge-facets", "set", ["contact.facets=100000000"], [], ["contact.facets", "[3, 64]"], 2),
    ("huge-gravity", "set", ["planner.gravity=[0, 0, 1e308]"], [], ["planner.gravity", "m/s^2"], 2),
    ("gap-gain", "set", ["planner.gap_gain=2"], [], ["planner.gap_gain", "got 2"], 2),
    ("zero-steps", "argv", lambda tmp: ["run", "--steps", "0", "-q", "-o", str(tmp / "o.npz")],
     ["planner.steps", "got 0"], 2),
    # --- consistency --------------------------------------------------------------------------------
    ("force-bounds-unordered", "file", paper_with("force_min = 0.0", "force_min = 30.0"), [],
     ["{file}", "limits.force_min", "limits.force_max", "30"], 2),
    ("grasp-count", "set", ["grasp.q=[0.0, 0.5]"], [], ["grasp.q", "needs 12 joint angles", "finger1_joint1"], 2),
    ("joint-limit-count", "set", [f"limits.joint_lower={JOINT_LOWER_2}"], [], ["limits.joint_lower", "needs 12 values"],
     2),
    ("joint-limits-unordered", "set", ["limits.joint_lower=[0.0, 1.0, 0.0]", "limits.joint_upper=[1.0, 0.5, 1.0]"], [],
     ["limits.joint_lower", "joint 1", "exceeds the upper limit"], 2),
    ("grasp-outside-limits", "set", ["limits.joint_lower=[1.0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"], [],
     ["grasp.q", "finger1_joint1", "outside its limits"], 2),
    ("waypoint-times", "set", ['motion.type="waypoints"', "motion.times=[0.0, 0.5, 0.5]",
                               "motion.poses=[[0,0,0,0,0,0,1], [0,0,0,0,0,0,1], [0,0,0,0,0,0,1]]"], [],
     ["motion.times", "increase strictly"], 2),
    ("waypoint-poses", "set", ['motion.type="waypoints"', "motion.times=[0.0, 1.0]", "motion.poses=[[0,0,0,0,0,0,1]]"],
     [], ["motion.poses", "one pose"], 2),
    ("waypoint-quaternion", "set", ['motion.type="waypoints"', "motion.times=[0.0, 1.0]",
                                    "motion.poses=[[0,0,0,0,0,0,1], [0,0,0,0,0,0,0]]"], [],
     ["motion.poses[1]", "unit quaternion", "norm 0"], 2),
    ("orientation", "set", ["object.orientation=[0.0, 0.0, 0.0, 2.0]"], [], ["object.orientation", "norm 2"], 2),
    ("zero-axis", "set", ["motion.axis=[0.0, 0.0, 0.0]"], [], ["motion.axis", "non-zero"], 2),
    ("inertia-triangle", "set", ["object.inertia=[[1e-5, 0, 0], [0, 1e-5, 0], [0, 0, 3e-5]]"], [],
     ["object.inertia", "not physical", "principal moments"], 2),
    ("inertia-negative", "set", ["object.inertia=[[-1e-5, 0, 0], [0, 1e-5, 0], [0, 0, 1e-5]]"], [],
     ["object.inertia", "not physical"], 2),
    ("inertia-shape", "set", ["object.inertia=[[1e-5, 0], [0, 1e-5]]"], [], ["object.inertia", "3x3"], 2),
    ("inertia-asymmetric", "set", ["object.inertia=[[1e-5, 1e-6, 0], [0, 1e-5, 0], [0, 0, 1e-5]]"], [],
     ["object.inertia", "symmetric"], 2),
    ("ellipsoid-axes", "set", ['object.shape="ellipsoid"', "object.axes=[0.03, 0.03]"], [],
     ["object.axes", "3 semi-axes"], 2),
    ("weights-term", "set", ["planner.weights={slipp = 1.0}"], [], ["planner.weights.slipp", "did you mean 'slip'"], 2),
    ("weights-type", "set", ["planner.weights=3"], [], ["planner.weights", "table of objective terms"], 2),
    ("weights-zero", "set", ["planner.weights={contact-force = 0.0}"], [], ["planner.weights", "positive weight"], 2),
    ("weights-value", "set", ['planner.weights={contact-force = "a"}'], [], ["planner.weights.contact-force", "'a'"],
     2),
    ("fingertips-miss", "set", ['object.shape="sphere"'], [], ["grasp.q", "initial grasp", "does not touch"], 2),
    # --- the core's checks, named by the scenario's field (handplan.scenario.fields) -----------------
    ("grasp-contacts-count", "set", ["grasp.contacts=[[0.0, 0.0]]"], [],
     ["field 'grasp.contacts'", "needs one [u1, u2] per fingertip (3"], 2),
    ("grasp-contact-not-numbers", "set", ['grasp.contacts=[[0.0, 0.0], [0.0, 0.0], [0.0, "a"]]'], [],
     ["field 'grasp.contacts[2]'", "must be 2 numbers (object surface coordinates)"], 2),
    ("grasp-tolerance", "set", ["grasp.contacts=[[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]", "grasp.tolerance=0.0"], [],
     ["field 'grasp.tolerance'", "must be positive [m], got 0.0"], 2),
    # --- names: unknown keys with the nearest valid name ---------------------------------------------
    ("unknown-key", "file", paper_with("mu = 0.5", "muu = 0.5"), [], ["{file}", "contact.muu", "did you mean 'mu'"], 2),
    ("unknown-section", "file", paper_with("[planner]", "[planer]"), [], ["{file}", "planer", "did you mean 'planner'"],
     2),
    ("missing-section", "file", without_section("object"), [], ["{file}", "object.mass", "is required"], 2),
    ("section-not-table", "file", "object = 3\n" + without_section("object"), [],
     ["'object' must be a table", "got 3"], 2),
    ("unknown-shape", "set", ['object.shape="spere"'], [], ["object.shape", "did you mean 'sphere'"], 2),
    ("unknown-motion", "set", ['motion.type="trapezoidal"'], [], ["motion.type", "did you mean 'trapezoid'"], 2),
    ("unknown-objective", "set", ['planner.objective="min-forse"'], [],
     ["planner.objective", "did you mean 'min-force'"], 2),
    ("unknown-solver", "set", ['planner.solver="proxsuit"'], [], ["planner.solver", "did you mean 'proxsuite'"], 2),
    ("unknown-modes", "argv", lambda tmp: ["run", "--modes", "fast", "--steps", "1", "-q", "-o", str(tmp / "o.npz")],
     ["--modes", "invalid choice: 'fast'", "'general', 'rolling', 'pure-rolling'"], 2),
    ("unknown-hand", "set", ['hand.name="papr"'], [], ["hand.name", "unknown hand 'papr'"], 2),
    ("set-unknown-key", "set", ["contact.muu=0.3"], [], ["--set", "contact.muu", "did you mean 'mu'"], 2),
    ("set-no-section", "set", ["mu=0.3"], [], ["--set", "section.field"], 2),
    ("set-names-override", "set", ["contact.mu=-0.3"], [], ["(--set contact.mu)", "contact.mu", "-0.3"], 2),
    ("set-no-equals", "argv", lambda tmp: ["run", "--set", "contact.mu", "-q", "-o", str(tmp / "o.npz")],
     ["KEY=VALUE", "contact.mu"], 2),
    # --- files ----------------------------------------------------------------------------------------
    ("not-toml", "file", "[object\nmass = = 1\n", [], ["{file}", "not valid TOML"], 2),
    ("not-utf8", "argv", lambda tmp: ["run", str(_write(tmp / "latin.toml", b"[object]\nname = '\xe9'\n")), "-q"],
     ["not valid TOML"], 2),
    ("missing-scenario", "argv", lambda tmp: ["run", str(tmp / "nope.toml"), "-q"], ["scenario file not found"], 2),
    ("folder-scenario", "argv", lambda tmp: ["run", str(tmp), "-q"], ["is a folder"], 2),
    ("output-folder", "argv", lambda tmp: ["run", "--steps", "1", "--modes", "rolling", "-q", "-o", str(tmp)],
     ["-o", "is a folder"], 2),
    # --- models: URDF and fingertips ------------------------------------------------------------------
    ("urdf-missing", "file", urdf_hand_scenario("no_such_hand.urdf"), [], ["hand.urdf", "URDF file not found"], 2),
    ("urdf-unparsable", "argv", lambda tmp: _urdf_case(tmp, "<robot name='x'><link name=\n"),
     ["cannot parse URDF", "broken.urdf"], 2),
    ("urdf-not-xml", "argv", lambda tmp: _urdf_case(tmp, "not a URDF at all\n"), ["cannot parse URDF"], 2),
    ("urdf-joint-to-missing-link", "argv", lambda tmp: _urdf_case(tmp, GHOST_JOINT_URDF, tips=("finger1_tip",)),
     ["cannot parse URDF", "broken.urdf"], 2),
    ("urdf-no-actuated-joints", "argv", lambda tmp: _urdf_case(tmp, NO_JOINT_URDF, tips=("tip",)),
     ["no actuated joints"], 2),
    ("urdf-missing-link", "file", urdf_hand_scenario(str(PAPER_URDF), tips=("finger1_tipp",)), [],
     ["hand.fingertips[0]", "'finger1_tipp' is not in URDF", "did you mean", "finger1_tip"], 2),
    # --- result files for plot and view ---------------------------------------------------------------
    ("plot-missing", "argv", lambda tmp: ["plot", str(tmp / "none.npz"), "-o", str(tmp / "figs")],
     ["none.npz", "no such result file"], 2),
    ("view-text-file", "argv", lambda tmp: ["view", str(_write(tmp / "t.npz", b"hello\n")), "--html",
                                            str(tmp / "v.html")], ["t.npz", "not a readable .npz"], 2),
    ("plot-no-meta", "argv", lambda tmp: ["plot", str(_npz(tmp / "m.npz", a=np.zeros(3))), "-o", str(tmp / "f")],
     ["no 'meta' array"], 2),
    ("view-other-format", "argv", lambda tmp: ["view", str(_npz(tmp / "f.npz", meta=np.array('{"format": "x/1"}'))),
                                               "--html", str(tmp / "v.html")], ["expected 'handplan-result/1'"], 2),
    ("plot-truncated", "argv", lambda tmp: ["plot", str(_truncated(tmp)), "-o", str(tmp / "figs")],
     ["not a readable .npz"], 2),
    # --- a planning failure: exit 3, the step and the group -------------------------------------------
    ("no-friction", "set", ["contact.mu=0"], [], ["step 0 (t = 0 s)", "friction", "contact.mu", "saved in"], 3),
]


CASES = [c if len(c) == 6 else (*c[:3], [], *c[3:]) for c in CASES]  # "argv" cases have no extra argv


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _npz(path: Path, **arrays) -> Path:
    np.savez(path, **arrays)
    return path


def _truncated(tmp: Path) -> Path:
    good = tmp / "good.npz"
    assert main(["run", "--steps", "1", "--modes", "rolling", "-q", "-o", str(good)]) == 0
    bad = tmp / "cut.npz"
    bad.write_bytes(good.read_bytes()[:200])
    return bad


def _urdf_case(tmp: Path, urdf_text: str, tips=("finger1_tip", "finger2_tip", "finger3_tip")) -> list:
    (tmp / "broken.urdf").write_text(urdf_text)
    scenario = tmp / "s.toml"
    scenario.write_text(urdf_hand_scenario("broken.urdf", tips))
    return ["run", str(scenario), *QUICK, "-o", str(tmp / "o.npz")]


def _argv(kind, payload, extra, tmp_path: Path) -> tuple[list, str]:
    scenario = tmp_path / "s.toml"
    if kind == "file":
        scenario.write_text(payload)
        return ["run", str(scenario), *QUICK, "-o", str(tmp_path / "o.npz"), *extra], str(scenario)
    if kind == "set":
        sets = [a for item in payload for a in ("--set", item)]
        return ["run", *QUICK, "-o", str(tmp_path / "o.npz"), *sets, *extra], str(DEFAULT_SCENARIO)
    return payload(tmp_path), str(scenario)


def test_the_table_is_large_enough():
    assert len(CASES) >= 30
    assert len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize("name, kind, payload, extra, fragments, code", CASES, ids=[c[0] for c in CASES])
def test_bad_input(name, kind, payload, extra, fragments, code, tmp_path, capsys):
    argv, scenario = _argv(kind, payload, extra, tmp_path)
    capsys.readouterr()
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == code, (rc, err)
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err  # one clear line
    assert lines[0].startswith("handplan: "), err
    for fragment in fragments:
        assert fragment.replace("{file}", scenario) in lines[0], (fragment, lines[0])


def test_verbose_adds_the_details(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(paper_with("mu = 0.5", "mu = -0.2"))
    assert main(["--verbose", "run", str(scenario), *QUICK, "-o", str(tmp_path / "o.npz")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("handplan: ") and "contact.mu" in err
    assert "Traceback" in err and "ScenarioError" in err


def test_planning_failure_verbose_prints_meta_stopped(tmp_path, capsys):
    assert main(["--verbose", "run", *QUICK, "--set", "contact.mu=0", "-o", str(tmp_path / "o.npz")]) == 3
    err = capsys.readouterr().err
    assert err.splitlines()[0].startswith("handplan: planning stopped: step 0 ")
    assert "meta.stopped = {" in err and '"groups"' in err


def test_an_internal_error_is_one_line_with_exit_code_1(tmp_path, capsys, monkeypatch):
    """A bug (here: a TypeError planted in the planner) is not a user's error: exit 1, one line, no traceback
    unless --verbose; the steps finished before it are still saved."""
    from handplan import planner as planner_module

    real = planner_module.Planner._one_step

    def broken(self, step, *args):
        if step == 1:
            raise TypeError("planted")
        return real(self, step, *args)

    monkeypatch.setattr(planner_module.Planner, "_one_step", broken)
    out = tmp_path / "o.npz"
    assert main(["run", *QUICK, "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error: TypeError: planted" in err and "Traceback" not in err
    from handplan.results import read_result

    r = read_result(out)
    assert r.n_steps == 1 and r.stopped["reason"] == "internal-error"


# --------------------------------------------------------------------------------------------------
# a real process: no traceback reaches the user

def _handplan(*args, cwd):
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "handplan", *args], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=300)


@pytest.mark.parametrize("setup, fragment, code", [
    (lambda tmp: ["run", str(_write(tmp / "s.toml", b"[object\n")), "-q"], "not valid TOML", 2),
    (lambda tmp: ["run", *QUICK, "--set", "contact.mu=nan", "-o", str(tmp / "o.npz")], "contact.mu", 2),
    (lambda tmp: _urdf_case(tmp, "<robot name='x'><link name=\n"), "cannot parse URDF", 2),
    (lambda tmp: ["view", str(_write(tmp / "t.npz", b"hello\n")), "--html", str(tmp / "v.html")], "not a readable", 2),
    (lambda tmp: ["run", *QUICK, "--set", "contact.mu=0", "-o", str(tmp / "o.npz")], "friction", 3),
], ids=["toml", "nan", "urdf", "result-file", "planning"])
def test_subprocess_no_traceback(setup, fragment, code, tmp_path):
    proc = _handplan(*setup(tmp_path), cwd=tmp_path)
    assert proc.returncode == code, proc.stderr
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("handplan: ") and fragment in lines[0], proc.stderr


@pytest.mark.xfail(strict=False, reason="urdfdom (C++) writes its own 'Error: Failed to build tree ...' lines to file "
                   "descriptor 2 before Pinocchio raises; hand loading (handplan/model/hand.py, catalogue.py) would "
                   "have to "
                   "capture them (and could put them in the message)")
def test_subprocess_bad_urdf_tree_is_one_line(tmp_path):
    proc = _handplan(*_urdf_case(tmp_path, GHOST_JOINT_URDF, tips=("finger1_tip",)), cwd=tmp_path)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr


# --- two layers: the core names its parameters, the scenario its fields (handplan.scenario.fields) ----

def _paper_parts():
    """The paper's planner, built from its scenario: a hand, an object and a motion to give the core."""
    from handplan.scenario import build_planner, load_scenario

    return build_planner(load_scenario()[0])


def _bad_planner(**change):
    from handplan.planner import Planner, PlannerSettings

    p = _paper_parts()
    q0 = change.pop("q0", p.q0)
    return Planner(p.hand, p.obj, p.motion, q0, p.objectives, p.limits, PlannerSettings(**change))


def _bad_grasp(**change):
    from handplan.model.grasp import solve_grasp

    p = _paper_parts()
    args = {"contacts": [[0.0, 0.0]] * 3, "q_guess": None, "tolerance": 1e-9}
    args.update(change)
    return solve_grasp(p.hand, p.obj, np.eye(3), np.zeros(3), args["contacts"], q_guess=args["q_guess"],
                       tolerance=args["tolerance"])


def _step_qp(**kw):
    from handplan.step.joint_qp import StepQP

    return StepQP([], [], **{"mu": 0.5, **kw})


def _mode_selector(**kw):
    from handplan.step.selection import ModeSelector

    return ModeSelector(_step_qp(), **kw)


def _grip(*args, **kw):
    from handplan.step.limits import GripMarginLimit

    return GripMarginLimit(*args, **kw)


def _trapezoid(**kw):
    from handplan.model.motion import TrapezoidRotation

    return TrapezoidRotation(**kw)


def _twist(**kw):
    from handplan.model.motion import ConstantTwist

    return ConstantTwist(**kw)


def _waypoints(times, n_poses):
    import pinocchio as pin

    from handplan.model.motion import Waypoints

    return Waypoints(times, [pin.SE3.Identity()] * n_poses)


def _contact_targets(contacts):
    from handplan.model.grasp import contact_targets
    from handplan.model.objects import make_object

    return contact_targets(make_object("cylinder", 0.1, radius=0.03, length=0.1), np.eye(3), np.zeros(3), contacts)


def _preset(name):
    from handplan.step.objectives import preset

    return preset(name)


def _terms(weights):
    from handplan.step.objectives import terms_from_weights

    return terms_from_weights(weights)


#: ``owner(parameter)``, a call that gives it a bad value, the element named (or None), a word of the message.
CORE_CASES = [
    ("StepQP(mu)", lambda: _step_qp(mu=-1.0), None, ">= 0"),
    ("StepQP(facets)", lambda: _step_qp(facets=2), None, ">= 3"),
    ("GripMarginLimit(facets)", lambda: _grip(0.1, facets=2), None, ">= 3"),
    ("GripMarginLimit(margin)", lambda: _grip(-1.0), None, ">= 0 [N]"),
    ("ModeSelector(modes)", lambda: _mode_selector(modes="rollin"), None, "unknown mode set 'rollin'"),
    ("ModeSelector(enumerate_max)", lambda: _mode_selector(enumerate_max=-1), None, ">= 0"),
    ("Planner(settings.dt)", lambda: _bad_planner(dt=0.0), None, "positive time step"),
    ("Planner(q0)", lambda: _bad_planner(q0=[0.0, 0.5]), None, "needs 12 joint angles [rad] (joints: finger1_joint1"),
    ("solve_grasp(q_guess)", lambda: _bad_grasp(q_guess=[0.0]), None, "needs 12 joint angles"),
    ("solve_grasp(tolerance)", lambda: _bad_grasp(tolerance=0.0), None, "must be positive [m], got 0.0"),
    ("solve_grasp(contacts)", lambda: _bad_grasp(contacts=[[0.0, 0.0]]), None, "needs one [u1, u2] per fingertip (3"),
    ("contact_targets(contacts)", lambda: _contact_targets([[0.0, 0.0], [0.0, "a"]]), 1, "must be 2 numbers"),
    ("TrapezoidRotation(axis)", lambda: _trapezoid(axis=(0.0, 0.0, 0.0)), None, "non-zero"),
    ("TrapezoidRotation(peak)", lambda: _trapezoid(peak=math.inf), None, "finite"),
    ("TrapezoidRotation(ramp)", lambda: _trapezoid(ramp=0.0), None, "positive duration"),
    ("TrapezoidRotation(hold)", lambda: _trapezoid(hold=-1.0), None, "non-negative duration"),
    ("ConstantTwist(linear)", lambda: _twist(linear=(math.nan, 0.0, 0.0)), None, "3 finite numbers"),
    ("ConstantTwist(angular)", lambda: _twist(angular=(0.0, 0.0)), None, "3 finite numbers"),
    ("Waypoints(times)", lambda: _waypoints([0.0, 0.5, 0.5], 3), None, "strictly increasing"),
    ("Waypoints(poses)", lambda: _waypoints([0.0, 1.0], 1), None, "one pose per time"),
    ("preset(name)", lambda: _preset("min-forse"), None, "unknown objective preset 'min-forse'"),
    ("terms_from_weights(weights)", lambda: _terms({"slip": -1.0}), "slip", ">= 0"),
]


def test_every_entry_of_the_field_table_is_reached_by_a_core_check():
    from handplan.scenario.fields import SCENARIO_FIELDS

    assert [c[0] for c in CORE_CASES] == list(SCENARIO_FIELDS)


@pytest.mark.parametrize("where, build, key, words", CORE_CASES, ids=[c[0] for c in CORE_CASES])
def test_a_core_object_with_a_bad_parameter_names_the_parameter(where, build, key, words):
    from handplan.exceptions import ParameterError, ScenarioError
    from handplan.scenario.fields import SCENARIO_FIELDS

    with pytest.raises(ParameterError) as info:
        build()
    err = info.value
    assert f"{err.owner}({err.parameter})" == where and err.key == key
    assert isinstance(err, ValueError) and not isinstance(err, ScenarioError)
    assert str(err).startswith(err.where + ": ") and words in err.message
    assert SCENARIO_FIELDS[where] not in str(err)  # the core does not speak TOML


@pytest.mark.parametrize("where, build, key, words", CORE_CASES, ids=[c[0] for c in CORE_CASES])
def test_the_same_while_a_scenario_is_built_names_the_field(where, build, key, words):
    from handplan.exceptions import ScenarioError
    from handplan.scenario.fields import SCENARIO_FIELDS, scenario_fields

    field = SCENARIO_FIELDS[where] + ("" if key is None else f"[{key}]" if isinstance(key, int) else f".{key}")
    with pytest.raises(ScenarioError) as info:
        with scenario_fields("s.toml"):
            build()
    err = info.value
    assert (err.field, err.source) == (field, "s.toml")
    assert str(err).startswith(f"s.toml: field '{field}': ") and words in str(err) and where not in str(err)


def test_a_bad_parameter_from_python_and_from_a_scenario():
    """``StepQP(mu=-1)`` names ``mu``; the same friction through a scenario names ``contact.mu``."""
    from handplan.exceptions import ParameterError, ScenarioError
    from handplan.scenario import load_scenario

    with pytest.raises(ParameterError, match=r"^StepQP\(mu\): must be a finite number >= 0, got -1"):
        _step_qp(mu=-1)
    with pytest.raises(ScenarioError) as info:
        load_scenario(overrides={"contact.mu": -1.0})
    assert info.value.field == "contact.mu" and "StepQP" not in str(info.value)


def test_the_core_speaks_no_toml():
    """No core module raises a ScenarioError or writes a scenario field into a message."""
    import re

    from handplan.scenario import SCHEMA

    fields = {f"{section}.{key}" for section, keys in SCHEMA.items() for key in keys}
    # the core: the geometry, model and step layers and the planner loop
    core = [p for layer in ("geometry", "model", "step", "gait", "planner")
            for p in sorted((ROOT / "handplan" / layer).rglob("*.py"))]
    assert len(core) > 20
    for path in core:
        name = path.name
        text = path.read_text()
        assert "ScenarioError(" not in text, name
        for message in re.findall(r'raise \w+Error\((f?"[^"]*")', text):
            words = re.sub(r"\{[^}]*\}", "", message)  # the text, not an f-string's code (hand.fingertips[j])
            assert not any(f in words for f in fields), (name, message)


def test_a_grasp_error_names_the_parameter_in_the_core_and_the_field_in_the_scenario():
    from handplan.exceptions import GraspError, ScenarioError
    from handplan.scenario.fields import to_scenario_error

    core = GraspError("fingertip 1 (ring) cannot reach its contact", contact=1, finger="ring", distance=0.01)
    assert str(core) == "solve_grasp(contacts): fingertip 1 (ring) cannot reach its contact" and core.field is None
    scen = to_scenario_error(core, "s.toml")
    assert isinstance(scen, GraspError) and isinstance(scen, ScenarioError)
    assert str(scen) == "s.toml: field 'grasp.contacts': fingertip 1 (ring) cannot reach its contact"
    assert (scen.contact, scen.finger, scen.distance) == (1, "ring", 0.01)
