"""Every ``examples/*.py`` runs, shortened (a few steps, given as its argument), in a fresh folder, and
writes what it says it writes (read back here with numpy, csv and tomllib)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
STEPS = 3

#: Each example, the files it writes and a fragment of its output. A new example needs an entry here.
SCRIPTS = {
    "one_call.py": (["paper-min-force.npz"], "3 steps"),
    "custom_objective.py": ([], "finger III normal force over 3 steps"),
    "friction_sweep.py": ([], "mu = 1.00"),
    "allegro.py": (["allegro.npz"], "normal force"),
    "export.py": (["min-force.toml", "min-force.csv", "min-force.json"], "wrote min-force.toml"),
    "dask_sweep.py": (["friction-sweep/sweep.csv"], "table:"),
}


def run(name, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, str(EXAMPLES / name), str(STEPS)], capture_output=True, text=True,
                          cwd=tmp_path, env=env, timeout=600)


def test_every_example_script_is_run_here():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(SCRIPTS)


@pytest.mark.parametrize("name", list(SCRIPTS))
def test_example_runs(name, tmp_path):
    p = run(name, tmp_path)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    files, fragment = SCRIPTS[name]
    assert fragment in p.stdout, p.stdout
    for f in files:
        assert (tmp_path / f).is_file(), f
    for f in files:
        if f.endswith(".npz"):
            with np.load(tmp_path / f, allow_pickle=False) as z:
                assert z["qdot"].shape[0] == STEPS
        if f.endswith(".csv") and f.startswith("min-force"):
            with open(tmp_path / f, newline="") as fh:
                assert len(list(csv.DictReader(fh))) == STEPS + 1
        if f == "friction-sweep/sweep.csv":
            with open(tmp_path / f, newline="") as fh:
                rows = list(csv.DictReader(fh))
            assert [r["status"] for r in rows] == ["ok"] * 3


def test_exported_scenario_plans_again(tmp_path):
    assert run("export.py", tmp_path).returncode == 0
    from handplan.cli import main
    from handplan.results import read_result

    assert main(["run", str(tmp_path / "min-force.toml"), "-q", "-o", str(tmp_path / "again.npz")]) == 0
    again = read_result(tmp_path / "again.npz")
    assert again.n_steps == STEPS and again.meta["scenario"]["planner"]["objective"] == "min-force"
