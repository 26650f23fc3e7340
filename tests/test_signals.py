"""Stop signals to a real ``handplan run`` process: the finished steps are kept whatever the signal.

Each test starts ``python tests/_signal_driver.py run ...`` (the ``handplan`` command, with hooks that
print ``STEP n`` after each step and can hold the process at a chosen point until the test writes a
line to its stdin), sends real signals with ``os.kill`` when the process says it has reached that
point, and reads the saved file back with :func:`handplan.results.read_result`. Nothing is timed: the
test waits for the process's own words.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from handplan.results import partfiles, read_result, write_result

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

ROOT = Path(__file__).resolve().parents[1]
DRIVER = Path(__file__).with_name("_signal_driver.py")
RUN = ["run", "--steps", "5000", "-q"]


def start(tmp_path, *args, hold: str | None = None) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    if hold:
        env["HANDPLAN_TEST_HOLD"] = hold
    return subprocess.Popen([sys.executable, str(DRIVER), *args], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=tmp_path, env=env, text=True)


def wait_for(proc: subprocess.Popen, word: str, steps: int = 0) -> list[str]:
    """Read the process's stdout until a line starting with ``word`` (and, for STEP, a count >= ``steps``)."""
    seen = []
    for line in proc.stdout:
        seen.append(line)
        if line.startswith(word) and (word != "STEP" or int(line.split()[1]) >= steps):
            return seen
    raise AssertionError(f"the process ended before saying {word!r}: {''.join(seen)}{proc.stderr.read()}")


def finish(proc: subprocess.Popen) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, err


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129)],
                         ids=["SIGINT", "SIGTERM", "SIGHUP"])
def test_a_stop_signal_keeps_the_finished_steps(tmp_path, sig, code):
    out = tmp_path / "p.npz"
    proc = start(tmp_path, *RUN, "-o", str(out))
    wait_for(proc, "STEP", 20)
    os.kill(proc.pid, sig)
    rc, err = finish(proc)
    assert rc == code, err
    assert "Traceback" not in err
    r = read_result(out)
    assert 20 <= r.n_steps < 5000
    assert r.stopped["reason"] == "interrupted" and r.stopped["signal"] == sig.name
    assert r.stopped["step"] == r.n_steps and r.q.shape[0] == r.n_steps + 1
    assert err.strip().splitlines()[-1] == (f"handplan: {r.stopped['message'].split(': ', 1)[1]}: the {r.n_steps} "
                                            f"steps planned so far are saved in {out}")
    assert [p.name for p in tmp_path.iterdir()] == ["p.npz"]


def test_a_second_signal_during_the_save_does_not_drop_it(tmp_path):
    """SIGTERM, then SIGINT while the file is being written (the process holds there until told): the
    file is written, the exit code and meta.stopped are the first signal's."""
    out = tmp_path / "p.npz"
    proc = start(tmp_path, *RUN, "-o", str(out), hold="save")
    wait_for(proc, "STEP", 10)
    os.kill(proc.pid, signal.SIGTERM)
    wait_for(proc, "HOLD save")
    os.kill(proc.pid, signal.SIGINT)
    os.kill(proc.pid, signal.SIGINT)
    proc.stdin.write("go\n")
    proc.stdin.flush()
    rc, err = finish(proc)
    assert rc == 143, err
    assert "Traceback" not in err
    r = read_result(out)
    assert r.n_steps >= 10 and r.stopped["signal"] == "SIGTERM"


def test_a_signal_during_a_normal_save_comes_after_it(tmp_path):
    """A run that finished its 3 steps gets SIGTERM while saving: the whole plan is saved (nothing
    stopped it), then the signal ends the command with 143."""
    out = tmp_path / "p.npz"
    proc = start(tmp_path, "run", "--steps", "3", "-q", "-o", str(out), hold="save")
    wait_for(proc, "HOLD save")
    os.kill(proc.pid, signal.SIGTERM)
    proc.stdin.write("go\n")
    proc.stdin.flush()
    rc, err = finish(proc)
    assert rc == 143, err
    assert "Traceback" not in err and "SIGTERM" in err
    r = read_result(out)
    assert r.n_steps == 3 and r.stopped is None


def test_ctrl_c_at_start_up_prints_no_traceback(tmp_path):
    """SIGINT while the scenario is being read (before any planning): one line, exit 130, no file."""
    proc = start(tmp_path, *RUN, "-o", str(tmp_path / "p.npz"), hold="load")
    wait_for(proc, "HOLD load")
    os.kill(proc.pid, signal.SIGINT)
    proc.stdin.write("go\n")
    proc.stdin.flush()
    rc, err = finish(proc)
    assert rc == 130, err
    assert "Traceback" not in err
    assert err.strip() == "handplan: interrupted by the user (Ctrl-C, SIGINT)"
    assert list(tmp_path.iterdir()) == []


def test_the_part_file_of_a_killed_run_is_removed_by_the_next_write(tmp_path):
    """SIGKILL while the result is being written leaves a .part file; the next run to the same target
    removes it (and writes its own file)."""
    out = tmp_path / "p.npz"
    proc = start(tmp_path, "run", "--steps", "2", "-q", "-o", str(out), hold="write")
    wait_for(proc, "HOLD write")
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    left = [p.name for p in tmp_path.iterdir()]
    assert len(left) == 1 and left[0].startswith(".p~") and left[0].endswith(".npz.part"), left
    proc = start(tmp_path, "run", "--steps", "2", "-q", "-o", str(out))
    rc, err = finish(proc)
    assert rc == 0, err
    assert [p.name for p in tmp_path.iterdir()] == ["p.npz"]


def test_part_files_of_live_writers_and_other_targets_are_kept(tmp_path):
    r = read_result(_tiny_plan(tmp_path / "seed.npz"))
    host = partfiles._host()
    sleeper = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE)
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    try:
        names = {
            f".p~{host}~{gone.pid}~abc123.npz.part": False,     # its writer has exited: removed
            ".p-a1b2c3d4.npz.part": False,                        # handplan 0.1's form: removed
            f".p~{host}~{sleeper.pid}~abc123.npz.part": True,   # its writer is alive: kept
            f".p~other-host~{gone.pid}~abc123.npz.part": True,  # another host's: kept
            f".q~{host}~{gone.pid}~abc123.npz.part": True,      # another target's: kept
        }
        for name in names:
            (tmp_path / name).write_bytes(b"half")
        write_result(tmp_path / "p.npz", r.arrays, {k: v for k, v in r.meta.items() if k != "format"})
    finally:
        sleeper.communicate(b"")
    for name, kept in names.items():
        assert (tmp_path / name).exists() == kept, name
    assert (tmp_path / "p.npz").is_file()


def _tiny_plan(path: Path) -> Path:
    from handplan.scenario import build_planner, load_scenario

    planner = build_planner(load_scenario(overrides={"planner.steps": 2})[0])
    return planner.run(out=path).path


def test_the_signal_module_restores_the_handlers():
    from handplan.signals import Interrupted, stop_signals

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    with pytest.raises(Interrupted) as info:
        with stop_signals():
            signal.raise_signal(signal.SIGTERM)
            np.zeros(1)  # the handler runs at the next bytecode
    assert info.value.name == "SIGTERM" and info.value.exit_code == 143
    assert {s: signal.getsignal(s) for s in before} == before


def test_an_interrupt_inside_a_compiled_call_is_found_behind_its_system_error():
    """A signal handled while a Numba kernel runs makes the call return as a SystemError chained to the
    interruption: the planner treats it as the interruption (exit 130, steps kept), not as a bug."""
    from handplan.signals import Interrupted, interrupt_in

    ki = Interrupted(signal.SIGINT)
    try:
        try:
            raise ki
        except KeyboardInterrupt as inner:
            raise SystemError("returned a result with an exception set") from inner
    except SystemError as err:
        assert interrupt_in(err) is ki
    assert interrupt_in(ValueError("x")) is None
