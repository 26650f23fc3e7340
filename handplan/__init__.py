"""handplan: quasistatic motion/force planning for multifingered hands with rolling, sliding and spin."""

__version__ = "0.1.0"

from .contact import Contact, find_contacts, solve_contact  # noqa: E402
from .exceptions import *  # noqa: E402,F401,F403
from .hand import Fingertip, HandModel, sphere_fingertip  # noqa: E402
from .hands import load_hand, paper_hand  # noqa: E402
from .objects import ObjectModel  # noqa: E402
from .surfaces import Cylinder, Ellipsoid, GenericSurface, Plane, Sphere, Surface, Torus  # noqa: E402
