r"""``relaxed`` (internal): the bound of a sliding set, a relaxation of both ``roll`` and ``slide``."""

from __future__ import annotations

import numpy as np

from handplan.step.contact_modes.base import F_OUT, K_FREE, ContactMode, SavedMode


class Relaxed(ContactMode):
    r"""The relaxation: the slip free (no tangential rows) and the force in the *circumscribed* pyramid
    (edges at :math:`\mu/\cos(\pi/N)`), :math:`F_i = E_{out}\lambda_i`, :math:`\lambda_i \ge 0`.

    Every rolling force lies in it and every sliding force (on the true cone's edge) too, and every slip
    is allowed, so an assignment's optimal value with ``relaxed`` contacts bounds from below those with
    ``roll`` or ``slide`` there (:mod:`handplan.step.selection`). Never saved: a plan shows the mode it
    stood for (saved as ``slide``).
    """

    code = 3
    name = "relaxed"
    saved = SavedMode.SLIDE
    kinematic = K_FREE
    force = F_OUT
    internal = True

    def block_size(self, facets: int) -> int:
        return facets

    def force_columns(self, E_in: np.ndarray, E_out: np.ndarray, mu: float, d: np.ndarray) -> np.ndarray | None:
        return E_out


RELAXED_MODE = Relaxed()
