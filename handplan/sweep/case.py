"""One case of a sweep: planned on a worker (:func:`_run_case`), stored in ``cases/`` (:func:`_store`),
found done by a rerun (:func:`_done_row`), and its row of the table."""

from __future__ import annotations

import json
import math
import os
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from handplan.exceptions import HandplanError, PlanningError

# imported with the module, not when the first case is stored: a Ctrl-C then could land inside the import of
# matplotlib and be reported as a missing module (the interrupt-of-a-sweep test)
from handplan.plots.common import active_sliding_share, contact_active, gait_count, state_active
from handplan.results import Result, normal_force
from handplan.sweep.spec import SweepCase, _sha

#: Outcomes of a case (column ``status``): planned every step / stopped at a step (``meta.stopped``) /
#: not planned (bad input: scenario, model, grasp) / the job itself failed (a crash, a lost worker; not
#: recorded in ``cases/``, so a rerun retries it) / never ran (the sweep was interrupted, or had no live worker).
STATUSES = ("ok", "stopped", "bad-input", "error", "not-run")
#: Table columns before and after the swept keys.
LEAD_COLUMNS = ("case_id", "status", "success", "reason", "message")
METRIC_COLUMNS = ("steps", "steps_requested", "planned_time", "objective_total", "qdot_sq_dt", "force_sq_dt",
                  "sliding_share", "min_normal_force", "min_cone_margin", "gaits", "max_abs_gap", "solve_time",
                  "wall_time", "file")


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


def _atomic_write(path: Path, write: Callable, newline: str | None = None) -> None:
    """Write a text file through a temporary file in the same folder, then rename it over ``path``."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.part")
    try:
        with open(tmp, "w", newline=newline) as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        _unlink(tmp)
        raise


def _write_json(path: Path, obj: object) -> None:
    _atomic_write(path, lambda f: json.dump(obj, f, indent=1, sort_keys=True, default=str))


def _unlink(path: Path) -> None:
    try:
        path.unlink()
    except FileNotFoundError:
        pass


def _metrics(result: Result) -> dict:
    """The table's numbers of a plan. Those of the contacts are over the held ones (finger gaiting: a
    released contact, not ``active``, neither slides nor carries a force, and its gap is a clearance):
    ``sliding_share`` of the held contact-steps, ``min_normal_force`` and ``min_cone_margin`` [N] over the
    held contact-steps, ``max_abs_gap`` [m] over the states at which a contact touches; ``gaits`` counts the
    plan's gaits (:func:`handplan.plots.common.gait_count`)."""
    N, dt = result.n_steps, float(result.meta["dt"])
    held = contact_active(result)
    touching = state_active(result)
    grip = result.grip() if N and held.any() else None

    def finite(x: Any) -> float | None:
        x = float(x)
        return x if math.isfinite(x) else None

    return {
        "steps": N,
        "steps_requested": result.meta.get("steps_requested"),
        "planned_time": N * dt,
        "objective_total": finite(np.sum(result.objective)),
        "qdot_sq_dt": finite(np.sum(result.qdot ** 2) * dt),
        "force_sq_dt": finite(np.sum(result.contact_force ** 2) * dt),
        "sliding_share": finite(active_sliding_share(result)) if result.mode.size else None,
        "min_normal_force": finite(np.min(normal_force(result)[held])) if grip is not None else None,
        "min_cone_margin": finite(np.min(grip["cone_margin"][held])) if grip is not None else None,
        "gaits": gait_count(result),
        "max_abs_gap": finite(np.max(np.abs(result.gap[touching]))) if touching.any() else None,
        "solve_time": finite(np.sum(result.solve_time)),
    }


def _row(case: SweepCase, status: str, reason: object = None, message: object = None,
         metrics: dict | None = None, wall_time: float | None = None, file: str | None = None) -> dict:
    row = {"case_id": case.case_id, "status": status, "success": status == "ok", "reason": reason,
           "message": message, **case.overrides}
    row.update({c: None for c in METRIC_COLUMNS})
    row.update(metrics or {})
    row["wall_time"] = wall_time
    row["file"] = file
    return row


def _row_from_result(case: SweepCase, result: Result, file: str) -> dict:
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
