"""What a replay measured against the plan: :class:`Simulation`.

Recorded at each of the plan's instants (every ``dt``; times before 0 are the hold):

- the object's position error [m] (distance between the simulated and the planned body origin) and
  orientation error [deg] (the angle of the rotation between the two body frames);
- each contact's normal force in MuJoCo against the plan's (:math:`-F \\cdot n`) [N];
- each contact's slip speed [m/s] (the tangential velocity of the object's material point relative to
  the fingertip's) against the planned mode: slip where the plan rolls, sticking where it slides;
- ``dropped``: a contact lost (no MuJoCo contact, zero normal force) for longer than
  ``settings.drop_time``, or the object ``settings.stop_error`` off the plan (the replay stops there).

A contact the plan releases (finger gaiting: its ``active`` flag false, :attr:`Simulation.planned_active`) is
measured only while the plan holds it: a released finger off the object is not a lost contact, its zero
planned force is not compared, and its slip is not held against a mode; ``touch_when_released_share`` tells
how often MuJoCo's fingertip still touches the object then.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from handplan.plots.common import contact_active
from handplan.results import Result, normal_force, sliding

if TYPE_CHECKING:
    from handplan.simulation.model import SimModel
    from handplan.simulation.settings import SimSettings


def rotation_angle_deg(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Angle [deg] of the rotation between unit quaternions (x, y, z, w), row by row."""
    d = np.abs(np.sum(np.asarray(q1) * np.asarray(q2), axis=-1))
    return np.degrees(2.0 * np.arccos(np.clip(d, 0.0, 1.0)))


@dataclass
class Simulation:
    """A MuJoCo replay of a plan (:func:`handplan.simulate`).

    Attributes:
        result: The plan.
        settings: The settings used, the timestep and the hold as run (a whole number of MuJoCo steps per
            plan step, a whole number of plan steps of hold).
        t: The recorded instants [s] (0 the motion's start; negative the hold), shape (K,).
        object_pose: The simulated object pose (xyz [m], quaternion xyzw), shape (K, 7); NaN after a stop.
        plan_pose: The planned pose at the same instants, shape (K, 7).
        normal_force: Each contact's normal force in MuJoCo [N], shape (K, k).
        slip_speed: Each contact's slip speed in MuJoCo [m/s], shape (K, k).
        penetration: How deep each fingertip sinks into the object in MuJoCo [m], shape (K, k) (MuJoCo's
            contacts are soft: the plan's are rigid).
        q: The simulated joint angles [rad], shape (K, n).
        fingertip_overlap: The deepest overlap of two fingertips at each instant [m], (K,) (the plan
            does not model finger-finger contact; MuJoCo's fingertips pass through each other too).
        stopped: ``{"time", "reason", "message"}`` when the replay stopped early, else ``None``.
        wall_time: Wall time of the MuJoCo loop [s].
        model: The :class:`handplan.simulation.model.SimModel` (``model.spec.to_xml()``: the MJCF).
    """

    result: Result
    settings: SimSettings
    t: np.ndarray
    object_pose: np.ndarray
    plan_pose: np.ndarray
    normal_force: np.ndarray
    slip_speed: np.ndarray
    penetration: np.ndarray
    q: np.ndarray
    fingertip_overlap: np.ndarray
    stopped: dict | None = None
    wall_time: float = 0.0
    model: SimModel | None = field(default=None, repr=False)

    # --- the plan at the recorded instants ---------------------------------------------------------
    @property
    def hold_samples(self) -> int:
        """Number of recorded instants before the motion."""
        return int(np.sum(self.t < -1e-12))

    @property
    def plan_step(self) -> np.ndarray:
        """Index of the plan step under way at each instant (0 during the hold, N-1 at the end), (K,)."""
        N = self.result.n_steps
        return np.clip(np.arange(len(self.t)) - self.hold_samples, 0, N - 1)

    @property
    def plan_normal_force(self) -> np.ndarray:
        """The plan's normal force of each contact at each instant [N], (K, k)."""
        return normal_force(self.result)[self.plan_step]

    @property
    def planned_sliding(self) -> np.ndarray:
        """Whether the plan slides each contact at each instant (never during the hold), (K, k)."""
        out = sliding(self.result)[self.plan_step]
        out[: self.hold_samples] = False
        return out

    @property
    def planned_active(self) -> np.ndarray:
        """Whether the plan holds each contact at each instant (during the hold: as in its first step),
        (K, k): false where finger gaiting releases it."""
        return contact_active(self.result)[self.plan_step]

    @property
    def valid(self) -> np.ndarray:
        """Instants recorded (before any stop), (K,)."""
        return np.isfinite(self.object_pose[:, 0])

    # --- errors ----------------------------------------------------------------------------------
    @property
    def position_error(self) -> np.ndarray:
        """Distance between the simulated and the planned object origin [m], (K,)."""
        return np.linalg.norm(self.object_pose[:, :3] - self.plan_pose[:, :3], axis=1)

    @property
    def orientation_error(self) -> np.ndarray:
        """Angle between the simulated and the planned object frame [deg], (K,)."""
        return rotation_angle_deg(self.object_pose[:, 3:], self.plan_pose[:, 3:])

    def lost_contacts(self) -> list[dict]:
        """Each contact's longest loss: ``{"contact", "finger", "start" [s], "duration" [s]}`` (losses only),
        counted only while the plan holds the contact (a released finger off the object is no loss)."""
        dt = self.result.dt
        out = []
        ok = self.valid
        ok[0] = False  # the first instant: the fingertips just touch, no force has built up yet
        held = self.planned_active
        for c, name in enumerate(self.result.finger_names):
            lost = (self.normal_force[:, c] <= 0.0) & ok & held[:, c]
            best, start, run, run_start = 0, None, 0, None
            for s, v in enumerate(lost):
                if v:
                    run_start = s if run == 0 else run_start
                    run += 1
                    if run > best:
                        best, start = run, run_start
                else:
                    run = 0
            if best:
                out.append({"contact": c, "finger": name, "start": float(self.t[start]), "duration": best * dt})
        return out

    @property
    def drop(self) -> dict | None:
        """Why the object counts as dropped, or ``None``: ``{"time", "reason", "message"}``; for a lost
        contact also ``contact``, ``finger``, ``duration`` [s], and the plan's force on that contact then:
        ``plan_normal_force_N`` and ``plan_friction_ratio`` (:math:`|F_t| / (\\mu F_n)`; 1 is the cone's edge), the
        usual reason (a grip near zero, or a force on the cone's edge)."""
        drop_time = self.settings.drop_time
        losses = [x for x in self.lost_contacts() if x["duration"] > drop_time + 1e-12]
        first = min(losses, key=lambda x: x["start"]) if losses else None
        if first is not None and (self.stopped is None or first["start"] <= self.stopped["time"]):
            c = first["contact"]
            i = int(self.plan_step[int(np.argmin(np.abs(self.t - first["start"])))])
            r = self.result
            F, n = r.contact_force[i, c], r.object_normal[i, c]
            normal = float(-F @ n)
            ratio = float(np.linalg.norm(F + normal * n) / (float(r.meta["mu"]) * max(normal, 1e-12)))
            return {"time": first["start"], "reason": "contact-lost", "contact": c, "finger": first["finger"],
                    "duration": first["duration"], "plan_normal_force_N": normal, "plan_friction_ratio": ratio,
                    "message": f"{first['finger']} lost contact at t = {first['start']:.3f} s for "
                               f"{first['duration']:.3f} s (more than {drop_time:g} s); the plan's force on it "
                               f"then: {normal:.3g} N normal, friction ratio {ratio:.2f}"}
        return self.stopped

    @property
    def dropped(self) -> bool:
        """A contact was lost for longer than ``settings.drop_time``, or the object left the grasp."""
        return self.drop is not None

    # --- summaries -------------------------------------------------------------------------------
    def contact_summary(self) -> list[dict]:
        """Per contact, over the motion: normal forces (MuJoCo against the plan); the deepest
        ``penetration_max_m`` of the fingertip into the object [m] (the hold included); ``contact_share``, the
        share of instants the tip touches; slip against the planned mode, where the tip touches:
        ``slip_when_rolling_share`` (slip above ``settings.slip_threshold`` where the plan rolls) and
        ``stick_when_sliding_share`` (no slip where the plan slides); shares are of instants [0-1]. All of
        them over the instants the plan holds the contact (finger gaiting releases it at others):
        ``held_share`` is the share of the motion's instants it is held, ``touch_when_released_share`` the
        share of its released instants at which MuJoCo's fingertip still touches the object (``None``
        when never released)."""
        ok = self.valid
        motion = ok & (self.t >= -1e-12)
        if motion.any():  # forces compared over the motion (the hold's first instants build them up)
            ok = motion
        plan_n = self.plan_normal_force
        slide = self.planned_sliding
        held = self.planned_active
        thr = self.settings.slip_threshold
        out = []
        for c, name in enumerate(self.result.finger_names):
            on = ok & held[:, c]
            err = np.abs(self.normal_force[on, c] - plan_n[on, c])
            held_motion = motion & held[:, c]
            touching = held_motion & (self.normal_force[:, c] > 0.0)  # slip is measured where the tip touches
            roll = touching & ~slide[:, c]
            sl = touching & slide[:, c]
            slip = self.slip_speed[:, c]
            plan_held = plan_n[self.hold_samples:, c][held[self.hold_samples:, c]]
            released = motion & ~held[:, c]
            out.append({
                "finger": name,
                "plan_normal_force_min_N": float(plan_held.min()) if plan_held.size else None,
                "plan_normal_force_mean_N": float(plan_n[on, c].mean()) if on.any() else None,
                "sim_normal_force_mean_N": float(self.normal_force[on, c].mean()) if on.any() else None,
                "normal_force_error_mean_N": float(err.mean()) if err.size else None,
                "normal_force_error_max_N": float(err.max()) if err.size else None,
                "penetration_max_m": float(np.nanmax(self.penetration[self.valid, c])),  # the hold too
                "contact_share": float(touching.sum() / max(held_motion.sum(), 1)),
                "held_share": float(held_motion.sum() / max(motion.sum(), 1)),
                "touch_when_released_share": (float((self.normal_force[released, c] > 0.0).mean())
                                              if released.any() else None),
                "planned_slide_share": float((motion & slide[:, c]).sum() / max(motion.sum(), 1)),
                "slip_when_rolling_share": float((slip[roll] > thr).mean()) if roll.any() else None,
                "slip_speed_max_when_rolling_m_s": float(slip[roll].max()) if roll.any() else None,
                "stick_when_sliding_share": float((slip[sl] <= thr).mean()) if sl.any() else None,
            })
        return out

    def summary_dict(self) -> dict:
        """The replay's key numbers as plain JSON values (what ``handplan simulate --json`` prints).

        ``position_error_max_m``, ``orientation_error_max_deg``, ``final_position_error_m``,
        ``final_orientation_error_deg`` (at the last instant recorded), ``dropped``, ``drop`` (why, or
        ``None``), ``completed`` (the whole plan replayed), ``fingertip_overlap_max_m`` (the deepest
        overlap of two fingertips, which the plan does not model), ``simulated_time`` [s], ``contacts``
        (:meth:`contact_summary`), ``mode``, ``settings``, ``plan``, ``wall_time`` [s].
        """
        ok = self.valid
        pe, oe = self.position_error[ok], self.orientation_error[ok]
        last = int(np.flatnonzero(ok)[-1])
        return {
            "plan": None if self.result.path is None else str(self.result.path),
            "mode": self.settings.mode,
            "position_error_max_m": float(pe.max()),
            "orientation_error_max_deg": float(oe.max()),
            "final_position_error_m": float(pe[-1]),
            "final_orientation_error_deg": float(oe[-1]),
            "dropped": self.dropped,
            "drop": self.drop,
            "completed": self.stopped is None,
            "fingertip_overlap_max_m": float(np.nanmax(self.fingertip_overlap)),
            "simulated_time": float(self.t[last] - self.t[0]),
            "contacts": self.contact_summary(),
            "settings": self.settings.to_dict(),
            "wall_time": float(self.wall_time),
        }

    def table(self) -> str:
        """The measures as a text table for a person."""
        d = self.summary_dict()
        s = self.settings
        lines = [f"MuJoCo replay ({d['mode']}; timestep {s.timestep:g} s, solref {s.solref[0]:g} s, impratio "
                 f"{s.impratio:g}, kp {s.kp:g}, hold {s.hold:g} s) of {d['plan'] or 'the plan'}",
                 f"object position error: max {1e3 * d['position_error_max_m']:.3g} mm, final "
                 f"{1e3 * d['final_position_error_m']:.3g} mm",
                 f"object orientation error: max {d['orientation_error_max_deg']:.3g} deg, final "
                 f"{d['final_orientation_error_deg']:.3g} deg",
                 "DROPPED: " + d["drop"]["message"] if d["dropped"] else "not dropped: every contact held",
                 ]
        if d["fingertip_overlap_max_m"] > 0:
            lines.append(f"fingertips overlap by up to {1e3 * d['fingertip_overlap_max_m']:.3g} mm (the plan does not "
                         "model finger-finger contact; MuJoCo lets them pass)")
        gaits = any(c["touch_when_released_share"] is not None for c in d["contacts"])
        if gaits:
            lines.append("the plan releases contacts (finger gaiting): each contact's numbers are of the instants "
                         "it is held; 'touch if released' is how often MuJoCo's tip still touches while released")
        lines.append("")
        head: tuple[str, ...] = ("finger", "plan N min", "plan N mean", "sim N mean", "|dN| mean", "|dN| max",
                                 "touching", "slide planned", "slip if roll", "stick if slide")
        if gaits:
            head += ("held", "touch if released")
        rows = []
        for c in d["contacts"]:
            def pct(v: float | None) -> str:
                return "-" if v is None else f"{100 * v:.0f}%"

            def num(v: float | None) -> str:
                return "-" if v is None else f"{v:.3g}"

            row: tuple[str, ...] = (c["finger"], num(c["plan_normal_force_min_N"]), num(c["plan_normal_force_mean_N"]),
                   num(c["sim_normal_force_mean_N"]), num(c["normal_force_error_mean_N"]),
                   num(c["normal_force_error_max_N"]), pct(c["contact_share"]), pct(c["planned_slide_share"]),
                   pct(c["slip_when_rolling_share"]), pct(c["stick_when_sliding_share"]))
            if gaits:
                row += (pct(c["held_share"]), pct(c["touch_when_released_share"]))
            rows.append(row)
        widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
        lines.append("  ".join(h.ljust(w) for h, w in zip(head, widths)) + "   (normal forces N [N])")
        lines += ["  ".join(v.ljust(w) for v, w in zip(r, widths)) for r in rows]
        return "\n".join(lines)

    def save(self, path: str | os.PathLike) -> Path:
        """The recorded arrays and the summary (JSON in ``summary``) as one ``.npz``."""
        path = Path(path)
        np.savez_compressed(path, t=self.t, object_pose=self.object_pose, plan_pose=self.plan_pose,
                            normal_force=self.normal_force, plan_normal_force=self.plan_normal_force,
                            slip_speed=self.slip_speed, penetration=self.penetration,
                            planned_sliding=self.planned_sliding, planned_active=self.planned_active, q=self.q,
                            fingertip_overlap=self.fingertip_overlap,
                            summary=np.array(json.dumps(self.summary_dict(), sort_keys=True)))
        return path

    def plot(self, folder: str | os.PathLike) -> list[Path]:
        """Figures of the replay in ``folder`` (:mod:`handplan.simulation.plots`)."""
        from handplan.simulation.plots import plot_simulation

        return plot_simulation(self, folder)
