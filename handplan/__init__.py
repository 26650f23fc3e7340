"""handplan: quasistatic motion/force planning for multifingered hands with rolling, sliding and spin.

The public API (``docs/python-api.md``)::

    import handplan

    result = handplan.plan()                              # the paper's task
    result = handplan.plan("examples/allegro_sphere.toml", steps=50, overrides={"contact.mu": 0.6})
    print(result.summary()); result.to_csv("plan.csv")

:func:`plan` takes a path, a :class:`Scenario` or ``None``; :class:`Scenario` is the typed scenario
(it writes back to TOML); :class:`Result` is the plan (:func:`read_result` reads one back). Every error
a user can cause is a :class:`HandplanError`.
"""

__version__ = "0.1.0"

from .exceptions import (ContactError, ContactLostError, GraspError, HandplanError,  # noqa: E402
                         InfeasibleStepError, MissingExtraError, ModelError, PlanningError, ScenarioError,
                         SingularContactError, SolverError, SurfaceDomainError, SurfaceError)
from .results import Result, ResultFormatError, read_result  # noqa: E402
from .scenario_model import Scenario  # noqa: E402
from .api import plan  # noqa: E402
from .contact import Contact, find_contacts, solve_contact  # noqa: E402
from .hand import Fingertip, HandModel, sphere_fingertip  # noqa: E402
from .hands import load_hand, paper_hand  # noqa: E402
from .objects import ObjectModel  # noqa: E402
from .surfaces import Cylinder, Ellipsoid, GenericSurface, Plane, Sphere, Surface, Torus  # noqa: E402

__all__ = [
    "__version__", "plan", "Scenario", "Result", "read_result",
    "HandplanError", "ScenarioError", "GraspError", "ModelError", "SurfaceError", "SurfaceDomainError",
    "ContactError", "SingularContactError", "ContactLostError", "PlanningError", "InfeasibleStepError",
    "SolverError", "MissingExtraError", "ResultFormatError",
    "Contact", "find_contacts", "solve_contact", "Fingertip", "HandModel", "sphere_fingertip", "load_hand",
    "paper_hand", "ObjectModel", "Cylinder", "Ellipsoid", "GenericSurface", "Plane", "Sphere", "Surface", "Torus",
]
