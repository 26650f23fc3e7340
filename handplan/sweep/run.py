"""A sweep run on Dask (:func:`run_sweep`): the cases resolved on the client, the jobs on the cluster's
workers, and a stop when the cluster has no live worker for ``worker_timeout`` seconds."""

from __future__ import annotations

import hashlib
import os
import sys
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

from handplan.exceptions import ScenarioError
from handplan.folders import output_folder
from handplan.sweep.case import LEAD_COLUMNS, METRIC_COLUMNS, _done_row, _public, _row, _run_case, _sha, _store
from handplan.sweep.spec import (
    DEFAULT_WORKER_TIMEOUT,
    NoWorkerError,
    SweepCase,
    SweepError,
    check_worker_timeout,
    load_sweep,
)
from handplan.sweep.table import _write_csv, _write_parquet, plot_sweep

#: ``progress(done, total, row)`` (:func:`run_sweep`).
Progress = Callable[[int, int, "dict | None"], None]
#: One job: the case, its resolved scenario (set: a case whose scenario failed is no job) and its fingerprint.
Job = tuple[SweepCase, "dict | None", str]

# ------------------------------------------------------------------------------------------- the sweep


def run_sweep(sweep_toml_path: str | os.PathLike, outdir: str | os.PathLike, scheduler: Any = None,
              n_workers: int = 2, progress: Progress | None = None,
              on_cluster: Callable[[str, int | None], None] | None = None,
              worker_timeout: float | None = None,
              on_workers: Callable[[int, float], None] | None = None) -> Path:
    """Run every case of a sweep file on Dask and write the table, the case files and the plots.

    Args:
        sweep_toml_path: The sweep file (module docstring, ``docs/sweeps.md``).
        outdir: Output folder: ``cases/<case-id>.npz|.json``, ``sweep.csv``, ``sweep.parquet`` (with
            pyarrow), ``sweep_<key>.png``.
        scheduler: ``None``: a LocalCluster of ``n_workers`` processes (one thread each) on this machine;
            a scheduler address (``"tcp://host:8786"``); or a ``distributed.Client``, used as is.
        n_workers: Worker processes of the local cluster.
        progress: ``progress(done, total, row)`` once before the jobs run (``row=None``; ``done`` counts the
            cases skipped because an earlier run did them) and after each finished case (its table row).
        on_cluster: ``on_cluster(where, workers)`` once the cluster is up: which cluster (a local one, or
            the scheduler's address) and its number of workers.
        worker_timeout: How long [s] to wait while the cluster has no live worker (all lost, or none
            started yet) before stopping with :class:`NoWorkerError`. Default: the sweep file's
            ``worker_timeout``, else :data:`DEFAULT_WORKER_TIMEOUT` (60 s).
        on_workers: ``on_workers(workers, timeout)`` when the cluster's live workers fall to 0 (the wait
            starts) and when some come back.

    Returns:
        The path of ``sweep.csv``.

    Raises:
        SweepError: An invalid sweep file, ``n_workers`` or ``worker_timeout``. A failing case never
            raises: it is a row of the table (``status``, ``reason``, ``message``). When no case is left
            to run, no cluster is started (nor connected to).
        NoWorkerError: No live worker for ``worker_timeout`` seconds: the finished cases are kept in
            ``cases/`` and the table is written (the others ``not-run``); the plots are not drawn.
    """
    from handplan.scenario import load_scenario

    sweep = load_sweep(sweep_toml_path)
    if scheduler is None and (not isinstance(n_workers, int) or n_workers < 1):
        raise SweepError(f"n_workers must be a positive integer, got {n_workers!r}")
    if worker_timeout is None:
        worker_timeout = DEFAULT_WORKER_TIMEOUT if sweep.worker_timeout is None else sweep.worker_timeout
    worker_timeout = check_worker_timeout(worker_timeout)
    outdir = Path(outdir)
    cases_dir = output_folder(outdir, SweepError, "sweep", subfolders=("cases",)) / "cases"
    base_sha = hashlib.sha256(sweep.base.read_bytes()).hexdigest()

    rows: dict = {}
    todo: list[Job] = []  # (case, resolved, fingerprint)
    for case in sweep.cases:
        try:
            resolved, _ = load_scenario(sweep.base, case.overrides)
            fp, err = _sha(_public(resolved)), None
        except ScenarioError as e:
            resolved, err = None, e
            fp = _sha({"base_sha256": base_sha, "overrides": case.overrides})
        done = _done_row(case, cases_dir, fp)
        if done is not None:
            rows[case.case_id] = done
        elif err is not None:  # bad input found while resolving: recorded without a job
            rows[case.case_id] = _store(case, {"status": "bad-input", "reason": type(err).__name__,
                                               "error": type(err).__name__, "message": str(err)}, cases_dir, fp)
        else:
            todo.append((case, resolved, fp))
    total = len(sweep.cases)
    if progress is not None:
        progress(len(rows), total, None)
    try:
        if todo:
            _run_jobs(todo, rows, cases_dir, scheduler, n_workers, progress, total, on_cluster, worker_timeout,
                      on_workers)
    finally:
        ordered = [rows.get(c.case_id) or _row(c, "not-run") for c in sweep.cases]
        columns = [*LEAD_COLUMNS, *sweep.keys, *METRIC_COLUMNS]
        table = outdir / "sweep.csv"
        _write_csv(table, columns, ordered)
        _write_parquet(outdir / "sweep.parquet", columns, ordered)
    plot_sweep(sweep, ordered, outdir)
    return table


def _live_workers(client: Any, wait: float) -> int:
    """The scheduler's live workers now; 0 when it does not answer within ``wait`` seconds (or is gone)."""
    if client.status not in ("running", "connecting"):
        return 0
    try:
        info = client.sync(client.scheduler.identity, n_workers=0, callback_timeout=wait)
        return int(info.get("n_workers", len(info.get("workers") or {})))
    except Exception:  # noqa: BLE001 - a lost scheduler (OSError, TimeoutError, CommClosedError...)
        return 0


def _run_jobs(todo: list[Job], rows: dict, cases_dir: Path, scheduler: Any, n_workers: int, progress: Progress | None,
              total: int, on_cluster: Callable[[str, int | None], None] | None = None,
              worker_timeout: float = DEFAULT_WORKER_TIMEOUT,
              on_workers: Callable[[int, float], None] | None = None) -> None:
    from handplan.exceptions import require

    distributed = require("distributed", "handplan sweep", "sweep", "dask[distributed]")
    client, cluster = _connect(distributed, scheduler, n_workers)
    where = ("a local cluster on this machine" if cluster is not None
             else f"the Dask scheduler {client.scheduler.address}")
    if on_cluster is not None:
        try:
            workers = len(client.scheduler_info().get("workers", {}))
        except Exception:  # noqa: BLE001 - only for the message
            workers = None
        on_cluster(where, workers)
    token = uuid.uuid4().hex[:8]
    futures: dict[Any, tuple[SweepCase, str]] = {}
    # Finished jobs are collected every `poll` seconds; between them, the scheduler's live workers are
    # counted: after `worker_timeout` seconds with none (all lost, or none ever started), the sweep stops.
    poll = min(0.5, worker_timeout / 10)
    alone_since: float | None = None  # when the live workers were last seen falling to 0
    try:
        for case, resolved, fp in todo:
            fut = client.submit(_run_case, resolved, case.case_id, key=f"handplan-{case.case_id}-{token}",
                                pure=False)
            futures[fut] = (case, fp)
        pending = distributed.as_completed(list(futures))
        while not pending.is_empty():
            batch = pending.next_batch(block=False)
            got = _collect(batch, futures, rows, cases_dir, progress, total, pending, min(worker_timeout, 5.0))
            if got or pending.is_empty():
                continue
            live = _live_workers(client, max(poll, min(5.0, worker_timeout / 2)))
            now = time.monotonic()
            if live:
                if alone_since is not None and on_workers is not None:
                    on_workers(live, worker_timeout)
                alone_since = None
            elif alone_since is None:
                alone_since = now
                if on_workers is not None:
                    on_workers(0, worker_timeout)
            elif now - alone_since >= worker_timeout:
                raise _no_worker(worker_timeout, where, len(rows), total, cases_dir)
            time.sleep(poll)
    finally:
        _close(futures, client, scheduler, cluster, interrupted=sys.exc_info()[0] is not None)


def _connect(distributed: ModuleType, scheduler: Any, n_workers: int) -> tuple[Any, Any]:
    """``(client, cluster)``: a new local cluster (``scheduler`` None) and its client, or a client of the
    scheduler at an address (``cluster`` None), or the given client."""
    Client, LocalCluster = distributed.Client, distributed.LocalCluster
    cluster = None
    if scheduler is None:
        # the workers' own loggers at ERROR: a Ctrl-C cancels their jobs, which Dask logs as a WARNING per
        # job ("... ended with CancelledError") from each worker process, noise for the user
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=40)  # logging.ERROR
        client = Client(cluster)
    elif isinstance(scheduler, Client):
        client = scheduler
    elif isinstance(scheduler, str):
        try:
            client = Client(scheduler, timeout="30s")
        except OSError as err:
            raise SweepError(f"cannot connect to the Dask scheduler at {scheduler}: {err}") from None
    else:
        raise SweepError(f"scheduler must be None, an address or a distributed.Client, got {scheduler!r}")
    return client, cluster


def _collect(batch: list, futures: dict[Any, tuple[SweepCase, str]], rows: dict, cases_dir: Path,
             progress: Progress | None, total: int, pending: Any = None, fetch_timeout: float | None = None) -> int:
    """The finished jobs of ``batch``: each one's row in ``rows`` (its outcome stored in ``cases/``, or an
    ``error`` row for a crash), told to ``progress``; returns how many were collected.

    A result that cannot be fetched within ``fetch_timeout`` seconds (its worker died after finishing it: the
    scheduler waits for a worker to compute it again) goes back to ``pending``, and the caller's count of live
    workers decides (a fetch without a timeout waited for ever there)."""
    got = 0
    for fut in batch:
        case, fp = futures[fut]
        try:
            out = fut.result(timeout=fetch_timeout)
        except TimeoutError:
            if pending is None:
                raise
            pending.add(fut)
            continue
        except Exception as err:  # noqa: BLE001 - a crash or a lost worker: a row, not a record
            row = _row(case, "error", type(err).__name__, str(err) or repr(err))
        else:
            row = _store(case, out, cases_dir, fp)
        fut.release()
        rows[case.case_id] = row
        got += 1
        if progress is not None:
            progress(len(rows), total, row)
    return got


def _no_worker(worker_timeout: float, where: str, done: int, total: int, cases_dir: Path) -> NoWorkerError:
    """The :class:`NoWorkerError` of a sweep with ``done`` of ``total`` cases finished."""
    left = total - done
    out = cases_dir.parent
    return NoWorkerError(
        f"sweep stopped: no live Dask worker for {worker_timeout:g} s on {where}; {done} of {total} "
        f"cases finished (kept in {cases_dir}, table {out / 'sweep.csv'}), {left} not run: start "
        "workers and rerun to do the rest (--worker-timeout or the sweep file's worker_timeout sets "
        "the wait)",
        timeout=worker_timeout, where=where, finished=done, not_run=left)


def _close(futures: dict, client: Any, scheduler: Any, cluster: Any, interrupted: bool) -> None:
    """Cancel the jobs not done, close the client (unless it was given) and the local cluster; quietly
    when the sweep is being ``interrupted`` (an exception on its way out)."""
    # on an interruption, cancelling the pending jobs makes distributed log a CancelledError warning
    # for each of them, and closing the cluster more: the sweep says what happened itself
    import logging

    loggers = [logging.getLogger(n) for n in ("distributed", "tornado", "asyncio")] if interrupted else []
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        for fut in futures:
            if not fut.done():
                fut.cancel()
        if client is not scheduler:
            client.close()
        if cluster is not None:
            cluster.close()
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)
