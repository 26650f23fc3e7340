"""handplan: quasistatic motion/force planning for multifingered hands with rolling, sliding and spin.

The public API (``docs/python-api.md``)::

    import handplan

    result = handplan.plan()                              # the paper's task
    result = handplan.plan("examples/allegro_sphere.toml", steps=50, overrides={"contact.mu": 0.6})
    print(result.summary()); result.to_csv("plan.csv")
    print(handplan.simulate(result).table())             # replayed in MuJoCo (the sim extra)

:func:`plan` takes a path, a :class:`Scenario` or ``None``; :class:`Scenario` is the typed scenario
(it writes back to TOML); :class:`Result` is the plan (:func:`read_result` reads one back). Every error
a user can cause is a :class:`HandplanError`.
"""

# Deliberate repetitions (what the `duplicates` tool still pairs in handplan/, each kept on purpose):
# - step/_kernels.py with itself and with step/active_set.py, step/force_qp.py: the compiled kernels mirror the
#   Python solvers line for line (the Python solver is their reference and their fallback), and the small dense
#   loops (A @ B, A.T @ B...) are written out for Numba; its _search mirrors step/selection.py's two Newton
#   refinements (off and on the equilibrium's manifold), which share their step rule;
# - step/contact_modes/*.py: one class a mode, each declaring the same attributes (code, name, saved, roles);
# - step/split_force.py ~ step/split_kinematic.py: the split step's attributes each part reads, declared for mypy;
# - step/objectives.py: the block-norm terms, one class a term, each naming its block;
# - viewer/__init__.py ~ viewer/scene.py: the package re-exports viewer.base's public names, which scene uses;
# - results/__init__.py: one typed property a saved array; reproduce/report.py: the report's table headers;
# - cli/run.py ~ results/__init__.py: the two summaries' last lines (the command's summary leaves the stop's
#   message to stderr, Result.summary prints it);
# - the constructors of exceptions.py, and two argument blocks in gait/lookahead.py and model/grasp.py (marked
#   boilerplate by the tool).
__version__ = "0.1.0"

from typing import Any  # noqa: E402

from handplan.exceptions import (  # noqa: E402
    ContactError,
    ContactLostError,
    GraspError,
    HandplanError,
    InfeasibleStepError,
    MissingExtraError,
    ModelError,
    ParameterError,
    PlanningError,
    ScenarioError,
    SingularContactError,
    SolverError,
    SurfaceDomainError,
    SurfaceError,
)

# The rest is imported on first use (PEP 562): ``import handplan`` (and so the ``handplan`` command) starts
# without NumPy and Pinocchio, so a Ctrl-C at start-up meets the command's own handler, not an import.
_LAZY = {
    "Result": "results", "ResultFormatError": "results", "read_result": "results",
    "Scenario": "scenario.model", "plan": "api",
    "Contact": "geometry.contact", "find_contacts": "geometry.contact", "solve_contact": "geometry.contact",
    "Fingertip": "model.hand", "HandModel": "model.hand", "sphere_fingertip": "model.hand",
    "load_hand": "model.catalogue", "paper_hand": "model.catalogue", "ObjectModel": "model.objects",
    "Cylinder": "geometry.surfaces", "Ellipsoid": "geometry.surfaces", "GenericSurface": "geometry.surfaces",
    "Plane": "geometry.surfaces", "Sphere": "geometry.surfaces", "Surface": "geometry.surfaces",
    "Torus": "geometry.surfaces",
    "simulate": "simulation",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'handplan' has no attribute '{name}'")
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_LAZY))


__all__ = [
    "__version__", "plan", "simulate", "Scenario", "Result", "read_result",
    "HandplanError", "ParameterError", "ScenarioError", "GraspError", "ModelError", "SurfaceError",
    "SurfaceDomainError",
    "ContactError", "SingularContactError", "ContactLostError", "PlanningError", "InfeasibleStepError",
    "SolverError", "MissingExtraError", "ResultFormatError",
    "Contact", "find_contacts", "solve_contact", "Fingertip", "HandModel", "sphere_fingertip", "load_hand",
    "paper_hand", "ObjectModel", "Cylinder", "Ellipsoid", "GenericSurface", "Plane", "Sphere", "Surface", "Torus",
]
