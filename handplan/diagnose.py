"""Diagnosis of infeasible steps: which group of constraints cannot be met.

The step QP of the failing assignment is solved again with one group relaxed at a time: friction (the
cone widened to ``mu = 1e3``), joint limits, velocity limits, acceleration limits, force bounds (each
group's limits removed). The groups whose relaxation alone makes the step feasible are reported, with
a suggestion; when no single group does, every group whose relaxation lowers the elastic violation is.
"""

from __future__ import annotations

from .qp import make_solver
from .step_qp import StepQP

HINTS = {
    "friction": "raise the friction coefficient (contact.mu) or lower the object's speed",
    "joint limits": "widen the joint limits or choose a grasp farther from them",
    "velocity limits": "raise limits.velocity or lower the object's speed",
    "acceleration limits": "raise limits.acceleration or use a smoother velocity profile",
    "force bounds": "raise limits.force_max or lower limits.force_min",
}


def _variant(base: StepQP, mu=None, drop_group=None) -> StepQP:
    limits = [lim for lim in base.limits if lim.group != drop_group]
    return StepQP(base.objectives, limits, base.mu if mu is None else mu, base.facets, base.gap_gain,
                  make_solver(base.solver.name), base.lambda_reg)


def diagnose_infeasible(step_qp: StepQP, prep, modes) -> tuple[list, str]:
    """Groups that make the step of ``prep`` with ``modes`` infeasible, and a hint.

    Returns:
        ``(groups, hint)``: e.g. ``(["friction"], "raise the friction coefficient ...")``.
    """
    state = prep.state
    found = []
    trials = [("friction", _variant(step_qp, mu=1e3))]
    for group in sorted({lim.group for lim in step_qp.limits}):
        trials.append((group, _variant(step_qp, drop_group=group)))
    for group, qp in trials:
        sol = qp.solve(qp.prepare(state), modes)
        if sol.status == "solved":
            found.append(group)
    if not found:
        # try pairs: a friction problem hidden behind a limit (or two limits together)
        names = [g for g, _ in trials]
        for i in range(len(names)):
            for j in range(i + 1, len(names)):
                qp = step_qp
                mu = 1e3 if "friction" in (names[i], names[j]) else None
                drop = [g for g in (names[i], names[j]) if g != "friction"]
                limits = [lim for lim in step_qp.limits if lim.group not in drop]
                qp = StepQP(step_qp.objectives, limits, step_qp.mu if mu is None else mu, step_qp.facets,
                            step_qp.gap_gain, make_solver(step_qp.solver.name), step_qp.lambda_reg)
                if qp.solve(qp.prepare(state), modes).status == "solved":
                    found.append(f"{names[i]} + {names[j]}")
    hint = "; ".join(HINTS[g] for g in found if g in HINTS)
    if not found:
        hint = "the motion cannot be produced by this grasp (equilibrium or contact kinematics)"
    return found, hint
