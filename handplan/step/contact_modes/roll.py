r"""``roll``: the contact rolls (no slip), its force inside the inscribed friction pyramid (eq. 26)."""

from __future__ import annotations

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

    def force_columns(self, E_in, E_out, mu, d):
        return E_in

    def tangential_rows(self, B, a, D, c, n, nx, col, d):
        return [no_slip_rows(B, a, n, nx, "rolling")]


ROLL_MODE = Roll()
