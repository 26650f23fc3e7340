"""Sweeps that lose their workers, and hostile sweep files (docs/bad-input.md, docs/sweeps.md).

The clusters here are real: a ``dask scheduler`` process on 127.0.0.1 and ``dask worker`` processes,
killed with SIGKILL; the sweep is the ``handplan sweep`` command in its own process.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from handplan.cli import main  # noqa: E402
from handplan.results import read_result  # noqa: E402
from handplan.sweep import NoWorkerError, SweepError, load_sweep, run_sweep  # noqa: E402

# Six cases of the paper's task, 200 rolling steps each (about a second each on one core).
SIX = """
[set]
planner.steps = 200
"planner.modes" = "rolling"
[grid]
"contact.mu" = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8]
"""
TWO = """
[set]
planner.steps = 5
[grid]
"contact.mu" = [0.3, 0.7]
"""


def _start(args, log: Path) -> subprocess.Popen:
    """A Dask process in its own session (so that killing its group kills its children: a worker's nanny)."""
    with open(log, "w") as f:
        return subprocess.Popen([sys.executable, "-m", *args], stdout=f, stderr=subprocess.STDOUT,
                                start_new_session=True)


def _kill(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)


@pytest.fixture
def scheduler_process(tmp_path):
    """A Dask scheduler on 127.0.0.1 (a free port), with no worker: (its address, its process)."""
    info = tmp_path / "scheduler.json"
    proc = _start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                   "--scheduler-file", str(info)], tmp_path / "scheduler.log")
    try:
        for _ in range(600):  # start-up: a few seconds
            if info.is_file() and info.stat().st_size:
                try:
                    address = json.loads(info.read_text())["address"]
                    break
                except (ValueError, KeyError):
                    pass
            assert proc.poll() is None, (tmp_path / "scheduler.log").read_text()
            time.sleep(0.1)
        else:
            pytest.fail("the Dask scheduler did not start: " + (tmp_path / "scheduler.log").read_text())
        yield address, proc
    finally:
        _kill(proc)


@pytest.fixture
def scheduler(scheduler_process):
    """The address of a Dask scheduler on 127.0.0.1 with no worker."""
    return scheduler_process[0]


def _worker(address: str, log: Path) -> subprocess.Popen:
    """A worker process (one thread) registered with the scheduler at ``address``."""
    from distributed import Client

    proc = _start(["distributed.cli.dask_worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard"],
                  log)
    with Client(address, timeout="30s") as client:
        client.wait_for_workers(1, timeout=120)
    return proc


def _until_first_case(sweep: subprocess.Popen) -> list:
    """The sweep command's stderr lines up to its first finished case (not a terminal: a line per case)."""
    lines = []
    for line in sweep.stderr:
        lines.append(line)
        if line.startswith("[1/"):
            break
    return lines


def _table(out: Path) -> list:
    with open(out / "sweep.csv", newline="") as f:
        return list(csv.DictReader(f))


def _sweep_command(sweep_file, out, address, *extra) -> list:
    return [sys.executable, "-m", "handplan", "sweep", str(sweep_file), "-o", str(out), "--scheduler", address,
            *extra]


@pytest.mark.slow  # a real cluster whose workers are killed, then a rerun (~20 s)
def test_a_sweep_whose_workers_are_all_killed_stops_and_keeps_the_finished_cases(tmp_path, scheduler):
    sweep_file = tmp_path / "six.toml"
    sweep_file.write_text(SIX)
    out = tmp_path / "out"
    worker = _worker(scheduler, tmp_path / "worker.log")
    sweep = subprocess.Popen(_sweep_command(sweep_file, out, scheduler, "--worker-timeout", "4"),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = _until_first_case(sweep)
        _kill(worker)  # the only worker, and its nanny: no live worker left
        stdout, rest = sweep.communicate(timeout=300)
    finally:
        if sweep.poll() is None:
            sweep.kill()
        _kill(worker)
    err = "".join(lines) + rest
    assert sweep.returncode == 3, err
    assert "Traceback" not in err
    assert "sweep: no live worker; stopping in 4 s unless one joins" in err
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"handplan: sweep stopped: no live Dask worker for 4 s on the Dask scheduler {scheduler}")
    assert "not run: start workers and rerun" in last
    rows = _table(out)
    finished = [r for r in rows if r["status"] == "ok"]
    assert {r["status"] for r in rows} == {"ok", "not-run"}
    assert 1 <= len(finished) < 6
    assert f"{len(finished)} of 6 cases finished" in last and f"{6 - len(finished)} not run" in last
    # every finished case is on disk, whole; nothing else is (no partial file)
    assert sorted(p.name for p in (out / "cases").iterdir()) == sorted(f"{r['case_id']}.npz" for r in finished)
    for r in finished:
        res = read_result(out / r["file"])
        assert res.n_steps == 200 and not res.stopped and res.meta["sweep"]["case_id"] == r["case_id"]
    kept = {p.name: p.stat().st_mtime_ns for p in (out / "cases").iterdir()}
    # a new worker and a rerun do the rest, the finished cases untouched
    worker = _worker(scheduler, tmp_path / "worker2.log")
    try:
        again = subprocess.run(_sweep_command(sweep_file, out, scheduler, "-q"), capture_output=True, text=True,
                               timeout=300)
    finally:
        _kill(worker)
    assert again.returncode == 0, again.stderr
    assert [r["status"] for r in _table(out)] == ["ok"] * 6
    assert {n: m for n, m in ((p.name, p.stat().st_mtime_ns) for p in (out / "cases").iterdir()) if n in kept} == kept


def test_a_scheduler_without_workers_stops_after_the_timeout(tmp_path, scheduler, capsys):
    sweep_file = tmp_path / "two.toml"
    sweep_file.write_text("worker_timeout = 1\n" + TWO)
    assert load_sweep(sweep_file).worker_timeout == 1.0
    calls = []
    with pytest.raises(NoWorkerError) as info:  # the sweep file's timeout
        run_sweep(sweep_file, tmp_path / "out", scheduler=scheduler, on_workers=lambda n, t: calls.append((n, t)))
    e = info.value
    assert (e.timeout, e.finished, e.not_run, e.reason) == (1.0, 0, 2, "no-worker")
    assert e.where == f"the Dask scheduler {scheduler}"
    assert calls == [(0, 1.0)]
    assert [r["status"] for r in _table(tmp_path / "out")] == ["not-run", "not-run"]
    assert list((tmp_path / "out" / "cases").iterdir()) == []
    with pytest.raises(NoWorkerError) as info:  # the argument over the file's
        run_sweep(sweep_file, tmp_path / "out", scheduler=scheduler, worker_timeout=0.5)
    assert info.value.timeout == 0.5
    # the command: exit 3, one line (and --json's error record)
    sweep_file.write_text(TWO)
    code = main(["sweep", str(sweep_file), "-o", str(tmp_path / "out"), "--scheduler", scheduler,
                 "--worker-timeout", "0.5", "--json"])
    assert code == 3
    captured = capsys.readouterr()
    record = json.loads(captured.out)
    assert record["exit_code"] == 3 and record["error"].startswith("sweep stopped: no live Dask worker for 0.5 s")
    assert captured.err.strip().splitlines()[-1] == f"handplan: {record['error']}"


@pytest.mark.parametrize("value", ["0", "-1", '"60"', "true", "nan", "inf", "1e9"])
def test_a_bad_worker_timeout_in_the_sweep_file_is_named(tmp_path, value):
    sweep_file = tmp_path / "s.toml"
    sweep_file.write_text(f"worker_timeout = {value}\n" + TWO)
    with pytest.raises(SweepError, match=r"'worker_timeout' must be a number of seconds in \(0, 604800\]"):
        load_sweep(sweep_file)


@pytest.mark.parametrize("value", ["abc", "0", "-5", "nan"])
def test_a_bad_worker_timeout_option_is_one_line(tmp_path, value, capsys):
    sweep_file = tmp_path / "s.toml"
    sweep_file.write_text(TWO)
    assert main(["sweep", str(sweep_file), "-o", str(tmp_path / "out"), f"--worker-timeout={value}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "argument --worker-timeout: must be a number of seconds" in err[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text, line", [
    ('[set]\n"contact.axes" = ' + "[" * 1000 + "]" * 1000 + "\n", 2),
    ("[" + ".".join(["a"] * 100_000) + "]\n", 1),
])
def test_a_deeply_nested_sweep_file_is_refused_before_it_is_parsed(tmp_path, text, line, capsys):
    sweep_file = tmp_path / "deep.toml"
    sweep_file.write_text(text)
    with pytest.raises(SweepError, match=f"line {line}: nests .* levels deep"):
        load_sweep(sweep_file)
    assert main(["sweep", str(sweep_file), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"handplan: {sweep_file}: line {line}: nests")


@pytest.mark.slow  # a Dask scheduler, a worker and a sweep in processes of their own: about 5 s
def test_a_lost_scheduler_makes_the_unfinished_cases_error_rows(tmp_path, scheduler_process):
    """Not a lost worker: Dask cancels every job at once; they are error rows (exit 1), retried by a rerun."""
    address, proc = scheduler_process
    sweep_file = tmp_path / "six.toml"
    sweep_file.write_text(SIX)
    out = tmp_path / "out"
    worker = _worker(address, tmp_path / "worker.log")
    try:
        sweep = subprocess.Popen(_sweep_command(sweep_file, out, address, "--worker-timeout", "600"),
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            lines = _until_first_case(sweep)
            _kill(proc)  # the scheduler
            stdout, rest = sweep.communicate(timeout=300)  # well before the 600 s of --worker-timeout
        finally:
            if sweep.poll() is None:
                sweep.kill()
    finally:
        _kill(worker)
    err = "".join(lines) + rest
    assert sweep.returncode == 1, err
    assert "Traceback" not in err and "no live Dask worker" not in err
    rows = _table(out)
    assert {r["status"] for r in rows} == {"ok", "error"}
    finished = [r for r in rows if r["status"] == "ok"]
    assert sorted(p.name for p in (out / "cases").iterdir()) == sorted(f"{r['case_id']}.npz" for r in finished)
    assert f"6 cases: {len(finished)} ok, {6 - len(finished)} error" in stdout


@pytest.mark.slow  # a real local cluster interrupted mid-way (~25 s)
def test_ctrl_c_of_a_sweep_prints_no_dask_noise(tmp_path):
    """Ctrl-C cancels the workers' jobs: one line from handplan, exit 130, none of Dask's per-job
    'ended with CancelledError' warnings from the worker processes."""
    import signal
    import subprocess
    import time

    sweep = tmp_path / "s.toml"
    sweep.write_text('[set]\n"planner.modes" = "general"\n"planner.steps" = 200\n'
                     '[grid]\n"contact.mu" = [0.3, 0.4, 0.5, 0.6, 0.8, 1.0]\n')
    p = subprocess.Popen([sys.executable, "-m", "handplan", "sweep", str(sweep), "-o", str(tmp_path / "out")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not list((tmp_path / "out" / "cases").glob("*")) and time.monotonic() < deadline:
        time.sleep(0.5)  # wait until the cluster works on the cases
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "CancelledError" not in err and "WARNING" not in err, err
    assert "sweep interrupted" in err
