"""The saved plan: the ``handplan-result/1`` file (``docs/result-format.md``).

One ``.npz`` that can be audited without handplan: SI units, palm (world) frame unless said otherwise.
State arrays have ``N+1`` rows (the state at each time), step arrays ``N`` rows (what the step from
``t[i]`` to ``t[i+1]`` decided). ``meta`` is a 0-d array holding one JSON string.

Files are written atomically: to a temporary file in the same folder, then renamed over the target, so
a crash never leaves a half-written result.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from handplan.exceptions import HandplanError

if TYPE_CHECKING:
    import pandas
from handplan.results.partfiles import SUFFIX as PART_SUFFIX
from handplan.results.partfiles import part_prefix, remove_stale_parts

FORMAT = "handplan-result/1"

#: State arrays (N+1 rows) and their trailing shapes ("n" joints, "k" contacts).
STATE_ARRAYS = {
    "t": (), "q": ("n",), "object_pose": (7,), "contact_point": ("k", 3), "object_normal": ("k", 3),
    "u_object": ("k", 2), "u_finger": ("k", 2), "psi": ("k",), "gap": ("k",),
}
#: Step arrays (N rows).
STEP_ARRAYS = {
    "qdot": ("n",), "object_twist": (6,), "object_accel": (6,), "contact_force": ("k", 3),
    "slip_velocity": ("k", 3), "spin": ("k",), "mode": ("k",), "objective": (), "solve_time": (),
}


class ResultFormatError(HandplanError):
    """A file is not a readable ``handplan-result/1`` plan."""


if TYPE_CHECKING:  # to a type checker, the attribute is the array it returns
    def _array_property(name: str, doc: str) -> np.ndarray: ...
else:
    def _array_property(name: str, doc: str) -> property:
        def get(self: Result) -> np.ndarray:
            return self.arrays[name]

        get.__name__ = name
        get.__doc__ = doc
        return property(get)


@dataclass(frozen=True, repr=False)
class Result:
    """A plan: the arrays and ``meta`` of a ``handplan-result/1`` file (``docs/result-format.md``).

    What :func:`handplan.plan`, :meth:`handplan.planner.Planner.run` and :func:`read_result` return.
    Every array of the format is an attribute (``result.q``, ``result.contact_force``...; ``N`` steps,
    ``n`` joints, ``k`` contacts): state arrays have ``N + 1`` rows, step arrays ``N``. ``meta`` is the
    decoded JSON, ``path`` the file (``None`` for a plan not saved). ``print(result.summary())`` tells
    what the plan decided; :meth:`to_csv` and :meth:`to_dataframe` export it as a table.
    """

    arrays: dict
    meta: dict
    path: Path | None = None

    # state arrays (N + 1 rows)
    t = _array_property("t", "Time of each state [s], shape (N+1,).")
    q = _array_property("q", "Joint angles [rad], shape (N+1, n), in ``meta['joint_names']`` order.")
    object_pose = _array_property("object_pose", "Object pose: position [m] then quaternion (x, y, z, w) in the palm "
                                  "frame, shape (N+1, 7).")
    contact_point = _array_property("contact_point", "Contact points [m] on the object, palm frame, shape (N+1, k, 3).")
    object_normal = _array_property("object_normal", "Object's outward unit normal at each contact, palm frame, "
                                    "shape (N+1, k, 3).")
    u_object = _array_property("u_object", "Contact coordinates on the object's surface chart, shape (N+1, k, 2).")
    u_finger = _array_property("u_finger", "Contact coordinates on each fingertip's surface chart, shape (N+1, k, 2).")
    psi = _array_property("psi", "Angle between the two surfaces' contact frames [rad], shape (N+1, k).")
    gap = _array_property("gap", "Signed gap between each fingertip and the object [m], shape (N+1, k).")
    # step arrays (N rows)
    qdot = _array_property("qdot", "Joint velocities of each step [rad/s], shape (N, n).")
    object_twist = _array_property("object_twist", "Object's spatial twist over each step (linear [m/s], angular "
                                   "[rad/s]), palm frame, shape (N, 6).")
    object_accel = _array_property("object_accel", "Object's acceleration (linear [m/s^2], angular [rad/s^2]), "
                                   "shape (N, 6).")
    contact_force = _array_property("contact_force", "Force of each fingertip on the object [N], palm frame, "
                                    "shape (N, k, 3).")
    slip_velocity = _array_property("slip_velocity", "Sliding velocity of each contact [m/s], palm frame, "
                                    "shape (N, k, 3).")
    spin = _array_property("spin", "Spin of each contact about its normal [rad/s], shape (N, k).")
    mode = _array_property("mode", "Contact mode of each step, an index into :attr:`mode_names`, shape (N, k).")
    objective = _array_property("objective", "Objective value of each step's QP, shape (N,).")
    solve_time = _array_property("solve_time", "Wall time of each step's QPs [s], shape (N,).")

    @property
    def contact_drift(self) -> np.ndarray | None:
        """Distance between the integrated and the re-anchored contact coordinates, shape (N, k, 2)
        (``None`` in a file without it)."""
        return self.arrays.get("contact_drift")

    @property
    def active(self) -> np.ndarray:
        """Whether each contact is held in each step (in that step's QP), booleans of shape (N, k); all true
        for a plan written before finger gaiting (a file without ``active``). Rows past the plan's ``N``
        steps (a plan cut short in memory, its arrays sliced alike) are not read."""
        a = self.arrays.get("active")
        N, k = self.n_steps, self.n_contacts
        if a is None:
            return np.ones((N, k), dtype=bool)
        return np.asarray(a, dtype=bool).reshape(-1, k)[:N]

    @property
    def state_active(self) -> np.ndarray:
        """Whether each saved state row is a contact (the fingertip on the object, ``gap`` within the contact
        tolerance), shape (N+1, k): row ``s`` is one when the contact is held in step ``s`` or in step ``s - 1``
        (the state a held step ends in). The other rows of a released finger hold the closest-point pair and
        its clearance (``docs/result-format.md``)."""
        a = self.active
        out = np.zeros((a.shape[0] + 1, a.shape[1]), dtype=bool)
        out[:-1] |= a
        out[1:] |= a
        if a.shape[0] == 0:
            out[:] = True
        return out

    @property
    def gaits(self) -> list:
        """The executed gaits, ``meta["gait"]`` (``[]`` for a plan without): one dict a release with
        ``contact``, ``finger``, ``release_step``, ``touchdown_step``, ``u_object``, ``u_finger``, ``reason``,
        ``clearance`` (``docs/result-format.md``)."""
        return list(self.meta.get("gait") or [])

    @property
    def qp_count(self) -> np.ndarray | None:
        """Number of QPs solved at each step, shape (N,) (``None`` in a file without it)."""
        return self.arrays.get("qp_count")

    def grip(self) -> dict:
        """The grip figures of each step (:mod:`handplan.results.stability`): ``normal_force`` (N, k) [N],
        ``cone_margin``
        (N, k) [N] (distance of each force from the friction cone's edge), ``min_normal_force`` and
        ``min_cone_margin`` (N,) [N]. The saved arrays when the file has them, else recomputed from
        ``contact_force``, ``object_normal`` and ``meta.mu`` (files written before they were saved)."""
        from handplan.results.stability import grip_from_plan

        out = grip_from_plan(self.contact_force, self.object_normal, float(self.meta.get("mu", 0.0)))
        for key in ("cone_margin", "min_normal_force", "min_cone_margin"):
            if key in self.arrays:
                out[key] = self.arrays[key]
        return out

    @property
    def cone_margin(self) -> np.ndarray:
        """Distance of each contact force from the edge of the friction cone [N], shape (N, k): positive
        inside, 0 on the edge (sliding or unloaded) (:meth:`grip`)."""
        return self.grip()["cone_margin"]

    @property
    def min_normal_force(self) -> np.ndarray:
        """Smallest normal force of each step over the contacts [N], shape (N,) (:meth:`grip`)."""
        return self.grip()["min_normal_force"]

    @property
    def min_cone_margin(self) -> np.ndarray:
        """Smallest cone margin of each step over the contacts [N], shape (N,) (:meth:`grip`)."""
        return self.grip()["min_cone_margin"]

    @property
    def n_steps(self) -> int:
        """Number of steps N."""
        return int(self.arrays["qdot"].shape[0])

    @property
    def n_contacts(self) -> int:
        """Number of contacts k."""
        return int(self.arrays["gap"].shape[1])

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return int(self.arrays["q"].shape[1])

    @property
    def dt(self) -> float:
        """Time step [s]."""
        return float(self.meta["dt"])

    @property
    def mode_names(self) -> list:
        """Names of the contact modes, indexed by ``mode``."""
        return list(self.meta["mode_names"])

    @property
    def stopped(self) -> dict | None:
        """``meta.stopped``: ``{"step", "time", "reason", "message"}`` when the run stopped early."""
        return self.meta.get("stopped")

    @property
    def finger_names(self) -> list:
        """Finger names in contact order."""
        return [f.get("name", f["link"]) for f in self.meta["fingertips"]]

    @property
    def joint_names(self) -> list:
        """Joint names in the order of the columns of ``q`` and ``qdot``."""
        return list(self.meta.get("joint_names", []))

    @classmethod
    def load(cls, path: str | os.PathLike) -> Result:
        """Read a result file (:func:`read_result`)."""
        return read_result(path)

    # --- what the plan decided -------------------------------------------------------------------
    def __repr__(self) -> str:
        N = self.n_steps
        parts = [f"{N} steps", f"{self.n_contacts} contacts", f"{self.n_joints} joints",
                 f"t = 0..{N * self.dt:.4g} s", f"solver {self.meta.get('solver', '?')}"]
        if self.stopped:
            parts.append(f"stopped at step {self.stopped.get('step')} ({self.stopped.get('reason')})")
        if self.path is not None:
            parts.append(f"path={str(self.path)!r}")
        return f"Result({', '.join(parts)})"

    def summary_dict(self) -> dict:
        """The plan's key numbers as plain JSON values (what ``handplan run --json`` prints).

        Keys: ``steps``, ``steps_requested``, ``duration`` [s], ``contacts``, ``joints``, ``fingers``,
        ``solver``, ``mode_share`` (share of contact-steps per mode name), ``max_abs_gap`` [m],
        ``median_step_time`` [s], ``joint_velocity_cost`` (:math:`\\sum |\\dot q|^2 dt` [rad^2/s]), ``max_normal_force``
        [N], ``min_normal_force`` (the plan's smallest normal force [N]), ``min_normal_force_finger`` (whose),
        ``min_cone_margin`` (the smallest distance of a force from the friction cone's edge [N]), each over
        the held contacts (``max_abs_gap``: the contact states, :attr:`state_active`), ``gaits`` (the number
        of releases), ``min_clearance`` (the smallest saved gap of a released fingertip [m], ``None``
        without one),
        ``stopped`` (``meta.stopped`` or ``None``), ``path``.
        """
        N, k = self.n_steps, self.n_contacts
        names = self.mode_names
        share = {}
        if N and k:
            counts = np.bincount(self.mode.reshape(-1).astype(np.int64), minlength=len(names))
            share = {(names[i] if i < len(names) else f"mode {i}"): float(c / (N * k))
                     for i, c in enumerate(counts) if c}
        normal = normal_force(self)
        active = self.active
        held = np.where(active, normal, np.inf)  # a released contact carries no force: not the weakest grip
        grip = self.grip() if N else None
        weakest = int(np.argmin(held.min(axis=0))) if normal.size else None
        gaps = np.abs(self.gap)[self.state_active] if self.gap.size else np.zeros(0)
        margins = np.where(active, grip["cone_margin"], np.inf) if grip is not None else None
        return {
            "steps": N,
            "steps_requested": self.meta.get("steps_requested"),
            "duration": N * self.dt,
            "contacts": k,
            "joints": self.n_joints,
            "fingers": self.finger_names,
            "solver": self.meta.get("solver"),
            "mode_share": share,
            "max_abs_gap": float(gaps.max()) if gaps.size else 0.0,
            "median_step_time": float(np.median(self.solve_time)) if N else None,
            "joint_velocity_cost": float(np.sum(self.qdot ** 2) * self.dt),
            "max_normal_force": float(normal.max()) if normal.size else None,
            "min_normal_force": float(held.min()) if normal.size else None,
            "min_normal_force_finger": self.finger_names[weakest] if weakest is not None else None,
            "min_cone_margin": float(margins.min()) if margins is not None else None,  # (set with grip)
            "gaits": len(self.gaits),
            "min_clearance": _min_clearance(self),
            "stopped": self.stopped,
            "path": None if self.path is None else str(self.path),
        }

    def summary(self) -> str:
        """A few lines for a person: steps, contact modes, gap, step time, cost, why it stopped."""
        d = self.summary_dict()
        lines = [f"{d['steps']} steps ({d['duration']:.3g} s of motion), {d['contacts']} contacts, "
                 f"{d['joints']} joints, solver {d['solver']}"]
        if d["steps"]:
            used = ", ".join(f"{name} {100 * s:.1f}%" for name, s in d["mode_share"].items())
            lines.append(f"contact modes: {used} of contact-steps")
            lines.append(f"max |gap|: {d['max_abs_gap']:.3g} m; "
                         f"median step time: {1e3 * d['median_step_time']:.3g} ms; "
                         f"sum |qdot|^2 dt: {d['joint_velocity_cost']:.4g} rad^2/s")
            lines.append(f"grip: smallest normal force {d['min_normal_force']:.4g} N ({d['min_normal_force_finger']}), "
                         f"smallest distance from the friction cone's edge {d['min_cone_margin']:.4g} N")
        gaits = self.gait_summary(d)
        if gaits:
            lines.append(gaits)
        if self.stopped:
            s = self.stopped
            lines.append(f"STOPPED at step {s.get('step')} (t = {float(s.get('time') or 0.0):.4g} s): "
                         f"{s.get('message')}")
        if self.path is not None:
            lines.append(f"result: {self.path}")
        return "\n".join(lines)

    def gait_summary(self, d: dict | None = None) -> str | None:
        """The summary's line on finger gaiting (releases per finger, the smallest clearance of a moving
        fingertip), or ``None`` for a plan without gaits; ``d``: :meth:`summary_dict` when already made."""
        d = self.summary_dict() if d is None else d
        if not d.get("gaits"):
            return None
        per: dict[str, int] = {}
        for g in self.gaits:
            per[g["finger"]] = per.get(g["finger"], 0) + 1
        clear = "" if d["min_clearance"] is None else \
            f"; smallest clearance of a moving fingertip {1e3 * d['min_clearance']:.3g} mm"
        return f"gaits: {d['gaits']} ({', '.join(f'{f} {n}' for f, n in per.items())}){clear}"

    # --- export ----------------------------------------------------------------------------------
    def table(self) -> dict:
        """The plan as columns of one table, ``{name: 1-D array}``, one row per state (``N + 1`` rows).

        Row ``i`` holds the state at ``t[i]`` and the step that leaves it (``t[i]`` to ``t[i+1]``); the
        step columns of the last row are NaN. Names: ``t``; ``q.<joint>``, ``qdot.<joint>``;
        ``object_pose.{x,y,z,qx,qy,qz,qw}``, ``object_twist.{vx,vy,vz,wx,wy,wz}``,
        ``object_accel.{ax,ay,az,alphax,alphay,alphaz}``; per contact ``<array>.<finger>`` and, for
        vectors, ``<array>.<finger>.{x,y,z}`` (``u_object``/``u_finger``: ``.u1``, ``.u2``); ``mode.<finger>``
        is the mode name; ``objective``, ``solve_time``.
        """
        N = self.n_steps
        joints = self.joint_names or [str(j) for j in range(self.n_joints)]
        fingers = self.finger_names
        comps: dict[Any, tuple[str, ...]] = {3: ("x", "y", "z"), 2: ("u1", "u2")}
        named = {"object_pose": ("x", "y", "z", "qx", "qy", "qz", "qw"),
                 "object_twist": ("vx", "vy", "vz", "wx", "wy", "wz"),
                 "object_accel": ("ax", "ay", "az", "alphax", "alphay", "alphaz")}
        cols: dict = {}

        def pad(values: np.ndarray) -> np.ndarray:  # step rows (N) to N + 1 rows
            values = np.asarray(values, dtype=float)
            return np.concatenate((values, np.full((1, *values.shape[1:]), np.nan)))

        for table, rows in ((STATE_ARRAYS, N + 1), (STEP_ARRAYS, N)):
            for name, tail in table.items():
                if name == "mode":
                    continue
                a = self.arrays[name]
                a = a.astype(float) if rows == N + 1 else pad(a)
                if tail == ():
                    cols[name] = a
                elif tail == ("n",):
                    for j, jn in enumerate(joints):
                        cols[f"{name}.{jn}"] = a[:, j]
                elif name in named:
                    for j, c in enumerate(named[name]):
                        cols[f"{name}.{c}"] = a[:, j]
                elif tail == ("k",):
                    for i, f in enumerate(fingers):
                        cols[f"{name}.{f}"] = a[:, i]
                else:
                    for i, f in enumerate(fingers):
                        for j, c in enumerate(comps[tail[1]]):
                            cols[f"{name}.{f}.{c}"] = a[:, i, j]
        names = self.mode_names
        for i, f in enumerate(fingers):
            cols[f"mode.{f}"] = np.array([names[m] if 0 <= m < len(names) else str(m) for m in self.mode[:, i]] + [""],
                                         dtype=object)
        return cols

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write :meth:`table` as CSV (a header line, then ``N + 1`` rows; no pandas needed).

        Returns:
            The path written.
        """
        import csv

        path = Path(path)
        cols = self.table()
        names = list(cols)
        with open(path, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(names)
            for i in range(self.n_steps + 1):
                w.writerow(["" if isinstance(v, float) and np.isnan(v) else
                            (repr(float(v)) if isinstance(v, (float, np.floating)) else v)
                            for v in (cols[n][i] for n in names)])
        return path

    def to_dataframe(self) -> pandas.DataFrame:
        """:meth:`table` as a pandas DataFrame indexed by ``t`` (pandas is optional: ``pip install
        "handplan[pandas]"``).

        Raises:
            MissingExtraError: Without pandas.
        """
        from handplan.exceptions import require

        pd = require("pandas", "Result.to_dataframe()", "pandas")
        return pd.DataFrame(self.table()).set_index("t")


# --- analysis shared by the plots, the reproduction, sweeps, the simulation and the tests ----------
def _min_clearance(r: Result) -> float | None:
    """The smallest saved gap of a released fingertip (the state rows that are not contacts) [m], or
    ``None`` when no contact was released."""
    free = ~r.state_active
    return float(r.gap[free].min()) if free.any() else None


def normal_force(r: Result) -> np.ndarray:
    r"""Normal force of each contact in each step [N], shape (N, k): :math:`F_n = -F\cdot n_o`, the
    fingertip's force on the object against the object's outward normal at the start of the step
    (the ``normal_force`` of :meth:`Result.grip`)."""
    return -np.einsum("ikj,ikj->ik", r.contact_force, r.object_normal[:-1])


def sliding(r: Result) -> np.ndarray:
    """Whether each contact slides (mode ``slide``) in each step, booleans of shape (N, k); all false in
    a plan whose ``mode_names`` have no ``slide``."""
    names = r.mode_names
    if "slide" not in names:
        return np.zeros(r.mode.shape, dtype=bool)
    return r.mode == names.index("slide")


def sliding_share(r: Result) -> float:
    """Share of the contact-steps in which the contact slides, in [0, 1] (0 for a plan of no steps)."""
    if r.n_steps == 0:
        return 0.0
    return float(np.mean(sliding(r)))


def sliding_share_per_contact(r: Result) -> np.ndarray:
    """Share of the steps in which each contact slides, shape (k,), in [0, 1] (zeros for no steps)."""
    if r.n_steps == 0:
        return np.zeros(r.n_contacts)
    return np.mean(sliding(r), axis=0)


def write_result(path: str | os.PathLike, arrays: dict, meta: dict) -> Path:
    """Write a plan atomically.

    Args:
        path: Target ``.npz`` path.
        arrays: Every array of :data:`STATE_ARRAYS` and :data:`STEP_ARRAYS` (extra arrays allowed).
        meta: The ``meta`` dictionary (``format`` is set here).

    Returns:
        The path written.
    """
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"format": FORMAT, **meta}
    payload: dict[str, Any] = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
    payload["meta"] = np.array(json.dumps(meta, sort_keys=True))
    remove_stale_parts(path)  # the .part files a killed run left for this target (handplan.results.partfiles)
    fd, tmp = tempfile.mkstemp(prefix=part_prefix(path), suffix=PART_SUFFIX, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **payload)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600 files; results are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def read_result(path: str | os.PathLike, extra: bool | Sequence[str] = ()) -> Result:
    """Read a ``handplan-result/1`` file, checked first (:func:`handplan.results.check.load_checked`).

    Args:
        path: The ``.npz`` file.
        extra: Arrays beyond the format to read too (names, or ``True`` for all); others are not read.

    Raises:
        ResultFormatError: If the file is missing, not an ``.npz``, not of this format, or an array's
            dtype, shape, values or declared size, or ``meta``'s type or depth, are not the format's.
    """
    from handplan.results.check import load_checked

    path = Path(path)
    arrays, meta = load_checked(path, extra)
    return Result(arrays, meta, path)
