"""Bad scenarios that used to pass validation or crash the parser: through ``handplan run``, exit 2 and one
line naming the field (both fields when two disagree); and the stop message said once.

Scenario texts are the paper's task with one thing changed, written to ``tmp_path``.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from handplan.cli import main
from handplan.scenario import DEFAULT_SCENARIO, load_scenario

PAPER = DEFAULT_SCENARIO.read_text()
QUICK = ["--steps", "2", "-q"]
WAYPOINTS = """
[motion]
type = "waypoints"
times = [0.0, {t1}]
poses = [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.001, 0.0, 0.0, 0.0, 1.0]]
"""


def paper_with(old: str, new: str) -> str:
    assert old in PAPER, old
    return PAPER.replace(old, new, 1)


def waypoints(t1="1.0", extra_object: str = "") -> str:
    """The paper's scenario with a waypoints motion instead of its trapezoid (and lines added to [object])."""
    text = PAPER.split("[motion]")[0] + WAYPOINTS.format(t1=t1) + "\n[contact]" + PAPER.split("[contact]", 1)[1]
    return text.replace("mass = 0.1", "mass = 0.1\n" + extra_object, 1)


def run_file(tmp_path, capsys, text: str, *extra: str) -> tuple[int, str, str]:
    path = tmp_path / "s.toml"
    path.write_text(text)
    code = main(["run", str(path), *QUICK, "-o", str(tmp_path / "o.npz"), *extra])
    out, err = capsys.readouterr()
    return code, out, err


CASES = [
    ("toml-1000-deep", "x = " + "[" * 1000 + "]" * 1000 + "\n", ["line 1: nests 1001 levels deep", "more than 24"]),
    ("toml-100k-headers", "[" + ".".join(["a"] * 100_000) + "]\n", ["nests 100000 levels deep"]),
    ("waypoints-1e-200", waypoints(t1="1e-200"), ["motion.times", "times[1] = 1e-200",
                                                                  "less than 1e-06 s (a microsecond) apart"]),
    ("ramp-subnormal", paper_with("ramp = 0.25", "ramp = 5e-324"), ["field 'motion.ramp'", "subnormal 5e-324"]),
    ("ramp-1e-300", paper_with("ramp = 0.25", "ramp = 1e-300"), ["field 'motion.ramp'", "at least 1e-06 s"]),
    ("hold-1e-9", paper_with("hold = 0.5", "hold = 1e-9"), ["field 'motion.hold'", "0 or at least 1e-06 s"]),
    ("mass-subnormal", paper_with("mass = 0.1", "mass = 1e-310"), ["field 'object.mass'", "subnormal"]),
    ("position-vs-waypoint", waypoints(extra_object="position = [0.0, 0.0, 0.05]"),
     ["field 'object.position'", "motion.poses[0]", "0.05 m from the first waypoint"]),
    ("orientation-vs-waypoint", waypoints(extra_object="orientation = [0.0, 0.0, 0.7071068, 0.7071068]"),
     ["field 'object.orientation'", "motion.poses[0][3:]", "rad from the first waypoint"]),
]


@pytest.mark.parametrize("text, fragments", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_bad_scenario_exits_2_naming_the_field(tmp_path, capsys, text, fragments):
    code, _, err = run_file(tmp_path, capsys, text)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("handplan: "), err
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    assert not (tmp_path / "o.npz").exists()


def test_grasp_q_is_not_blamed_for_a_subnormal_ramp(tmp_path, capsys):
    _, _, err = run_file(tmp_path, capsys, paper_with("ramp = 0.25", "ramp = 5e-324"))
    assert "grasp.q" not in err


def test_a_deep_set_value_exits_2(tmp_path, capsys):
    code = main(["run", *QUICK, "-o", str(tmp_path / "o.npz"), "--set", "contact.mu=" + "[" * 5000 + "]" * 5000])
    err = capsys.readouterr().err
    assert code == 2 and "nests 5001 levels deep" in err and err.count("\n") == 1


def test_steps_beyond_the_limit_are_shown_whole(tmp_path, capsys):
    assert main(["run", "--steps", "1000001", "-q", "-o", str(tmp_path / "o.npz")]) == 2
    err = capsys.readouterr().err
    assert "must be in [1, 1000000], got 1000001" in err and "1e+06" not in err


def test_waypoints_without_a_position_start_the_object_at_the_first_pose(tmp_path):
    path = tmp_path / "s.toml"
    first = [0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    path.write_text(waypoints().replace("[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]", str(first), 1))
    resolved, _ = load_scenario(path)
    assert resolved["object"]["position"] == first[:3] and resolved["object"]["orientation"] == first[3:]


def test_a_motion_that_gives_a_nan_is_stopped_naming_its_fields():
    from handplan.exceptions import ScenarioError
    from handplan.model.motion import TrapezoidRotation
    from handplan.scenario import _check_motion

    with pytest.raises(ScenarioError, match=r"motion.peak, motion.ramp, motion.hold.*not finite at t = 0"):
        _check_motion(TrapezoidRotation(peak=1e308, ramp=1e-300, hold=0.0), "trapezoid", 0.005, 4, None)


def test_the_deep_file_is_refused_at_once(tmp_path):
    """The 100,000-deep header (53 s in Python's TOML parser) through a real process."""
    path = tmp_path / "deep.toml"
    path.write_text("[" + ".".join(["a"] * 100_000) + "]\nx = 1\n")
    proc = subprocess.run([sys.executable, "-m", "handplan", "run", str(path), "-q"], capture_output=True, text=True,
                          timeout=60, cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and "levels deep" in proc.stderr


def test_a_planning_failure_is_told_once(tmp_path, capsys):
    """Item 9: the stop message goes to stderr once; the summary on stdout gives the step and the reason."""
    path = tmp_path / "o.npz"
    code = main(["run", "--set", "limits.velocity=0.05", "--steps", "40", "-o", str(path)])
    out, err = capsys.readouterr()
    assert code == 3, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("handplan: planning stopped: step "), err
    step = lines[0].split("step ", 1)[1].split(" ", 1)[0]
    assert lines[0].count(f"step {step} (t = ") == 1, err
    assert f"stopped at step {step} of 40" in out and "no contact-mode assignment" not in out, out
