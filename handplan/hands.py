"""Hands by name: where their URDFs live and where their fingertips are.

``"paper"`` is the three-fingered hand of the paper's section 6 (``urdf/paper_hand.urdf``, built by
``urdf/build_paper_hand.py``): hemispherical tips of radius 0.01 m centred at each ``fingerN_tip``
frame, whose x is the distal direction; the chart frame has ``y = -distal`` and ``z`` along the flexion
axis, so the distal point is ``(alpha, beta) = (0, pi/2)`` and the hemisphere is ``beta in [0, pi]``.
"""

from __future__ import annotations

from pathlib import Path

from .exceptions import ModelError
from .hand import Fingertip, HandModel, distal_chart_rotation, sphere_fingertip

PAPER_TIP_RADIUS = 0.01


def urdf_dir() -> Path:
    """Folder holding the URDFs shipped with handplan (inside the wheel, or the repository's ``urdf/``)."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "_urdf", here.parent / "urdf"):
        if (candidate / "paper_hand.urdf").is_file():
            return candidate
    raise ModelError("the shipped URDFs are missing: reinstall handplan (pip install .)")


def paper_fingertips() -> list[Fingertip]:
    """The paper hand's three fingertips, in contact order (fingers I, II, III)."""
    rot = distal_chart_rotation([1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    return [sphere_fingertip(f"finger{i}_tip", PAPER_TIP_RADIUS, rotation=rot, name=name)
            for i, name in zip((1, 2, 3), ("finger I", "finger II", "finger III"))]


def paper_hand() -> HandModel:
    """The paper's hand, loaded by Pinocchio."""
    return HandModel(urdf_dir() / "paper_hand.urdf", paper_fingertips())


HANDS = {"paper": paper_hand}


def load_hand(name: str) -> HandModel:
    """A hand by name (see :data:`HANDS`)."""
    try:
        return HANDS[name]()
    except KeyError:
        raise ModelError(f"unknown hand '{name}'; known hands: {', '.join(sorted(HANDS))}") from None
