r"""The contact mode: what one contact contributes to the step QP (Problem I, paper eqs. 24-31).

A mode is a small class with one instance (:data:`handplan.step.contact_modes.MODES` lists them by code).
It says, for contact :math:`i`:

- its **force block**: the columns of the map from its variables to its force
  :math:`F_i = (F_x, F_y, F_n)` in the object's contact frame [N] (:meth:`ContactMode.block_size`,
  :meth:`ContactMode.force_columns`): the pyramid's edges :math:`F_i = E\lambda`, :math:`\lambda \ge 0`
  (eq. 26), a ray on the cone's edge against the slip, or nothing;
- its **tangential rows**: the equality rows on the relative motion besides contact maintenance (eq. 20):
  no slip :math:`v_{x,i} = v_{y,i} = 0`, slip along a direction :math:`v_{t,i} = s_i d_i`, no spin
  :math:`\omega_{z,i} = 0` (:meth:`ContactMode.tangential_rows`);
- its **roles** in the split step (:mod:`handplan.step.split`): the kinematic role (``K_ROLL``,
  ``K_PURE``, ``K_SLIDE``, ``K_FREE``) and the force role (``F_IN``, ``F_SLIDE``, ``F_OUT``, ``F_ZERO``)
  that the kinematic and force QPs dispatch on;
- its **saved code** (:class:`SavedMode`): what a plan's ``mode`` column holds. The search states that
  exist only inside the mode selection (``relaxed``, ``unloaded``) are saved as the mode they stand for,
  so saved codes and search codes are separate numbers.

A new mode whose kinematic and force roles are existing ones is one file: a subclass here, registered in
:data:`handplan.step.contact_modes.MODES`. A new *role* (a new kind of force set or relative motion) also
needs its part in :mod:`handplan.step.split_kinematic` / :mod:`handplan.step.split_force`.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import ClassVar

import numpy as np

#: Kinematic roles of the split step: rolling, pure rolling, sliding along ``d``, free slip.
K_ROLL, K_PURE, K_SLIDE, K_FREE = 0, 1, 2, 3
#: Force roles of the split step: inscribed pyramid, sliding on the cone's edge, circumscribed pyramid, none.
F_IN, F_SLIDE, F_OUT, F_ZERO = 0, 1, 2, 3


class SavedMode(IntEnum):
    """The mode codes saved in a plan (``mode`` column; ``meta.mode_names`` lists their names in order).

    ``FREE`` is a released contact (finger gaiting): it is not part of the step's QP at all (its contact
    is left out of the :class:`handplan.step.state.StepState`), carries no force and has no relative-motion
    rows, so it has no :class:`ContactMode`.
    """

    ROLL = 0
    SLIDE = 1
    PURE_ROLL = 2
    FREE = 3

    @property
    def label(self) -> str:
        """The saved name (``"roll"``, ``"slide"``, ``"pure-roll"``, ``"free"``)."""
        return _SAVED_NAMES[self]


_SAVED_NAMES = {SavedMode.ROLL: "roll", SavedMode.SLIDE: "slide", SavedMode.PURE_ROLL: "pure-roll",
                SavedMode.FREE: "free"}


class ContactMode:
    """One contact mode of the step QP (a search state of the mode selection).

    Attributes:
        code: Its number in an assignment (a tuple of codes, one per contact) [-].
        name: Its name (``"roll"``...).
        saved: The code saved in a plan for it.
        kinematic: Its kinematic role in the split step.
        force: Its force role in the split step.
        sliding: Whether it counts as a sliding contact (the tie-break prefers fewer).
        directed: Whether it has a slip direction ``d`` given to the QP (``slide``).
        internal: Whether it exists only inside the mode selection (bounds, unloaded variants).
    """

    code: ClassVar[int]
    name: ClassVar[str]
    saved: ClassVar[SavedMode]
    kinematic: ClassVar[int]
    force: ClassVar[int]
    sliding: ClassVar[bool] = False
    directed: ClassVar[bool] = False
    internal: ClassVar[bool] = False

    def block_size(self, facets: int) -> int:
        """Number of the contact's force variables (``facets``: the pyramid's edges)."""
        raise NotImplementedError

    def force_columns(self, E_in: np.ndarray, E_out: np.ndarray, mu: float, d: np.ndarray) -> np.ndarray | None:
        r"""The map from the contact's variables to its force ``(F_x, F_y, F_n)``, (3, block), or ``None``.

        Args:
            E_in: The inscribed pyramid's edges (3, facets) (eq. 26).
            E_out: The circumscribed pyramid's edges (3, facets).
            mu: Friction coefficient [-].
            d: The unit slip direction in the contact frame (2,) (``directed`` modes only).
        """
        raise NotImplementedError

    def tangential_rows(self, B: np.ndarray, a: np.ndarray, D: np.ndarray, c: np.ndarray, n: int, nx: int,
                        col: int, d: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, list[str]]]:
        r"""The contact's equality rows besides contact maintenance, unscaled: ``[(rows, rhs, groups)]``.

        The relative velocity at the contact is :math:`v_i = a_i - B_i\dot q` and the relative angular
        velocity :math:`\omega_i = c_i - D_i\dot q` (contact frame; :class:`handplan.step.state.StepState`).

        Args:
            B, a: The contact's ``B_i`` (3, n) and ``a_i`` (3,).
            D, c: The contact's ``D_i`` (3, n) and ``c_i`` (3,).
            n: Number of joints.
            nx: Number of QP variables.
            col: The first column of the contact's force block.
            d: The unit slip direction (2,) (``directed`` modes only).
        """
        return []

    def __repr__(self) -> str:
        return f"<contact mode {self.name} (code {self.code}, saved as {self.saved.label})>"


def no_slip_rows(B: np.ndarray, a: np.ndarray, n: int, nx: int, group: str
                 ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    r"""The rows :math:`v_{x,i} = v_{y,i} = 0`: :math:`-B_{i,xy}\dot q = -a_{i,xy}` (eq. 22 with no slip)."""
    rows = np.zeros((2, nx))
    rows[:, :n] = -B[:2]
    return rows, -a[:2], [group] * 2


def pyramid_edges(mu: float, facets: int, outer: bool = False) -> np.ndarray:
    r"""Edges of the friction pyramid, columns ``(mu' cos th_j, mu' sin th_j, 1)``, (3, facets) (eq. 26).

    ``mu' = mu`` (inscribed: edges on the true cone) or ``mu / cos(pi/facets)`` (circumscribed).
    """
    th = 2 * np.pi * np.arange(facets) / facets
    m = mu / math.cos(math.pi / facets) if outer else mu
    return np.vstack((m * np.cos(th), m * np.sin(th), np.ones(facets)))
