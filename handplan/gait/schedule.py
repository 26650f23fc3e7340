r"""What the planner is told about finger gaiting: the settings (:class:`GaitSettings`), the hand-given
releases (:class:`GaitRequest`), the fingers' joints (:func:`finger_joints`) and the error of a hand-given
schedule that would drop the object (:class:`GaitScheduleError`).

A *gait* of contact ``i``: at the start of step ``s0`` the contact is released (it leaves the step QP:
equilibrium, cone and limits are those of the ``k - 1`` held contacts), its finger's joints follow a
free-space path (:class:`handplan.gait.transfer.TransferPath`) for ``duration`` seconds, and at step
``s1 = s0 + round(duration / dt)`` the fingertip touches the object again at its placement, found
geometrically; from step ``s1`` on it is held again (``docs/gaiting.md``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from handplan.exceptions import ParameterError
from handplan.gait.errors import GaitError

if TYPE_CHECKING:
    from handplan.model.hand import HandModel

#: ``GaitSettings.mode``: ``"off"`` (only the hand-given releases) or ``"auto"`` (the planner's look-ahead).
GAIT_MODES = ("off", "auto")
#: The ``reason`` of a gait (``meta.gait[].reason``).
GAIT_REASONS = ("joint-limit", "rim", "friction", "schedule", "other")


class GaitScheduleError(GaitError):
    """A hand-given release (``[[gait.schedule]]``) that the other contacts cannot follow: at ``step`` the
    held contacts cannot hold the object (or the finger cannot be placed or moved). ``handplan run`` exits
    with code 2 (a bad input), naming the step and the finger."""


@dataclass(frozen=True)
class GaitRequest:
    """One release of a contact.

    Attributes:
        time: Release time [s] (the start of the step ``round(time / dt)``).
        contact: Index of the contact (fingertip order).
        u_object: Target object surface coordinates ``(u1, u2)`` of the new contact, or ``None``: the
            placement's choice (:func:`handplan.gait.placement.choose_placement`).
        duration: Time the finger is away [s].
        clearance: Smallest fingertip-object distance of the free-space path [m].
        reason: ``"schedule"`` for a hand-given release, else what the look-ahead foresaw.
        exclude: Object surface coordinates not to touch down near (placements whose transfer failed).
    """

    time: float
    contact: int
    u_object: tuple[float, float] | None = None
    duration: float = 0.2
    clearance: float = 0.002
    reason: str = "schedule"
    exclude: tuple = ()

    def steps(self, dt: float) -> tuple[int, int]:
        """``(s0, s1)``: the release step and the touchdown step (the state index where it is held again)."""
        s0 = int(round(self.time / dt))
        return s0, s0 + max(2, int(round(self.duration / dt)))


@dataclass(frozen=True)
class GaitSettings:
    """Finger gaiting settings of a planner (``[gait]`` of a scenario, ``docs/scenarios.md``).

    Attributes:
        mode: ``"off"`` or ``"auto"`` (:data:`GAIT_MODES`).
        duration: Time a released finger is away [s].
        clearance: Smallest fingertip-object distance of its path [m].
        lead: How far before a predicted failure a contact is released [s].
        horizon: Release the held contact whose predicted failure (a joint limit of its finger, the rim of its
            fingertip's chart, extrapolated from the last step) comes first, when it is this close [s] (0: only
            on a failing step).
        tries: Largest number of (release step, contact) choices the look-ahead tries for one failure.
        schedule: The hand-given releases, in time order.
    """

    mode: str = "off"
    duration: float = 0.2
    clearance: float = 0.002
    lead: float = 0.05
    horizon: float = 0.5
    tries: int = 6
    schedule: tuple[GaitRequest, ...] = ()

    def __post_init__(self) -> None:
        if self.mode not in GAIT_MODES:
            raise ParameterError(f"must be one of {', '.join(GAIT_MODES)}, got {self.mode!r}", "mode",
                                 "GaitSettings", self.mode)
        for name in ("duration", "clearance", "lead", "horizon"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ParameterError(f"must be a finite number >= 0, got {v!r}", name, "GaitSettings", v)
        if int(self.tries) != self.tries or self.tries < 1:
            raise ParameterError(f"must be an integer >= 1, got {self.tries!r}", "tries", "GaitSettings", self.tries)

    @property
    def enabled(self) -> bool:
        """Can this plan release a contact (the look-ahead on, or a hand-given release)?"""
        return self.mode == "auto" or bool(self.schedule)


def finger_joints(hand: HandModel, contact: int) -> np.ndarray:
    """The joints (indices into ``q``) that move fingertip ``contact``: its kinematic chain, from Pinocchio's
    joint supports (``model.supports``)."""
    model = hand.model
    jid = hand._joint_ids[contact]
    out = [model.joints[j].idx_q + r for j in model.supports[jid] if j > 0 for r in range(model.joints[j].nq)]
    return np.array(sorted(out), dtype=np.int64)


def check_independent(hand: HandModel, contact: int, others: Sequence[int] | None = None) -> np.ndarray:
    """:func:`finger_joints` of ``contact``, checked not to move any other fingertip.

    Raises:
        GaitError: When a joint of the finger also moves another contact (a shared chain: releasing the
            finger would move the held contact), naming both and the joint.
    """
    mine = finger_joints(hand, contact)
    k = len(hand.fingertips)
    for j in (range(k) if others is None else others):
        if j == contact:
            continue
        shared = np.intersect1d(mine, finger_joints(hand, j))
        if shared.size:
            name = hand.joint_names[int(shared[0])]
            raise GaitError(f"its joint {name} also moves contact {j} ({hand.fingertips[j].name}): a finger can be "
                            "released only when its joints move no other fingertip (independent chains, as on the "
                            "Allegro hand and the paper's hand)", contact=contact, finger=hand.fingertips[contact].name,
                            reason="shared-joints")
    return mine


__all__ = ["GAIT_MODES", "GAIT_REASONS", "GaitRequest", "GaitScheduleError", "GaitSettings", "check_independent",
           "finger_joints"]
