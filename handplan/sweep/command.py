"""The ``handplan sweep`` command (:func:`add_sweep_parser`, :func:`cmd_sweep`)."""

from __future__ import annotations

import csv
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from handplan.sweep.case import STATUSES
from handplan.sweep.run import run_sweep
from handplan.sweep.spec import DEFAULT_WORKER_TIMEOUT, MAX_WORKER_TIMEOUT, SweepError, check_worker_timeout

if TYPE_CHECKING:
    import argparse

# ------------------------------------------------------------------------------------------- command line


def _timeout_arg(text: str) -> float:
    """``--worker-timeout``: seconds, checked like ``worker_timeout`` (argparse makes a bad one a usage error)."""
    import argparse

    try:
        return check_worker_timeout(float(text))
    except (ValueError, SweepError):
        raise argparse.ArgumentTypeError(f"must be a number of seconds in (0, {MAX_WORKER_TIMEOUT:.0f}], "
                                         f"got '{text}'") from None


def add_sweep_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``handplan sweep SWEEP.toml -o DIR [--scheduler ADDR] [--workers N] [--worker-timeout S]`` to the
    CLI's subparsers."""
    s = subparsers.add_parser("sweep", help="run a parameter sweep on Dask (docs/sweeps.md)",
                              description="Plan every case of a sweep file on a Dask cluster (a local one "
                              "by default) and write cases/, sweep.csv, sweep.parquet and plots to DIR. "
                              "Cases done by an earlier run are skipped.")
    s.add_argument("sweep", metavar="SWEEP.toml", help="sweep file ([set], [grid], [[cases]]; docs/sweeps.md)")
    s.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder")
    s.add_argument("--scheduler", metavar="ADDR", help="address of a running Dask scheduler, e.g. "
                   "tcp://host:8786 (default: start a local cluster)")
    s.add_argument("--workers", type=int, default=2, metavar="N", help="worker processes of the local cluster "
                   "(default 2; ignored with --scheduler)")
    s.add_argument("--worker-timeout", type=_timeout_arg, metavar="SECONDS", help="stop when the cluster has had no "
                   "live worker this long, keeping the finished cases (exit 3; default: the sweep file's "
                   f"worker_timeout, else {DEFAULT_WORKER_TIMEOUT:g})")
    s.set_defaults(func=cmd_sweep)
    return s


def cmd_sweep(args: argparse.Namespace) -> int:
    """``handplan sweep``. Exit 0 when every case has an outcome (failed cases are rows of the table),
    1 when some jobs crashed (``status = error``; a rerun retries them), 3 when no worker was alive for
    ``--worker-timeout`` seconds (:class:`NoWorkerError`, raised to the command's handler), 130 when
    interrupted."""
    from handplan.exceptions import require
    from handplan.progress import Bar

    require("distributed", "handplan sweep", "sweep", "dask[distributed]")  # before any output
    quiet = getattr(args, "quiet", False)
    verbose = getattr(args, "verbose", False)
    bar = Bar("sweep", "case", enabled=not quiet and sys.stderr.isatty())
    say = (lambda text: None) if quiet else (bar.write if bar.enabled else
                                             (lambda text: (sys.stderr.write(text + "\n"), sys.stderr.flush())))

    def progress(done: int, total: int, row: dict | None) -> None:
        if row is None:
            say(f"sweep: {total} cases, {done} done by an earlier run, {total - done} to run")
            bar.start(total, done)
            return
        extra = f" ({row['reason']})" if row["status"] != "ok" and row["reason"] else ""
        if verbose or not bar.enabled:
            say(f"[{done}/{total}] {row['case_id']}: {row['status']}{extra}")
        bar(done, total, postfix=f"{row['case_id']}: {row['status']}")

    def on_cluster(where: str, workers: int | None) -> None:
        say(f"sweep: running on {where}" + (f" with {workers} workers" if workers is not None else ""))

    def on_workers(workers: int, timeout: float) -> None:
        say(f"sweep: no live worker; stopping in {timeout:g} s unless one joins" if workers == 0 else
            f"sweep: {workers} live worker{'s' if workers > 1 else ''} again")

    try:
        table = run_sweep(args.sweep, args.output, scheduler=args.scheduler, n_workers=args.workers,
                          progress=progress, on_cluster=on_cluster,
                          worker_timeout=getattr(args, "worker_timeout", None), on_workers=on_workers)
    except KeyboardInterrupt:
        bar.close()
        sys.stderr.write(f"\nhandplan: sweep interrupted; finished cases are in {Path(args.output) / 'cases'}, "
                         "rerun to do the rest\n")
        return 130
    finally:
        bar.close()
    with open(table, newline="") as f:
        statuses = [r["status"] for r in csv.DictReader(f)]
    if not quiet:
        counts = ", ".join(f"{statuses.count(s)} {s}" for s in STATUSES if statuses.count(s))
        print(f"{len(statuses)} cases: {counts}\ntable: {table}")
    return 1 if "error" in statuses else 0
