"""Planning failures built from scenarios that really fail, through the ``handplan`` command.

Each run stops at a step that cannot be planned; the command exits with 3 and one line on stderr that
names the step and what failed (the group of constraints, the contact, the joint); the result file
holds exactly the finished steps and ``meta.stopped`` says why. Ctrl-C keeps the steps planned so far.

The scenarios (the paper's task with rolling contacts, ~1 ms a step, unless said otherwise):

- too little friction: ``contact.mu = 0.05`` with ``limits.force_max = 2 N`` cannot hold the cylinder
  once the contacts have rolled (~step 60): friction (and the force bound) would have to give;
- a speed the joint velocity limits cannot reach: ``limits.velocity = 0.05 rad/s`` (~step 6);
- a joint limit in the way: finger III's joints 3 and 4 may not go below 1.2 and 0.7 rad (~step 70);
- a contact rolled off its fingertip: ``motion.peak = 3 rad/s`` turns the cylinder 2.25 rad, finger
  III's contact leaves its hemisphere (beta < 0, ~step 110);
- a singular contact: a flat fingertip on the cylinder (a line contact, Python API: no scenario field
  gives a flat fingertip);
- Ctrl-C: SIGINT to a ``python -m handplan`` process planning 20,000 steps.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from laws import cone_excess, force_parts

from handplan.cli import main
from handplan.results import read_result

ROOT = Path(__file__).resolve().parents[1]
PAPER_LOWER = [-1.5708, -3.1416, -3.1416, -3.1416] * 2 + [-1.5708, -3.1416]


def run_failing(tmp_path, capsys, *args):
    """Run the command; returns (stderr line, result, stopped)."""
    out = tmp_path / "plan.npz"
    capsys.readouterr()
    rc = main(["run", "--modes", "rolling", "-q", "-o", str(out), *args])
    err = capsys.readouterr().err
    assert rc == 3, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("handplan: planning stopped: "), err
    r = read_result(out)
    stopped = r.stopped
    assert stopped is not None
    k = stopped["step"]
    # exactly the finished steps: N step rows, N + 1 states, the last at t = N dt
    assert r.n_steps == k
    assert r.qdot.shape[0] == r.contact_force.shape[0] == r.mode.shape[0] == k
    assert r.q.shape[0] == r.t.shape[0] == k + 1
    assert r.t[-1] == pytest.approx(k * r.meta["dt"])
    assert stopped["time"] == pytest.approx(k * r.meta["dt"])
    assert f"step {k} (t = {stopped['time']:.4g} s)" in lines[0]
    assert f"the {k} steps planned before are saved in {out}" in lines[0]
    assert stopped["message"] in lines[0]
    assert np.all(np.isfinite(r.q)) and np.abs(r.gap).max() <= r.meta["scenario"]["contact"]["tolerance"]
    return lines[0], r, stopped


def test_too_little_friction(tmp_path, capsys):
    line, r, stopped = run_failing(tmp_path, capsys, "--set", "contact.mu=0.05", "--set", "limits.force_max=2.0")
    assert stopped["reason"] == "infeasible" and stopped["error"] == "InfeasibleStepError"
    assert stopped["step"] > 10  # a failure of the motion, not of the start
    assert "friction" in stopped["groups"]
    assert "the constraints that cannot be met together: friction" in line
    assert re.search(r"mu >= [0-9.]+ would do \(contact.mu = 0.05\)", line), line
    assert "contact 0 (finger I)" in line
    # until then the forces stayed in the cone and within the bound
    fn, ft, _ = force_parts(r)
    assert cone_excess(ft, fn, 0.05).max() <= 1e-9 and fn.max() <= 2.0 + 1e-9


def test_speed_the_joint_velocity_limits_cannot_reach(tmp_path, capsys):
    line, r, stopped = run_failing(tmp_path, capsys, "--steps", "40", "--set", "limits.velocity=0.05")
    assert stopped["reason"] == "infeasible"
    assert stopped["groups"] == ["velocity limits"]
    need = float(re.search(r"this step needs limits.velocity >= ([0-9.e+-]+) rad/s", line).group(1))
    assert 0.05 < need < 0.1
    assert "finger3_joint3" in line
    assert np.abs(r.qdot).max() <= 0.05 + 1e-9


def test_a_joint_limit_blocks_the_motion(tmp_path, capsys):
    lower = PAPER_LOWER + [1.2, 0.7]
    line, r, stopped = run_failing(tmp_path, capsys, "--set", f"limits.joint_lower={lower}")
    assert stopped["reason"] == "infeasible"
    assert stopped["groups"] == ["joint limits"]
    assert "finger3_joint3 (at its lower limit 1.2 rad)" in line
    assert "widen the joint limits" in line
    assert r.q[:, 10].min() >= 1.2 - 1e-9 and r.q[:, 11].min() >= 0.7 - 1e-9
    assert min(r.q[-1, 10] - 1.2, r.q[-1, 11] - 0.7) < 0.01  # a joint at its limit


def test_a_contact_rolls_off_its_fingertip(tmp_path, capsys):
    line, r, stopped = run_failing(tmp_path, capsys, "--steps", "300", "--set", "motion.peak=3.0")
    assert stopped["reason"] == "surface-domain"
    assert stopped["contact"] == 2 and stopped["finger"] == "finger III"
    assert "contact 2 (finger III) leaves the fingertip's surface (hemisphere: beta = -" in line
    assert r.u_finger[-1, 2, 1] < 0.05  # beta was near the hemisphere's rim (beta = 0)
    assert r.u_finger[0, 2, 1] == pytest.approx(np.pi / 2, abs=1e-3)  # it started at the distal point


def _flat_fingertip_planner(build_planner=None):
    """The paper's task with finger I's hemisphere replaced by a flat pad at its distal point: a line contact
    with the cylinder, whose relative curvature is singular along the cylinder's axis. The step QP is solved
    by PIQP: ProxSuite's pipeline rejects this degenerate QP in some runs (then the step stops as infeasible,
    diagnosed "solver", before the contact update that finds the singularity)."""
    from handplan.geometry.surfaces import Plane
    from handplan.model.hand import Fingertip, HandModel
    from handplan.planner import Planner
    from handplan.scenario import load_scenario

    if build_planner is None:
        from handplan.scenario import build_planner
    base = build_planner(load_scenario(overrides={"planner.modes": "rolling", "planner.steps": 5})[0])
    tips = list(base.hand.fingertips)
    chart = np.column_stack(([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]))  # pad normal: the link's x
    tips[0] = Fingertip(tips[0].link, Plane((0.02, 0.02)), centre=[0.01, 0.0, 0.0], rotation=chart, name="finger I")
    hand = HandModel(base.hand.urdf_path, tips)
    return Planner(hand, base.obj, base.motion, base.q0, base.objectives, base.limits, base.settings, "piqp",
                   scenario=base.scenario)


def test_a_singular_contact(tmp_path, capsys, monkeypatch):
    import handplan.scenario

    real = handplan.scenario.build_planner
    monkeypatch.setattr(handplan.scenario, "build_planner",
                        lambda resolved, base_dir=None: _flat_fingertip_planner(real))
    line, r, stopped = run_failing(tmp_path, capsys)
    assert stopped["reason"] == "singular-contact" and stopped["error"] == "SingularContactError"
    assert stopped["contact"] == 0 and stopped["finger"] == "finger I"
    assert "contact 0 (finger I): the relative curvature form K_o + R_psi K_f R_psi is singular" in line
    assert "line contact" in line


def test_planner_run_raise_mode_carries_the_saved_result(tmp_path):
    """The Python API: ``on_stop="raise"`` raises the planning error after saving, with ``.result``."""
    from handplan.exceptions import InfeasibleStepError
    from handplan.scenario import build_planner, load_scenario

    planner = build_planner(load_scenario(overrides={"planner.modes": "rolling", "planner.steps": 40,
                                                     "limits.velocity": 0.05})[0])
    with pytest.raises(InfeasibleStepError) as info:
        planner.run(out=tmp_path / "p.npz")
    err = info.value
    assert err.groups == ["velocity limits"] and err.step == err.result.n_steps > 0
    assert read_result(tmp_path / "p.npz").stopped["step"] == err.step


# --------------------------------------------------------------------------------------------------
# Ctrl-C

@pytest.mark.skipif(sys.platform == "win32", reason="a pty and SIGINT")
def test_ctrl_c_keeps_the_steps_planned_so_far(tmp_path):
    """SIGINT to a process planning 20,000 rolling steps, once its progress bar (on a pty) shows planning
    has started: exit code 130, and the file holds the finished steps with meta.stopped.reason ==
    "interrupted"."""
    import pty

    out = tmp_path / "long.npz"
    master, slave = pty.openpty()
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "handplan", "run", "--modes", "rolling", "--steps", "20000",
                             "-o", str(out)], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave,
                            cwd=tmp_path, env=env)
    os.close(slave)
    seen, done = b"", 0
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline:
            try:
                chunk = os.read(master, 4096)
            except OSError:
                break
            if not chunk:
                break
            seen += chunk
            counts = re.findall(rb"(\d+)/20000 ?(?:steps|\[)", seen)  # the bar (tqdm): "200/20000 [00:01<..."
            if counts and int(counts[-1]) >= 200:
                done = int(counts[-1])
                break
        assert done, seen.decode(errors="replace")
        proc.send_signal(signal.SIGINT)
        rest = b""
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:
                break
            if not chunk:
                break
            rest += chunk
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    text = rest.decode(errors="replace")
    assert proc.returncode == 130, text
    assert "Traceback" not in text and "interrupted" in text
    r = read_result(out)
    stopped = r.stopped
    assert stopped["reason"] == "interrupted"
    assert done <= r.n_steps == stopped["step"] < 20000
    assert r.q.shape[0] == r.n_steps + 1
    assert f"the {r.n_steps} steps planned so far are saved in {out}" in text
    assert [p.name for p in tmp_path.iterdir()] == ["long.npz"]  # no temporary file left


def test_a_feasible_step_the_solver_rejects_is_not_blamed_on_the_scenario(tmp_path, capsys, monkeypatch):
    """When the mode selection declares a step infeasible that is not (here: a selector that refuses step 3;
    in practice the elastic-equilibrium penalty or ProxSuite failing), the diagnosis re-solves it, finds it
    feasible and says so (group "solver") instead of naming constraints that are not in the way."""
    from handplan.step import selection as modes
    real = modes.ModeSelector.select

    def refuse_step_3(self, prep):
        sel = real(self, prep)
        if prep.state.step != 3:
            return sel
        bad = sel.best._replace(status="infeasible")
        return sel._replace(best=bad, infeasible=bad)

    monkeypatch.setattr(modes.ModeSelector, "select", refuse_step_3)
    line, r, stopped = run_failing(tmp_path, capsys, "--steps", "10")
    assert stopped["step"] == 3 and stopped["groups"] == ["solver"]
    assert "the step is feasible, but the planner's QP rejected it" in line
    assert "cannot be met together" not in line
