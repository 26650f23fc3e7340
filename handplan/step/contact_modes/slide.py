r"""``slide``: the contact slips along a given direction, friction on the cone's edge against it."""

from __future__ import annotations

import numpy as np

from handplan.step.contact_modes.base import F_SLIDE, K_SLIDE, ContactMode, SavedMode, no_slip_rows


class Slide(ContactMode):
    r"""Sliding along the unit direction :math:`d_i` (contact frame): variables :math:`(F_{n,i}, s_i) \ge 0`,

    .. math:: F_i = F_{n,i}\,(-\mu d_{i,x}, -\mu d_{i,y}, 1), \qquad v_{t,i} = s_i d_i,

    so friction opposes the slip with :math:`|F_t| = \mu F_n` (Coulomb's law on the cone's edge), the
    rows :math:`-B_{i,xy}\dot q - s_i d_i = -a_{i,xy}`.
    """

    code = 1
    name = "slide"
    saved = SavedMode.SLIDE
    kinematic = K_SLIDE
    force = F_SLIDE
    sliding = True
    directed = True

    def block_size(self, facets: int) -> int:
        return 2

    def force_columns(self, E_in: np.ndarray, E_out: np.ndarray, mu: float, d: np.ndarray) -> np.ndarray | None:
        cols = np.zeros((3, 2))
        cols[:, 0] = (-mu * d[0], -mu * d[1], 1.0)
        return cols

    def tangential_rows(self, B: np.ndarray, a: np.ndarray, D: np.ndarray, c: np.ndarray, n: int, nx: int,
                        col: int, d: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, list[str]]]:
        rows, rhs, _ = no_slip_rows(B, a, n, nx, "sliding")
        rows[:, col + 1] = -d
        return [(rows, rhs, ["sliding"] * 2)]


SLIDE_MODE = Slide()
