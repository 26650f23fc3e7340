"""The paper's task (section 6): three fingers re-orienting a circular cylinder.

The numbers the paper gives (Tables 1-4) and the choices it leaves open (``docs/paper-task.md``) in one
place. :func:`paper_planner` builds a ready :class:`handplan.planner.Planner`; the shipped scenario
``handplan/scenario/data/paper.toml`` holds the same values.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from handplan.geometry.surfaces import Cylinder
from handplan.model.catalogue import paper_hand
from handplan.model.motion import TrapezoidRotation
from handplan.model.objects import ObjectModel
from handplan.planner import Planner, PlannerSettings
from handplan.step.backends import QPSolverBase
from handplan.step.limits import JointAccelerationLimit, JointPositionLimit, JointVelocityLimit, NormalForceLimit
from handplan.step.objectives import Objective, preset

#: Table 3, wrapped to (-pi, pi] [rad]: fingers I, II then III, joints 1-4.
TABLE3 = (0.0, 0.5236, 4.9742, 5.4978) * 2 + (0.0, 5.7596, 1.3090, 0.7854)
Q0 = tuple(float((a + math.pi) % (2 * math.pi) - math.pi) for a in TABLE3)
CYLINDER = {"radius": 0.0273, "length": 0.15, "mass": 0.1}
MU = 0.5
DT = 0.005
STEPS = 200
PROFILE: dict[str, Any] = {"axis": (1.0, 0.0, 0.0), "peak": 1.0, "ramp": 0.25, "hold": 0.5}
VELOCITY_LIMIT = 5.0
ACCELERATION_LIMIT = 200.0
FORCE_MIN = 0.0
FORCE_MAX = 20.0


def paper_planner(objective: str = "min-joint-velocity", modes: str = "general", force_min: float = FORCE_MIN,
                  mu: float = MU, solver: QPSolverBase | str = "proxsuite", steps: int = STEPS,
                  repeat: bool = False, objectives: Sequence[Objective] | None = None, dt: float = DT) -> Planner:
    """A planner for the paper's task with its defaults (see the module docstring).

    Args:
        objective: A preset name (ignored when ``objectives``, a list of terms, is given).
    """
    hand = paper_hand()
    obj = ObjectModel(Cylinder(CYLINDER["radius"], CYLINDER["length"]), CYLINDER["mass"])
    limits = [JointPositionLimit(hand.lower, hand.upper), JointVelocityLimit(VELOCITY_LIMIT),
              JointAccelerationLimit(ACCELERATION_LIMIT), NormalForceLimit(force_min, FORCE_MAX)]
    settings = PlannerSettings(dt=dt, steps=steps, mu=mu, modes=modes)
    terms = preset(objective) if objectives is None else list(objectives)
    # the resolved scenario of the same task, saved in the plan's meta so that it can be repeated
    from handplan.scenario import load_scenario

    overrides = {"planner.objective": objective, "planner.modes": modes, "limits.force_min": float(force_min),
                 "contact.mu": float(mu), "planner.steps": int(steps), "planner.dt": float(dt),
                 "motion.repeat": bool(repeat), "planner.solver": solver if isinstance(solver, str) else solver.name}
    if objectives is not None:  # the built-in terms; a user term (UserCost) is only in meta.objective
        from handplan.step.objectives import TERMS

        weights = {t.name: t.weight for t in terms if t.name in TERMS}
        if weights:
            overrides["planner.weights"] = weights
    scenario, _ = load_scenario(None, overrides)
    scenario = {k: v for k, v in scenario.items() if not k.startswith("_")}
    return Planner(hand, obj, TrapezoidRotation(repeat=repeat, **PROFILE), np.array(Q0), terms, limits,
                   settings, solver, scenario=scenario)
