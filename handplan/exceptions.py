"""Exceptions raised by handplan.

Every error a user can cause derives from :class:`HandplanError`. Each subclass carries the context a
user needs to act (which contact, which step, which field) as attributes, and its message says what
happened, where, and what to try.

Bad values have two layers and two vocabularies (``docs/bad-input.md``, "Two layers of bad values"):

- the core (hands, objects, motions, grasps, objectives, limits, the step QP, the planner) raises
  :class:`ParameterError` naming its own parameter, ``StepQP(mu)``, ``Planner(q0)``: what a Python caller
  passed;
- the scenario layer raises :class:`ScenarioError` naming the TOML field, ``contact.mu``, ``grasp.q``.
  Where it builds core objects it re-raises their :class:`ParameterError` as a :class:`ScenarioError`
  through one table, :data:`handplan.scenario.fields.SCENARIO_FIELDS` (core parameter -> field), with
  the core's wording: a value is checked once, by whichever layer owns the rule.
"""

from __future__ import annotations

from collections.abc import Iterable
from types import ModuleType
from typing import Any


class HandplanError(Exception):
    """Root of every handplan error."""

    #: The steps planned before this error stopped a run (a :class:`handplan.results.Result`), set by
    #: :meth:`handplan.planner.Planner.run` when it raises after saving them; absent otherwise.
    result: Any


class ParameterError(HandplanError, ValueError):
    """A core class or function was given a bad value for one of its parameters.

    The core's vocabulary: ``parameter`` is the argument's name and ``owner`` the class or function that
    takes it; they have no knowledge of scenario files. The scenario layer turns one into a
    :class:`ScenarioError` naming the TOML field (:mod:`handplan.scenario.fields`). The message reads
    ``StepQP(mu): must be a finite number >= 0, got -1.0``.

    Attributes:
        parameter: The parameter's name, e.g. ``"mu"``.
        owner: The class or function it belongs to, e.g. ``"StepQP"``.
        value: The offending value (``None`` when not kept).
        key: Which element of the parameter, when it is a sequence (an index) or a table (a key), else
            ``None``: ``solve_grasp(contacts[2])``.
        message: The message without its ``owner(parameter)`` prefix (what the scenario layer shows).
    """

    def __init__(self, message: str, parameter: str, owner: str, value: object = None,
                 key: int | str | None = None) -> None:
        self.parameter = parameter
        self.owner = owner
        self.value = value
        self.key = key
        self.message = message
        super().__init__(f"{self.where}: {message}")

    @property
    def where(self) -> str:
        """``owner(parameter)``, with the element when there is one: ``solve_grasp(contacts[2])``."""
        item = "" if self.key is None else f"[{self.key!r}]" if isinstance(self.key, str) else f"[{self.key}]"
        return f"{self.owner}({self.parameter}{item})"


class ScenarioError(HandplanError):
    """A scenario (TOML file or dict) is invalid.

    What the scenario layer raises, naming the TOML field. A core :class:`ParameterError` met while a
    scenario is built comes out as one of these, its field found in
    :data:`handplan.scenario.fields.SCENARIO_FIELDS` and its message the core's.

    Attributes:
        field: Dotted path of the offending field, e.g. ``"object.radius"``.
        value: The offending value (or ``None`` when the field is missing).
        source: The file the scenario came from, when known.
    """

    def __init__(self, message: str, field: str | None = None, value: object = None,
                 source: str | None = None) -> None:
        self.field = field
        self.value = value
        self.source = source
        where = []
        if source:
            where.append(str(source))
        if field:
            where.append(f"field '{field}'")
        prefix = (": ".join(where) + ": ") if where else ""
        super().__init__(prefix + message)


class ModelError(HandplanError):
    """The hand or object model is unusable (missing URDF, link, frame, unphysical inertia...)."""


class SurfaceError(HandplanError):
    """A surface is ill-defined (e.g. its chart's normal points into the body)."""


class SurfaceDomainError(SurfaceError):
    """Surface coordinates lie outside the chart's domain (a pole, a cap, the hemisphere rim).

    Attributes:
        surface: Name of the surface.
        u: The coordinates that were rejected.
        contact: Index of the contact involved, when known.
    """

    def __init__(self, message: str, surface: str = "", u: object = None,
                 contact: int | None = None) -> None:
        self.surface = surface
        self.u = u
        self.contact = contact
        super().__init__(message)


class ContactError(HandplanError):
    """Base class of errors tied to one contact.

    Attributes:
        contact: Index of the contact (0-based).
        finger: Name of the finger/fingertip link, when known.
    """

    def __init__(self, message: str, contact: int | None = None, finger: str | None = None) -> None:
        self.contact = contact
        self.finger = finger
        super().__init__(message)


class SingularContactError(ContactError):
    """The relative curvature form ``K_o + R_psi K_f R_psi`` is singular at a contact."""


class ContactLostError(ContactError):
    """A fingertip does not touch the object (its gap exceeds the tolerance).

    Attributes:
        gap: Signed gap [m].
    """

    def __init__(self, message: str, contact: int | None = None, finger: str | None = None,
                 gap: float = float("nan")) -> None:
        self.gap = gap
        super().__init__(message, contact=contact, finger=finger)


class PlanningError(HandplanError):
    """Planning stopped at a step.

    Attributes:
        step: Index of the step that failed.
        time: Time at the start of that step [s].
        reason: Short machine-readable reason (``"infeasible"``, ``"surface-domain"``, ...).
    """

    #: The contact (index) whose update failed and its fingertip's name, set by the planner when one did.
    contact: int | None
    finger: str | None

    def __init__(self, message: str, step: int | None = None, time: float | None = None, reason: str = "error") -> None:
        self.step = step
        self.time = time
        self.reason = reason
        super().__init__(message)


class InfeasibleStepError(PlanningError):
    """No contact-mode assignment gives a feasible step QP.

    Attributes:
        groups: Constraint groups that cannot be met together (e.g. ``["friction"]``), when diagnosed.
    """

    def __init__(self, message: str, step: int | None = None, time: float | None = None,
                 groups: Iterable[str] | None = None) -> None:
        self.groups = list(groups or [])
        super().__init__(message, step=step, time=time, reason="infeasible")


class SolverError(HandplanError):
    """A QP solver is unknown, not installed, or failed unexpectedly."""


class GraspError(ParameterError, ScenarioError):
    """The initial grasp cannot be reached: inverse kinematics left a fingertip off its contact, or the
    contact lands outside the fingertip's surface.

    Raised by both layers, so ``except GraspError`` works at both: by the core
    (:func:`handplan.model.grasp.solve_grasp`) as a :class:`ParameterError` of its ``contacts`` (``field`` is
    ``None``, the message starts ``solve_grasp(contacts):``), and re-raised by the scenario layer with
    ``field = "grasp.contacts"`` and the file (the message starts with them, as a
    :class:`ScenarioError`'s). It is a :class:`ScenarioError` at both, as it always was.

    Attributes:
        contact: Index of the contact (0-based).
        finger: Name of the fingertip.
        distance: Distance left between the fingertip and its requested contact [m] (``nan`` when the
            failure is not a distance).
    """

    def __init__(self, message: str, contact: int | None = None, finger: str | None = None,
                 distance: float = float("nan"), field: str | None = None, value: object = None,
                 source: str | None = None, parameter: str = "contacts", owner: str = "solve_grasp") -> None:
        self.contact = contact
        self.finger = finger
        self.distance = distance
        self.parameter, self.owner, self.key, self.message = parameter, owner, None, message
        self.field, self.value, self.source = field, value, source
        if field is None and source is None:  # the core's: named by its parameter
            text = f"{self.where}: {message}"
        else:  # the scenario's: named by its field, as ScenarioError words it
            text = str(ScenarioError(message, field=field, source=source))
        Exception.__init__(self, text)


class MissingExtraError(HandplanError, ImportError):
    """A feature needs a package of an optional extra that is not installed.

    The message is one line with the command that installs it, e.g.
    ``handplan sweep needs dask (not installed): pip install "handplan[sweep]"``.

    Attributes:
        feature: What needs it (``"handplan sweep"``, ``"the QP solver 'osqp'"``...).
        package: The missing distribution (``"dask"``...).
        extra: The extra that brings it (``"sweep"``...), or ``None`` for a plain package.
    """

    def __init__(self, feature: str, package: str, extra: str | None = None) -> None:
        self.feature = feature
        self.package = package
        self.extra = extra
        command = f'pip install "handplan[{extra}]"' if extra else f"pip install {package}"
        super().__init__(f"{feature} needs {package} (not installed): {command}")


def require(module: str, feature: str, extra: str | None = None, package: str | None = None) -> ModuleType:
    """Import ``module`` or raise :class:`MissingExtraError` naming the extra that installs it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(feature, package or module.split(".")[0], extra) from None
