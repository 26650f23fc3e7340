r"""The planner loop: Problem I then Problem II at every step (paper section 5.6, Steps 0-6).

Each step, from the state at time ``t`` (joints ``q``, object pose ``T``, contacts):

1. *Object motion over the step*: :math:`T_{+}` = ``motion.pose(t + dt)``; the step's spatial twist
   :math:`\xi = \log(T_{+}T^{-1})/\Delta t` (Pinocchio ``log6``), so that :math:`\exp(\xi\Delta t)\,T =
   T_{+}` exactly; the acceleration is ``motion.accel(t + dt/2)``.
2. *Problem I*: the step QP for each mode assignment and the mode selection
   (:mod:`handplan.step.joint_qp`, :mod:`handplan.step.selection`), giving :math:`\dot q` and the contact forces.
3. *Problem II*: :math:`q_{+} = q + \dot q\,\Delta t` (``pin.integrate``); the contact coordinates are
   integrated with Montana's equations by Heun's method (second order): the rates at the current
   contact and at the predicted one, in the new configuration with the same velocities, averaged.
4. *Re-anchoring*: the contact is solved geometrically in the new configuration, starting from the
   integrated coordinates; the distance between the two (``contact_drift``) is recorded and the
   geometric contact is kept, so errors do not accumulate. The measured gap feeds the next step's
   contact-maintenance row.

A step that cannot be planned (infeasible, a contact leaving its chart, a lost contact) stops the run:
the finished steps are kept and ``meta.stopped`` says where and why.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from handplan import __version__
from handplan.exceptions import (
    ContactLostError,
    HandplanError,
    InfeasibleStepError,
    ParameterError,
)
from handplan.gait.runner import GaitRunner
from handplan.gait.schedule import GaitSettings
from handplan.geometry._vec import cross
from handplan.geometry.contact import ContactGeometry, find_contacts, solve_contact_from
from handplan.geometry.contact_kinematics import ContactRates, montana_rates
from handplan.geometry.surfaces import SurfacePoint
from handplan.model.hand import HandModel
from handplan.model.motion import ObjectMotion
from handplan.model.objects import ObjectModel
from handplan.planner.records import (
    _MAX_PREALLOCATED,
    _contact_step_error,
    _internal_record,
    _interrupt_record,
    _keep_finished,
    _Recorder,
    _stop_record,
)
from handplan.results import Result, write_result
from handplan.results.stability import step_figures
from handplan.signals import deferred, interrupt_in
from handplan.step.backends import QPSolverBase, make_solver
from handplan.step.diagnose import diagnose_infeasible
from handplan.step.joint_qp import MODE_NAMES, RELAXED, Prepared, StepQP
from handplan.step.limits import Limit
from handplan.step.objectives import Objective
from handplan.step.selection import ModeSelector, Selection, saved_modes
from handplan.step.state import StepState

#: A state's contacts, in contact order.
_Contacts = list[ContactGeometry]


def _cross_floats(a: Sequence[float], b: Sequence[float]) -> list[float]:
    """The cross product of two 3-vectors of Python floats (the formula of ``geometry._vec.cross``)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return [a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0]


@dataclass
class PlannerSettings:
    """Settings of the planner loop.

    Attributes:
        dt: Time step [s].
        steps: Number of steps.
        mu: Friction coefficient.
        facets: Facets of the friction pyramid.
        modes: ``"general"``, ``"rolling"`` or ``"pure-rolling"``.
        enumerate_max: Largest number of contacts for exhaustive mode enumeration.
        gap_gain: Share of the measured gap closed per step.
        contact_tolerance: Largest ``|gap|`` before a contact is lost [m].
        gravity: Gravity [m/s^2] (palm frame).
    """

    dt: float = 0.005
    steps: int = 200
    mu: float = 0.5
    facets: int = 8
    modes: str = "general"
    enumerate_max: int = 5
    gap_gain: float = 1.0
    contact_tolerance: float = 1e-4
    gravity: Sequence[float] = (0.0, 0.0, -9.81)


#: Local ``(Fx, Fy, Fn)`` to the components along the object's contact frame (``Fn`` pushes along ``-z_o``).
_FLIP = np.array([1.0, 1.0, -1.0])
_FLIP.setflags(write=False)


class Planner:
    """Plans a manipulation step by step.

    Args:
        hand: The hand.
        obj: The object.
        motion: The desired object motion (its pose at ``t = 0`` is the initial pose).
        q0: Initial joints [rad]; the contacts are found from them geometrically.
        objectives: Objective terms (see :mod:`handplan.step.objectives`).
        limits: Limits (see :mod:`handplan.step.limits`).
        settings: :class:`PlannerSettings`.
        solver: A QP solver or its name (default ProxSuite).
        scenario: The resolved scenario, saved in ``meta`` (optional).
        gait: Finger gaiting (:class:`handplan.gait.schedule.GaitSettings`): releases given by hand and the
            look-ahead (``None``: every contact is held for the whole plan). After a run with gaiting,
            ``gait_stats`` holds the look-ahead's counts and times (``benchmarks/gait.py``) and ``gait_log``
            its roll-backs.

    Raises:
        ContactLostError: If a fingertip does not touch the object at ``q0``.
        ParameterError: For a time step ``settings.dt`` that is not positive, a ``q0`` that is not the
            hand's joint vector (:meth:`handplan.model.hand.HandModel.joints`), and from the step QP and the mode
            selector (``settings.mu``, ``facets``, ``modes``, ``enumerate_max``).
    """

    def __init__(self, hand: HandModel, obj: ObjectModel, motion: ObjectMotion, q0: ArrayLike,
                 objectives: Sequence[Objective],
                 limits: Sequence[Limit], settings: PlannerSettings | None = None,
                 solver: QPSolverBase | str = "proxsuite", scenario: dict | None = None,
                 gait: GaitSettings | None = None) -> None:
        self.hand = hand
        self.obj = obj
        self.motion = motion
        self.settings = settings or PlannerSettings()
        s = self.settings
        if not (math.isfinite(s.dt) and s.dt > 0):
            raise ParameterError(f"must be a positive time step [s], got {s.dt}", "settings.dt", "Planner", s.dt)
        self.q0 = q0 = hand.joints(q0, "q0", "Planner")
        self.solver = make_solver(solver) if isinstance(solver, str) else solver
        self.objectives = list(objectives)
        self.limits = list(limits)
        self.step_qp = StepQP(self.objectives, self.limits, s.mu, s.facets, s.gap_gain, self.solver)
        self.selector = ModeSelector(self.step_qp, s.modes, s.enumerate_max)
        self.gravity = np.asarray(s.gravity, dtype=float)
        self.scenario = scenario or {}
        self.gait = gait
        self.gait_stats: dict | None = None
        T0 = motion.pose(0.0)
        self.contacts0 = find_contacts(hand, q0, obj, T0.rotation, T0.translation, s.contact_tolerance)

    # ------------------------------------------------------------------------------------------------
    def meta(self) -> dict:
        s = self.settings
        return {
            "handplan_version": __version__,
            "scenario": self.scenario,
            "urdf": self.hand.meta(),
            "joint_names": self.hand.joint_names,
            "fingertips": [t.meta() for t in self.hand.fingertips],
            "object": self.obj.meta(),
            "motion": self.motion.params(),
            "mu": s.mu,
            "gravity": self.gravity.tolist(),
            "dt": s.dt,
            "mode_names": MODE_NAMES,
            "modes": s.modes,
            "facets": s.facets,
            "objective": [t.meta() for t in self.objectives],
            "solver": self.solver.name,
        }

    def _record_state(self, rec: _Recorder, t: float, q: np.ndarray, T: pin.SE3, contacts: _Contacts) -> None:
        rec.add(t=t, q=q, object_pose=np.concatenate((T.translation, pin.Quaternion(T.rotation).coeffs())),
                contact_point=[g.point for g in contacts], object_normal=[g.frame[:, 2] for g in contacts],
                u_object=[g.contact.u_object for g in contacts], u_finger=[g.contact.u_finger for g in contacts],
                psi=[g.contact.psi for g in contacts], gap=[g.contact.gap for g in contacts])

    def _record_step(self, step: int, steps: int, rec_step: dict, rec: _Recorder, srec: _Recorder, q: np.ndarray,
                     T: pin.SE3, contacts: _Contacts, progress: Callable[[int, int], None] | None,
                     on_step: Callable[[int, dict], None] | None) -> None:
        """Record step ``step`` (``rec_step``) and the state it reached, then call ``on_step`` and ``progress``."""
        dt = self.settings.dt
        srec.add(**rec_step)
        self._record_state(rec, (step + 1) * dt, q, T, contacts)
        if on_step is not None:
            on_step(step, {**rec_step, "t": (step + 1) * dt, "q": q.copy(),
                           "object_pose": np.concatenate((T.translation, pin.Quaternion(T.rotation).coeffs())),
                           "contact_point": np.array([g.point for g in contacts])})
        if progress is not None:
            progress(step + 1, steps)

    def _step_state(self, step: int, t: float, q: np.ndarray, qdot_prev: np.ndarray, T: pin.SE3, contacts: _Contacts,
                    v_s: np.ndarray, w: np.ndarray, accel: tuple[np.ndarray, np.ndarray],
                    index: Sequence[int] | None = None) -> tuple[StepState, list]:
        """The step's state over ``contacts``; ``index`` their fingertips (default: contact ``i`` on fingertip
        ``i``; a gait step passes the held ones)."""
        hand, obj, dt = self.hand, self.obj, self.settings.dt
        k, n = len(contacts), hand.nq
        R = T.rotation
        com = T.translation + R @ obj.com
        jacobians = [hand.point_jacobian(i if index is None else index[i], g.g_finger.point)
                     for i, g in enumerate(contacts)]
        # every contact at once: the same products as one contact at a time (numpy's matmul makes the
        # same BLAS call for each stacked matrix), so the same numbers (tests/test_step_core.py)
        frames = np.array([g.frame for g in contacts]).reshape(k, 3, 3)
        points = np.array([g.point for g in contacts]).reshape(k, 3)
        Lt = frames.transpose(0, 2, 1)
        J = np.array(jacobians).reshape(k, 6, n)
        B = np.matmul(Lt, J[:, :3])
        D = np.matmul(Lt, J[:, 3:])
        # the small vectors in Python floats: the same double arithmetic as numpy's, without its overhead
        wl, (v0, v1, v2), pts, (c0, c1, c2) = w.tolist(), v_s.tolist(), points.tolist(), com.tolist()
        v = [0.0] * (3 * k)  # v_s + w x p of each contact
        for i, p in enumerate(pts):
            x, y, z = _cross_floats(wl, p)
            v[3 * i:3 * i + 3] = v0 + x, v1 + y, v2 + z
        a = np.matmul(Lt, np.array(v).reshape(k, 3, 1)).reshape(k, 3)
        c = np.matmul(Lt, w)
        W = np.empty((k, 6, 3))
        Lf = np.multiply(frames, _FLIP, out=W[:, :3])  # local (Fx, Fy, Fn) -> palm-frame force; Fn pushes along -z_o
        # pin.skew of each contact's point about the centre of mass
        S = [0.0] * (9 * k)
        for i, (px, py, pz) in enumerate(pts):
            x, y, z = px - c0, py - c1, pz - c2
            S[9 * i + 1:9 * i + 8] = -z, y, z, 0.0, -x, -y, x
        np.matmul(np.array(S).reshape(k, 3, 3), Lf, out=W[:, 3:])
        a_o, alpha = accel
        r = (com - T.translation).tolist()
        wr = _cross_floats(wl, r)
        a_com = [x + y + z for x, y, z in zip(a_o.tolist(), _cross_floats(alpha.tolist(), r), _cross_floats(wl, wr))]
        Iw = R @ obj.inertia @ R.T
        m = obj.mass
        wrench = np.array([m * (x - y) for x, y in zip(a_com, self.gravity.tolist())]
                          + [x + y for x, y in zip((Iw @ alpha).tolist(), _cross_floats(wl, (Iw @ w).tolist()))])
        st = StepState(step, t, dt, q.copy(), qdot_prev.copy(), a, B, c, D, frames, points,
                       np.array([g.contact.gap for g in contacts]), W, wrench, self.settings.mu)
        return st, jacobians

    def _rates(self, i: int, g_o: SurfacePoint, g_f: SurfacePoint, psi: float, L: np.ndarray, p: np.ndarray,
               J: np.ndarray, qdot: np.ndarray, v_s: np.ndarray, w: np.ndarray
               ) -> tuple[ContactRates, np.ndarray, np.ndarray]:
        v = L.T @ (v_s + cross(w, p) - J[:3] @ qdot)
        om = L.T @ (w - J[3:] @ qdot)
        tip = self.hand.fingertips[i]
        return montana_rates(g_o, g_f, psi, v, om, contact=i, finger=tip.name), v, om

    # ------------------------------------------------------------------------------------------------
    def run(self, steps: int | None = None, out: str | Path | None = None, on_stop: str = "raise",
            progress: Callable[[int, int], None] | None = None,
            on_step: Callable[[int, dict], None] | None = None) -> Result:
        """Plan ``steps`` steps (default ``settings.steps``).

        Args:
            steps: Number of steps.
            out: Where to write the plan (``.npz``); also written when the run stops early.
            on_stop: ``"raise"``: re-raise a planning error after saving (the error has ``.result``);
                ``"return"``: return the partial result (``result.stopped`` says why).
            progress: ``progress(done, total)`` after each step.
            on_step: ``on_step(step, record)`` after each step: the step's arrays (``qdot``,
                ``contact_force``, ``mode``...) and the state it reached (``q``, ``object_pose``,
                ``contact_point``, ``t``).

        Returns:
            The :class:`handplan.results.Result` (``path`` set when ``out`` was given).
        """
        s = self.settings
        steps = s.steps if steps is None else int(steps)
        self.solver.reset()
        self.selector.reset()
        rows = min(steps, _MAX_PREALLOCATED)
        rec = _Recorder(rows + 1)  # the states (the initial one and one a step)
        srec = _Recorder(rows)  # the steps
        q = self.q0.copy()
        T = self.motion.pose(0.0)
        contacts = find_contacts(self.hand, q, self.obj, T.rotation, T.translation, s.contact_tolerance)
        self._record_state(rec, 0.0, q, T, contacts)
        stopped, stop_error, interrupted = self._steps(steps, rec, srec, q, T, contacts, progress, on_step)
        # Saving: a stop signal arriving now waits until the file is written (handplan.signals), then stops
        # the caller (the plan is complete and saved); on a run already stopping on a signal, it is dropped.
        result = None
        try:
            with deferred(deliver=interrupted is None):
                result = self._finish(rec, srec, steps, stopped, out)
        except KeyboardInterrupt as late:
            late.result = result  # type: ignore[attr-defined]  # the saved steps ride on the interruption
            raise
        if interrupted is not None:
            interrupted.result = result  # type: ignore[attr-defined]  # as above (any exception)
            raise interrupted
        if stopped is not None and on_stop == "raise":
            if not (stop_error is not None):  # set with stopped
                raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                    "(set with stopped)")
            stop_error.result = result
            raise stop_error
        return result

    def _steps(self, steps: int, rec: _Recorder, srec: _Recorder, q: np.ndarray, T: pin.SE3, contacts: _Contacts,
               progress: Callable[[int, int], None] | None, on_step: Callable[[int, dict], None] | None
               ) -> tuple[dict | None, HandplanError | None, BaseException | None]:
        """The steps, recorded: ``(stopped, stop_error, interrupted)``, the stop record (``None``: all planned),
        the planning error and the interruption (or internal error) to re-raise once the plan is saved."""
        if self.gait is not None and self.gait.enabled:  # contacts may be released (handplan.gait.runner)
            runner = GaitRunner(self, _stop_record, _interrupt_record, _keep_finished, _internal_record)
            out = runner.steps(steps, rec, srec, q, T, contacts, progress, on_step)
            self._gaits, self.gait_stats, self.gait_log = runner.gaits, runner.stats, runner.log
            return out
        dt = self.settings.dt
        qdot_prev = np.zeros(self.hand.nq)
        stopped: dict | None = None
        stop_error: HandplanError | None = None
        interrupted: BaseException | None = None
        for step in range(steps):
            t = step * dt
            try:
                rec_step, q, T, contacts = self._one_step(step, t, q, qdot_prev, T, contacts)
            except HandplanError as err:
                stopped = _stop_record(step, t, err)
                stop_error = err
                break
            except KeyboardInterrupt as err:  # Ctrl-C, SIGTERM, SIGHUP (handplan.signals)
                stopped = _interrupt_record(step, t, err)
                interrupted = err
                break
            except Exception as err:  # a bug: keep the finished steps, say so, then let it propagate
                ki = interrupt_in(err)  # or a signal that arrived inside a compiled kernel
                stopped = _internal_record(step, t, err) if ki is None else _interrupt_record(step, t, ki)
                interrupted = err if ki is None else ki
                break
            try:
                qdot_prev = rec_step["qdot"]
                self._record_step(step, steps, rec_step, rec, srec, q, T, contacts, progress, on_step)
            except KeyboardInterrupt as err:  # while recording a step or in a callback: keep the finished steps
                done = _keep_finished(rec, srec)
                stopped = _interrupt_record(done, done * dt, err)
                interrupted = err
                break
        return stopped, stop_error, interrupted

    def _finish(self, rec: _Recorder, srec: _Recorder, steps: int, stopped: dict | None,
                out: str | Path | None) -> Result:
        """The plan from the recorders, written to ``out`` when given."""
        k, n = len(self.hand.fingertips), self.hand.nq
        arrays = rec.arrays()
        sarr = srec.arrays()
        N = len(arrays["t"]) - 1
        empty = {"qdot": (n,), "object_twist": (6,), "object_accel": (6,), "contact_force": (k, 3),
                 "slip_velocity": (k, 3), "spin": (k,), "mode": (k,), "objective": (), "solve_time": (),
                 "contact_drift": (k, 2), "qp_count": (), "cone_margin": (k,), "min_normal_force": (),
                 "min_cone_margin": ()}
        for key, shape in empty.items():
            arrays[key] = sarr.pop(key, np.zeros((0, *shape))).reshape((N, *shape))
        active = sarr.pop("active", None)
        arrays["active"] = np.ones((N, k), dtype=bool) if active is None else active.reshape(N, k)
        arrays["mode"] = arrays["mode"].astype(np.int64, copy=False)
        arrays["qp_count"] = arrays["qp_count"].astype(np.int64, copy=False)
        meta = self.meta()
        meta["steps_requested"] = steps
        if self.gait is not None and self.gait.enabled:
            meta["gait"] = [dict(g) for g in getattr(self, "_gaits", [])]
        if stopped is not None:
            meta["stopped"] = stopped
        path = write_result(out, arrays, meta) if out is not None else None
        return Result(arrays, meta, path)

    def _one_step(self, step: int, t: float, q: np.ndarray, qdot_prev: np.ndarray, T: pin.SE3, contacts: _Contacts
                  ) -> tuple[dict, np.ndarray, pin.SE3, _Contacts]:
        s, hand, dt = self.settings, self.hand, self.settings.dt
        T1 = self.motion.pose(t + dt)
        xi = pin.log6(T1 * T.inverse()).vector / dt
        v_s, w = xi[:3], xi[3:]
        accel = self.motion.accel(t + 0.5 * dt)
        t0 = time.perf_counter()
        st, jac = self._step_state(step, t, q, qdot_prev, T, contacts, v_s, w, accel)
        prep = self.step_qp.prepare(st)
        sel = self.selector.select(prep)
        best = sel.best
        if best.status != "solved":
            raise self._infeasible_error(step, t, prep, sel)
        solve_time = time.perf_counter() - t0
        qdot, force = best.qdot, best.force
        if not (qdot is not None and force is not None):  # a solved step's arrays are set
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(a solved step's arrays are set)")
        k = len(contacts)
        forces, slips, rates1, ws = np.empty((k, 3)), np.empty((k, 3)), [], []
        for i, g in enumerate(contacts):
            L = g.frame
            forces[i] = L @ (force[i] * _FLIP)
            r, v, om = self._rates(i, g.g_object, g.g_finger, g.contact.psi, L, g.point, jac[i], qdot, v_s, w)
            rates1.append(r)
            slips[i] = L @ v
            ws.append(om)
        # Problem II
        q1 = pin.integrate(hand.model, q, qdot * dt)
        hand.update(q1)
        new_contacts, drift = [], np.zeros((k, 2))
        for i, g in enumerate(contacts):
            ng, drift[i] = self._advance_contact(step, t, i, g, rates1[i], T1, qdot, v_s, w)
            new_contacts.append(ng)
        v_origin = v_s + cross(w, T.translation)
        rec = {"qdot": qdot, "object_twist": np.concatenate((v_origin, w)),
               "object_accel": np.concatenate(accel), "contact_force": forces, "slip_velocity": slips,
               "spin": np.array([om[2] for om in ws]), "mode": np.array(saved_modes(best.modes), dtype=float),
               "objective": best.objective, "solve_time": solve_time, "contact_drift": drift,
               "qp_count": sel.evaluated, **step_figures(force, s.mu)}
        return rec, q1, T1, new_contacts

    def _infeasible_error(self, step: int, t: float, prep: Prepared, sel: Selection) -> InfeasibleStepError:
        """The error of a step with no feasible mode assignment, naming the constraints that conflict."""
        if not (sel.infeasible is not None):  # an infeasible selection names its assignment
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(an infeasible selection names its assignment)")
        groups, hint = diagnose_infeasible(self.step_qp, prep, sel.infeasible.modes, joint_names=self.hand.joint_names,
                                           contact_names=[tip.name for tip in self.hand.fingertips])
        return InfeasibleStepError(
            f"step {step} (t = {t:.4g} s): no contact-mode assignment is feasible"
            + (f"; the constraints that cannot be met together: {', '.join(groups)}"
               if groups and groups != ["solver"] else "")
            + (f"; {hint}" if hint else ""), step=step, time=t, groups=groups)

    def _advance_contact(self, step: int, t: float, i: int, g: ContactGeometry, r1: ContactRates, T1: pin.SE3,
                         qdot: np.ndarray, v_s: np.ndarray, w: np.ndarray
                         ) -> tuple[ContactGeometry, tuple[float, float]]:
        """Problem II for contact ``i``: Heun's step of its coordinates, re-anchored; the contact, its drift."""
        s, hand, obj, dt = self.settings, self.hand, self.obj, self.settings.dt
        R1, p1 = T1.rotation, T1.translation
        tip = hand.fingertips[i]
        uo_p = g.contact.u_object + dt * r1.du_object
        uf_p = g.contact.u_finger + dt * r1.du_finger
        psi_p = g.contact.psi + dt * r1.dpsi
        try:
            go_p = obj.surface.at(uo_p, contact=i)
            gf_p = tip.surface.at(uf_p, contact=i)
        except HandplanError as err:
            raise _contact_step_error(step, t, i, tip, obj.surface, err) from None
        L_p = R1 @ go_p.frame
        pt_p = p1 + R1 @ go_p.point
        J_p = hand.point_jacobian(i, gf_p.point)
        r2, _, _ = self._rates(i, go_p, gf_p, psi_p, L_p, pt_p, J_p, qdot, v_s, w)
        uo = g.contact.u_object + 0.5 * dt * (r1.du_object + r2.du_object)
        uf = g.contact.u_finger + 0.5 * dt * (r1.du_finger + r2.du_finger)
        R_c, p_c = hand.chart_pose(i)
        try:
            ng, start = solve_contact_from(obj.surface, R1, p1, tip.surface, R_c, p_c, guess=(uo, uf),
                                           contact=i, finger=tip.name)
        except HandplanError as err:
            raise _contact_step_error(step, t, i, tip, obj.surface, err) from None
        gap = ng.contact.gap
        if not math.isfinite(gap) or abs(gap) > s.contact_tolerance:
            raise ContactLostError(f"step {step} (t = {t:.4g} s): fingertip {i} ({tip.name}) lost the contact: "
                                   f"gap {gap:.3g} m (tolerance {s.contact_tolerance:g} m)",
                                   contact=i, finger=tip.name, gap=gap)
        # the surface points of the integrated coordinates: the contact solve's starting points
        if not (start is not None):  # max_iter > 0: the solve started somewhere
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(max_iter > 0: the solve started somewhere)")
        do, df = start[0] - ng.g_object.point, start[1] - ng.g_finger.point
        return ng, (math.sqrt(do.dot(do)), math.sqrt(df.dot(df)))  # numpy.linalg.norm's formula, no checks


__all__ = ["Planner", "PlannerSettings", "RELAXED"]
