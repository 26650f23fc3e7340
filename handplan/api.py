"""One call from Python: :func:`plan`."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from handplan.results import Result
from handplan.scenario.model import Scenario, as_scenario


def plan(scenario: str | Path | Scenario | dict[str, Any] | None = None, *, steps: int | None = None,
         out: str | Path | None = None, progress: bool | Callable[[int, int], None] = False,
         overrides: dict | None = None) -> Result:
    """Plan a scenario and return the plan.

    Args:
        scenario: A scenario TOML file's path, a :class:`handplan.Scenario` (or a ``dict`` of its
            tables), or ``None`` for the paper's task.
        steps: Number of steps (default: the scenario's, i.e. its whole motion). Saved in the plan's
            scenario as ``planner.steps``.
        out: Where to save the plan (``.npz``; ``docs/result-format.md``); not saved when ``None``.
        progress: ``True`` for a progress bar with an ETA on stderr, or a ``progress(done, total)``
            callable.
        overrides: Fields to set, ``{"contact.mu": 0.3, "planner.objective": "min-force"}``, as
            ``handplan run --set``.

    Returns:
        The :class:`handplan.results.Result` (``len(plan(steps=5).qdot) == 5``).

    Raises:
        ScenarioError: An invalid scenario or override (the field is named).
        PlanningError: A step could not be planned; ``err.result`` holds the steps planned before (and
            ``meta.stopped`` says why); they are saved in ``out`` when given.
        MissingExtraError: The scenario needs an extra that is not installed (the message says which).
    """
    s = as_scenario(scenario)
    extra = dict(overrides or {})
    if steps is not None:
        extra["planner.steps"] = steps
    if extra:
        s = s.with_overrides(extra)
    planner = s.build_planner()
    if progress is True:
        from handplan.progress import Bar

        with Bar("planning", "step") as bar:
            return planner.run(out=None if out is None else Path(out), progress=bar)
    return planner.run(out=None if out is None else Path(out), progress=progress or None)
