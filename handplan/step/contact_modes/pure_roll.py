r"""``pure-roll``: rolling with no spin about the normal (``modes = "pure-rolling"``)."""

from __future__ import annotations

import numpy as np

from handplan.step.contact_modes.base import K_PURE, SavedMode
from handplan.step.contact_modes.roll import Roll


class PureRoll(Roll):
    r"""Pure rolling: ``roll``'s rows and force, and no spin :math:`\omega_{z,i} = 0`
    (:math:`-D_{i,z}\dot q = -c_{i,z}`)."""

    code = 2
    name = "pure-roll"
    saved = SavedMode.PURE_ROLL
    kinematic = K_PURE

    def tangential_rows(self, B: np.ndarray, a: np.ndarray, D: np.ndarray, c: np.ndarray, n: int, nx: int,
                        col: int, d: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, list[str]]]:
        row = np.zeros((1, nx))
        row[0, :n] = -D[2]
        return [*super().tangential_rows(B, a, D, c, n, nx, col, d), (row, np.array([-c[2]]), ["no spin"])]


PURE_ROLL_MODE = PureRoll()
