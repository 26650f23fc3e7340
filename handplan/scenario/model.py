"""The scenario as typed Python objects: :class:`Scenario` and its sections, which write back to TOML.

A :class:`Scenario` has one dataclass per TOML table (``scenario.object.radius``,
``scenario.planner.steps``...), with the fields, types and defaults of :data:`handplan.scenario.SCHEMA`
(``docs/scenarios.md``). It is checked by the same validation as a file (:func:`handplan.scenario.resolve`:
the error names the field and the value), when it is loaded (:meth:`Scenario.load`,
:meth:`Scenario.from_dict`), changed with :meth:`Scenario.with_overrides`, or planned. It writes back to
TOML (:meth:`Scenario.to_toml`, :meth:`Scenario.save`) and to a plain ``dict`` (:meth:`Scenario.to_dict`).

Why dataclasses and not pydantic: the validation and its messages already live in one place, the schema
that also generates the docs, so a second one would drift from it; dataclasses are in the standard
library (no compiled dependency in the core install), and give typed attributes, tab completion,
``dataclasses.replace`` and ``asdict``.

Example::

    from handplan import Scenario, plan

    s = Scenario.load()                  # the paper's task
    s.contact.mu = 0.3
    s.save("low-friction.toml")
    result = plan(s, steps=20)
"""

from __future__ import annotations

import copy
import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from handplan.exceptions import ScenarioError
from handplan.gait.schedule import GaitSettings
from handplan.scenario import DEFAULT_SCENARIO, apply_overrides, load_scenario, resolve

if TYPE_CHECKING:
    from handplan.planner import Planner


class _Section:
    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field]]  # each section is a dataclass

    def to_dict(self) -> dict:
        """The fields that are set (``None`` ones left out, as in a TOML file)."""
        return {f.name: copy.deepcopy(getattr(self, f.name)) for f in dataclasses.fields(self)
                if getattr(self, f.name) is not None}


@dataclass
class HandSection(_Section):
    """``[hand]``: see docs/scenarios.md for each field's unit and meaning."""

    name: str | None = None
    urdf: str | None = None
    fingertips: list[dict] | None = None
    package_dirs: Any = None


@dataclass
class ObjectSection(_Section):
    """``[object]``: see docs/scenarios.md for each field's unit and meaning."""

    shape: str = "cylinder"
    radius: float | None = None
    length: float | None = None
    axes: list[float] | None = None
    mass: float | None = None
    com: list[float] | None = None
    inertia: Any = None
    position: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    orientation: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 1.0])


@dataclass
class GraspSection(_Section):
    """``[grasp]``: see docs/scenarios.md for each field's unit and meaning."""

    q: list[float] | None = None
    contacts: Any = None
    tolerance: float = 1e-09


@dataclass
class MotionSection(_Section):
    """``[motion]``: see docs/scenarios.md for each field's unit and meaning."""

    type: str = "trapezoid"
    axis: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])
    peak: float = 1.0
    ramp: float = 0.25
    hold: float = 0.5
    centre: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    repeat: bool = False
    linear: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    angular: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    times: list[float] | None = None
    poses: Any = None


@dataclass
class ContactSection(_Section):
    """``[contact]``: see docs/scenarios.md for each field's unit and meaning."""

    mu: float = 0.5
    facets: int = 8
    tolerance: float = 0.0001


@dataclass
class LimitsSection(_Section):
    """``[limits]``: see docs/scenarios.md for each field's unit and meaning."""

    velocity: float = 5.0
    acceleration: float = 200.0
    force_min: float = 0.0
    force_max: float = 20.0
    grip_margin: float = 0.0
    joint_lower: list[float] | None = None
    joint_upper: list[float] | None = None


@dataclass
class PlannerSection(_Section):
    """``[planner]``: see docs/scenarios.md for each field's unit and meaning."""

    dt: float = 0.005
    duration: float | None = None
    steps: int | None = None
    objective: str = "min-joint-velocity"
    weights: Any = None
    modes: str = "general"
    solver: str = "proxsuite"
    gap_gain: float = 1.0
    enumerate_max: int = 5
    gravity: list[float] = field(default_factory=lambda: [0.0, 0.0, -9.81])


@dataclass
class GaitSection(_Section):
    """``[gait]``: finger gaiting; see docs/scenarios.md and docs/gaiting.md (the defaults are
    :class:`handplan.gait.schedule.GaitSettings`'s)."""

    mode: str = GaitSettings.mode
    duration: float = GaitSettings.duration
    clearance: float = GaitSettings.clearance
    lead: float = GaitSettings.lead
    horizon: float = GaitSettings.horizon
    tries: int = GaitSettings.tries
    schedule: list[dict] | None = None


_SECTIONS = {"hand": HandSection, "object": ObjectSection, "grasp": GraspSection, "motion": MotionSection,
             "contact": ContactSection, "limits": LimitsSection, "planner": PlannerSection, "gait": GaitSection}


@dataclass
class Scenario:
    """A scenario: a hand, an object, a grasp, a motion, contact, limits and the planner's settings.

    ``source`` is the file it came from, if any: relative paths in it (``hand.urdf``,
    ``hand.package_dirs``) are relative to that file's folder.
    """

    hand: HandSection = field(default_factory=HandSection)
    object: ObjectSection = field(default_factory=ObjectSection)
    grasp: GraspSection = field(default_factory=GraspSection)
    motion: MotionSection = field(default_factory=MotionSection)
    contact: ContactSection = field(default_factory=ContactSection)
    limits: LimitsSection = field(default_factory=LimitsSection)
    planner: PlannerSection = field(default_factory=PlannerSection)
    gait: GaitSection = field(default_factory=GaitSection)
    source: Path | None = None

    # --- construction ------------------------------------------------------------------------------
    @classmethod
    def load(cls, path: str | os.PathLike | None = None, overrides: dict | None = None) -> Scenario:
        """Read a scenario file (default: the paper's task), apply ``overrides`` (``{"contact.mu": 0.3}``,
        as ``--set``) and validate it.

        Raises:
            ScenarioError: A missing or invalid file, or an invalid field (named).
        """
        resolved, path = load_scenario(path, overrides)
        return cls._from_resolved(resolved, Path(resolved["_source"]))

    @classmethod
    def paper(cls) -> Scenario:
        """The paper's task (``handplan/scenario/data/paper.toml``)."""
        return cls.load(DEFAULT_SCENARIO)

    @classmethod
    def from_dict(cls, data: dict, source: str | os.PathLike | None = None) -> Scenario:
        """A validated scenario from a nested ``dict`` (as read from TOML).

        Raises:
            ScenarioError: An invalid field (named) or an unknown key.
        """
        src = None if source is None else Path(source)
        resolved = resolve({k: v for k, v in data.items() if not str(k).startswith("_")},
                           source=None if src is None else str(src))
        return cls._from_resolved(resolved, src)

    @classmethod
    def _from_resolved(cls, resolved: dict, source: Path | None) -> Scenario:
        sections = {name: kind(**{k: copy.deepcopy(v) for k, v in resolved[name].items()
                                  if k in {f.name for f in dataclasses.fields(kind)}})
                    for name, kind in _SECTIONS.items()}
        return cls(**sections, source=source)

    # --- changes -----------------------------------------------------------------------------------
    def with_overrides(self, overrides: dict) -> Scenario:
        """A validated copy with dotted fields set, as ``--set`` does: ``{"contact.mu": 0.3}``.

        Raises:
            ScenarioError: An unknown key (the nearest name suggested) or an invalid value.
        """
        src = None if self.source is None else str(self.source)
        data = apply_overrides(self.to_dict(), dict(overrides), source=src)
        return Scenario.from_dict(data, self.source)

    def validate(self) -> Scenario:
        """Check every field (and their consistency); returns ``self``.

        Raises:
            ScenarioError: The first invalid field, named, with its value.
        """
        self.resolved()
        return self

    def resolved(self) -> dict:
        """The validated scenario with every default, as :func:`handplan.scenario.build_planner` takes it."""
        src = None if self.source is None else str(self.source)
        out = resolve(self.to_dict(), source=src)
        if self.source is not None:
            out["_source"] = str(Path(self.source).resolve())
        return out

    def build_planner(self) -> Planner:
        """A ready :class:`handplan.planner.Planner` (:func:`handplan.scenario.build_planner`)."""
        from handplan.scenario import build_planner

        return build_planner(self.resolved(), base_dir=None if self.source is not None else Path.cwd())

    # --- output ------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The scenario as nested dicts of TOML values (fields that are ``None`` left out)."""
        return {name: getattr(self, name).to_dict() for name in _SECTIONS}

    def to_toml(self) -> str:
        """The scenario as TOML text; reading it back gives the same scenario."""
        return dumps_toml(self.to_dict())

    def save(self, path: str | os.PathLike) -> Path:
        """Write the scenario as a TOML file. Relative ``hand.urdf`` and ``hand.package_dirs`` are made
        absolute when the file goes to another folder than :attr:`source`'s, so that they still resolve.

        Returns:
            The path written.
        """
        path = Path(path)
        out = copy.deepcopy(self)
        base = None if self.source is None else Path(self.source).resolve().parent
        if base is not None and path.resolve().parent != base:
            h = out.hand
            if h.urdf and "://" not in h.urdf and not Path(h.urdf).is_absolute():
                h.urdf = str(base / h.urdf)
            if isinstance(h.package_dirs, list):
                h.package_dirs = [d if Path(d).is_absolute() else str(base / d) for d in h.package_dirs]
        path.write_text(out.to_toml(), encoding="utf-8")
        return path


def _toml_key(key: str) -> str:
    return key if key and all(c.isalnum() or c in "-_" for c in key) else _toml_value(key)


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if v != v or v in (float("inf"), float("-inf")):
            raise ScenarioError(f"cannot write {v!r} to TOML: a scenario's numbers are finite")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(str(k))} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise ScenarioError(f"cannot write a {type(v).__name__} to TOML: {v!r}")


def dumps_toml(data: dict) -> str:
    """A scenario ``dict`` (tables of TOML values) as TOML text: one ``[section]`` per table, arrays of
    tables (``hand.fingertips``) as ``[[section.key]]``, other values inline. ``None`` values are left out."""
    lines = []
    for section, table in data.items():
        if not table:
            continue
        plain = {k: v for k, v in table.items() if v is not None and not (isinstance(v, list) and v
                                                                           and all(isinstance(x, dict) for x in v))}
        arrays = {k: v for k, v in table.items() if v is not None and k not in plain}
        lines.append(f"[{section}]")
        lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in plain.items()]
        lines.append("")
        for key, items in arrays.items():
            for item in items:
                lines.append(f"[[{section}.{key}]]")
                lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in item.items() if v is not None]
                lines.append("")
    return "\n".join(lines)


def as_scenario(scenario: str | os.PathLike | Scenario | dict | None) -> Scenario:
    """A :class:`Scenario` from a path, a :class:`Scenario`, a ``dict`` or ``None`` (the paper's task).

    Raises:
        ScenarioError: For anything else, or an invalid scenario.
    """
    if scenario is None:
        return Scenario.paper()
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, (str, Path)):
        return Scenario.load(scenario)
    if isinstance(scenario, dict):
        return Scenario.from_dict(scenario)
    raise ScenarioError(f"a scenario is a TOML file's path, a handplan.Scenario, a dict or None (the paper's task), "
                        f"got {type(scenario).__name__}")

