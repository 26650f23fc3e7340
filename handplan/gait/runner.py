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

**The look-ahead** (``mode = "auto"``): :mod:`handplan.gait.lookahead`.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from handplan.exceptions import HandplanError, InfeasibleStepError
from handplan.gait.errors import GaitError
from handplan.gait.lookahead import LookAhead, _Problem
from handplan.gait.released import Away, clearance_state, free_code, touchdown
from handplan.gait.schedule import GaitRequest, GaitScheduleError, GaitSettings, check_independent
from handplan.geometry.contact import ContactGeometry
from handplan.results.stability import step_figures
from handplan.signals import interrupt_in
from handplan.step.backends import make_solver
from handplan.step.diagnose import diagnose_infeasible
from handplan.step.joint_qp import Prepared, StepQP
from handplan.step.limits import JointAccelerationLimit, JointPositionLimit, JointVelocityLimit, NormalForceLimit
from handplan.step.selection import ModeSelector, Selection, saved_modes

if TYPE_CHECKING:
    from handplan.gait.placement import Placement
    from handplan.gait.transfer import TransferPath

_FLIP = np.array([1.0, 1.0, -1.0])
#: Tolerance of the released finger's joint velocities against the step's bounds [rad/s].
_BOUND_TOL = 1e-9


def default_place(*args: Any, **kwargs: Any) -> Placement:
    """:func:`handplan.gait.placement.choose_placement` (imported when first needed)."""
    from handplan.gait.placement import choose_placement

    return choose_placement(*args, **_accepted(choose_placement, kwargs))


def default_transfer(*args: Any, **kwargs: Any) -> TransferPath:
    """:func:`handplan.gait.transfer.plan_transfer` (imported when first needed)."""
    from handplan.gait.transfer import plan_transfer

    return plan_transfer(*args, **_accepted(plan_transfer, kwargs))


class GaitRunner(LookAhead):
    """The steps of ``planner`` with releases (see the module docstring).

    Args:
        planner: The :class:`handplan.planner.Planner` (its ``gait`` a :class:`GaitSettings`).
        stop_record, interrupt_record, keep_finished: The planner's stop records (``handplan.planner``).
        internal_record: The planner's record of an internal error (``meta.stopped`` for a bug).
        place, transfer: The placement and transfer functions (default: :mod:`handplan.gait.placement`'s
            ``choose_placement`` and :mod:`handplan.gait.transfer`'s ``plan_transfer``; tests pass scripted ones).
    """

    def __init__(self, planner: Any, stop_record: Callable, interrupt_record: Callable, keep_finished: Callable,
                 internal_record: Callable, place: Callable[..., Placement] | None = None,
                 transfer: Callable[..., TransferPath] | None = None) -> None:
        self.pl = planner
        self.settings: GaitSettings = planner.gait
        self.k = len(planner.hand.fingertips)
        self.stop_record, self.interrupt_record, self.keep_finished = stop_record, interrupt_record, keep_finished
        self.internal_record = internal_record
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
        pos = next((lim for lim in planner.limits if isinstance(lim, JointPositionLimit)), None)
        self._lower = planner.hand.lower if pos is None else pos.lower
        self._upper = planner.hand.upper if pos is None else pos.upper
        # the plan's limits, for the placement and the transfer (passed to the ones that take them, with the
        # finger's time away and the joint velocities before the release)
        self._limits_kw = {"lower": self._lower, "upper": self._upper, "facets": planner.settings.facets}
        for lim in planner.limits:
            if isinstance(lim, JointVelocityLimit):
                self._limits_kw["velocity_limit"] = lim.limit
            if isinstance(lim, NormalForceLimit):
                self._limits_kw["force_max"] = lim.maximum
            if isinstance(lim, JointAccelerationLimit):
                self._limits_kw["acceleration_limit"] = lim.limit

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
    def steps(self, steps: int, rec: Any, srec: Any, q: np.ndarray, T: pin.SE3, contacts: list[ContactGeometry],
              progress: Callable[[int, int], None] | None, on_step: Callable[[int, dict], None] | None
              ) -> tuple[dict | None, HandplanError | None, BaseException | None]:
        """The steps, recorded (as ``Planner._steps``): ``(stopped, stop_error, interrupted)``."""
        pl = self.pl
        dt = pl.settings.dt
        qdot_prev = np.zeros(pl.hand.nq)
        away: dict[int, Away] = {}
        snaps: dict[int, tuple] = {}
        window = 4 * (self._lead * self.settings.tries + int(round(self.settings.duration / dt))) + 8
        schedule: dict[int, list[GaitRequest]] = {}
        for req in self.settings.schedule:
            schedule.setdefault(req.steps(dt)[0], []).append(req)
        self._schedule = schedule
        stopped: dict | None = None
        stop_error: HandplanError | None = None
        interrupted: BaseException | None = None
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
                rec_step, q, T, contacts = self._plan_step(step, t, q, qdot_prev, T, contacts, away, snaps)
            except HandplanError as err:
                back = self._recover(step, err, away, snaps) if self.settings.mode == "auto" else None
                if back is not None:
                    q, T, contacts, qdot_prev, away = self._roll_back(step, back, err, t_step, walls, snaps, rec, srec)
                    step = back
                    continue
                stop_error = self._schedule_error(step, t, err, away)
                stopped = self.stop_record(step, t, stop_error)
                if self._problem is not None and self._problem.tried:
                    stopped["gait_tried"] = [[int(b), int(c)] for b, c in self._problem.tried]
                break
            except KeyboardInterrupt as err:
                stopped = self.interrupt_record(step, t, err)
                interrupted = err
                break
            except Exception as err:  # a bug: keep the finished steps, say so, then let it propagate
                ki = interrupt_in(err)  # or a signal that arrived inside a compiled kernel
                stopped = self.internal_record(step, t, err) if ki is None else self.interrupt_record(step, t, ki)
                interrupted = err if ki is None else ki
                break
            qdot_prev = rec_step["qdot"]
            try:
                pl._record_step(step, steps, rec_step, rec, srec, q, T, contacts, progress, on_step)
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

    def _plan_step(self, step: int, t: float, q: np.ndarray, qdot_prev: np.ndarray, T: pin.SE3, contacts: list,
                   away: dict, snaps: dict) -> tuple[dict, np.ndarray, pin.SE3, list]:
        """Step ``step``: the releases due (hand-given, forced by the look-ahead, ahead of time), then the step
        with the contacts held (the planner's own when all are): ``(record, q1, T1, contacts1)``."""
        for req in (*self._schedule.get(step, ()), *self._forced.get(step, ())):
            self._release(req, step, q, contacts, away)
        if not away and self.settings.mode == "auto" and self.settings.horizon > 0 and step > 0 \
                and (self._problem is None or step > self._problem.step):
            self._release_urgent(step, q, qdot_prev, contacts, snaps[step - 1][2] if step - 1 in snaps else None,
                                 away)
        if away:
            rec_step, q, T, contacts = self.step(step, t, q, qdot_prev, T, contacts, away)
            self.stats["gait_steps"] += 1
            self.stats["gait_step_time"] += rec_step["solve_time"]
        else:
            rec_step, q, T, contacts = self.pl._one_step(step, t, q, qdot_prev, T, contacts)
            rec_step["active"] = np.ones(self.k, dtype=bool)
            self.stats["normal_steps"] += 1
            self.stats["normal_step_time"] += rec_step["solve_time"]
        return rec_step, q, T, contacts

    def _roll_back(self, step: int, back: int, err: HandplanError, t_step: float, walls: dict, snaps: dict,
                   rec: Any, srec: Any) -> tuple:
        """Back to the saved state of step ``back`` after the failure ``err`` at ``step``: the recorders cut,
        the rejected choice's releases and gaits dropped; ``(q, T, contacts, qdot_prev, away)`` there."""
        if self._problem is not None and self._problem.tried and self._problem.tried[-1][0] >= back:
            self.log.append((step, back, self._problem.tried[-1], type(err).__name__, str(err)[:160]))
        self.stats["rollbacks"] += 1
        self.stats["rolled_back_steps"] += step - back + 1
        # the look-ahead's cost: the steps planned again, and the failing one
        self.stats["wasted_time"] += time.perf_counter() - t_step + sum(walls.pop(s, 0.0) for s in range(back, step))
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
        self.pl.hand.update(q)
        return q, T, contacts, qdot_prev, away

    # ------------------------------------------------------------------------------------------------
    def _release(self, req: GaitRequest, step: int, q: np.ndarray, contacts: list[ContactGeometry], away: dict) -> None:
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
        extra = {**self._limits_kw, "duration": t1s - t0s, "qdot_release": self._qdot_prev.copy(),
                 "object_motion": pl.motion, "touchdown_time": t1s, "touchdown": "rolling"}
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

    def _holds(self, step: int, q: np.ndarray, contacts: list[ContactGeometry], c: int, away: dict) -> bool:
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

    def step(self, step: int, t: float, q: np.ndarray, qdot_prev: np.ndarray, T: pin.SE3,
             contacts: list[ContactGeometry], away: dict) -> tuple[dict, np.ndarray, pin.SE3, list[ContactGeometry]]:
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
        prep, targets = self._path_bounds(sq.prepare(st), t, q, away)
        sel = selector.select(prep)
        best = sel.best
        if best.status != "solved":
            raise self._infeasible(step, t, sq, prep, sel, held)
        solve_time = time.perf_counter() - t0
        qdot, force = best.qdot, best.force
        if not (qdot is not None and force is not None):  # a solved step's arrays are set
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(a solved step's arrays are set)")
        forces, slips, spin = np.zeros((k, 3)), np.zeros((k, 3)), np.zeros(k)
        modes = np.full(k, float(free_code()))
        rates1 = {}
        for j, i in enumerate(held):
            g = contacts[i]
            L = g.frame
            forces[i] = L @ (force[j] * _FLIP)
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
                new[c] = touchdown(self.pl, c, a, T1)
                del away[c]
            else:
                new[c] = clearance_state(self.pl, c, a, T1)
        figs = step_figures(force, s.mu)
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

    def _path_bounds(self, prep: Prepared, t: float, q: np.ndarray, away: dict) -> tuple:
        """``prep`` with each released finger's joint velocities fixed to its path's over the step, checked
        against the step's bounds first; and each one's ``(joints, q at t + dt)``."""
        hand, dt = self.pl.hand, self.pl.settings.dt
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
        return prep._replace(qdot_lower=lo, qdot_upper=hi), targets

    def _infeasible(self, step: int, t: float, sq: StepQP, prep: Prepared, sel: Selection,
                    held: tuple) -> InfeasibleStepError:
        """The error of a step with the contacts ``held`` and no feasible mode assignment."""
        names = [self.pl.hand.fingertips[i].name for i in held]
        if not (sel.infeasible is not None):  # an infeasible selection names its assignment
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(an infeasible selection names its assignment)")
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


def _accepted(fn: Callable, kwargs: dict) -> dict:
    """The entries of ``kwargs`` that ``fn`` takes by name (the placement and transfer functions may take the
    plan's limits; a scripted stand-in need not)."""
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return {}
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return dict(kwargs)
    return {k: v for k, v in kwargs.items() if k in params}


__all__ = ["Away", "GaitRunner", "default_place", "default_transfer"]  # Away re-exported (handplan.gait.released)
