r"""``pure-roll``: rolling with no spin about the normal (``modes = "pure-rolling"``)."""

from __future__ import annotations

import numpy as np

from handplan.step.contact_modes.base import F_IN, K_PURE, ContactMode, SavedMode, no_slip_rows


class PureRoll(ContactMode):
    r"""Pure rolling: :math:`v_{x,i} = v_{y,i} = 0` and :math:`\omega_{z,i} = 0`
    (:math:`-D_{i,z}\dot q = -c_{i,z}`), :math:`F_i = E\lambda_i`, :math:`\lambda_i \ge 0`."""

    code = 2
    name = "pure-roll"
    saved = SavedMode.PURE_ROLL
    kinematic = K_PURE
    force = F_IN

    def block_size(self, facets: int) -> int:
        return facets

    def force_columns(self, E_in, E_out, mu, d):
        return E_in

    def tangential_rows(self, B, a, D, c, n, nx, col, d):
        row = np.zeros((1, nx))
        row[0, :n] = -D[2]
        return [no_slip_rows(B, a, n, nx, "rolling"), (row, np.array([-c[2]]), ["no spin"])]


PURE_ROLL_MODE = PureRoll()
