"""The pieces the split step's parts share (:mod:`handplan.step.split`): each mode's kinematic and force
role, a part's solution, the unit scaling of rows."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from handplan.step.active_set import INF
from handplan.step.contact_modes import MODES

#: Facets of the circumscribed pyramid of the relaxation (the bound of a sliding contact).
RELAXED_FACETS = 64

_BIG = INF / 2

#: Kinematic and force role of each mode code (:class:`handplan.step.contact_modes.ContactMode`).
_KIN_ROLE = {m.code: m.kinematic for m in MODES}
_FORCE_ROLE = {m.code: m.force for m in MODES}


class PartSolution(NamedTuple):
    """One part (kinematic or force QP) of an assignment.

    Attributes:
        status: ``"solved"``, ``"infeasible"`` or ``"failed"``.
        value: Its optimal value (``inf`` unless solved).
        x: Its solution.
        grad: ``d value / d theta_i`` for each contact (zero where the part has no direction).
        path: Which path solved it (``"shortcut"``, ``"proxsuite"``, ``"daqp"``, ``"certificate"``,
            ``"phase1"``, ``"failed"``).
    """

    status: str
    value: float
    x: np.ndarray | None
    grad: np.ndarray | None
    path: str


def _unit_rows(M: np.ndarray, *vecs: np.ndarray) -> tuple[np.ndarray, ...]:
    """Rows of ``M`` scaled to unit norm (``vecs`` scaled with them); returns the norms too."""
    nr = np.sqrt(np.einsum("ij,ij->i", M, M))
    nr[nr < 1e-12] = 1.0
    return (M / nr[:, None], *[np.where(np.abs(v) < _BIG, v / nr, v) for v in vecs], nr)


def unloaded_directions(dirs: np.ndarray, slip: np.ndarray, unloaded: Sequence[int]) -> np.ndarray:
    """``dirs`` (k, 2) with each unloaded contact's slip direction set to its slip's (``(1, 0)`` where it
    does not slip): complementarity holds for any direction there, and the saved plan reports the slip's."""
    for i in unloaded:
        nv = math.sqrt(slip[i].dot(slip[i]))
        dirs[i] = slip[i] / nv if nv > 1e-15 else (1.0, 0.0)
    return dirs
