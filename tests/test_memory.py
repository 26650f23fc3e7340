"""Flat memory: a long run grows by the bytes it saves, not more (docs/memory.md).

The bytes saved per step are read back from the written plan; the growth is measured (tracemalloc in this
process, the resident memory of another process), never taken from the planner's own accounting.
"""

from __future__ import annotations

import gc
import json
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from handplan.scenario import build_planner, load_scenario

ROOT = Path(__file__).resolve().parents[1]
#: The target: growth per step at most this times the bytes saved per step.
TARGET = 1.2
#: A rolling run of the paper's task that plans every step (motion.repeat at a slow rate: docs/memory.md).
LONG = {"planner.modes": "rolling", "motion.repeat": True, "motion.peak": 0.002}


def _saved_bytes_per_step(path: Path) -> int:
    """One row of every array of the plan file: what one more step adds to it."""
    with np.load(path) as z:
        return int(sum(z[k][0].nbytes for k in z.files if k != "meta"))


def _traced_run(planner, steps: int, path: Path) -> dict:
    """Plan ``steps`` steps under tracemalloc: what is allocated and alive at the last step, the peak of the
    end of the run (the plan made from the recorded rows and saved), and what the result keeps."""
    marks = {}

    def progress(done, total):
        if done == total:
            gc.collect()
            marks["last_step"] = tracemalloc.get_traced_memory()[0]
            tracemalloc.reset_peak()

    gc.collect()
    tracemalloc.start()
    try:
        result = planner.run(steps=steps, out=path, progress=progress)
        marks["save_peak"] = tracemalloc.get_traced_memory()[1]
        gc.collect()
        marks["kept"] = tracemalloc.get_traced_memory()[0]  # the result is alive
    finally:
        tracemalloc.stop()
    assert result.n_steps == steps and not result.stopped
    return marks


@pytest.mark.slow  # a long traced run (~20 s)
def test_a_long_run_grows_by_the_bytes_it_saves(tmp_path):
    """Every Python and NumPy allocation (tracemalloc) of two rolling runs, 100 and 600 steps: what the longer
    one keeps (the plan it returns, with everything else still allocated) grows by at most 1.2x the saved
    bytes per step, and so does the peak of making and saving the plan (no copy of the recorded arrays).

    About 15 s (tracemalloc slows each step about 7 times). The long run's resident memory:
    ``test_the_resident_memory_of_a_long_run_grows_by_the_bytes_it_saves``.
    """
    resolved, _ = load_scenario(overrides=LONG)
    planner = build_planner(resolved)
    planner.run(steps=5)  # the first steps' one-off allocations (lazy imports, solver workspaces)
    short = _traced_run(planner, 100, tmp_path / "short.npz")
    long = _traced_run(planner, 600, tmp_path / "long.npz")
    row = _saved_bytes_per_step(tmp_path / "long.npz")
    assert row > 800  # the paper's hand: 12 joints, 3 contacts; 904 bytes a step
    kept = (long["kept"] - short["kept"]) / 500
    assert 0.9 * row <= kept <= TARGET * row, f"{kept:.0f} B per step kept for {row} B saved"
    # making and saving the plan: its peak over what the last step had, per step (the largest array is
    # written through one buffer of its size, 96 of the 904 bytes: about 0.1)
    save = ((long["save_peak"] - long["last_step"]) - (short["save_peak"] - short["last_step"])) / 500
    assert save <= (TARGET - 1) * row, f"{save:.0f} B per step to save {row} B"


@pytest.mark.slow  # 20,000 steps: about a minute
def test_the_resident_memory_of_a_long_run_grows_by_the_bytes_it_saves(tmp_path):
    """The benchmark (``python -m benchmarks.memory``), in its own process: its resident memory, sampled
    every 500 steps over 20,000 rolling steps, grows by at most 1.2x the saved bytes per step, and making
    and saving the plan adds at most 0.2x its arrays' bytes to the peak (a recorder whose rows are joined at
    the end doubled it: the process kept the freed pieces)."""
    out = tmp_path / "memory"
    p = subprocess.run([sys.executable, "-m", "benchmarks.memory", "-o", str(out), "--steps", "20000",
                        "--every", "500"], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr
    s = json.loads((out / "memory.json").read_text())
    assert s["steps"] == 20000 and s["stopped"] is None
    assert s["saved_bytes_per_step"] > 800
    assert 0 < s["rss_growth_bytes_per_step"] <= TARGET * s["saved_bytes_per_step"], s["ratio"]
    rss = s["samples"]["rss_bytes"]
    assert len(rss) == 41 and rss[-1] - rss[0] > 20000 * s["saved_bytes_per_step"] * 0.5  # the RSS does grow
    assert s["save_ratio"] <= TARGET - 1, s["save_ratio"]
    assert (out / "memory.png").stat().st_size > 10_000
    assert not (out / "memory-plan.npz").exists()
