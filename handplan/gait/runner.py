r"""The planner's loop when contacts can be released (finger gaiting, ``docs/gaiting.md``).

:class:`GaitRunner` runs the steps of a :class:`handplan.planner.Planner` whose ``gait`` settings allow a
release (:attr:`handplan.gait.schedule.GaitSettings.enabled`). While every contact is held a step is the
planner's own (``Planner._one_step``: the plan is the one without gaiting, bit for bit). While contact ``c``
is released:

- the step QP is built over the held contacts only (:meth:`GaitRunner.step`): the state's velocity maps,
  the equilibrium, the cones and the limits of the ``k - 1`` contacts, solved by a :class:`StepQP` and a
  :class:`ModeSelector` of that contact set (made on first use and kept: their per-assignment caches and
  warm starts are never shared between two contact sets);
- the released finger's joints follow its :class:`~handplan.gait.transfer.TransferPath`: their joint
  velocities are fixed, in the QP's bounds, to :math:`(q_{path}(t + \Delta t) - q(t))/\Delta t` (checked
  against the step's joint position, velocity and acceleration bounds first), which no held contact sees
  (the finger's joints move no other fingertip: :func:`handplan.gait.schedule.check_independent`);
- its saved state rows are the closest-point pair of the fingertip and the object (the contact solve of
  :mod:`handplan.geometry.contact` from the last pair: normals opposite, separation along them), ``gap``
  its clearance, which must stay positive;
- at the touchdown step the contact is solved geometrically from the placement's coordinates and must be
  within ``contact.tolerance``; it joins the next step's QP.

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
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from handplan.exceptions import HandplanError, InfeasibleStepError, PlanningError
from handplan.gait.errors import GaitError, TransferError
from handplan.gait.schedule import GaitRequest, GaitScheduleError, GaitSettings, check_independent
from handplan.geometry.contact import Contact, ContactGeometry, solve_contact_from
from handplan.results.stability import step_figures
from handplan.step.backends import make_solver
from handplan.step.diagnose import diagnose_infeasible
from handplan.step.joint_qp import MODE_NAMES, StepQP
from handplan.step.limits import JointPositionLimit, JointVelocityLimit, NormalForceLimit
from handplan.step.selection import ModeSelector, saved_modes

_FLIP = np.array([1.0, 1.0, -1.0])
#: Tolerance of the released finger's joint velocities against the step's bounds [rad/s].
_BOUND_TOL = 1e-9


def _free_code() -> int:
    """The saved mode code of a released contact (``"free"`` in :data:`MODE_NAMES`)."""
    return MODE_NAMES.index("free")


@dataclass
class Away:
    """A released contact during its transfer.

    Attributes:
        request: What released it.
        path: Its finger's joint path.
        placement: Where it touches down.
        release_step, touchdown_step: ``s0`` (the first step without it) and ``s1`` (the state index where it
            touches the object again).
        record: Its entry of ``meta.gait`` (updated at touchdown).
        guess: The last closest-point coordinates ``(u_object, u_finger)``.
        min_gap: The smallest clearance saved so far [m].
    """

    request: GaitRequest
    path: object
    placement: object
    release_step: int
    touchdown_step: int
    record: dict
    guess: tuple
    min_gap: float = math.inf


@dataclass
class _Problem:
    """A failure the look-ahead is resolving: where it happened and the choices left."""

    step: int
    error: HandplanError
    choices: list
    tried: list = field(default_factory=list)
    given_up: bool = False


def default_place(*args, **kwargs):
    """:func:`handplan.gait.placement.choose_placement` (imported when first needed)."""
    from handplan.gait.placement import choose_placement

    return choose_placement(*args, **_accepted(choose_placement, kwargs))


def default_transfer(*args, **kwargs):
    """:func:`handplan.gait.transfer.plan_transfer` (imported when first needed)."""
    from handplan.gait.transfer import plan_transfer

    return plan_transfer(*args, **_accepted(plan_transfer, kwargs))


class GaitRunner:
    """The steps of ``planner`` with releases (see the module docstring).

    Args:
        planner: The :class:`handplan.planner.Planner` (its ``gait`` a :class:`GaitSettings`).
        stop_record, interrupt_record, keep_finished: The planner's stop records (``handplan.planner``).
        place, transfer: The placement and transfer functions (default: :mod:`handplan.gait.placement`'s
            ``choose_placement`` and :mod:`handplan.gait.transfer`'s ``plan_transfer``; tests pass scripted ones).
    """

    def __init__(self, planner, stop_record, interrupt_record, keep_finished, place=None, transfer=None):
        self.pl = planner
        self.settings: GaitSettings = planner.gait
        self.k = len(planner.hand.fingertips)
        self.stop_record, self.interrupt_record, self.keep_finished = stop_record, interrupt_record, keep_finished
        self.place = place or getattr(planner, "gait_place", None) or default_place
        self.transfer = transfer or getattr(planner, "gait_transfer", None) or default_transfer
        self.qps: dict = {}
        self.gaits: list[dict] = []
        self.stats = {"rolled_back_steps": 0, "rollbacks": 0, "lookahead_time": 0.0, "wasted_time": 0.0,
                      "gait_steps": 0, "gait_step_time": 0.0, "normal_steps": 0, "normal_step_time": 0.0,
                      "release_time": 0.0}
        self._joints: dict = {}
        self.log: list = []  # (failing step, rolled back to, released contact, error, message)
        dt = planner.settings.dt
        self._lead = max(1, int(round(self.settings.lead / dt)))
        self._forced: dict[int, list[GaitRequest]] = {}
        self._problem: _Problem | None = None
        self._qdot_prev = np.zeros(planner.hand.nq)
        self._costs: dict[int, float] = {}  # id of a meta.gait record -> its placement and transfer time [s]
        self._tried_at: dict[int, np.ndarray] = {}  # contact -> the placement of its last transfer searched
        self._cool: dict[int, int] = {}  # contact -> the first step it may be released again ahead of time
        self._max_rollbacks = 50 + planner.settings.steps // 5  # a bound on the look-ahead's work
        lim = next((lim for lim in planner.limits if isinstance(lim, JointPositionLimit)), None)
        self._lower = planner.hand.lower if lim is None else lim.lower
        self._upper = planner.hand.upper if lim is None else lim.upper
        # the plan's limits, for the placement and the transfer (passed to the ones that take them, with the
        # finger's time away and the joint velocities before the release)
        self._limits_kw = {"lower": self._lower, "upper": self._upper, "facets": planner.settings.facets}
        for lim in planner.limits:
            if isinstance(lim, JointVelocityLimit):
                self._limits_kw["velocity_limit"] = lim.limit
            if isinstance(lim, NormalForceLimit):
                self._limits_kw["force_max"] = lim.maximum

    # ------------------------------------------------------------------------------------------------
    def qp_for(self, held: tuple) -> tuple[StepQP, ModeSelector]:
        """The step QP and mode selector of the held contacts ``held`` (the planner's own for all of them)."""
        pl = self.pl
        if len(held) == self.k:
            return pl.step_qp, pl.selector
        got = self.qps.get(held)
        if got is None:
            s = pl.settings
            try:
                solver = make_solver(pl.solver.name)
            except (HandplanError, AttributeError, TypeError):
                solver = copy.deepcopy(pl.solver)
            sq = StepQP(pl.objectives, pl.limits, s.mu, s.facets, s.gap_gain, solver)
            got = self.qps[held] = (sq, ModeSelector(sq, s.modes, s.enumerate_max))
        return got

    def joints_of(self, contact: int) -> np.ndarray:
        """The finger joints of ``contact``, checked to move no other fingertip."""
        got = self._joints.get(contact)
        if got is None:
            got = self._joints[contact] = check_independent(self.pl.hand, contact)
        return got

    # ------------------------------------------------------------------------------------------------
    def steps(self, steps: int, rec, srec, q, T, contacts, progress, on_step):
        """The steps, recorded (as ``Planner._steps``): ``(stopped, stop_error, interrupted)``."""
        pl = self.pl
        dt = pl.settings.dt
        k = self.k
        qdot_prev = np.zeros(pl.hand.nq)
        away: dict[int, Away] = {}
        snaps: dict[int, tuple] = {}
        window = 4 * (self._lead * self.settings.tries + int(round(self.settings.duration / dt))) + 8
        schedule: dict[int, list[GaitRequest]] = {}
        for req in self.settings.schedule:
            schedule.setdefault(req.steps(dt)[0], []).append(req)
        self._schedule = schedule
        stopped = stop_error = interrupted = None
        step = 0
        walls: dict[int, float] = {}  # each kept step's wall time [s]
        while step < steps:
            t = step * dt
            snaps[step] = (q, T, list(contacts), qdot_prev, {c: dataclasses.replace(a) for c, a in away.items()},
                           len(self.gaits))
            snaps.pop(step - window, None)
            t_step = time.perf_counter()
            self._qdot_prev = qdot_prev
            try:
                for req in (*schedule.get(step, ()), *self._forced.get(step, ())):
                    self._release(req, step, q, contacts, away)
                if not away and self.settings.mode == "auto" and self.settings.horizon > 0 and step > 0 \
                        and (self._problem is None or step > self._problem.step):
                    self._release_urgent(step, q, qdot_prev, contacts, snaps[step - 1][2] if step - 1 in snaps
                                         else None, away)
                if away:
                    rec_step, q, T, contacts = self.step(step, t, q, qdot_prev, T, contacts, away)
                    self.stats["gait_steps"] += 1
                    self.stats["gait_step_time"] += rec_step["solve_time"]
                else:
                    rec_step, q, T, contacts = pl._one_step(step, t, q, qdot_prev, T, contacts)
                    rec_step["active"] = np.ones(k, dtype=bool)
                    self.stats["normal_steps"] += 1
                    self.stats["normal_step_time"] += rec_step["solve_time"]
            except HandplanError as err:
                back = self._recover(step, err, away, snaps) if self.settings.mode == "auto" else None
                if back is not None:
                    if self._problem is not None and self._problem.tried and self._problem.tried[-1][0] >= back:
                        self.log.append((step, back, self._problem.tried[-1], type(err).__name__, str(err)[:160]))
                    self.stats["rollbacks"] += 1
                    self.stats["rolled_back_steps"] += step - back + 1
                    # the look-ahead's cost: the steps planned again, and the failing one
                    self.stats["wasted_time"] += time.perf_counter() - t_step + sum(walls.pop(s, 0.0)
                                                                                    for s in range(back, step))
                    q, T, contacts, qdot_prev, away, ngaits = snaps[back]
                    contacts = list(contacts)
                    away = {c: dataclasses.replace(a) for c, a in away.items()}
                    # the releases of the rejected choice are dropped; the new one is at ``back``
                    self._forced = {s: r for s, r in self._forced.items() if s <= back}
                    del self.gaits[ngaits:]
                    for s in [s for s in snaps if s > back]:
                        del snaps[s]
                    srec.truncate(back)
                    rec.truncate(back + 1)
                    pl.hand.update(q)
                    step = back
                    continue
                err = self._schedule_error(step, t, err, away)
                stopped = self.stop_record(step, t, err)
                if self._problem is not None and self._problem.tried:
                    stopped["gait_tried"] = [[int(b), int(c)] for b, c in self._problem.tried]
                stop_error = err
                break
            except KeyboardInterrupt as err:
                stopped = self.interrupt_record(step, t, err)
                interrupted = err
                break
            except Exception as err:  # a bug: keep the finished steps, say so, then let it propagate
                stopped = {"step": step, "time": t, "reason": "internal-error", "error": type(err).__name__,
                           "message": f"step {step} (t = {t:.4g} s): internal error: {type(err).__name__}: {err}"}
                interrupted = err
                break
            try:
                qdot_prev = rec_step["qdot"]
                srec.add(**rec_step)
                pl._record_state(rec, (step + 1) * dt, q, T, contacts)
                if on_step is not None:
                    on_step(step, {**rec_step, "t": (step + 1) * dt, "q": q.copy(),
                                   "object_pose": np.concatenate((T.translation, pin.Quaternion(T.rotation).coeffs())),
                                   "contact_point": np.array([g.point for g in contacts])})
                if progress is not None:
                    progress(step + 1, steps)
            except KeyboardInterrupt as err:
                done = self.keep_finished(rec, srec)
                stopped = self.interrupt_record(done, done * dt, err)
                interrupted = err
                break
            walls[step] = time.perf_counter() - t_step
            walls.pop(step - window, None)
            if self._problem is not None and step >= self._problem.step and not away:
                self._problem = None  # the failure is behind and every finger is back: resolved
            step += 1
        for a in away.values():  # the plan ended (or stopped) with a finger away: say so
            a.record["touchdown_step"] = None
        self.stats["kept_release_time"] = sum(self._costs.get(id(g), 0.0) for g in self.gaits)
        return stopped, stop_error, interrupted

    # ------------------------------------------------------------------------------------------------
    def _release(self, req: GaitRequest, step: int, q, contacts, away: dict) -> None:
        """Release ``req.contact`` at ``step``: its placement and path (raises their errors)."""
        t0 = time.perf_counter()
        pl = self.pl
        hand, dt = pl.hand, pl.settings.dt
        c = req.contact
        tip = hand.fingertips[c]
        if c in away:
            raise GaitError("is already released", contact=c, finger=tip.name,
                            reason="already-released")
        joints = self.joints_of(c)
        n = max(2, int(round(req.duration / dt)))
        s0, s1 = step, step + n
        t0s, t1s = s0 * dt, s1 * dt
        T_td = pl.motion.pose(t1s)
        held_u = {j: np.array(contacts[j].contact.u_object) for j in range(self.k) if j != c and j not in away}
        if not held_u:
            raise GaitError("is the last held contact: the object would fall", contact=c, finger=tip.name,
                            reason="last-contact")
        if not self._holds(step, q, contacts, c, away):
            raise GaitError(f"cannot be released at t = {t0s:.4g} s: the other contacts cannot hold the object (no "
                            "feasible step without it)", contact=c, finger=tip.name, reason="not-holdable")
        cands = None if req.u_object is None else [np.asarray(req.u_object, dtype=float)]
        if cands is None and req.exclude:  # another placement than those whose transfer failed
            from handplan.gait.placement import candidate_grid

            grid = candidate_grid(pl.obj.surface)
            cands = [u for u in grid if min(float(np.linalg.norm(u - np.asarray(e))) for e in req.exclude) > 0.3]
        extra = {**self._limits_kw, "duration": t1s - t0s, "qdot_release": self._qdot_prev.copy()}
        placement = self.place(hand, pl.obj, T_td, q.copy(), c, held_u, pl.settings.mu, pl.gravity, cands,
                               **_accepted(self.place, extra))
        self._tried_at[c] = np.asarray(placement.u_object, dtype=float)
        path = self.transfer(hand, pl.obj, pl.motion, c, q.copy(), t0s, t1s, placement, clearance=req.clearance, dt=dt,
                             **_accepted(self.transfer, extra))
        pj = np.asarray(path.joints, dtype=np.int64)
        if set(pj.tolist()) != set(joints.tolist()):
            raise GaitError(f"the transfer path moves joints {pj.tolist()}, not the finger's {joints.tolist()}",
                            contact=c, finger=tip.name, reason="transfer")
        g = contacts[c]
        record = {"contact": c, "finger": tip.name, "release_step": s0, "touchdown_step": s1,
                  "u_object": [float(x) for x in placement.u_object],
                  "u_finger": [float(x) for x in placement.u_finger],
                  "reason": req.reason, "clearance": float(path.min_clearance), "min_gap": None,
                  "release_u_object": [float(x) for x in g.contact.u_object]}
        away[c] = Away(req, path, placement, s0, s1, record, (g.contact.u_object, g.contact.u_finger))
        self.gaits.append(record)
        cost = time.perf_counter() - t0
        self.stats["release_time"] += cost
        self._costs[id(record)] = cost

    def _holds_at(self, back: int, c: int, snaps: dict) -> bool:
        """:meth:`_holds` at the saved state of step ``back`` (a choice the others cannot follow there is not
        worth a placement)."""
        q, _, contacts, qdot_prev, away, _ = snaps[back]
        if c in away:
            return False
        keep = self._qdot_prev
        self._qdot_prev = qdot_prev
        try:
            self.pl.hand.update(q)
            return self._holds(back, q, contacts, c, away)
        except HandplanError:
            return False
        finally:
            self._qdot_prev = keep

    def _holds(self, step: int, q, contacts, c: int, away: dict) -> bool:
        """Can the contacts other than ``c`` (and those away) hold the object in the step from ``step``, its
        finger's joints at rest (within the step's bounds)? One step QP of the held set: the cheap check made
        before a placement is searched; the whole time the finger is away is checked by planning it."""
        pl = self.pl
        dt = pl.settings.dt
        held = tuple(i for i in range(self.k) if i != c and i not in away)
        t = step * dt
        T = pl.motion.pose(t)
        T1 = pl.motion.pose(t + dt)
        xi = pin.log6(T1 * T.inverse()).vector / dt
        sq, selector = self.qp_for(held)
        qdot_prev = self._qdot_prev
        st, _ = pl._step_state(step, t, q, qdot_prev, T, [contacts[i] for i in held], xi[:3], xi[3:],
                               pl.motion.accel(t + 0.5 * dt), index=held)
        prep = sq.prepare(st)
        J = self.joints_of(c)
        lo, hi = prep.qdot_lower.copy(), prep.qdot_upper.copy()
        lo[J] = hi[J] = np.clip(0.0, lo[J], hi[J])
        return selector.select(prep._replace(qdot_lower=lo, qdot_upper=hi)).best.status == "solved"

    def step(self, step: int, t: float, q, qdot_prev, T, contacts, away: dict):
        """One step with the contacts of ``away`` released: ``(record, q1, T1, contacts1)`` like
        ``Planner._one_step``; a contact whose touchdown is at ``step + 1`` is held again in ``contacts1``."""
        pl = self.pl
        s, hand, dt, k = pl.settings, pl.hand, pl.settings.dt, self.k
        held = tuple(i for i in range(k) if i not in away)
        T1 = pl.motion.pose(t + dt)
        xi = pin.log6(T1 * T.inverse()).vector / dt
        v_s, w = xi[:3], xi[3:]
        accel = pl.motion.accel(t + 0.5 * dt)
        t0 = time.perf_counter()
        sq, selector = self.qp_for(held)
        st, jac = pl._step_state(step, t, q, qdot_prev, T, [contacts[i] for i in held], v_s, w, accel, index=held)
        prep = sq.prepare(st)
        lo, hi = prep.qdot_lower.copy(), prep.qdot_upper.copy()
        targets = {}
        for c, a in away.items():
            J = np.asarray(a.path.joints, dtype=np.int64)
            qn = np.asarray(a.path.q(t + dt), dtype=float)
            v = (qn - q[J]) / dt
            bad = np.flatnonzero((v < lo[J] - _BOUND_TOL) | (v > hi[J] + _BOUND_TOL))
            if bad.size:
                j = int(J[bad[0]])
                raise GaitError(f"its transfer path asks joint {hand.joint_names[j]} for {v[bad[0]]:.6g} rad/s, "
                                f"outside the step's bounds [{lo[j]:.6g}, {hi[j]:.6g}] rad/s (joint position, velocity "
                                "and acceleration limits)", contact=c, finger=hand.fingertips[c].name,
                                reason="transfer-limits")
            lo[J] = v
            hi[J] = v
            targets[c] = (J, qn)
        prep = prep._replace(qdot_lower=lo, qdot_upper=hi)
        sel = selector.select(prep)
        best = sel.best
        if best.status != "solved":
            raise self._infeasible(step, t, sq, prep, sel, held)
        solve_time = time.perf_counter() - t0
        qdot = best.qdot
        forces, slips, spin = np.zeros((k, 3)), np.zeros((k, 3)), np.zeros(k)
        modes = np.full(k, float(_free_code()))
        rates1 = {}
        for j, i in enumerate(held):
            g = contacts[i]
            L = g.frame
            forces[i] = L @ (best.force[j] * _FLIP)
            r, v, om = pl._rates(i, g.g_object, g.g_finger, g.contact.psi, L, g.point, jac[j], qdot, v_s, w)
            rates1[i] = r
            slips[i] = L @ v
            spin[i] = om[2]
        modes[list(held)] = saved_modes(best.modes)
        q1 = pin.integrate(hand.model, q, qdot * dt)
        for J, qn in targets.values():
            q1[J] = qn  # the path's joints exactly (q + qdot dt up to rounding)
        hand.update(q1)
        new = list(contacts)
        drift = np.zeros((k, 2))
        for i in held:
            new[i], drift[i] = pl._advance_contact(step, t, i, contacts[i], rates1[i], T1, qdot, v_s, w)
        for c, a in list(away.items()):
            if step + 1 >= a.touchdown_step:
                new[c] = self._touchdown(step, t, c, a, T1)
                del away[c]
            else:
                new[c] = self._clearance_state(step, t, c, a, T1)
        figs = step_figures(best.force, s.mu)
        cone = np.zeros(k)
        cone[list(held)] = figs["cone_margin"]
        active = np.zeros(k, dtype=bool)
        active[list(held)] = True
        v_origin = v_s + np.cross(w, T.translation)
        rec = {"qdot": qdot, "object_twist": np.concatenate((v_origin, w)), "object_accel": np.concatenate(accel),
               "contact_force": forces, "slip_velocity": slips, "spin": spin, "mode": modes,
               "objective": best.objective, "solve_time": solve_time, "contact_drift": drift,
               "qp_count": sel.evaluated, "cone_margin": cone, "min_normal_force": figs["min_normal_force"],
               "min_cone_margin": figs["min_cone_margin"], "active": active}
        return rec, q1, T1, new

    # ------------------------------------------------------------------------------------------------
    def _clearance_state(self, step: int, t: float, c: int, a: Away, T1) -> ContactGeometry:
        """The closest-point pair of released fingertip ``c`` and the object at the new state; its gap must be
        positive (the fingertip outside the object)."""
        pl = self.pl
        tip = pl.hand.fingertips[c]
        R_c, p_c = pl.hand.chart_pose(c)
        try:
            g, _ = solve_contact_from(pl.obj.surface, T1.rotation, T1.translation, tip.surface, R_c, p_c,
                                      guess=a.guess, contact=c, finger=tip.name)
        except HandplanError:
            g = self._sphere_closest(c, a, T1, R_c, p_c)
        gap = g.contact.gap
        if not (math.isfinite(gap) and gap > 0):
            raise GaitError(f"the moving fingertip touches or enters the object during its transfer (gap {gap:.3g} m)",
                            contact=c, finger=tip.name, reason="clearance")
        a.guess = (g.contact.u_object, g.contact.u_finger)
        a.min_gap = min(a.min_gap, gap)
        return g

    def _sphere_closest(self, c: int, a: Away, T1, R_c, p_c) -> ContactGeometry:
        """The closest points when the contact solve cannot give them (the nearest tip point off its chart):
        for a spherical tip, the object's point nearest the tip's centre, the tip's point kept."""
        pl = self.pl
        tip = pl.hand.fingertips[c]
        radius = getattr(tip.surface, "radius", None)
        if radius is None:
            raise GaitError("the closest points of the moving fingertip and the object cannot be found", contact=c,
                            finger=tip.name, reason="clearance")
        centre = p_c + R_c @ np.asarray(getattr(tip.surface, "centre", np.zeros(3)), dtype=float)
        R, p = T1.rotation, T1.translation
        uo = pl.obj.surface.project(R.T @ (centre - p))
        go = pl.obj.surface.at(uo, contact=c)
        gf = tip.surface.at(a.guess[1], contact=c)
        point = p + R @ go.point
        gap = float(np.linalg.norm(centre - point) - radius)
        return ContactGeometry(Contact(np.asarray(uo, dtype=float), np.asarray(a.guess[1], dtype=float), 0.0, gap),
                               go, gf, R @ go.frame, point)

    def _touchdown(self, step: int, t: float, c: int, a: Away, T1) -> ContactGeometry:
        """The contact of fingertip ``c`` at its touchdown, solved from the placement's coordinates."""
        pl = self.pl
        tip = pl.hand.fingertips[c]
        R_c, p_c = pl.hand.chart_pose(c)
        g, _ = solve_contact_from(pl.obj.surface, T1.rotation, T1.translation, tip.surface, R_c, p_c,
                                  guess=(a.placement.u_object, a.placement.u_finger), contact=c, finger=tip.name)
        gap = g.contact.gap
        tol = pl.settings.contact_tolerance
        if not (math.isfinite(gap) and abs(gap) <= tol):
            raise GaitError(f"does not touch the object at its touchdown: gap {gap:.3g} m (tolerance {tol:g} m)",
                            contact=c, finger=tip.name, reason="touchdown")
        a.record["min_gap"] = None if not math.isfinite(a.min_gap) else float(a.min_gap)
        a.record["touchdown_u_object"] = [float(x) for x in g.contact.u_object]
        return g

    def _infeasible(self, step, t, sq, prep, sel, held) -> InfeasibleStepError:
        """The error of a step with the contacts ``held`` and no feasible mode assignment."""
        names = [self.pl.hand.fingertips[i].name for i in held]
        groups, hint = diagnose_infeasible(sq, prep, sel.infeasible.modes, joint_names=self.pl.hand.joint_names,
                                           contact_names=names)
        return InfeasibleStepError(
            f"step {step} (t = {t:.4g} s): no contact-mode assignment is feasible with the held contacts "
            f"({', '.join(names)})"
            + (f"; the constraints that cannot be met together: {', '.join(groups)}"
               if groups and groups != ["solver"] else "")
            + (f"; {hint}" if hint else ""), groups=groups)

    def _schedule_error(self, step: int, t: float, err: HandplanError, away: dict) -> HandplanError:
        """A failure while a hand-given release is away (or at its release): a :class:`GaitScheduleError`
        naming the step and the finger; other errors as they are."""
        req = None
        for a in away.values():
            if a.request.reason == "schedule":
                req = a.request
        for r in self._schedule.get(step, ()):
            req = r
        if req is None:
            return err
        tip = self.pl.hand.fingertips[req.contact]
        i = list(self.settings.schedule).index(req) if req in self.settings.schedule else None
        field = f"gait.schedule[{i}]" if i is not None else "the gait schedule"
        text = str(err)
        text = text[len(f"step {step} "):].split("): ", 1)[-1] if text.startswith(f"step {step} ") else text
        out = GaitScheduleError(f"the hand-given release of {tip.name} at t = {req.time:.4g} s ({field}) cannot be "
                                f"followed: {text}; release another finger, at another time or for a shorter "
                                "duration", contact=req.contact, finger=tip.name,
                                reason="gait-schedule")
        out.__cause__ = err
        return out

    # ------------------------------------------------------------------------------------------------
    def _release_urgent(self, step: int, q, qdot_prev, contacts, before, away: dict) -> None:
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

    def time_to_failure(self, q, qdot, contacts, before) -> tuple[np.ndarray, list]:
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
        deep = []
        if blamed and self.settings.horizon > 0:
            reach = max(1, int(round(2 * self.settings.horizon / self.pl.settings.dt)))
            deep = [(b, blamed[0], reason) for b in range(step - (self.settings.tries + 1) * self._lead,
                                                         step - reach - 1, -self._lead)
                    if b in snaps and b < earliest and not snaps[b][4]]
        return named + deep + rest

    def _joint_margins(self, q) -> np.ndarray:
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


def _accepted(fn, kwargs: dict) -> dict:
    """The entries of ``kwargs`` that ``fn`` takes by name (the placement and transfer functions may take the
    plan's limits; a scripted stand-in need not)."""
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return {}
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return dict(kwargs)
    return {k: v for k, v in kwargs.items() if k in params}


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


__all__ = ["Away", "GaitRunner", "default_place", "default_transfer"]
