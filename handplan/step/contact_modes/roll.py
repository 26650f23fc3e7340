r"""``roll``: the contact rolls (no slip), its force inside the inscribed friction pyramid (eq. 26)."""

from __future__ import annotations

import numpy as np

from handplan.step.contact_modes.base import F_IN, K_ROLL, ContactMode, SavedMode, no_slip_rows


class Roll(ContactMode):
    r"""Rolling: :math:`v_{x,i} = v_{y,i} = 0`, :math:`F_i = E\lambda_i`, :math:`\lambda_i \ge 0`; spin free."""

    code = 0
    name = "roll"
    saved = SavedMode.ROLL
    kinematic = K_ROLL
    force = F_IN

    def block_size(self, facets: int) -> int:
        return facets

    def force_columns(self, E_in: np.ndarray, E_out: np.ndarray, mu: float, d: np.ndarray) -> np.ndarray | None:
        return E_in

    def tangential_rows(self, B: np.ndarray, a: np.ndarray, D: np.ndarray, c: np.ndarray, n: int, nx: int,
                        col: int, d: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, list[str]]]:
        return [no_slip_rows(B, a, n, nx, "rolling")]


ROLL_MODE = Roll()
