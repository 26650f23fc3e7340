"""The command line's conventions: help, --version, global options anywhere, choices in the usage,
exit codes in --help, --json, -q, shell completion, bench outside a checkout, and the one-line install
hints of missing extras.

The command runs in a subprocess where its output is what is checked; the JSON summary is compared
with the saved file read by numpy alone.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from handplan.cli import main

ROOT = Path(__file__).resolve().parents[1]


def handplan(*args, cwd=None):
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "handplan", *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=300)


def test_no_arguments_prints_the_help_and_exits_0():
    p = handplan()
    assert p.returncode == 0 and p.stderr == ""
    assert p.stdout.startswith("usage: handplan") and "run" in p.stdout and "exit codes:" in p.stdout


def test_version():
    from handplan import __version__

    p = handplan("--version")
    assert p.returncode == 0 and p.stdout.strip() == f"handplan {__version__}"


def test_usage_lists_the_choices_and_help_the_exit_codes():
    p = handplan("run", "--help")
    assert p.returncode == 0
    usage = p.stdout.split("\n\n", 1)[0]
    assert "{general,rolling,pure-rolling}" in usage
    assert "{min-force,min-slip,min-joint-velocity,min-joint-acceleration}" in usage
    assert "proxsuite" in usage and "daqp" in usage
    for code in ("0", "1", "2", "3", "130", "143", "129"):
        assert f"\n  {code} " in p.stdout, code
    assert "-v, --verbose" in p.stdout and "--json" in p.stdout


def test_a_bad_option_is_one_line_and_exit_2():
    p = handplan("run", "--modes", "fast")
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("handplan: ") and "pure-rolling" in p.stderr


def test_json_summary_after_the_subcommand_matches_the_file(tmp_path):
    out = tmp_path / "p.npz"
    p = handplan("run", "--steps", "3", "-o", str(out), "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)  # stdout is the JSON document alone
    with np.load(out, allow_pickle=False) as z:
        qdot, dt = z["qdot"], json.loads(str(z["meta"][()]))["dt"]
        assert summary["steps"] == len(qdot) == 3
        assert summary["joint_velocity_cost"] == pytest.approx(float(np.sum(qdot ** 2)) * dt, rel=1e-12)
        assert summary["max_abs_gap"] == pytest.approx(float(np.abs(z["gap"]).max()), rel=1e-12)
    assert summary["path"] == str(out) and summary["exit_code"] == 0 and summary["stopped"] is None


@pytest.mark.slow  # three planning processes: about 5 s
def test_global_options_before_or_after_the_subcommand(tmp_path):
    before = handplan("-q", "run", "--steps", "1", "-o", str(tmp_path / "a.npz"), cwd=tmp_path)
    after = handplan("run", "--steps", "1", "-o", str(tmp_path / "b.npz"), "-q", cwd=tmp_path)
    for p in (before, after):
        assert p.returncode == 0 and p.stdout == "" and p.stderr == ""
    loud = handplan("run", "--steps", "1", "-o", str(tmp_path / "c.npz"), cwd=tmp_path)
    assert "1 steps" in loud.stdout or "planned 1 steps" in loud.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text("[contact]\nmu = -1\n")
    verbose = handplan("run", str(bad), "-v", cwd=tmp_path)
    assert verbose.returncode == 2 and "Traceback" in verbose.stderr


def test_json_error_is_machine_readable(tmp_path):
    p = handplan("run", str(tmp_path / "missing.toml"), "--json", cwd=tmp_path)
    assert p.returncode == 2
    doc = json.loads(p.stdout)
    assert doc["exit_code"] == 2 and "missing.toml" in doc["error"]


def test_bash_completion_script():
    p = handplan("completion", "bash")
    assert p.returncode == 0
    assert "complete" in p.stdout and "reproduce" in p.stdout and "pure-rolling" in p.stdout


def test_bench_outside_a_checkout_says_what_works(monkeypatch, capsys, tmp_path):
    from handplan.cli import options as cli_options
    monkeypatch.setattr(cli_options, "find_checkout", lambda start=None: None)
    assert main(["bench", "-o", str(tmp_path / "bench")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "python -m benchmarks" in err and 'pip install ".[bench]"' in err


def test_find_checkout_finds_a_source_tree(tmp_path):
    from handplan.cli.options import find_checkout

    assert find_checkout(ROOT / "docs") == ROOT  # this checkout
    fake = tmp_path / "src"
    (fake / "benchmarks").mkdir(parents=True)
    (fake / "benchmarks" / "__main__.py").write_text("")
    (fake / "pyproject.toml").write_text('[project]\nname = "handplan"\n')
    assert find_checkout(fake / "benchmarks") in (fake, ROOT)


# --- missing extras: one line with the install command, exit 2 ------------------------------------
def _one_line_hint(capsys, extra):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f'pip install "handplan[{extra}]"' in err, err
    assert "Traceback" not in err


def test_sweep_without_dask_gives_the_install_hint(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)
    sweep = tmp_path / "s.toml"
    sweep.write_text('[set]\n"planner.steps" = 1\n')
    assert main(["sweep", str(sweep), "-o", str(tmp_path / "out")]) == 2
    _one_line_hint(capsys, "sweep")


def test_a_solver_of_the_extra_not_installed_gives_the_hint(monkeypatch, capsys, tmp_path):
    import qpsolvers

    monkeypatch.setattr(qpsolvers, "available_solvers", [s for s in qpsolvers.available_solvers if s != "osqp"])
    assert main(["run", "--solver", "osqp", "--steps", "1", "-o", str(tmp_path / "o.npz")]) == 2
    _one_line_hint(capsys, "solvers")


def test_allegro_without_example_robot_data_gives_the_hint(monkeypatch, capsys, tmp_path):
    from handplan.model import catalogue as hands
    monkeypatch.setattr(hands, "_erd_candidates", lambda: iter(()))
    for fn in vars(hands).values():  # cached lookups
        if hasattr(fn, "cache_clear"):
            fn.cache_clear()
    assert main(["run", str(ROOT / "examples" / "allegro_sphere.toml"), "--steps", "1",
                 "-o", str(tmp_path / "o.npz")]) == 2
    _one_line_hint(capsys, "hands")
