"""Replay a plan in MuJoCo: :func:`simulate`.

The hand holds the plan's first configuration for ``settings.hold`` seconds, then follows the plan
(:mod:`handplan.simulation.drive`) while the object, a free body, moves as the contacts make it
(:mod:`handplan.simulation.model`). At each of the plan's instants (every ``dt``, the hold included) the
replay records the object's pose, each fingertip's normal force on the object and its slip speed; the
measures against the plan are :class:`handplan.simulation.metrics.Simulation`'s.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from handplan.results import Result, normal_force, read_result
from handplan.simulation.drive import Reference, feedforward_torques, plan_hand
from handplan.simulation.metrics import Simulation
from handplan.simulation.model import SimModel, build_model, mujoco
from handplan.simulation.settings import SimSettings, SimulationError


def _load(result: Result | str | Path) -> Result:
    if isinstance(result, Result):
        return result
    if isinstance(result, (str, Path)):
        return read_result(result)
    raise SimulationError(f"simulate takes a handplan.Result or the path of a plan (.npz), got {type(result).__name__}")


def check_plan(result: Result) -> None:
    """A plan that can be replayed: steps, contact forces, and a scenario's object in its meta.

    Raises:
        SimulationError: What is missing.
    """
    where = f"{result.path}: " if result.path is not None else ""
    if result.n_steps == 0:
        raise SimulationError(f"{where}the plan has no steps (it stopped at its first: "
                              f"{(result.stopped or {}).get('message', 'no motion')}): nothing to replay")
    if not np.any(normal_force(result) > 1e-9):
        raise SimulationError(f"{where}the plan has no contact forces (every normal force is 0): a plan without "
                              "forces cannot be replayed; plan with handplan run")
    for key in ("object", "fingertips", "mu", "joint_names"):
        if key not in result.meta:
            raise SimulationError(f"{where}the plan's meta has no '{key}'")


def initial_state(sm: SimModel, data: Any, result: Result, k: int = 0) -> None:
    """Put the hand at the plan's ``q[k]`` and the object at its ``object_pose[k]`` (zero velocities)."""
    mj = mujoco()
    data.qpos[sm.qpos_adr] = result.q[k]
    pose = result.object_pose[k]
    data.qpos[sm.object_qpos:sm.object_qpos + 3] = pose[:3]
    data.qpos[sm.object_qpos + 3:sm.object_qpos + 7] = [pose[6], pose[3], pose[4], pose[5]]
    data.qvel[:] = 0.0
    mj.mj_forward(sm.model, data)


def contact_readings(sm: SimModel, data: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each fingertip's normal force on the object [N] (summed over its MuJoCo contacts; 0 when not
    touching), the speed of the object's material point relative to the fingertip's, tangential to the
    contact [m/s], and how deep the fingertip sinks into the object [m] (0 when not touching)."""
    mj = mujoco()
    m = sm.model
    k = len(sm.tip_geoms)
    normal, slip, depth = np.zeros(k), np.zeros(k), np.zeros(k)
    index = {g: i for i, g in enumerate(sm.tip_geoms)}
    f6 = np.zeros(6)
    jac_o, jac_t = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for j in range(data.ncon):
        c = data.contact[j]
        pair = {int(c.geom1), int(c.geom2)}
        if sm.object_geom not in pair:
            continue
        other = (pair - {sm.object_geom}).pop() if len(pair) == 2 else None
        if other not in index:
            continue
        i = index[other]
        mj.mj_contactForce(m, data, j, f6)
        normal[i] += max(float(f6[0]), 0.0)
        depth[i] = max(depth[i], -float(c.dist))
        n = np.array(c.frame[:3])
        mj.mj_jac(m, data, jac_o, None, c.pos, sm.object_body)
        mj.mj_jac(m, data, jac_t, None, c.pos, int(m.geom_bodyid[other]))
        rel = (jac_o - jac_t) @ data.qvel
        slip[i] = max(slip[i], float(np.linalg.norm(rel - (rel @ n) * n)))
    return normal, slip, depth


def fingertip_overlap(sm: SimModel, data: Any) -> float:
    """The deepest overlap of two fingertips [m] (0 when none overlap): the plan does not model
    finger-finger contact, so its fingertips may pass through each other (MuJoCo's geoms do not collide)."""
    mj = mujoco()
    deepest = 0.0
    tips = sm.tip_geoms
    for a in range(len(tips)):
        for b in range(a + 1, len(tips)):
            dist = mj.mj_geomDistance(sm.model, data, tips[a], tips[b], 0.01, None)
            deepest = max(deepest, -float(dist))
    return deepest


def simulate(result: Result | str | Path, settings: SimSettings | None = None, **overrides: Any) -> Simulation:
    """Replay a plan in MuJoCo and measure it against the plan.

    Args:
        result: A :class:`handplan.Result` or the path of a plan (``.npz``).
        settings: How to replay it (:class:`SimSettings`; default: feedforward with the documented
            contact settings).
        **overrides: Fields of :class:`SimSettings` to change, e.g. ``mode="position"``, ``kp=300``.

    Returns:
        A :class:`Simulation`: the replay over time and its measures (``summary_dict()``, ``table()``,
        ``plot(folder)``).

    Raises:
        SimulationError: A plan without steps or forces, an object MuJoCo cannot simulate, a bad setting.
        ResultFormatError: The file is not a readable plan.
        MissingExtraError: Without MuJoCo (``pip install "handplan[sim]"``).
    """
    settings = _settings(settings, overrides)
    mj = mujoco()
    result = _load(result)
    check_plan(result)
    dt = result.dt
    settings, per_step, hold_samples = _aligned(settings, dt)
    ts = dt / per_step  # the MuJoCo step (settings.timestep within 1e-12)
    sm = build_model(result.meta, settings, result.path)
    hand = plan_hand(result.meta, sm.urdf)
    tau = feedforward_torques(result, hand) if settings.mode == "feedforward" else None
    ref = Reference(result, tau)
    data = mj.MjData(sm.model)
    initial_state(sm, data, result)
    N, k = result.n_steps, result.n_contacts
    K = hold_samples + N + 1
    times = (np.arange(K) - hold_samples) * dt
    pose = np.full((K, 7), np.nan)
    normal = np.full((K, k), np.nan)
    slip = np.full((K, k), np.nan)
    q_sim = np.full((K, result.n_joints), np.nan)
    overlap = np.full(K, np.nan)
    depth = np.full((K, k), np.nan)
    qadr = sm.qpos_adr
    oq = sm.object_qpos
    plan_pose = _plan_poses(result, hold_samples)
    t0 = time.perf_counter()

    def record(s: int) -> None:
        p = data.qpos[oq:oq + 7]
        pose[s] = [p[0], p[1], p[2], p[4], p[5], p[6], p[3]]
        normal[s], slip[s], depth[s] = contact_readings(sm, data)
        q_sim[s] = data.qpos[qadr]
        overlap[s] = fingertip_overlap(sm, data)

    record(0)
    stopped = _replay(mj, sm, data, ref, settings, times, per_step, ts, record, pose, plan_pose)
    wall = time.perf_counter() - t0
    return Simulation(result=result, settings=settings, t=times, object_pose=pose, plan_pose=plan_pose,
                      normal_force=normal, slip_speed=slip, penetration=depth, q=q_sim, fingertip_overlap=overlap,
                      stopped=stopped, wall_time=wall, model=sm)


def _settings(settings: SimSettings | None, overrides: dict) -> SimSettings:
    """``settings`` (default :class:`SimSettings`) with ``overrides``, checked."""
    import dataclasses

    names = {f.name for f in dataclasses.fields(SimSettings)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise SimulationError(f"unknown simulation setting {unknown[0]!r}; settings: {', '.join(sorted(names))}")
    settings = dataclasses.replace(settings or SimSettings(), **overrides) if overrides else (settings or SimSettings())
    settings.validate()
    return settings


def _aligned(settings: SimSettings, dt: float) -> tuple[SimSettings, int, int]:
    """``(settings, per_step, hold_samples)``: the timestep made a whole fraction of the plan's ``dt``
    (``per_step`` MuJoCo steps a plan step) and the hold a whole number of plan steps."""
    import dataclasses

    per_step = max(1, math.ceil(dt / settings.timestep - 1e-9))  # MuJoCo steps per plan step
    ts = dt / per_step
    if abs(ts - settings.timestep) > 1e-12:
        settings = dataclasses.replace(settings, timestep=ts)  # a whole number of MuJoCo steps per plan step
    hold_samples = int(round(settings.hold / dt))
    if abs(hold_samples * dt - settings.hold) > 1e-12:
        settings = dataclasses.replace(settings, hold=hold_samples * dt)  # a whole number of plan steps
    return settings, per_step, hold_samples


def _replay(mj: ModuleType, sm: SimModel, data: Any, ref: Reference, settings: SimSettings, times: np.ndarray,
            per_step: int, ts: float, record: Callable[[int], None], pose: np.ndarray,
            plan_pose: np.ndarray) -> dict | None:
    """Step MuJoCo through the plan's instants ``times[1:]`` (``per_step`` steps each, the servos on the
    reference, MuJoCo steps of ``ts``), ``record`` each one; the stop record when MuJoCo diverges or the
    object leaves the plan."""
    kp, kd = settings.kp, settings.kd
    dofs, qadr = sm.dof_adr, sm.qpos_adr
    for s in range(1, len(times)):
        for j in range(per_step):
            t = times[s - 1] + j * ts
            q_ref, qd_ref, ff = ref(t)
            data.qfrc_applied[dofs] = kp * (q_ref - data.qpos[qadr]) + kd * qd_ref + ff
            mj.mj_step(sm.model, data)
        if not np.all(np.isfinite(data.qpos)):
            return {"time": float(times[s]), "reason": "diverged",
                    "message": "MuJoCo's state diverged (try a smaller timestep or a softer servo)"}
        record(s)
        off = float(np.linalg.norm(pose[s, :3] - plan_pose[s, :3]))
        if off > settings.stop_error:
            return {"time": float(times[s]), "reason": "left",
                    "message": f"the object was {1e3 * off:.3g} mm off the plan (more than "
                               f"{1e3 * settings.stop_error:g} mm): replay stopped"}
    return None


def _plan_poses(result: Result, hold_samples: int) -> np.ndarray:
    """The plan's object pose at each recorded instant (the first pose during the hold)."""
    return np.concatenate((np.repeat(result.object_pose[:1], hold_samples, axis=0), result.object_pose))
