"""Errors of the gait layer: a released finger has no place to go, or no path to get there.

Both are :class:`handplan.exceptions.PlanningError`\\ s (``step``, ``time``, ``reason``) that also carry
the contact and the finger, like :class:`handplan.exceptions.ContactError`, so the planner can report
them with the step it was planning.
"""

from __future__ import annotations

from handplan.exceptions import PlanningError


class GaitError(PlanningError):
    """Base of the gait layer's errors: tied to one contact (and its finger) at one time.

    Attributes:
        contact: Index of the released contact (0-based).
        finger: Name of its fingertip frame, when known.
        step: Index of the step, when known (the planner fills it).
        time: Time [s] the failure refers to (touchdown for a placement, the path's time for a transfer).
        reason: Short machine-readable reason, e.g. ``"unreachable"``, ``"joint-limit"``, ``"clearance"``.
    """

    def __init__(self, message: str, contact: int | None = None, finger: str | None = None,
                 step: int | None = None, time: float | None = None, reason: str = "error") -> None:
        self.contact = contact
        self.finger = finger
        where = []
        if contact is not None:
            where.append(f"contact {contact}" + (f" ({finger})" if finger else ""))
        elif finger:
            where.append(finger)
        if step is not None:
            where.append(f"step {step}")
        if time is not None:
            where.append(f"t = {time:.4g} s")
        prefix = (", ".join(where) + ": ") if where else ""
        super().__init__(prefix + message, step=step, time=time, reason=reason)


class PlacementError(GaitError):
    """No new contact point for a released finger can be reached (``choose_placement``).

    ``reason`` is ``"unreachable"`` (no candidate reached by the grasp IK), ``"no-candidates"`` (the
    candidate list was empty or every candidate lay outside the object's chart), or ``"unsupported"``.
    """


class TransferError(GaitError):
    """No free-space path takes a released finger to its placement (``plan_transfer``).

    ``reason`` is ``"joint-limit"``, ``"tracking"`` (the differential IK could not follow the path),
    ``"clearance"`` (the fingertip came closer to the object than asked), ``"timing"`` (the interval is too
    short) or ``"unsupported"`` (a fingertip whose orientation would have to be tracked).
    """
