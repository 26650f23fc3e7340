"""The scenario's ``[gait]`` section and its ``[[gait.schedule]]`` entries (issue 17): validated like every
other field, each mistake a ScenarioError naming the field and what to try."""

from __future__ import annotations

import pytest

from handplan import Scenario
from handplan.exceptions import ScenarioError
from handplan.gait.schedule import GaitRequest, GaitSettings

ALLEGRO = "examples/allegro_sphere.toml"


def _with(entries=None, **gait):
    s = Scenario.load(ALLEGRO)
    s.gait.schedule = entries
    for key, value in gait.items():
        setattr(s.gait, key, value)
    return s


def test_the_default_is_off_and_changes_nothing():
    s = Scenario.load(ALLEGRO)
    assert s.gait.mode == "off" and s.gait.schedule is None
    p = s.build_planner()
    assert isinstance(p.gait, GaitSettings) and not p.gait.enabled


def test_a_schedule_builds_the_requests():
    s = _with([{"time": 0.1, "finger": "index", "target": [-0.4, -2.6], "duration": 0.15},
               {"time": 0.05, "finger": 2, "clearance": 0.003}])
    p = s.with_overrides({"planner.steps": 100}).build_planner()
    assert p.gait.schedule == (GaitRequest(0.05, 2, None, 0.2, 0.003), GaitRequest(0.1, 0, (-0.4, -2.6), 0.15, 0.002))
    assert p.gait.enabled and p.gait.mode == "off"
    back = Scenario.from_dict(s.to_dict())
    assert back.gait.schedule == s.gait.schedule  # written as [[gait.schedule]] and read back
    assert "[[gait.schedule]]" in s.to_toml()


@pytest.mark.parametrize("entries, field, fragment", [
    ([{"time": 0.1, "finger": "index", "speed": 1}], "gait.schedule[0].speed", "unknown key 'speed'"),
    ([{"finger": "index"}], "gait.schedule[0]", "needs 'time'"),
    ([{"time": 0.1}], "gait.schedule[0]", "needs 'finger'"),
    ([{"time": "soon", "finger": "index"}], "gait.schedule[0].time", "must be a finite number"),
    ([{"time": -0.1, "finger": "index"}], "gait.schedule[0].time", "in [0, 1e5] s"),
    ([{"time": 0.1, "finger": True}], "gait.schedule[0].finger", "name"),
    ([{"time": 0.1, "finger": "index", "target": [1.0]}], "gait.schedule[0].target", "2 object surface coordinates"),
    ([{"time": 0.1, "finger": "index", "duration": 0}], "gait.schedule[0].duration", "positive"),
    ([{"time": 0.1, "finger": "index", "clearance": 1.0}], "gait.schedule[0].clearance", "in [0, 0.1] m"),
])
def test_a_bad_entry_names_its_field(entries, field, fragment):
    with pytest.raises(ScenarioError) as e:
        _with(entries).validate()
    assert e.value.field == field and fragment in str(e.value), str(e.value)


@pytest.mark.parametrize("entries, field, fragment", [
    ([{"time": 0.1, "finger": "pinky"}], "gait.schedule[0].finger", "unknown finger 'pinky'"),
    ([{"time": 0.1, "finger": "indx"}], "gait.schedule[0].finger", "did you mean 'index'"),
    ([{"time": 0.1, "finger": 7}], "gait.schedule[0].finger", "0 to 3 (index, middle, ring, thumb)"),
    ([{"time": 0.45, "finger": "index"}], "gait.schedule[0].time", "after the plan's end"),
    ([{"time": 0.1, "finger": "index", "duration": 0.001}], "gait.schedule[0].duration", "at least 2 steps"),
    ([{"time": 0.1, "finger": "index"}, {"time": 0.2, "finger": 0}], "gait.schedule[1].time",
     "before it is back from gait.schedule[0]"),
])
def test_an_entry_that_does_not_fit_the_hand_or_the_plan_names_its_field(entries, field, fragment):
    with pytest.raises(ScenarioError) as e:
        _with(entries).with_overrides({"planner.steps": 100}).build_planner()
    assert e.value.field == field and fragment in str(e.value), str(e.value)


@pytest.mark.parametrize("key, value, fragment", [
    ("mode", "always", "unknown gait mode 'always'"),
    ("duration", -1.0, "positive"),
    ("tries", 0, "in [1, 100]"),
    ("horizon", 20.0, "in [0, 10] s"),
])
def test_bad_gait_settings_name_their_field(key, value, fragment):
    with pytest.raises(ScenarioError) as e:
        Scenario.load(ALLEGRO, overrides={f"gait.{key}": value})
    assert e.value.field == f"gait.{key}" and fragment in str(e.value), str(e.value)


def test_an_unknown_gait_key_suggests_the_nearest():
    with pytest.raises(ScenarioError, match="did you mean 'duration'"):
        Scenario.load(ALLEGRO, overrides={"gait.duraton": 0.3})
