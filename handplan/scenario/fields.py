"""The core's parameters and the scenario fields they come from: one table, used where a scenario is built.

The core (:mod:`handplan.step.joint_qp`, :mod:`handplan.step.selection`, :mod:`handplan.planner`,
:mod:`handplan.model.grasp`, :mod:`handplan.model.motion`, :mod:`handplan.step.objectives`,
:mod:`handplan.step.limits`, :mod:`handplan.model.hand`) checks
the values it is given and raises :class:`handplan.exceptions.ParameterError` naming its own parameter,
``StepQP(mu)``. It knows nothing of TOML. :func:`handplan.scenario.build_planner` builds the core's objects
inside :func:`scenario_fields`, which re-raises such an error as the
:class:`handplan.exceptions.ScenarioError` a scenario's user expects: the TOML field from
:data:`SCENARIO_FIELDS`, the file, and the core's own words, so that a check lives in one place
(``docs/bad-input.md``, "Two layers of bad values").
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from handplan.exceptions import GraspError, ParameterError, ScenarioError

#: ``owner(parameter)`` of a core :class:`~handplan.exceptions.ParameterError` -> the scenario field it is
#: built from. An element of a parameter (``ParameterError.key``) is appended: an index as ``[i]``
#: (``contact_targets(contacts[2])`` -> ``grasp.contacts[2]``), a table's key as ``.key``
#: (``terms_from_weights(weights['slip'])`` -> ``planner.weights.slip``).
SCENARIO_FIELDS: dict[str, str] = {
    "StepQP(mu)": "contact.mu",
    "StepQP(facets)": "contact.facets",
    "GripMarginLimit(facets)": "contact.facets",
    "GripMarginLimit(margin)": "limits.grip_margin",
    "ModeSelector(modes)": "planner.modes",
    "ModeSelector(enumerate_max)": "planner.enumerate_max",
    "Planner(settings.dt)": "planner.dt",
    "Planner(q0)": "grasp.q",
    "solve_grasp(q_guess)": "grasp.q",
    "solve_grasp(tolerance)": "grasp.tolerance",
    "solve_grasp(contacts)": "grasp.contacts",
    "contact_targets(contacts)": "grasp.contacts",
    "TrapezoidRotation(axis)": "motion.axis",
    "TrapezoidRotation(peak)": "motion.peak",
    "TrapezoidRotation(ramp)": "motion.ramp",
    "TrapezoidRotation(hold)": "motion.hold",
    "ConstantTwist(linear)": "motion.linear",
    "ConstantTwist(angular)": "motion.angular",
    "Waypoints(times)": "motion.times",
    "Waypoints(poses)": "motion.poses",
    "preset(name)": "planner.objective",
    "terms_from_weights(weights)": "planner.weights",
}


def field_of(err: ParameterError) -> str | None:
    """The scenario field of a core error (:data:`SCENARIO_FIELDS`, its element appended), or ``None``."""
    field = SCENARIO_FIELDS.get(f"{err.owner}({err.parameter})")
    if field is None or err.key is None:
        return field
    return f"{field}[{err.key}]" if isinstance(err.key, int) else f"{field}.{err.key}"


def to_scenario_error(err: ParameterError, source: str | None = None) -> ScenarioError:
    """``err`` in the scenario's words: its field, the file, the core's message.

    A :class:`~handplan.exceptions.GraspError` stays one (with its contact, finger and distance). A
    parameter without a field (a core object the scenario does not build from a field) keeps the core's
    name in its message.
    """
    field = field_of(err)
    if isinstance(err, GraspError):
        return GraspError(err.message, contact=err.contact, finger=err.finger, distance=err.distance,
                          field=field, value=err.value, source=source, parameter=err.parameter, owner=err.owner)
    if field is None:
        return ScenarioError(str(err), value=err.value, source=source)
    return ScenarioError(err.message, field=field, value=err.value, source=source)


@contextmanager
def scenario_fields(source: str | None = None) -> Iterator[None]:
    """Re-raise a core :class:`~handplan.exceptions.ParameterError` raised inside as a
    :class:`~handplan.exceptions.ScenarioError` naming the scenario field (:func:`to_scenario_error`)."""
    try:
        yield
    except ParameterError as err:
        raise to_scenario_error(err, source) from None
