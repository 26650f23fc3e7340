"""The sweep file (``docs/sweeps.md``): its keys, its cases (:class:`SweepCase`, :func:`case_id`) and
:func:`load_sweep`, which reads and checks it."""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
import os
import re
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from handplan.exceptions import HandplanError, PlanningError, ScenarioError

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

    def __init__(self, message: str, timeout: float, where: str, finished: int, not_run: int) -> None:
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


def _schema() -> dict:
    from handplan.scenario import SCHEMA

    return SCHEMA


def _suggest(key: str, valid: Iterable[str]) -> str:
    close = difflib.get_close_matches(key, list(valid), n=1, cutoff=0.5)
    return f"; did you mean '{close[0]}'?" if close else ""


def _flatten(table: object, where: str, src: str) -> dict:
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
            raise SweepError(f"{src}: {where}: '{key}' is not a dotted scenario key "
                             f"(section.field){_suggest(key, valid)}")
        for k, v in items:
            section, _, name = k.partition(".")
            if section not in schema or name not in schema[section]:
                raise SweepError(f"{src}: {where}: unknown scenario key '{k}'{_suggest(k, valid)} "
                                 "(fields: docs/scenarios.md)")
            out[k] = v
    return out


def _normalise(key: str, value: Any) -> Any:
    """Ints given for float fields become floats, so ``mu = 1`` and ``mu = 1.0`` are the same case."""
    section, name = key.split(".")
    kind = _schema()[section][name][0]

    def num(x: Any) -> Any:
        return float(x) if isinstance(x, int) and not isinstance(x, bool) else x

    if kind == "float":
        return num(value)
    if kind in ("vec3", "floats") and isinstance(value, list):
        return [num(x) for x in value]
    return value


def _canonical(obj: object) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)


def _sha(obj: object) -> str:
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


def check_worker_timeout(value: Any, name: str = "worker_timeout") -> float:
    """``value`` as a wait in seconds: a number in (0, :data:`MAX_WORKER_TIMEOUT`].

    Raises:
        SweepError: Not a number (a bool, a string), not finite, not positive, or too large; ``name`` says
            where it came from.
    """
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and 0 < value <= MAX_WORKER_TIMEOUT):
        raise SweepError(f"{name} must be a number of seconds in (0, {MAX_WORKER_TIMEOUT:.0f}], got {value!r}")
    return float(value)


def _base_path(base: object, path: Path) -> Path:
    """The sweep's base scenario: ``base`` relative to the sweep file at ``path``, default the paper's task."""
    from handplan.scenario import DEFAULT_SCENARIO

    if base is None:
        return DEFAULT_SCENARIO
    if not isinstance(base, str):
        raise SweepError(f"{path}: 'base' must be the path of a scenario file, got {base!r}")
    base_path = Path(base).expanduser()
    if not base_path.is_absolute():
        base_path = path.resolve().parent / base_path
    if not base_path.is_file():
        raise SweepError(f"{path}: base scenario not found: {base_path}")
    return base_path


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read and check a sweep file (see the module docstring).

    Raises:
        SweepError: Missing or unparsable file, one too large or nested too deep
            (:func:`handplan.scenario.read_toml`), an unknown key, a grid value that is not a non-empty
            list, a key given both by a case and by the grid, a bad ``worker_timeout``.
    """
    from handplan.scenario import read_toml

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
    base_path = _base_path(data.get("base"), path)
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
