"""The Python API: handplan.plan(), the typed Scenario (and its TOML), the Result class and its exports.

Checks read back what was written (the saved .npz with numpy alone, the TOML with tomllib, the CSV with
the csv module) rather than trusting the objects that wrote them.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import sys

import numpy as np
import pytest

import handplan
from handplan import MissingExtraError, Result, Scenario, ScenarioError, plan, read_result
from handplan.scenario import DEFAULT_SCENARIO, REQUIRED, SCHEMA
from handplan.scenario.model import dumps_toml

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def test_plan_five_steps_from_one_call(tmp_path):
    out = tmp_path / "p.npz"
    r = plan(steps=5, out=out)
    assert len(r.qdot) == 5 and r.n_steps == 5
    with np.load(out, allow_pickle=False) as z:  # the file, read without handplan
        assert z["qdot"].shape[0] == 5 and z["q"].shape[0] == 6
        meta = json.loads(str(z["meta"][()]))
        np.testing.assert_array_equal(z["q"], r.q)
    assert meta["scenario"]["planner"]["steps"] == 5
    assert meta["scenario"]["hand"]["name"] == "paper"


def test_plan_takes_a_path_a_scenario_and_overrides(tmp_path):
    s = Scenario.load()
    s.contact.mu = 0.3
    path = s.save(tmp_path / "low.toml")
    from_path = plan(path, steps=2)
    from_object = plan(s, steps=2)
    from_overrides = plan(steps=2, overrides={"contact.mu": 0.3})
    for r in (from_path, from_object, from_overrides):
        assert r.meta["mu"] == 0.3 and r.n_steps == 2
    np.testing.assert_array_equal(from_path.qdot, from_overrides.qdot)


def test_plan_progress_callable_sees_every_step():
    seen = []
    plan(steps=3, progress=lambda done, total: seen.append((done, total)))
    assert seen == [(1, 3), (2, 3), (3, 3)]


def test_plan_bad_input_is_a_handplan_error():
    with pytest.raises(ScenarioError) as err:
        plan(steps=2, overrides={"contact.muu": 0.3})
    assert err.value.field == "contact.muu" and "did you mean 'mu'" in str(err.value)
    with pytest.raises(ScenarioError):
        plan(steps=0)
    with pytest.raises(ScenarioError):
        plan(42)


# --- the typed scenario ------------------------------------------------------------------------------
def test_scenario_sections_mirror_the_schema():
    s = Scenario()
    for section, fields in SCHEMA.items():
        sec = getattr(s, section)
        assert [f.name for f in dataclasses.fields(sec)] == list(fields), section
        for key, (_kind, default, _doc) in fields.items():
            want = None if default is REQUIRED else default
            assert getattr(sec, key) == want, f"{section}.{key}"


def test_scenario_round_trips_through_toml(tmp_path):
    s = Scenario.load(DEFAULT_SCENARIO).with_overrides({"planner.weights": {"contact-force": 1.0, "slip": 0.5},
                                                        "hand.name": "paper"})
    path = s.save(tmp_path / "s.toml")
    raw = tomllib.loads(path.read_text())
    assert raw["planner"]["weights"] == {"contact-force": 1.0, "slip": 0.5}
    assert raw["object"]["radius"] == 0.0273 and "axes" not in raw["object"]  # None fields left out
    back = Scenario.load(path)
    assert back.to_dict() == s.to_dict()


def test_toml_writer_escapes_and_writes_arrays_of_tables():
    text = dumps_toml({"hand": {"urdf": 'a "quoted"\\path', "fingertips": [{"link": "tip", "radius": 0.01},
                                                                            {"link": "tip2"}]},
                       "planner": {"steps": 3, "repeat": True, "gravity": [0.0, 0.0, -9.81]}})
    back = tomllib.loads(text)
    assert back["hand"]["urdf"] == 'a "quoted"\\path'
    assert back["hand"]["fingertips"] == [{"link": "tip", "radius": 0.01}, {"link": "tip2"}]
    assert back["planner"] == {"steps": 3, "repeat": True, "gravity": [0.0, 0.0, -9.81]}
    with pytest.raises(ScenarioError):
        dumps_toml({"contact": {"mu": math.nan}})


def test_saved_urdf_scenario_elsewhere_still_resolves(tmp_path):
    src = tmp_path / "a"
    src.mkdir()
    s = Scenario.load(DEFAULT_SCENARIO)
    s.source = src / "x.toml"
    s.hand.name, s.hand.urdf, s.hand.fingertips = None, "hand.urdf", [{"link": "tip"}]
    other = tmp_path / "b" / "y.toml"
    other.parent.mkdir()
    s.save(other)
    assert tomllib.loads(other.read_text())["hand"]["urdf"] == str(src.resolve() / "hand.urdf")


def test_scenario_validation_names_the_field():
    s = Scenario.load()
    s.contact.mu = -1.0
    with pytest.raises(ScenarioError) as err:
        s.validate()
    assert err.value.field == "contact.mu"
    with pytest.raises(ScenarioError) as err:
        s.with_overrides({"planner.stepz": 3})
    assert err.value.field == "planner.stepz" and "did you mean 'steps'" in str(err.value)


# --- the result ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    out = tmp_path_factory.mktemp("api") / "r.npz"
    plan(steps=4, out=out)
    return out


def test_result_arrays_are_explicit_attributes(saved):
    r = read_result(saved)
    assert not hasattr(Result, "__getattr__") or Result.__getattr__ is object.__getattr__
    with np.load(saved, allow_pickle=False) as z:
        for name in ("t", "q", "object_pose", "contact_point", "object_normal", "u_object", "u_finger", "psi", "gap",
                     "qdot", "object_twist", "object_accel", "contact_force", "slip_velocity", "spin", "mode",
                     "objective", "solve_time"):
            assert name in dir(r) and isinstance(getattr(Result, name), property), name
            np.testing.assert_array_equal(getattr(r, name), z[name])
    with pytest.raises(AttributeError):
        r.not_an_array  # noqa: B018


def test_saved_shapes_rebuild_the_plans_surfaces(saved):
    """The meta's object and fingertip surfaces rebuild (handplan.geometry.surfaces.surface_from_params, the one
    table of shape names) into the surfaces that wrote them; every built-in shape round-trips, a generic chart
    does not."""
    import math

    from handplan.exceptions import SurfaceError
    from handplan.geometry.surfaces import (
        Cylinder,
        Ellipsoid,
        Plane,
        Sphere,
        Torus,
        coordinates,
        surface_class,
        surface_from_params,
    )

    r = read_result(saved)
    obj = surface_from_params(r.meta["object"])
    assert isinstance(obj, Cylinder) and obj.params() == {k: r.meta["object"][k] for k in obj.params()}
    for tip in r.meta["fingertips"]:
        assert surface_from_params(tip["surface"]).params() == tip["surface"]
    for s in (Sphere(0.02, (0.0, 0.01, 0.0)), Sphere.hemisphere(0.01), Cylinder(0.03, 0.1), Torus(0.1, 0.02),
              Ellipsoid([0.01, 0.02, 0.03], beta_range=(0.0, math.pi)), Plane((0.2, 0.3)), Plane()):
        back = surface_from_params(json.loads(json.dumps(s.params())))
        assert type(back) is type(s) and back.params() == s.params() and back.bounds == s.bounds
        u = np.array([0.3, 0.7])
        for a, b in zip(s.derivatives(u), back.derivatives(u)):
            np.testing.assert_array_equal(a, b)
        assert surface_class(s.params()["shape"]) is type(s)
    with pytest.raises(SurfaceError):
        surface_from_params({"shape": "generic"})
    assert coordinates("cylinder") == (("eta", "rad"), ("xi", "m"))
    assert coordinates("hemisphere") == (("alpha", "rad"), ("beta", "rad"))
    assert coordinates("generic") == coordinates(None) == (("u1", "-"), ("u2", "-"))


def test_result_repr_is_short_and_summary_tells_the_plan(saved):
    r = read_result(saved)
    text = repr(r)
    assert len(text) < 200 and text.startswith("Result(4 steps, 3 contacts, 12 joints")
    assert "array(" not in text
    s = r.summary()
    assert s.startswith("4 steps") and "contact modes" in s and str(saved) in s
    d = r.summary_dict()
    json.dumps(d)  # plain JSON values
    assert d["steps"] == 4 and d["joints"] == 12 and d["contacts"] == 3
    assert d["joint_velocity_cost"] == pytest.approx(float(np.sum(r.qdot ** 2)) * r.meta["dt"], rel=1e-12)
    assert sum(d["mode_share"].values()) == pytest.approx(1.0)


def test_csv_export_reads_back_with_the_csv_module(saved, tmp_path):
    r = read_result(saved)
    path = r.to_csv(tmp_path / "r.csv")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == r.n_steps + 1
    joint = r.meta["joint_names"][2]
    finger = r.finger_names[2]
    for i, row in enumerate(rows):
        assert float(row["t"]) == r.t[i]
        assert float(row[f"q.{joint}"]) == r.q[i, 2]
        assert float(row[f"contact_point.{finger}.z"]) == r.contact_point[i, 2, 2]
        if i < r.n_steps:
            assert float(row[f"qdot.{joint}"]) == r.qdot[i, 2]
            assert float(row[f"contact_force.{finger}.x"]) == r.contact_force[i, 2, 0]
            m = int(r.mode[i, 2])
            assert row[f"mode.{finger}"] == (r.mode_names[m] if m < len(r.mode_names) else str(m))
        else:  # the last state has no step
            assert row[f"qdot.{joint}"] == "" and row[f"mode.{finger}"] == ""


def test_dataframe_export_or_the_install_hint(saved, monkeypatch):
    r = read_result(saved)
    pd = pytest.importorskip("pandas")
    df = r.to_dataframe()
    assert len(df) == r.n_steps + 1 and df.index.name == "t"
    np.testing.assert_array_equal(df[f"q.{r.meta['joint_names'][0]}"].to_numpy(), r.q[:, 0])
    assert pd.isna(df[f"qdot.{r.meta['joint_names'][0]}"].iloc[-1])
    monkeypatch.setitem(sys.modules, "pandas", None)  # as if not installed
    with pytest.raises(MissingExtraError) as err:
        r.to_dataframe()
    assert 'pip install "handplan[pandas]"' in str(err.value) and "\n" not in str(err.value)


def test_public_api_is_exported():
    for name in ("plan", "Scenario", "Result", "read_result", "HandplanError", "ScenarioError", "PlanningError",
                 "MissingExtraError", "__version__"):
        assert name in handplan.__all__ and hasattr(handplan, name)
