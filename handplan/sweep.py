"""Parameter sweeps: many variants of one scenario, planned in parallel on Dask (``docs/sweeps.md``).

A sweep file is TOML::

    base = "my_scenario.toml"          # relative to the sweep file; default: the paper's task
    [set]                              # overrides shared by every case (optional)
    "planner.steps" = 100
    [grid]                             # Cartesian product of these values (optional)
    "contact.mu" = [0.2, 0.5, 1.0]
    [[cases]]                          # explicit cases (optional); each one runs at every grid point
    "planner.objective" = "min-force"

Keys are the dotted scenario fields of ``docs/scenarios.md``, quoted (``"contact.mu"``) or as TOML dotted
keys (``contact.mu``). A case's overrides are ``[set]``, then the case's own, then its grid point. A top-level
``worker_timeout = 60`` sets how long [s] the sweep waits while no Dask worker is alive before it stops.
The file is read like a scenario file (:func:`handplan.scenario.read_toml`: size and nesting limited).

Each case is one Dask task (``dask.distributed``): the client resolves the scenario, a worker builds the
planner and plans, and the client writes ``cases/<case-id>.npz`` (the ``handplan-result/1`` file, also when
the run stopped early; ``meta.sweep`` records the case) or, when the case could not be planned at all
(bad input), ``cases/<case-id>.json``. Workers need handplan installed but no shared file system.
A rerun skips every case whose file exists, is readable and was made from the same resolved scenario.
When the cluster has had no live worker for ``worker_timeout`` seconds, the sweep stops
(:class:`NoWorkerError`): the finished cases stay in ``cases/``, the table marks the others ``not-run``.
The table ``sweep.csv`` (and ``sweep.parquet`` when pyarrow is installed) has one row per case, and
``sweep_<key>.png`` plots the main figures against each swept key.
"""

from __future__ import annotations

import csv
import difflib
import hashlib
import itertools
import json
import math
import os
import re
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from handplan.exceptions import HandplanError, PlanningError, ScenarioError
from handplan.results import sliding_share

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Top-level keys of a sweep file.
SWEEP_KEYS = ("base", "set", "grid", "cases", "worker_timeout")
#: How long [s] a sweep waits while its cluster has no live worker before it stops (``worker_timeout``).
DEFAULT_WORKER_TIMEOUT = 60.0
#: The longest ``worker_timeout`` accepted [s] (a week).
MAX_WORKER_TIMEOUT = 7 * 24 * 3600.0
#: Outcomes of a case (column ``status``): planned every step / stopped at a step (``meta.stopped``) /
#: not planned (bad input: scenario, model, grasp) / the job itself failed (a crash, a lost worker; not
#: recorded in ``cases/``, so a rerun retries it) / never ran (the sweep was interrupted, or had no live worker).
STATUSES = ("ok", "stopped", "bad-input", "error", "not-run")
#: Table columns before and after the swept keys.
LEAD_COLUMNS = ("case_id", "status", "success", "reason", "message")
METRIC_COLUMNS = ("steps", "steps_requested", "planned_time", "objective_total", "qdot_sq_dt", "force_sq_dt",
                  "sliding_share", "max_abs_gap", "solve_time", "wall_time", "file")
#: The figures plotted against each swept key: (column, axis label).
PLOTTED = (("objective_total", "sum of objective"), ("qdot_sq_dt", "sum |qdot|² dt [rad²/s]"),
           ("force_sq_dt", "sum |F|² dt [N² s]"), ("sliding_share", "sliding share of contact-steps"))


class SweepError(HandplanError):
    """A sweep file is invalid (unknown key, a grid value that is not a list, conflicting cases...)."""


class NoWorkerError(PlanningError):
    """The sweep stopped: its Dask cluster had no live worker for ``timeout`` seconds.

    The finished cases are in ``cases/`` and the table (``sweep.csv``) is written, the others marked
    ``not-run``; a rerun does the rest. ``handplan sweep`` exits with 3.

    Attributes:
        timeout: The wait [s] (``worker_timeout``).
        where: The cluster (the scheduler's address).
        finished: Cases with an outcome (this run's and an earlier run's).
        not_run: Cases left to do.
    """

    def __init__(self, message: str, timeout: float, where: str, finished: int, not_run: int):
        self.timeout, self.where, self.finished, self.not_run = timeout, where, finished, not_run
        super().__init__(message, reason="no-worker")


@dataclass(frozen=True)
class SweepCase:
    """One case of a sweep.

    Attributes:
        case_id: ``<slug>-<hash>``: the slug names the case's own and grid values, the hash covers every
            override (``[set]`` included), so the id is stable across reruns and sweep-file edits that
            keep the case.
        overrides: Every dotted override of the case (``[set]``, the case's own, its grid point).
        params: The case's own and grid overrides (what varies in the sweep).
    """

    case_id: str
    overrides: dict
    params: dict


@dataclass
class Sweep:
    """A parsed sweep file."""

    path: Path
    base: Path
    cases: list = field(default_factory=list)
    #: Every key set by ``[set]``, ``[grid]`` or ``[[cases]]``, in file order (the table's parameter columns).
    keys: list = field(default_factory=list)
    #: The file's ``worker_timeout`` [s], or None when it sets none.
    worker_timeout: float | None = None


# ----------------------------------------------------------------------------------------------- parsing


def _schema():
    from handplan.scenario import SCHEMA

    return SCHEMA


def _suggest(key: str, valid) -> str:
    close = difflib.get_close_matches(key, list(valid), n=1, cutoff=0.5)
    return f"; did you mean '{close[0]}'?" if close else ""


def _flatten(table, where: str, src: str) -> dict:
    """Dotted overrides from a TOML table: ``"contact.mu" = 1`` and ``contact.mu = 1`` (a nested table)."""
    if not isinstance(table, dict):
        raise SweepError(f"{src}: '{where}' must be a table of dotted keys, e.g. \"contact.mu\" = 0.3")
    schema = _schema()
    valid = [f"{s}.{f}" for s, fields in schema.items() for f in fields]
    out = {}
    for key, value in table.items():
        if "." in key:
            items = [(key, value)]
        elif key in schema and isinstance(value, dict):
            items = [(f"{key}.{sub}", v) for sub, v in value.items()]
        else:
            raise SweepError(f"{src}: {where}: '{key}' is not a dotted scenario key (section.field){_suggest(key, valid)}")
        for k, v in items:
            section, _, name = k.partition(".")
            if section not in schema or name not in schema[section]:
                raise SweepError(f"{src}: {where}: unknown scenario key '{k}'{_suggest(k, valid)} "
                                 "(fields: docs/scenarios.md)")
            out[k] = v
    return out


def _normalise(key: str, value):
    """Ints given for float fields become floats, so ``mu = 1`` and ``mu = 1.0`` are the same case."""
    section, name = key.split(".")
    kind = _schema()[section][name][0]

    def num(x):
        return float(x) if isinstance(x, int) and not isinstance(x, bool) else x

    if kind == "float":
        return num(value)
    if kind in ("vec3", "floats") and isinstance(value, list):
        return [num(x) for x in value]
    return value


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)


def _sha(obj) -> str:
    return hashlib.sha256(_canonical(obj).encode()).hexdigest()


def case_id(overrides: dict, params: dict | None = None) -> str:
    """The id of a case: a readable slug of ``params`` (default: every override) and a hash of ``overrides``."""
    params = overrides if params is None else params
    parts = []
    for key in sorted(params):
        v = params[key]
        text = v if isinstance(v, str) else _canonical(v)
        parts.append(f"{key.split('.')[-1]}={text}")
    slug = re.sub(r"[^A-Za-z0-9.=+-]+", "_", "_".join(parts)).strip("_")[:48].rstrip("_") or "base"
    return f"{slug}-{_sha(overrides)[:10]}"


def check_worker_timeout(value, name: str = "worker_timeout") -> float:
    """``value`` as a wait in seconds: a number in (0, :data:`MAX_WORKER_TIMEOUT`].

    Raises:
        SweepError: Not a number (a bool, a string), not finite, not positive, or too large; ``name`` says
            where it came from.
    """
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and 0 < value <= MAX_WORKER_TIMEOUT):
        raise SweepError(f"{name} must be a number of seconds in (0, {MAX_WORKER_TIMEOUT:.0f}], got {value!r}")
    return float(value)


def load_sweep(path) -> Sweep:
    """Read and check a sweep file (see the module docstring).

    Raises:
        SweepError: Missing or unparsable file, one too large or nested too deep
            (:func:`handplan.scenario.read_toml`), an unknown key, a grid value that is not a non-empty
            list, a key given both by a case and by the grid, a bad ``worker_timeout``.
    """
    from handplan.scenario import DEFAULT_SCENARIO, read_toml

    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise SweepError(f"sweep file not found: {path}")
    try:
        data = read_toml(path)
    except ScenarioError as err:  # too large or too deep, refused before it is parsed
        raise SweepError(str(err)) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise SweepError(f"{src}: not valid TOML: {err}") from None
    unknown = [k for k in data if k not in SWEEP_KEYS]
    if unknown:
        k = unknown[0]
        hint = _suggest(k, SWEEP_KEYS) or f"; valid: {', '.join(SWEEP_KEYS)}"
        raise SweepError(f"{src}: unknown key '{k}'{hint} (scenario fields go in [set], [grid] or [[cases]])")
    timeout = data.get("worker_timeout")
    if timeout is not None:
        timeout = check_worker_timeout(timeout, f"{src}: 'worker_timeout'")
    base = data.get("base")
    if base is None:
        base_path = DEFAULT_SCENARIO
    else:
        if not isinstance(base, str):
            raise SweepError(f"{src}: 'base' must be the path of a scenario file, got {base!r}")
        base_path = Path(base).expanduser()
        if not base_path.is_absolute():
            base_path = path.resolve().parent / base_path
        if not base_path.is_file():
            raise SweepError(f"{src}: base scenario not found: {base_path}")
    common = _flatten(data.get("set", {}), "[set]", src)
    grid = _flatten(data.get("grid", {}), "[grid]", src)
    schema = _schema()
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SweepError(f"{src}: [grid] '{key}' must be a non-empty list of values, got {values!r}")
        section, name = key.split(".")
        if schema[section][name][0] in ("vec3", "floats") and not all(isinstance(v, list) for v in values):
            raise SweepError(f"{src}: [grid] '{key}' takes list values: give a list of them, "
                             f"e.g. [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]")
    raw_cases = data.get("cases", [{}])
    if not isinstance(raw_cases, list) or not all(isinstance(c, dict) for c in raw_cases):
        raise SweepError(f"{src}: 'cases' must be an array of tables ([[cases]])")
    explicit = [_flatten(c, f"[[cases]] #{i + 1}", src) for i, c in enumerate(raw_cases)] or [{}]
    for i, c in enumerate(explicit):
        both = sorted(set(c) & set(grid))
        if both:
            raise SweepError(f"{src}: [[cases]] #{i + 1} sets '{both[0]}', which [grid] also sweeps")
    keys = list(dict.fromkeys([*common, *[k for c in explicit for k in c], *grid]))
    cases, seen = [], set()
    for c in explicit:
        for point in itertools.product(*grid.values()):
            params = {k: _normalise(k, v) for k, v in {**c, **dict(zip(grid, point))}.items()}
            overrides = {**{k: _normalise(k, v) for k, v in common.items()}, **params}
            cid = case_id(overrides, params)
            if cid in seen:
                continue
            seen.add(cid)
            cases.append(SweepCase(cid, overrides, params))
    return Sweep(path=path, base=base_path, cases=cases, keys=keys, worker_timeout=timeout)


# ------------------------------------------------------------------------------------------- one case


def _run_case(resolved: dict, cid: str) -> dict:
    """The Dask task: build the planner of a resolved scenario and plan (runs on a worker)."""
    from handplan.scenario import build_planner

    t0 = time.perf_counter()
    try:
        from distributed import get_worker

        worker = get_worker().address
    except Exception:  # noqa: BLE001 - not on a worker (called directly)
        worker = None
    try:
        result = build_planner(resolved).run(on_stop="return")
    except PlanningError as err:  # raised before the step loop
        return {"status": "stopped", "reason": err.reason, "error": type(err).__name__, "message": str(err),
                "wall_time": time.perf_counter() - t0, "worker": worker}
    except HandplanError as err:  # a scenario that does not fit the hand, a grasp that does not touch...
        return {"status": "bad-input", "reason": type(err).__name__, "error": type(err).__name__,
                "message": str(err), "wall_time": time.perf_counter() - t0, "worker": worker}
    return {"status": "stopped" if result.stopped else "ok", "arrays": result.arrays, "meta": result.meta,
            "wall_time": time.perf_counter() - t0, "worker": worker}


def _public(resolved: dict) -> dict:
    """The resolved scenario as saved in ``meta.scenario`` (JSON round trip, private keys dropped)."""
    return json.loads(json.dumps({k: v for k, v in resolved.items() if not k.startswith("_")}))


def _atomic_write(path: Path, write: Callable, newline=None) -> None:
    """Write a text file through a temporary file in the same folder, then rename it over ``path``."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.part")
    try:
        with open(tmp, "w", newline=newline) as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        _unlink(tmp)
        raise


def _write_json(path: Path, obj) -> None:
    _atomic_write(path, lambda f: json.dump(obj, f, indent=1, sort_keys=True, default=str))


def _unlink(path: Path) -> None:
    try:
        path.unlink()
    except FileNotFoundError:
        pass


def _metrics(result) -> dict:
    N, dt = result.n_steps, float(result.meta["dt"])

    def finite(x):
        x = float(x)
        return x if math.isfinite(x) else None

    return {
        "steps": N,
        "steps_requested": result.meta.get("steps_requested"),
        "planned_time": N * dt,
        "objective_total": finite(np.sum(result.objective)),
        "qdot_sq_dt": finite(np.sum(result.qdot ** 2) * dt),
        "force_sq_dt": finite(np.sum(result.contact_force ** 2) * dt),
        "sliding_share": finite(sliding_share(result)) if result.mode.size else None,
        "max_abs_gap": finite(np.max(np.abs(result.gap))) if result.gap.size else None,
        "solve_time": finite(np.sum(result.solve_time)),
    }


def _row(case: SweepCase, status: str, reason=None, message=None, metrics=None, wall_time=None, file=None) -> dict:
    row = {"case_id": case.case_id, "status": status, "success": status == "ok", "reason": reason,
           "message": message, **case.overrides}
    row.update({c: None for c in METRIC_COLUMNS})
    row.update(metrics or {})
    row["wall_time"] = wall_time
    row["file"] = file
    return row


def _row_from_result(case: SweepCase, result, file: str) -> dict:
    s = result.stopped
    info = result.meta.get("sweep", {})
    return _row(case, "stopped" if s else "ok", s and s.get("reason"), s and s.get("message"), _metrics(result),
                info.get("wall_time"), file)


def _row_from_record(case: SweepCase, rec: dict, file: str) -> dict:
    return _row(case, rec["status"], rec.get("reason"), rec.get("message"), None, rec.get("wall_time"), file)


def _done_row(case: SweepCase, cases_dir: Path, fingerprint: str) -> dict | None:
    """The row of a case already done by an earlier run with the same resolved scenario, else None."""
    from handplan.results import ResultFormatError, read_result

    npz = cases_dir / f"{case.case_id}.npz"
    if npz.is_file():
        try:
            result = read_result(npz)
        except ResultFormatError:
            result = None
        if result is not None and _sha(result.meta.get("scenario")) == fingerprint:
            return _row_from_result(case, result, f"cases/{npz.name}")
    rec_path = cases_dir / f"{case.case_id}.json"
    if rec_path.is_file():
        try:
            rec = json.loads(rec_path.read_text())
        except (OSError, ValueError):
            rec = None
        if isinstance(rec, dict) and rec.get("fingerprint") == fingerprint and rec.get("status") in STATUSES:
            return _row_from_record(case, rec, f"cases/{rec_path.name}")
    return None


def _store(case: SweepCase, out: dict, cases_dir: Path, fingerprint: str) -> dict:
    """Write a finished case's file (result ``.npz`` or failure ``.json``) and return its row."""
    from handplan.results import read_result, write_result

    npz = cases_dir / f"{case.case_id}.npz"
    rec_path = cases_dir / f"{case.case_id}.json"
    if "arrays" in out:
        meta = dict(out["meta"])
        meta["sweep"] = {"case_id": case.case_id, "overrides": case.overrides, "wall_time": out.get("wall_time"),
                         "worker": out.get("worker")}
        write_result(npz, out["arrays"], meta)
        _unlink(rec_path)
        return _row_from_result(case, read_result(npz), f"cases/{npz.name}")
    rec = {"case_id": case.case_id, "overrides": case.overrides, "fingerprint": fingerprint,
           **{k: out.get(k) for k in ("status", "reason", "error", "message", "wall_time", "worker")}}
    _write_json(rec_path, rec)
    _unlink(npz)
    return _row_from_record(case, rec, f"cases/{rec_path.name}")


# ------------------------------------------------------------------------------------------- the table


def _cell(v):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    if isinstance(v, (list, dict)):
        return _canonical(v)
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _write_csv(path: Path, columns: list, rows: list) -> None:
    def write(f):
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in columns])

    _atomic_write(path, write, newline="")


def _write_parquet(path: Path, columns: list, rows: list) -> bool:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False

    def column(values):
        present = [v for v in values if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            return pa.array(values, pa.bool_())
        if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
            return pa.array(values, pa.int64())
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
            return pa.array([None if v is None else float(v) for v in values], pa.float64())
        return pa.array([None if v is None else (v if isinstance(v, str) else _canonical(v)) for v in values],
                        pa.string())

    table = pa.table({c: column([r.get(c) for r in rows]) for c in columns})
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.part")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return True


# ------------------------------------------------------------------------------------------- plots


def _axes(sweep: Sweep) -> list:
    """The swept keys: those taking more than one value over the cases."""
    return [k for k in sweep.keys if len({_canonical(c.overrides.get(k)) for c in sweep.cases}) > 1]


#: A sweep panel's vertical axis spans at least this share of its values' magnitude, so that values
#: equal up to rounding (1e-16 relative) are drawn flat instead of zoomed into floating-point noise.
MIN_RELATIVE_SPAN = 0.05


def _sensible_axis(ax, rel: float = MIN_RELATIVE_SPAN) -> None:
    """Widen the panel's y-axis to at least ``rel`` times the largest |value| drawn (1 when all are
    0), centred on the data, with plain tick labels (no offset, no 17-digit ticks)."""
    from matplotlib.ticker import MaxNLocator, ScalarFormatter

    ys = [y for line in ax.get_lines() if line.get_transform() is ax.transData
          for y in np.asarray(line.get_ydata(), dtype=float) if np.isfinite(y)]
    if ys:
        lo, hi = min(ys), max(ys)
        span = max(rel * max(abs(lo), abs(hi)), 1e-300) if (lo or hi) else 1.0
        if hi - lo < span:
            c = 0.5 * (lo + hi)
            ax.set_ylim(c - 0.5 * span, c + 0.5 * span)
        else:
            pad = 0.05 * (hi - lo)
            ax.set_ylim(lo - pad, hi + pad)
    fmt = ScalarFormatter(useOffset=False)
    fmt.set_powerlimits((-3, 4))
    ax.yaxis.set_major_formatter(fmt)
    ax.yaxis.set_major_locator(MaxNLocator(nbins=6))


def sweep_figure(sweep: Sweep, rows: list, key: str):
    """The figure of swept key ``key``: the main figures (:data:`PLOTTED`) against it, one line per
    combination of the other swept keys (matplotlib's colour cycle), failed cases as red x marks on the
    horizontal axis; vertical axes span at least :data:`MIN_RELATIVE_SPAN` of their values."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    axes = _axes(sweep)
    by_id = {r["case_id"]: r for r in rows}
    xs = [c.overrides.get(key) for c in sweep.cases]
    numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
    labels = list(dict.fromkeys(_cell(x) for x in xs))
    pos = (lambda x: float(x)) if numeric else (lambda x: float(labels.index(_cell(x))))
    others = [k for k in axes if k != key]
    groups: dict = {}
    for c in sweep.cases:
        label = ", ".join(f"{k.split('.')[-1]}={_cell(c.overrides.get(k))}" for k in others)
        groups.setdefault(label, []).append(c)
    fig = Figure(figsize=(10, 7), layout="constrained")
    FigureCanvasAgg(fig)
    panels = fig.subplots(2, 2, sharex=True).ravel()
    for ax, (col, ylabel) in zip(panels, PLOTTED):
        failed_x = []
        for label, cases in groups.items():
            pts = []
            for c in cases:
                r = by_id.get(c.case_id)
                if r is None:
                    continue
                if r["success"] and r.get(col) is not None:
                    pts.append((pos(c.overrides.get(key)), r[col]))
                elif not r["success"]:
                    failed_x.append(pos(c.overrides.get(key)))
            pts.sort()
            if pts:
                ax.plot(*zip(*pts), "o-", ms=4, label=label or None)
        if col == "sliding_share":
            ax.set_ylim(-0.03, 1.03)
        else:
            _sensible_axis(ax)
        if failed_x:
            ax.plot(failed_x, [0.0] * len(failed_x), "x", color="red", ms=8, mew=2, clip_on=False,
                    transform=ax.get_xaxis_transform(), label="failed")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if not numeric:
            ax.set_xticks(range(len(labels)), labels, rotation=20)
    for ax in panels[2:]:
        ax.set_xlabel(key)
    handles, names = panels[0].get_legend_handles_labels()
    if len(handles) > 1 and len(handles) <= 12:
        panels[0].legend(fontsize=8)
    fig.suptitle(f"{sweep.path.name}: sweep over {key} (successful cases)")
    return fig


def plot_sweep(sweep: Sweep, rows: list, outdir) -> list:
    """One PNG per swept key (``sweep_<key>.png``, :func:`sweep_figure`): the main figures against that key.

    Cases that differ in other swept keys are drawn as separate lines; failed cases (not ``success``) are
    marked with a red x on the horizontal axis.

    Returns:
        The files written.
    """
    outdir = Path(outdir)
    files = []
    for key in _axes(sweep):
        path = outdir / f"sweep_{re.sub(r'[^A-Za-z0-9.+-]+', '_', key)}.png"
        sweep_figure(sweep, rows, key).savefig(path, dpi=110)
        files.append(path)
    return files


# ------------------------------------------------------------------------------------------- the sweep


def run_sweep(sweep_toml_path, outdir, scheduler=None, n_workers: int = 2,
              progress: Callable[[int, int, dict | None], None] | None = None,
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
    cases_dir = outdir / "cases"
    cases_dir.mkdir(parents=True, exist_ok=True)
    base_sha = hashlib.sha256(sweep.base.read_bytes()).hexdigest()

    rows: dict = {}
    todo = []  # (case, resolved, fingerprint)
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


def _live_workers(client, wait: float) -> int:
    """The scheduler's live workers now; 0 when it does not answer within ``wait`` seconds (or is gone)."""
    if client.status not in ("running", "connecting"):
        return 0
    try:
        info = client.sync(client.scheduler.identity, n_workers=0, callback_timeout=wait)
        return int(info.get("n_workers", len(info.get("workers") or {})))
    except Exception:  # noqa: BLE001 - a lost scheduler (OSError, TimeoutError, CommClosedError...)
        return 0


def _run_jobs(todo, rows, cases_dir, scheduler, n_workers, progress, total, on_cluster=None,
              worker_timeout: float = DEFAULT_WORKER_TIMEOUT, on_workers=None) -> None:
    from handplan.exceptions import require

    distributed = require("distributed", "handplan sweep", "sweep", "dask[distributed]")
    Client, LocalCluster, as_completed = distributed.Client, distributed.LocalCluster, distributed.as_completed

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
    where = "a local cluster on this machine" if cluster is not None else f"the Dask scheduler {client.scheduler.address}"
    if on_cluster is not None:
        try:
            workers = len(client.scheduler_info().get("workers", {}))
        except Exception:  # noqa: BLE001 - only for the message
            workers = None
        on_cluster(where, workers)
    token = uuid.uuid4().hex[:8]
    futures = {}
    # Finished jobs are collected every `poll` seconds; between them, the scheduler's live workers are
    # counted: after `worker_timeout` seconds with none (all lost, or none ever started), the sweep stops.
    poll = min(0.5, worker_timeout / 10)
    alone_since = None  # when the live workers were last seen falling to 0
    try:
        for case, resolved, fp in todo:
            fut = client.submit(_run_case, resolved, case.case_id, key=f"handplan-{case.case_id}-{token}",
                                pure=False)
            futures[fut] = (case, fp)
        pending = as_completed(list(futures))
        while not pending.is_empty():
            batch = pending.next_batch(block=False)
            for fut in batch:
                case, fp = futures[fut]
                try:
                    out = fut.result()
                except Exception as err:  # noqa: BLE001 - a crash or a lost worker: a row, not a record
                    row = _row(case, "error", type(err).__name__, str(err) or repr(err))
                else:
                    row = _store(case, out, cases_dir, fp)
                fut.release()
                rows[case.case_id] = row
                if progress is not None:
                    progress(len(rows), total, row)
            if batch or pending.is_empty():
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
                done = len(rows)
                left = total - done
                out = cases_dir.parent
                raise NoWorkerError(
                    f"sweep stopped: no live Dask worker for {worker_timeout:g} s on {where}; {done} of {total} "
                    f"cases finished (kept in {cases_dir}, table {out / 'sweep.csv'}), {left} not run: start "
                    "workers and rerun to do the rest (--worker-timeout or the sweep file's worker_timeout sets "
                    "the wait)",
                    timeout=worker_timeout, where=where, finished=done, not_run=left)
            time.sleep(poll)
    finally:
        # on an interruption, cancelling the pending jobs makes distributed log a CancelledError warning
        # for each of them, and closing the cluster more: the sweep says what happened itself
        import logging

        interrupted = sys.exc_info()[0] is not None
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


# ------------------------------------------------------------------------------------------- command line


def _timeout_arg(text: str) -> float:
    """``--worker-timeout``: seconds, checked like ``worker_timeout`` (argparse makes a bad one a usage error)."""
    import argparse

    try:
        return check_worker_timeout(float(text))
    except (ValueError, SweepError):
        raise argparse.ArgumentTypeError(f"must be a number of seconds in (0, {MAX_WORKER_TIMEOUT:.0f}], "
                                         f"got '{text}'") from None


def add_sweep_parser(subparsers):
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


def cmd_sweep(args) -> int:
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

    def progress(done, total, row):
        if row is None:
            say(f"sweep: {total} cases, {done} done by an earlier run, {total - done} to run")
            bar.start(total, done)
            return
        extra = f" ({row['reason']})" if row["status"] != "ok" and row["reason"] else ""
        if verbose or not bar.enabled:
            say(f"[{done}/{total}] {row['case_id']}: {row['status']}{extra}")
        bar(done, total, postfix=f"{row['case_id']}: {row['status']}")

    def on_cluster(where, workers):
        say(f"sweep: running on {where}" + (f" with {workers} workers" if workers is not None else ""))

    def on_workers(workers, timeout):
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
