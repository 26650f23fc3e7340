r"""Objective terms of the step QP, and the presets named after the paper's cases.

Each term returns ``(H, g)`` over the physical vector ``y`` of :mod:`handplan.step.state`: its value is
:math:`\tfrac12 y^T H y + g^T y` (+ :meth:`Objective.offset`). A term of weight ``w`` on a squared norm
:math:`w|z|^2` has ``H = 2 w I`` on ``z``'s block. The paper's indices are norms; handplan uses squared
norms, so every step is a QP.

Presets (``preset(name)``), each with a small regularisation of what it leaves free so that every
step has one solution:

========================== ================================== ==========================================
preset                     main term                          regularisation
========================== ================================== ==========================================
``min-force``              :math:`|F|^2` (paper Figs. 7-9)    :math:`10^{-4}|\dot q|^2`
``min-slip``               :math:`|v_t|^2` (Figs. 13-15)      :math:`10^{-4}(|F|^2 + |\dot q|^2)`
``min-joint-velocity``     :math:`|\dot q|^2 + |F|^2` (16-18) none needed
``min-joint-acceleration`` :math:`|\ddot q|^2`                :math:`10^{-4}(|F|^2 + |\dot q|^2)`
========================== ================================== ==========================================

with :math:`\ddot q = (\dot q - \dot q_{prev})/\Delta t`. Independently of the preset, the step QP adds
:math:`10^{-9}|\lambda|^2` on the friction pyramid's edge weights, whose split is not unique, and on a
sliding contact's normal force and slip speed.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from handplan.exceptions import ParameterError
from handplan.step.state import StepState


class Objective(ABC):
    """A weighted objective term.

    Attributes:
        weight: Its weight (>= 0).
        name: Its name in the saved plan's ``meta.objective``.

    Raises:
        ParameterError: For a weight that is not a finite number >= 0 (``ContactForceCost(weight)``...).
    """

    name = "objective"

    def __init__(self, weight: float = 1.0) -> None:
        try:
            ok = bool(np.isfinite(float(weight)) and float(weight) >= 0)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ParameterError(f"must be a finite number >= 0, got {weight!r}", "weight", type(self).__name__,
                                 weight)
        self.weight = float(weight)

    @abstractmethod
    def cost(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        """``(H, g)``: shapes ``(ny, ny)`` and ``(ny,)``."""

    def offset(self, state: StepState) -> float:
        """Constant part of the term's value (reported, not optimised)."""
        return 0.0

    def meta(self) -> dict:
        return {"term": self.name, "weight": self.weight}

    def __repr__(self) -> str:
        return f"{type(self).__name__}(weight={self.weight})"


class _BlockNorm(Objective):
    """``weight * |y[block]|^2``, the block named by ``block`` (a slice attribute of the state)."""

    #: The :class:`StepState` slice of ``y`` the term weighs (``"qdot_slice"``, ``"force_slice"``...).
    block: str

    def cost(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        H = np.zeros((state.ny, state.ny))
        s = getattr(state, self.block)
        idx = np.arange(s.start, s.stop)
        H[idx, idx] = 2.0 * self.weight
        return H, np.zeros(state.ny)


class JointVelocityCost(_BlockNorm):
    r""":math:`w|\dot q|^2` [rad^2/s^2]."""

    name = "joint-velocity"
    block = "qdot_slice"


class ContactForceCost(_BlockNorm):
    r""":math:`w\sum_i |F_i|^2` [N^2]."""

    name = "contact-force"
    block = "force_slice"


class SlipCost(_BlockNorm):
    r""":math:`w\sum_i |v_{t,i}|^2` [m^2/s^2]."""

    name = "slip"
    block = "slip_slice"


class SpinCost(_BlockNorm):
    r""":math:`w\sum_i \omega_{z,i}^2` [rad^2/s^2]."""

    name = "spin"
    block = "spin_slice"


class JointAccelerationCost(Objective):
    r""":math:`w|\ddot q|^2` with :math:`\ddot q = (\dot q - \dot q_{prev})/\Delta t` [rad^2/s^4]:
    :math:`H = 2w/\Delta t^2\, I`, :math:`g = -2w\dot q_{prev}/\Delta t^2`, offset
    :math:`w|\dot q_{prev}|^2/\Delta t^2`."""

    name = "joint-acceleration"

    def cost(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        H = np.zeros((state.ny, state.ny))
        g = np.zeros(state.ny)
        s = state.qdot_slice
        c = 2.0 * self.weight / state.dt**2
        idx = np.arange(s.start, s.stop)
        H[idx, idx] = c
        g[s] = -c * state.qdot_prev
        return H, g

    def offset(self, state: StepState) -> float:
        return float(self.weight * state.qdot_prev @ state.qdot_prev / state.dt**2)


class UserCost(Objective):
    """A user term: ``func(state) -> (H, g)`` over ``y`` (value ``1/2 y'Hy + g'y``), times ``weight``."""

    name = "user"

    def __init__(self, func: Callable[[StepState], tuple[np.ndarray, np.ndarray]], weight: float = 1.0,
                 name: str = "user") -> None:
        super().__init__(weight)
        self.func = func
        self.name = name

    def cost(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        H, g = self.func(state)
        H, g = np.asarray(H, dtype=float), np.asarray(g, dtype=float)
        if H.shape != (state.ny, state.ny) or g.shape != (state.ny,):
            raise ParameterError(f"user objective '{self.name}' must return H ({state.ny}, {state.ny}) and g "
                                f"({state.ny},), got {H.shape} and {g.shape}", "func", type(self).__name__)
        return self.weight * H, self.weight * g


TERMS: dict[str, type[Objective]] = {
    cls.name: cls for cls in (JointVelocityCost, ContactForceCost, SlipCost, SpinCost, JointAccelerationCost)}

REG = 1e-4

#: The presets by name (the module's table): each a tuple of ``(term name, weight)``.
PRESETS = {
    "min-force": (("contact-force", 1.0), ("joint-velocity", REG)),
    "min-slip": (("slip", 1.0), ("contact-force", REG), ("joint-velocity", REG)),
    "min-joint-velocity": (("joint-velocity", 1.0), ("contact-force", 1.0)),
    "min-joint-acceleration": (("joint-acceleration", 1.0), ("contact-force", REG), ("joint-velocity", REG)),
}


def preset(name: str) -> list[Objective]:
    """The terms of a preset (see the module docstring).

    Raises:
        ParameterError: For an unknown preset (``preset(name)``).
    """
    if name not in PRESETS:
        raise ParameterError(f"unknown objective preset '{name}'; choose one of {', '.join(PRESETS)}", "name",
                             "preset", name)
    return [TERMS[t](w) for t, w in PRESETS[name]]


def terms_from_weights(weights: dict) -> list[Objective]:
    """Terms from ``{"contact-force": 1.0, "joint-velocity": 0.1, ...}``.

    Raises:
        ParameterError: For an unknown term name or a bad weight, named by its key:
            ``terms_from_weights(weights['slip'])``.
    """
    out: list[Objective] = []
    for name, w in weights.items():
        if name not in TERMS:
            raise ParameterError(f"unknown objective term '{name}'; terms: {', '.join(TERMS)}", "weights",
                                 "terms_from_weights", w, key=name)
        try:
            out.append(TERMS[name](w))
        except ParameterError as err:  # the term's weight: named as the key of this function's argument
            raise ParameterError(err.message, "weights", "terms_from_weights", w, key=name) from None
    return out
