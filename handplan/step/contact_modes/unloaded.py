r"""``unloaded`` (internal): a sliding contact that carries no load."""

from __future__ import annotations

import numpy as np

from handplan.step.contact_modes.base import F_ZERO, K_FREE, ContactMode, SavedMode


class Unloaded(ContactMode):
    r"""A sliding contact with :math:`F_i = 0` and the slip free (no force variables, no tangential rows).

    Complementarity holds for any slip (friction :math:`\mu F_n = 0` is on the cone's edge), so the slip
    direction is the one the objective prefers, read from the solution's slip afterwards. Saved as
    ``slide``.
    """

    code = 4
    name = "unloaded"
    saved = SavedMode.SLIDE
    kinematic = K_FREE
    force = F_ZERO
    sliding = True
    internal = True

    def block_size(self, facets: int) -> int:
        return 0

    def force_columns(self, E_in: np.ndarray, E_out: np.ndarray, mu: float, d: np.ndarray) -> np.ndarray | None:
        return None


UNLOADED_MODE = Unloaded()
