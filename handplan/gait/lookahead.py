r"""The look-ahead of finger gaiting: when to release a finger, and what to try when a step fails.

**The look-ahead** (``mode = "auto"``) plans ahead speculatively and keeps what it planned. Ahead of
time (``horizon``): each held contact's time to failure (a joint limit of its finger, its fingertip's rim)
is extrapolated from the last step, and the contact due first is released when the queue comes within the
horizon (one finger away at a time). On a failing step (a joint limit, a fingertip at its rim, a force
the friction cannot give) the runner rolls back ``lead`` seconds before it, releases there the contact
the failure names (or the one whose finger is nearest its joint limits), and plans on. Whether the other
contacts hold the object while it is away is not assumed: one step QP of the held set is checked before a
placement is searched, and the whole time away is planned with ``k - 1`` contacts; a step that fails during
the transfer rejects that choice, and the next one is tried (an earlier release, another contact, a longer
time, another placement), at most ``tries`` choices a failure. When none works it gives up on that failure
and plans again without its choices; the plan then stops where that plan stops.

:class:`LookAhead` holds these decisions; :class:`handplan.gait.runner.GaitRunner` (which derives from it)
plans the steps they lead to.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from handplan.exceptions import HandplanError, InfeasibleStepError, PlanningError
from handplan.gait.errors import GaitError, TransferError
from handplan.gait.schedule import GaitRequest, GaitSettings
from handplan.geometry.contact import ContactGeometry


@dataclass
class _Problem:
    """A failure the look-ahead is resolving: where it happened and the choices left."""

    step: int
    error: HandplanError
    choices: list
    tried: list = field(default_factory=list)
    given_up: bool = False


class LookAhead:
    """The look-ahead's decisions, a base of :class:`handplan.gait.runner.GaitRunner` (which sets the attributes
    below and provides :meth:`_release`, :meth:`_holds_at` and :meth:`joints_of`)."""

    pl: Any
    settings: GaitSettings
    k: int
    stats: dict
    gaits: list
    log: list
    _lead: int
    _forced: dict
    _problem: _Problem | None
    _tried_at: dict
    _cool: dict
    _max_rollbacks: int
    _lower: np.ndarray
    _upper: np.ndarray

    def _release(self, req: GaitRequest, step: int, q: np.ndarray, contacts: list, away: dict) -> None:
        raise NotImplementedError

    def _holds_at(self, back: int, c: int, snaps: dict) -> bool:
        raise NotImplementedError

    def joints_of(self, contact: int) -> np.ndarray:
        raise NotImplementedError

    def _release_urgent(self, step: int, q: np.ndarray, qdot_prev: np.ndarray, contacts: list[ContactGeometry],
                        before: list[ContactGeometry] | None, away: dict) -> None:
        """Release the held contact whose predicted failure comes first, when the queue of predicted failures
        comes within ``horizon`` (the first of them, or the ``i``-th one ``i`` gaits later): the time to a
        joint limit of its finger (at the last step's joint velocities) or to the rim of its fingertip's chart
        (at the last step's rate of ``u_finger``). A release that cannot be
        placed or moved is not made (that contact is left alone for ``lead`` seconds)."""
        pl = self.pl
        dt = pl.settings.dt
        ttf, reasons = self.time_to_failure(q, qdot_prev, contacts, before)
        order = [int(i) for i in np.argsort(ttf, kind="stable") if self._cool.get(int(i), -1) <= step]
        # one finger away at a time, earliest failure first: the i-th contact due (0-based) can go only after
        # the i before it, so the queue is due when any ttf_i - i * duration comes within the horizon
        due = min((ttf[c] - i * self.settings.duration for i, c in enumerate(order)), default=np.inf)
        if not due < self.settings.horizon:
            return
        for c in order:
            if not np.isfinite(ttf[c]):
                continue
            req = GaitRequest(time=step * dt, contact=c, duration=self.settings.duration,
                              clearance=self.settings.clearance, reason=reasons[c])
            try:
                self._release(req, step, q, contacts, away)
            except HandplanError as err:
                longer = self._retry(err, req)
                if longer is not None:
                    try:
                        self._release(longer, step, q, contacts, away)
                    except HandplanError:
                        longer = None
                if longer is None:
                    self._cool[c] = step + self._lead
                    continue
            self._cool[c] = away[c].touchdown_step + int(round(self.settings.duration / dt))
            return

    def time_to_failure(self, q: np.ndarray, qdot: np.ndarray, contacts: list[ContactGeometry],
                        before: list[ContactGeometry] | None) -> tuple[np.ndarray, list]:
        """Each contact's predicted time [s] to a joint limit of its finger or to its fingertip chart's rim,
        by extrapolating the last step (``inf``: none foreseen, or a finger that cannot be released), and
        which of the two (``"joint-limit"``, ``"rim"``)."""
        pl = self.pl
        dt = pl.settings.dt
        ttf = np.full(self.k, np.inf)
        reasons = ["joint-limit"] * self.k
        with np.errstate(divide="ignore", invalid="ignore"):
            to_limit = np.where(qdot < 0, (q - self._lower) / -qdot, np.where(qdot > 0, (self._upper - q) / qdot,
                                                                                np.inf))
        for i in range(self.k):
            try:
                J = self.joints_of(i)
            except GaitError:
                continue
            ttf[i] = float(np.min(to_limit[J])) if len(J) else np.inf
            if before is None:
                continue
            surface = pl.hand.fingertips[i].surface
            u, u0 = contacts[i].contact.u_finger, before[i].contact.u_finger
            rate = (np.asarray(u) - np.asarray(u0)) / dt
            for j in range(2):
                lo, hi = surface.bounds[j]
                t_rim = (u[j] - lo) / -rate[j] if rate[j] < 0 else (hi - u[j]) / rate[j] if rate[j] > 0 else np.inf
                if t_rim < ttf[i]:
                    ttf[i], reasons[i] = float(t_rim), "rim"
        return ttf, reasons

    def _recover(self, step: int, err: HandplanError, away: dict, snaps: dict) -> int | None:
        """The look-ahead's answer to a failure at ``step``: the step to roll back to (a release set there in
        ``_forced``), or ``None`` (stop)."""
        t0 = time.perf_counter()
        try:
            if any(a.request.reason == "schedule" for a in away.values()):
                return None  # a hand-given release failing is the schedule's error
            if self.stats["rollbacks"] >= self._max_rollbacks:
                return None
            p = self._problem
            if p is not None and p.given_up:
                return None
            ours = p is not None and any((a.release_step, c) in p.tried for c, a in away.items())
            ahead = [a for a in away.values() if a.request.reason != "schedule" and a.release_step in snaps]
            if not ours and ahead:
                # a release made ahead of time (the horizon) failed: give its finger more time when its path
                # was too fast, else undo it and leave that contact alone for a while
                a = min(ahead, key=lambda a: a.release_step)
                longer = self._retry(err, a.request)
                if longer is not None:
                    self._forced[a.release_step] = [longer]
                    return a.release_step
                self._cool[a.request.contact] = a.release_step + 2 * max(1, int(round(self.settings.horizon
                                                                                      / self.pl.settings.dt)))
                forced = [r for r in self._forced.get(a.release_step, ()) if r.contact != a.request.contact]
                if forced:
                    self._forced[a.release_step] = forced
                else:
                    self._forced.pop(a.release_step, None)
                self.log.append((step, a.release_step, (a.release_step, a.request.contact), type(err).__name__,
                                 "ahead-of-time release undone: " + str(err)[:120]))
                return a.release_step
            if p is None:
                p = self._problem = _Problem(step, err, self._choices(step, err, away, snaps))
            elif p.tried and p.tried[-1][0] == step and self._forced.get(step):
                # the last choice's release failed at once: its finger gets more time when its path was too fast
                longer = self._retry(err, self._forced[step][0])
                if longer is not None:
                    self._forced[step] = [longer]
                    return min(b for b, _ in p.tried)
            while p.choices and len(p.tried) < self.settings.tries:
                back, c, reason = p.choices.pop(0)
                restore = min([back] + [b for b, _ in p.tried])  # before every release an earlier choice made
                if restore not in snaps or back > step or not self._holds_at(back, c, snaps):
                    continue
                for b, _ in p.tried:
                    self._forced.pop(b, None)
                p.tried.append((back, c))
                dt = self.pl.settings.dt
                req = GaitRequest(time=back * dt, contact=c, duration=self.settings.duration,
                                  clearance=self.settings.clearance, reason=reason)
                self._forced[back] = [req]
                return restore
            if p.tried:
                # no choice worked: plan again without them, to end with the plan that got furthest (the first
                # failure's), not the last choice's
                p.given_up = True
                for b, _ in p.tried:
                    self._forced.pop(b, None)
                restore = min(b for b, _ in p.tried)
                return restore if restore in snaps else None
            return None
        finally:
            self.stats["lookahead_time"] += time.perf_counter() - t0

    def _retry(self, err: HandplanError, req: GaitRequest) -> GaitRequest | None:
        """The same release again when ``err`` says its path failed: with more time (:meth:`_longer`), or
        else towards another placement (a transfer that could not follow its path, touch down or keep its
        clearance: the failed placement excluded, at most twice); else ``None``."""
        longer = self._longer(err, req)
        if longer is not None:
            return longer
        failed = self._tried_at.get(req.contact)
        if not isinstance(err, TransferError) or failed is None or req.u_object is not None or len(req.exclude) >= 2 \
                or getattr(err, "contact", req.contact) != req.contact:
            return None
        return dataclasses.replace(req, exclude=req.exclude + (tuple(float(x) for x in failed),))

    def _longer(self, err: HandplanError, req: GaitRequest) -> GaitRequest | None:
        """``req`` with 1.5 times its duration when ``err`` says its finger's path was too fast (a transfer's
        ``velocity``/``timing``/``tracking``, or a joint velocity beyond the step's bounds), up to twice
        ``gait.duration``; else ``None``."""
        fast = getattr(err, "reason", "") in ("velocity", "timing", "tracking", "transfer-limits")
        if not fast or getattr(err, "contact", req.contact) != req.contact:
            return None
        duration = 1.5 * req.duration
        if duration > 2 * self.settings.duration + 1e-12:
            return None
        return dataclasses.replace(req, duration=duration)

    def _choices(self, step: int, err: HandplanError, away: dict, snaps: dict) -> list:
        """``(release step, contact, reason)`` to try for a failure at ``step``, best first."""
        reason = _reason(err)
        q = snaps[step][0]
        blamed = []
        c = getattr(err, "contact", None)
        if c is not None and 0 <= c < self.k:
            blamed.append(int(c))
        margins = self._joint_margins(q)
        if isinstance(err, InfeasibleStepError) and any("joint limits" in g for g in err.groups):
            blamed += [int(i) for i in np.argsort(margins)]
        others = [int(i) for i in np.argsort(margins)]
        order = []
        for i in blamed + others:
            if i not in order:
                try:
                    self.joints_of(i)
                except GaitError:
                    continue
                order.append(i)
        earliest = 0
        for g in self.gaits:  # one finger away at a time: after the last touchdown before this step
            if g.get("touchdown_step") is not None and g["touchdown_step"] <= step:
                earliest = max(earliest, g["touchdown_step"])
        out = []
        for i in order:
            for m in range(1, self.settings.tries + 1):
                back = step - m * self._lead
                if back >= earliest and back in snaps:
                    out.append((back, i, reason))
        # the contact the failure names, latest release first, then further back, before the gaits that came
        # before (they are planned again after it); then the others, latest first
        named = [ch for ch in out if blamed and ch[1] == blamed[0]]
        rest = sorted((ch for ch in out if ch not in named), key=lambda ch: (step - ch[0], order.index(ch[1])))
        if reason == "rim" and blamed:
            # the object's motion is given, so each held finger rolls by its own kinematics: releasing another
            # one cannot keep the named contact off its rim (its choices cost a placement and transfer each)
            rest = []
        deep = []
        if blamed and self.settings.horizon > 0:
            reach = max(1, int(round(2 * self.settings.horizon / self.pl.settings.dt)))
            deep = [(b, blamed[0], reason) for b in range(step - (self.settings.tries + 1) * self._lead,
                                                         step - reach - 1, -self._lead)
                    if b in snaps and b < earliest and not snaps[b][4]]
        return named + deep + rest

    def _joint_margins(self, q: np.ndarray) -> np.ndarray:
        """Each contact's finger: the smallest distance of its joints from their limits [rad] (``inf`` for
        a contact that cannot be released)."""
        d = np.minimum(q - self._lower, self._upper - q)
        out = np.full(self.k, np.inf)
        for i in range(self.k):
            try:
                J = self.joints_of(i)
            except GaitError:
                continue
            out[i] = float(np.min(d[J])) if len(J) else np.inf
        return out


def _reason(err: HandplanError) -> str:
    """The gait reason of a failure (``meta.gait[].reason``)."""
    if isinstance(err, InfeasibleStepError):
        groups = " ".join(err.groups)
        if "joint limits" in groups:
            return "joint-limit"
        if "friction" in groups or "force" in groups:
            return "friction"
        return "other"
    if isinstance(err, PlanningError) and err.reason == "surface-domain":
        return "rim"
    return "other"

