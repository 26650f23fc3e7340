"""Parameter sweeps on Dask (handplan.sweep): the sweep file, a run on a local cluster, reruns."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")

from handplan.results import read_result  # noqa: E402
from handplan.scenario import DEFAULT_SCENARIO, load_scenario  # noqa: E402
from handplan.sweep import SweepError, _done_row, _run_case, add_sweep_parser, case_id, load_sweep, run_sweep  # noqa: E402

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "sweep_mu.toml"
UNREACHABLE = "tcp://127.0.0.1:9"  # nothing listens there: a run that needs a cluster would fail

# Four cases of the paper's task, 5 rolling steps each: two that succeed, one infeasible at its first
# step (no friction), one with bad input (a negative friction coefficient).
SWEEP = """
[set]
planner.steps = 5
"planner.modes" = "rolling"
[grid]
"contact.mu" = [0.3, 0.7, 0.0, -1]
"""


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _table(outdir: Path) -> list:
    with open(outdir / "sweep.csv", newline="") as f:
        return list(csv.DictReader(f))


def _mtimes(outdir: Path) -> dict:
    return {p.name: p.stat().st_mtime_ns for p in sorted((outdir / "cases").iterdir())}


# --------------------------------------------------------------------------------- the sweep file


def test_grid_cases_and_set(tmp_path):
    sweep = load_sweep(_write(tmp_path / "s.toml", """
[set]
planner.steps = 5
[grid]
contact.mu = [0.2, 1]
"limits.force_max" = [10.0, 20.0, 30.0]
[[cases]]
"planner.objective" = "min-force"
[[cases]]
planner.objective = "min-joint-velocity"
"""))
    assert sweep.base == DEFAULT_SCENARIO
    assert len(sweep.cases) == 2 * 2 * 3
    assert sweep.keys == ["planner.steps", "planner.objective", "contact.mu", "limits.force_max"]
    first = sweep.cases[0]
    assert first.overrides == {"planner.steps": 5, "planner.objective": "min-force", "contact.mu": 0.2,
                               "limits.force_max": 10.0}
    assert "planner.steps" not in first.params
    assert {c.overrides["contact.mu"] for c in sweep.cases} == {0.2, 1.0}
    assert isinstance(sweep.cases[3].overrides["contact.mu"], float)  # mu = 1 is the case mu = 1.0
    assert len({c.case_id for c in sweep.cases}) == len(sweep.cases)
    # stable ids: the same overrides give the same id, in any order; the slug names the varying values
    o = first.overrides
    assert first.case_id == case_id(dict(reversed(list(o.items()))), first.params)
    assert first.case_id.startswith("mu=0.2_force_max=10.0_objective=min-force-")  # keys sorted


def test_base_is_relative_to_the_sweep_file(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "scn.toml").write_text(DEFAULT_SCENARIO.read_text())
    sweep = load_sweep(_write(tmp_path / "sub" / "s.toml", 'base = "scn.toml"\n'))
    assert sweep.base == (tmp_path / "sub" / "scn.toml").resolve()
    assert len(sweep.cases) == 1 and sweep.cases[0].overrides == {}


@pytest.mark.parametrize("text, match", [
    ('[grid]\n"contact.muu" = [0.1]\n', "did you mean 'contact.mu'"),
    ('[grid]\n"contact.mu" = 0.3\n', "non-empty list"),
    ('[grid]\n"motion.axis" = [1.0, 0.0, 0.0]\n', "list values"),
    ('[grid]\n"contact.mu" = [0.1]\n[[cases]]\n"contact.mu" = 0.2\n', "which \\[grid\\] also sweeps"),
    ('grid_ = 1\n', "unknown key 'grid_'"),
    ('base = "nowhere.toml"\n', "base scenario not found"),
    ('[grid\n', "not valid TOML"),
])
def test_bad_sweep_files(tmp_path, text, match):
    with pytest.raises(SweepError, match=match):
        load_sweep(_write(tmp_path / "s.toml", text))


def test_example_sweep_file():
    sweep = load_sweep(EXAMPLE)
    mus = [c.overrides["contact.mu"] for c in sweep.cases]
    assert mus[0] == 0.2 and mus[-1] == 1.0 and mus == sorted(mus)
    for c in sweep.cases:
        resolved, _ = load_scenario(sweep.base, c.overrides)
        assert resolved["planner"]["objective"] == "min-joint-velocity"
        assert resolved["planner"]["steps"] <= 200


def test_a_scenario_that_does_not_fit_the_hand_is_bad_input():
    resolved, _ = load_scenario(overrides={"grasp.q": [0.0, 0.0], "planner.steps": 2})
    out = _run_case(resolved, "x")
    assert out["status"] == "bad-input" and out["reason"] == "ScenarioError" and "grasp.q" in out["message"]


# --------------------------------------------------------------------------------- a run on Dask


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    sweep_file = _write(root / "s.toml", SWEEP)
    calls = []
    table = run_sweep(sweep_file, root / "out", n_workers=2, progress=lambda d, t, r: calls.append((d, t, r)))
    return sweep_file, root / "out", table, calls


def test_table_rows_and_failures(first_run):
    sweep_file, out, table, calls = first_run
    assert table == out / "sweep.csv"
    rows = _table(out)
    assert [float(r["contact.mu"]) for r in rows] == [0.3, 0.7, 0.0, -1.0]
    assert [r["status"] for r in rows] == ["ok", "ok", "stopped", "bad-input"]
    assert [r["success"] for r in rows] == ["True", "True", "False", "False"]
    assert [r["reason"] for r in rows] == ["", "", "infeasible", "ScenarioError"]
    assert "friction" in rows[2]["message"] and "contact.mu" in rows[3]["message"]
    assert [r["case_id"] for r in rows] == [c.case_id for c in load_sweep(sweep_file).cases]
    for r in rows[:2]:
        assert int(r["steps"]) == 5 and float(r["planned_time"]) == pytest.approx(0.025)
        assert float(r["qdot_sq_dt"]) > 0 and float(r["force_sq_dt"]) > 0
        assert float(r["sliding_share"]) == 0.0  # rolling contacts only
        assert 0 <= float(r["max_abs_gap"]) < 1e-4
    assert rows[2]["steps"] == "0" and rows[3]["steps"] == "" and rows[3]["qdot_sq_dt"] == ""
    # progress: once before the jobs (the bad-input case is recorded without a job), once per job
    assert calls[0] == (1, 4, None)
    assert [d for d, _, _ in calls[1:]] == [2, 3, 4]
    assert sorted(r["status"] for _, _, r in calls[1:]) == ["ok", "ok", "stopped"]


def test_result_files(first_run):
    _, out, _, _ = first_run
    rows = _table(out)
    for r in rows[:3]:
        assert r["file"] == f"cases/{r['case_id']}.npz"
        res = read_result(out / r["file"])
        assert res.meta["sweep"]["case_id"] == r["case_id"]
        assert res.meta["scenario"]["contact"]["mu"] == float(r["contact.mu"])
        assert res.meta["scenario"]["planner"]["modes"] == "rolling"
        dt = res.meta["dt"]
        assert float(r["qdot_sq_dt"]) == pytest.approx(np.sum(res.qdot ** 2) * dt, rel=1e-12)
        assert float(r["force_sq_dt"]) == pytest.approx(np.sum(res.contact_force ** 2) * dt, rel=1e-12)
        assert float(r["objective_total"]) == pytest.approx(np.sum(res.objective), rel=1e-12)
    assert read_result(out / rows[2]["file"]).stopped["reason"] == "infeasible"
    rec = json.loads((out / "cases" / f"{rows[3]['case_id']}.json").read_text())
    assert rec["status"] == "bad-input" and rec["overrides"]["contact.mu"] == -1.0
    assert sorted(p.name for p in (out / "cases").iterdir()) == sorted(Path(r["file"]).name for r in rows)
    assert (out / "sweep_contact.mu.png").stat().st_size > 1000
    pq = pytest.importorskip("pyarrow.parquet")
    t = pq.read_table(out / "sweep.parquet").to_pydict()
    assert t["success"] == [True, True, False, False] and t["contact.mu"] == [0.3, 0.7, 0.0, -1.0]
    assert t["qdot_sq_dt"][3] is None


def test_rerun_does_no_work(first_run, capsys):
    sweep_file, out, _, _ = first_run
    before, text = _mtimes(out), (out / "sweep.csv").read_text()
    calls = []
    # every case is done: no cluster is started or connected to (the address is unreachable)
    run_sweep(sweep_file, out, scheduler=UNREACHABLE, progress=lambda d, t, r: calls.append((d, t, r)))
    assert calls == [(4, 4, None)]
    assert _mtimes(out) == before
    assert (out / "sweep.csv").read_text() == text
    # the command line does the same
    parser = argparse.ArgumentParser()
    add_sweep_parser(parser.add_subparsers())
    args = parser.parse_args(["sweep", str(sweep_file), "-o", str(out), "--scheduler", UNREACHABLE])
    assert args.func(args) == 0
    assert "4 cases: 2 ok, 1 stopped, 1 bad-input" in capsys.readouterr().out
    assert _mtimes(out) == before


def test_stale_or_damaged_cases_are_redone(first_run):
    from distributed import Client, LocalCluster

    sweep_file, out, _, _ = first_run
    rows = _table(out)
    case = load_sweep(sweep_file).cases[0]
    resolved, _ = load_scenario(DEFAULT_SCENARIO, case.overrides)
    assert _done_row(case, out / "cases", "another scenario") is None  # e.g. the base file was edited
    (out / rows[0]["file"]).unlink()
    (out / rows[1]["file"]).write_bytes(b"not an npz")
    before = _mtimes(out)
    calls = []
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        run_sweep(sweep_file, out, scheduler=client, progress=lambda d, t, r: calls.append((d, t, r)))
        assert client.status != "closed"  # a client given by the caller is left open
    assert calls[0] == (2, 4, None) and len(calls) == 3
    assert sorted(r["case_id"] for _, _, r in calls[1:]) == sorted([rows[0]["case_id"], rows[1]["case_id"]])
    after = _mtimes(out)
    for r in rows[2:]:
        name = Path(r["file"]).name
        assert after[name] == before[name]
    assert [r["status"] for r in _table(out)] == ["ok", "ok", "stopped", "bad-input"]
    read_result(out / rows[1]["file"])
