"""Integrity of results: the same input gives a bit-identical result (except ``solve_time``), a failing
write leaves neither a half file nor a temporary one, and a long run's memory stays flat."""

from __future__ import annotations

import gc
import os
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from laws import differing_arrays

from handplan import results
from handplan.cli import main
from handplan.results import read_result, write_result
from handplan.scenario import build_planner, load_scenario

ROOT = Path(__file__).resolve().parents[1]


def assert_identical(a, b):
    assert differing_arrays(a, b) == []
    strip = {"scenario"}  # the scenario records the file it came from
    assert {k: v for k, v in a.meta.items() if k not in strip} == {k: v for k, v in b.meta.items() if k not in strip}
    assert a.meta["scenario"] == b.meta["scenario"]


# --------------------------------------------------------------------------------------------------
# determinism

def test_two_runs_of_the_paper_task_rolling_are_bit_identical(tmp_path):
    """The paper's task, whole (200 steps), with rolling contacts: two runs of the command, bit-identical."""
    for name in ("a", "b"):
        assert main(["run", "--modes", "rolling", "-q", "-o", str(tmp_path / f"{name}.npz")]) == 0
    a, b = read_result(tmp_path / "a.npz"), read_result(tmp_path / "b.npz")
    assert a.n_steps == 200
    assert_identical(a, b)


def test_two_processes_give_bit_identical_results(tmp_path):
    """The paper's task as shipped (general modes), in two separate processes (other heap addresses, a fresh
    import): the same bits."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    for name in ("a", "b"):
        proc = subprocess.run([sys.executable, "-m", "handplan", "run", "--steps", "30", "-q",
                               "-o", str(tmp_path / f"{name}.npz")], capture_output=True, text=True, env=env,
                              timeout=300)
        assert proc.returncode == 0, proc.stderr
    assert_identical(read_result(tmp_path / "a.npz"), read_result(tmp_path / "b.npz"))


def test_two_runs_of_the_paper_task_general_are_bit_identical(tmp_path):
    """The paper's task as shipped (roll or slide, ProxSuite): 60 steps, through the switch to sliding (~15),
    two runs of the command in one process. (ProxSuite's vectorised builds alone are not reproducible to
    the last bit; the planner polishes every solution on its active set: docs/method.md.)"""
    for name in ("a", "b"):
        assert main(["run", "--steps", "60", "-q", "-o", str(tmp_path / f"{name}.npz")]) == 0
    assert_identical(read_result(tmp_path / "a.npz"), read_result(tmp_path / "b.npz"))


# --------------------------------------------------------------------------------------------------
# atomic writes

def _arrays_and_meta():
    planner = build_planner(load_scenario(overrides={"planner.modes": "rolling", "planner.steps": 3})[0])
    r = planner.run()
    return r.arrays, {k: v for k, v in r.meta.items() if k != "format"}


@pytest.mark.parametrize("error", [OSError(28, "No space left on device"), KeyboardInterrupt()],
                         ids=["disk-full", "ctrl-c"])
def test_a_failing_write_leaves_no_file(tmp_path, monkeypatch, error):
    arrays, meta = _arrays_and_meta()
    real_savez = np.savez

    def half_then_fail(f, **payload):
        real_savez(f, **payload)
        f.truncate(f.tell() // 2)  # half of the file is on disk...
        raise error  # ...when the write fails

    monkeypatch.setattr(results.np, "savez", half_then_fail)
    target = tmp_path / "plan.npz"
    with pytest.raises(type(error)):
        write_result(target, arrays, meta)
    assert list(tmp_path.iterdir()) == []  # no target, no temporary file


def test_a_failing_rewrite_keeps_the_old_file(tmp_path, monkeypatch):
    arrays, meta = _arrays_and_meta()
    target = write_result(tmp_path / "plan.npz", arrays, meta)
    before = target.read_bytes()

    def fail(f, **payload):
        f.write(b"PK\x03\x04 half")
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(results.np, "savez", fail)
    with pytest.raises(OSError):
        write_result(target, arrays, meta)
    assert [p.name for p in tmp_path.iterdir()] == ["plan.npz"]
    assert target.read_bytes() == before
    read_result(target)


def test_the_command_reports_a_failing_write(tmp_path, monkeypatch, capsys):
    def fail(f, **payload):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(results.np, "savez", fail)
    out = tmp_path / "plan.npz"
    assert main(["run", "--steps", "2", "--modes", "rolling", "-q", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"handplan: cannot write the result file {out}: No space left on device\n"
    assert list(tmp_path.iterdir()) == []


def test_the_saved_file_round_trips(tmp_path):
    arrays, meta = _arrays_and_meta()
    path = write_result(tmp_path / "plan", arrays, meta)  # .npz is appended
    assert path.name == "plan.npz"
    r = read_result(path)
    for name, a in arrays.items():
        assert np.array_equal(r.arrays[name], a), name


# --------------------------------------------------------------------------------------------------
# memory

@pytest.mark.slow  # a long run
def test_a_long_run_keeps_memory_flat():
    """2000 rolling steps, with tracemalloc on over the last 500 (it slows planning ~10x): what the run
    allocated from step 1500 on and still holds when it returns is the result's arrays and meta, nothing
    that grows with the steps; and a second run leaves nothing behind."""
    planner = build_planner(load_scenario(overrides={"planner.modes": "rolling"})[0])
    planner.run(steps=20)  # imports, caches and solver objects
    marks = {}

    def start_tracing(step, record):
        if step == 1499:
            gc.collect()
            tracemalloc.start()
            marks["start"] = tracemalloc.get_traced_memory()[0]

    try:
        r = planner.run(steps=2000, on_step=start_tracing)
        gc.collect()
        current, peak = tracemalloc.get_traced_memory()
        data = sum(a.nbytes for a in r.arrays.values())
        assert r.n_steps == 2000 and data > 1_500_000
        kept = current - marks["start"] - data
        assert kept < 40_000, (kept, data)  # 500 steps: < 80 bytes a step beyond the result
        assert peak < 6 * data, (peak, data)
        del r
        gc.collect()
        after = tracemalloc.get_traced_memory()[0]
        planner.run(steps=100)
        gc.collect()
        assert tracemalloc.get_traced_memory()[0] - after < 20_000  # no leak from run to run
    finally:
        tracemalloc.stop()
