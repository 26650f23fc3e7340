"""Property: no scenario file, valid or not, makes ``handplan run`` crash.

Hypothesis writes scenario files mutated from the paper's task: fields set to wrong types, NaN and
infinities (TOML has ``nan`` and ``inf`` literals), zero, negative and huge numbers, strings, dates,
arrays and tables; fields and sections deleted, unknown keys and sections added, sections replaced by
values; and plausible changes that keep the scenario valid so that it plans. Each file runs through
``handplan.cli.main``. The property: the exit code is 0, 2 or 3, stderr has no traceback (one line on
a failure), and a result file, when there is one, reads with ``read_result`` (never partial, no
temporary file left) and holds exactly the steps planned.

Runs are kept tiny: ``planner.steps`` forced to 1-3 (unless the mutation makes it invalid) and
``planner.modes = "rolling"`` in most examples.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import io
import json
import math
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from handplan.cli import main
from handplan.results import read_result
from handplan.scenario import DEFAULT_SCENARIO, SCHEMA

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PAPER = tomllib.loads(DEFAULT_SCENARIO.read_text())
FIELDS = [(section, key) for section, fields in SCHEMA.items() for key in fields]
NUMERIC = [(s, k) for s, k in FIELDS if SCHEMA[s][k][0] in ("float", "int")]
VECTORS = [(s, k) for s, k in FIELDS if SCHEMA[s][k][0] in ("vec3", "floats")]
NAMES = {
    ("object", "shape"): ["cylinder", "sphere", "ellipsoid", "cube", ""],
    ("motion", "type"): ["trapezoid", "twist", "waypoints", "spiral"],
    ("planner", "modes"): ["general", "rolling", "pure-rolling", "fast"],
    ("planner", "objective"): ["min-force", "min-slip", "min-joint-velocity", "min-joint-acceleration", "min-foo"],
    ("planner", "solver"): ["proxsuite", "daqp", "nope", ""],
    ("hand", "name"): ["paper", "nope", ""],
}


# --- a TOML writer (the standard library reads TOML but does not write it) ---------------------------

def _string(text: str) -> str:
    """A TOML basic string (JSON's escapes are TOML's; DEL must be escaped too)."""
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def _key(k) -> str:
    return _string(str(k))


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (dt.datetime, dt.date, dt.time)):
        return v.isoformat()
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_document(data: dict) -> str:
    head = [f"{_key(k)} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    body = []
    for k, v in data.items():
        if isinstance(v, dict):
            body.append(f"[{_key(k)}]")
            body += [f"{_key(kk)} = {toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(head + body) + "\n"


# --- values ------------------------------------------------------------------------------------------

NASTY_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, -1e-3, 1e-300, 5e-324, 1e308,
                                -1e308, 1e6, 1e-6, 3.0])
INT64 = st.integers(min_value=-(2**63), max_value=2**63 - 1)
TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=12)
SCALARS = (NASTY_FLOATS | st.floats(allow_nan=True, allow_infinity=True) | INT64
           | st.sampled_from([0, -1, 1, 2, 3, 64, 65, 10**7]) | st.booleans() | TEXT
           | st.dates(min_value=dt.date(1, 1, 1)) | st.datetimes(min_value=dt.datetime(1, 1, 1)))
TOML_VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(TEXT, inner, max_size=3), max_leaves=10)


@st.composite
def plausible(draw, section: str, key: str):
    """A value of the field's own kind near the paper's (often valid)."""
    kind, default, _ = SCHEMA[section][key]
    current = PAPER.get(section, {}).get(key, default)
    if (section, key) in NAMES:
        return draw(st.sampled_from(NAMES[(section, key)]))
    if kind == "float":
        base = current if isinstance(current, (int, float)) and current else 1.0
        return draw(st.sampled_from([base, -base, 0.0, base * 1e-3, base * 10.0])
                    | st.floats(min_value=-abs(base) * 3, max_value=abs(base) * 3))
    if kind == "int":
        return draw(st.integers(min_value=-2, max_value=70))
    if kind == "bool":
        return draw(st.booleans())
    if kind in ("vec3", "floats"):
        n = len(current) if isinstance(current, list) else 3
        size = draw(st.sampled_from([n, n, n, 0, 1, 2, 4, 7]))
        return draw(st.lists(st.floats(min_value=-2.0, max_value=2.0) | NASTY_FLOATS, min_size=size, max_size=size))
    return draw(TOML_VALUES)


#: Changes that keep the scenario valid: these plan (exit 0) or fail to plan (exit 3).
VALID = {
    ("contact", "mu"): st.floats(min_value=0.0, max_value=1.5),
    ("contact", "facets"): st.integers(min_value=3, max_value=16),
    ("contact", "tolerance"): st.floats(min_value=1e-5, max_value=1e-3),
    ("limits", "velocity"): st.floats(min_value=0.01, max_value=10.0),
    ("limits", "acceleration"): st.floats(min_value=1.0, max_value=500.0),
    ("limits", "force_max"): st.floats(min_value=0.5, max_value=30.0),
    ("limits", "force_min"): st.floats(min_value=0.0, max_value=0.5),
    ("motion", "peak"): st.floats(min_value=-5.0, max_value=5.0),
    ("motion", "ramp"): st.floats(min_value=0.005, max_value=0.5),
    ("motion", "hold"): st.floats(min_value=0.0, max_value=1.0),
    ("motion", "axis"): st.lists(st.floats(min_value=-1.0, max_value=1.0), min_size=3, max_size=3),
    ("motion", "repeat"): st.booleans(),
    ("object", "mass"): st.floats(min_value=0.01, max_value=2.0),
    ("object", "radius"): st.floats(min_value=0.0272, max_value=0.0274),
    ("object", "com"): st.lists(st.floats(min_value=-0.01, max_value=0.01), min_size=3, max_size=3),
    ("planner", "dt"): st.floats(min_value=1e-4, max_value=0.02),
    ("planner", "objective"): st.sampled_from(["min-force", "min-slip", "min-joint-velocity",
                                               "min-joint-acceleration"]),
    ("planner", "gap_gain"): st.floats(min_value=0.05, max_value=1.0),
    ("planner", "gravity"): st.lists(st.floats(min_value=-20.0, max_value=20.0), min_size=3, max_size=3),
    ("planner", "modes"): st.sampled_from(["rolling", "pure-rolling", "general"]),
}


@st.composite
def valid_change(draw):
    section, key = draw(st.sampled_from(sorted(VALID)))
    return ("set", section, key, draw(VALID[(section, key)]))


@st.composite
def mutation(draw):
    op = draw(st.sampled_from(["set-plausible", "set-plausible", "set-nasty", "scale", "delete", "delete-section",
                               "unknown-key", "unknown-section", "section-value", "waypoints", "weights"]))
    section, key = draw(st.sampled_from(FIELDS))
    if op == "set-plausible":
        return ("set", section, key, draw(plausible(section, key)))
    if op == "set-nasty":
        return ("set", section, key, draw(TOML_VALUES))
    if op == "scale":
        section, key = draw(st.sampled_from(NUMERIC))
        return ("scale", section, key, draw(st.sampled_from([-1.0, 0.0, 0.5, 2.0, 1e3, 1e-3, math.nan])))
    if op == "delete":
        return ("delete", section, key, None)
    if op == "delete-section":
        return ("delete-section", section, None, None)
    if op == "unknown-key":
        return ("set", section, draw(st.sampled_from([key + "s", key[:-1], "extra", "Mu", "radius "])), 1.0)
    if op == "unknown-section":
        return ("set-section", draw(st.sampled_from([section + "s", "planer", "extra", "Object"])), None, {"a": 1})
    if op == "section-value":
        return ("set-section", section, None, draw(SCALARS | st.lists(SCALARS, max_size=2)))
    if op == "waypoints":
        n = draw(st.integers(min_value=0, max_value=4))
        times = draw(st.lists(st.sampled_from([0.0, 0.01, 0.02, 0.5, 1.0, -1.0, math.nan]), min_size=n, max_size=n))
        pose = st.lists(st.sampled_from([0.0, 0.0, 0.001, 1.0, math.nan]), min_size=7, max_size=7)
        poses = draw(st.lists(pose, min_size=n, max_size=n) | TOML_VALUES)
        return ("waypoints", "motion", None, (times, poses))
    terms = st.sampled_from(["contact-force", "joint-velocity", "slip", "spin", "joint-acceleration", "slipp"])
    return ("set", "planner", "weights", draw(st.dictionaries(terms, st.floats(allow_nan=True) | TEXT | st.integers(),
                                                               max_size=3) | TOML_VALUES))


def apply(data: dict, m) -> None:
    op, section, key, value = m
    sec = data.get(section)
    if op == "set-section":
        data[section] = value
    elif op == "delete-section":
        data.pop(section, None)
    elif not isinstance(sec, dict):
        if op in ("set", "waypoints"):
            data[section] = {} if op == "waypoints" else {key: value}
            if op == "waypoints":
                apply(data, m)
    elif op == "set":
        sec[key] = value
    elif op == "scale":
        if isinstance(sec.get(key), (int, float)) and not isinstance(sec.get(key), bool):
            sec[key] = sec[key] * value
    elif op == "delete":
        sec.pop(key, None)
    elif op == "waypoints":
        sec.update({"type": "waypoints", "times": value[0], "poses": value[1]})


def keep_it_small(data: dict, steps: int, rolling: bool) -> None:
    """Force ``planner.steps`` to 1-3 (an invalid value is kept: it is a test case) and rolling modes (or,
    in general mode, ~10 ms a step or more, a single step)."""
    steps = steps if rolling else 1
    pl = data.get("planner")
    if pl is None:
        pl = data["planner"] = {}
    if not isinstance(pl, dict):
        return
    s = pl.get("steps")
    if s is None or (isinstance(s, int) and not isinstance(s, bool) and s >= 1):
        pl["steps"] = min(s, steps) if s is not None else steps
    if rolling and pl.get("modes") in (None, "general"):
        pl["modes"] = "rolling"


@settings(max_examples=500, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@pytest.mark.slow  # fuzzing: many command runs
@given(mutations=st.lists(valid_change() | valid_change() | mutation(), max_size=4),
       steps=st.integers(min_value=1, max_value=3),
       rolling=st.sampled_from([True] * 7 + [False]))
def test_no_scenario_file_crashes_the_command(mutations, steps, rolling):
    data = json.loads(json.dumps(PAPER))
    for m in mutations:
        apply(data, m)
    keep_it_small(data, steps, rolling)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scenario = tmp / "s.toml"
        scenario.write_text(toml_document(data), encoding="utf-8")
        out = tmp / "out" / "plan.npz"
        err, std = io.StringIO(), io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
            rc = main(["run", str(scenario), "-q", "-o", str(out)])
        err = err.getvalue()
        assert rc in (0, 2, 3), (rc, err)
        assert "Traceback" not in err, err
        if rc != 0:
            lines = [line for line in err.splitlines() if line.strip()]
            assert len(lines) == 1 and lines[0].startswith("handplan: "), err
        leftovers = [p.name for p in out.parent.glob("*")] if out.parent.exists() else []
        assert all(name == "plan.npz" for name in leftovers), leftovers  # no temporary file left behind
        if rc == 2:
            assert not out.exists()  # bad input is found before planning
        if out.exists():
            r = read_result(out)  # a whole, readable plan
            if rc == 0:
                assert r.stopped is None and r.n_steps == r.meta["steps_requested"]
            else:
                assert rc == 3 and r.stopped is not None and r.n_steps == r.stopped["step"]
        else:
            assert rc == 2, (rc, err)
