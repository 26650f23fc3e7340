"""Scenario files (TOML): a hand, an object, a grasp, a motion and the planner's settings.

Every field, its unit and default is listed in :data:`SCHEMA` (and in ``docs/scenarios.md``). A
scenario is validated field by field: a wrong type, value or an unknown key raises
:class:`handplan.exceptions.ScenarioError` naming the file, the dotted field and the value (unknown
keys get the nearest valid name). :func:`resolve` fills in every default; the resolved scenario is
saved in each plan's ``meta.scenario`` so a run can be repeated from it. :func:`build_planner` leaves the
checks of the core's own parameters to the core: it builds the core's objects inside
:func:`handplan.scenario.fields.scenario_fields`, which turns their
:class:`~handplan.exceptions.ParameterError` into a :class:`ScenarioError` naming the field
(``docs/bad-input.md``, "Two layers of bad values").

The paper's task ships as ``handplan/scenario/data/paper.toml`` and is the default scenario.

The modules: :mod:`~handplan.scenario.schema` (the fields, their kinds, defaults and ranges),
:mod:`~handplan.scenario.resolve` (a whole scenario checked), :mod:`~handplan.scenario.load` (files and
``--set`` overrides), :mod:`~handplan.scenario.build` (the planner), :mod:`~handplan.scenario.fields` (the core's
parameters named by their fields), :mod:`~handplan.scenario.model` (the :class:`~handplan.Scenario` object).
"""

from __future__ import annotations

from handplan.scenario.build import EXTRA_SOLVERS, FINGERTIP_KEYS, build_planner
from handplan.scenario.build import _check_motion as _check_motion
from handplan.scenario.load import apply_overrides, load_scenario, parse_value, read_toml
from handplan.scenario.resolve import resolve
from handplan.scenario.schema import (
                                      DEFAULT_SCENARIO,
                                      MAX_SCENARIO_BYTES,
                                      MAX_STEPS,
                                      MAX_TOML_DEPTH,
                                      MIN_DURATION,
                                      QUATERNION_TOL,
                                      RANGES,
                                      REQUIRED,
                                      SCENARIO_DIR,
                                      SCHEMA,
                                      START_TOL,
                                      UNITS,
                                      VECTOR_BOUNDS,
)

__all__ = ["DEFAULT_SCENARIO", "EXTRA_SOLVERS", "FINGERTIP_KEYS", "MAX_SCENARIO_BYTES", "MAX_STEPS", "MAX_TOML_DEPTH",
           "MIN_DURATION", "QUATERNION_TOL", "RANGES", "REQUIRED", "SCENARIO_DIR", "SCHEMA", "START_TOL", "UNITS",
           "VECTOR_BOUNDS", "apply_overrides", "build_planner", "load_scenario", "parse_value", "read_toml", "resolve"]
