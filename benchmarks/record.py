"""Recording handplan's real runs: the step states, the chosen steps, the times, and the step's QPs.

:class:`RunRecorder` wraps, for one run, the planner's ``step_qp.prepare`` (the :class:`StepState` of
every step), ``selector.select`` (the step it chose, and the Problem I time: prepare + mode selection)
and, on the recorded steps, the QPs the step core solved:

- the **part QPs** of the split step (:class:`handplan.step.split.SplitStep`, the core whenever no user
  term couples the joint velocities with the forces), through its ``on_part`` hook: every kinematic QP
  (variables ``q'`` and the slip speeds) and every force QP (variables the contact forces ``F``, in the
  facet form of :meth:`SplitStep.force_problem`) that the core solved (parts it took from its per-step
  cache are not solved again and not recorded), with the path that solved it (``shortcut``,
  ``proxsuite``, ``dual``, ``daqp``, ``certificate``, ``phase1``, ``failed``), its status, its time and its
  answer (no multipliers: the hook gives none);
- the **joint step QPs** that ``step_qp.solver.solve`` solved (the path of coupled user terms, and the
  core's own fallbacks that call the solver), with ProxSuite's multipliers when a ProxSuite solve was
  accepted.

The hook is set only during recorded steps (it builds the force QP's solver-neutral form, which costs
time); the recorded steps' times include that, so ``python -m benchmarks`` records its QP test set in a
run of its own, not in the runs it times. The run's counts of the paths (``selector.split.stats``)
are kept whole (:attr:`RunRecord.paths`), and per step (:attr:`RunRecord.part_counts`: part QPs solved,
from the same counters). The wrappers only append to lists; they are removed after the run.

The QPs are saved as a test set (:func:`save_testset`), one ``.npz`` per run, readable with NumPy alone:
``meta`` (JSON: ``info``, and ``problems``, one record per problem with its sizes ``n, n_eq, n_in``, and
for the part QPs ``roles`` and, for force QPs, ``dirs``, ``mu``, ``facets_in``, ``facets_out`` and
``n_bounds``: what :mod:`benchmarks.qpbench` needs to replay the core's force shortcut) and,
for problem ``i``, the vectors ``{i}_g, {i}_b, {i}_l, {i}_u, {i}_lb, {i}_ub`` (ProxSuite's form, ``+-1e20``
for no bound) and the matrices ``H (n, n), A (n_eq, n), C (n_in, n)`` stored sparse: ``{i}_H`` the
non-zero values in row-major order and ``{i}_H_nz`` where they are (``np.packbits`` of the non-zero
mask; same for ``A`` and ``C``). Problems are in the order the planner solved them (the warm-start
replays of :mod:`benchmarks.qpbench` rely on it). :func:`load_testset` rebuilds the
:class:`handplan.step.backends.QPProblem`.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from handplan.step.backends import QPProblem

MODE_CODES = {0: "R", 1: "S", 2: "P", 3: "X", 4: "U"}  # roll, slide, pure-roll, relaxed, unloaded
FIELDS = ("H", "g", "A", "b", "C", "l", "u", "lb", "ub")
MATRICES = ("H", "A", "C")


def key_name(key) -> str:
    """``(0, 1, 4)`` -> ``"RSU"`` (roll, slide, pure-roll, relaXed bound, Unloaded); a key made of a mode
    tuple and a tag, e.g. ``((0, 1, 0), "hard")``, -> ``"RSR:hard"``."""
    try:
        return "".join(MODE_CODES.get(int(m), "?") for m in key)
    except (TypeError, ValueError):
        pass
    if isinstance(key, tuple) and key and isinstance(key[0], tuple):
        return key_name(key[0]) + "".join(f":{part}" for part in key[1:])
    return str(key)


#: Letters of the split step's per-contact roles (``handplan.step.split``): kinematic roll, pure roll, slide
#: along ``d``, free slip; force in the inscribed pyramid, on the sliding ray, in the circumscribed pyramid
#: (the relaxation), zero (unloaded).
KIN_CODES = {0: "R", 1: "P", 2: "S", 3: "F"}
FORCE_CODES = {0: "I", 1: "S", 2: "O", 3: "Z"}
PART_KINDS = ("kinematic", "force")


def part_key(kind: str, roles) -> str:
    """``("kinematic", (0, 0, 2))`` -> ``"kinematic:RRS"``; ``("force", (0, 0, 1))`` -> ``"force:IIS"``."""
    codes = KIN_CODES if kind == "kinematic" else FORCE_CODES
    return f"{kind}:" + "".join(codes.get(int(r), "?") for r in roles)


def key_kind(name: str) -> str:
    """``"kinematic"``, ``"force"`` or ``"joint"`` (a joint step QP) of a key name."""
    head = name.split(":", 1)[0]
    return head if head in PART_KINDS else "joint"


def key_contacts(name: str) -> int:
    """Number of contacts of a key name (``"RSR:hard"`` -> 3, ``"force:IIS"`` -> 3)."""
    parts = name.split(":")
    if parts[0] in PART_KINDS and len(parts) > 1:
        return len(parts[1])
    return len(parts[0])


@dataclass
class RecordedQP:
    """One step QP as the planner solved it."""

    qp: QPProblem
    meta: dict
    x: np.ndarray | None = None
    y: np.ndarray | None = None
    z: np.ndarray | None = None


@dataclass
class RunRecord:
    """What a recorded run gives the benchmark."""

    label: str
    states: list = field(default_factory=list)
    best: list = field(default_factory=list)
    t_problem1: list = field(default_factory=list)
    qps: list = field(default_factory=list)
    result: object = None
    wall: float = 0.0
    #: ``selector.split.stats`` over the run: part QPs solved by each path (every step).
    paths: dict = field(default_factory=dict)
    #: Part QPs solved in each step (from the same counters).
    part_counts: list = field(default_factory=list)
    #: Whether each step went through the split step (False: the joint QP of coupled user terms).
    split_steps: list = field(default_factory=list)

    @property
    def t_step(self) -> np.ndarray:
        """handplan's own step time (``solve_time`` of the plan: StepState, prepare, mode selection) [s]."""
        return np.asarray(self.result.solve_time, dtype=float)

    @property
    def qp_count(self) -> np.ndarray:
        return np.asarray(self.result.qp_count)

    @property
    def n_steps(self) -> int:
        return len(self.best)


class RunRecorder:
    """Runs a planner and records it (see the module docstring).

    Args:
        planner: A :class:`handplan.planner.Planner`.
        label: Name of the run (e.g. the preset).
        qp_steps: Steps whose QPs are recorded (a set, or a callable ``step -> bool``); ``None``: none.
        after_select: ``after_select(prep, selection, prepare_seconds)`` called after each mode
            selection, outside the timed part (e.g. to time another selector on the same step).
    """

    def __init__(self, planner, label: str, qp_steps=None, after_select=None):
        self.planner = planner
        self.label = label
        self.after_select = after_select
        if qp_steps is None:
            self.want = lambda s: False
        elif callable(qp_steps):
            self.want = qp_steps
        else:
            wanted = set(int(s) for s in qp_steps)
            self.want = lambda s: s in wanted

    def run(self, steps: int | None = None) -> RunRecord:
        pl = self.planner
        sq, selector, solver = pl.step_qp, pl.selector, pl.step_qp.solver
        split = getattr(selector, "split", None)
        rec = RunRecord(self.label)
        cur = {"step": -1, "call": 0, "t": 0.0, "parts0": 0, "dirs": None}
        orig_prepare, orig_select, orig_solve = sq.prepare, selector.select, solver.solve
        cache = getattr(solver, "_cache", None)
        stats0 = dict(split.stats) if split is not None else {}

        def n_parts():
            return sum(split.stats.values()) if split is not None else 0

        def prepare(state):
            t0 = time.perf_counter()
            prep = orig_prepare(state)
            cur["t"] = time.perf_counter() - t0
            cur["step"], cur["call"] = state.step, 0
            rec.states.append(state)
            if split is not None:
                # the hook only on recorded steps: it builds the force QP's solver-neutral form
                split.on_part = on_part if self.want(state.step) else None
                cur["parts0"] = n_parts()
            return prep

        def select(prep):
            t0 = time.perf_counter()
            sel = orig_select(prep)
            dt = time.perf_counter() - t0
            b = sel.best
            rec.t_problem1.append(cur["t"] + dt)
            rec.part_counts.append(n_parts() - cur["parts0"])
            rec.split_steps.append(bool(getattr(selector, "_split_now", False)))
            rec.best.append({"status": b.status, "modes": tuple(int(m) for m in b.modes), "objective": b.objective,
                             "qdot": None if b.qdot is None else np.array(b.qdot),
                             "force": None if b.force is None else np.array(b.force),
                             "directions": np.array(b.directions), "evaluated": sel.evaluated})
            if self.after_select is not None:
                self.after_select(prep, sel, cur["t"])
            return sel

        def solve(p, key=None):
            step = cur["step"]
            if not self.want(step):
                return orig_solve(p, key=key)
            t0 = time.perf_counter()
            sol = orig_solve(p, key=key)
            dt = time.perf_counter() - t0
            y = z = None
            if cache is not None and key is not None and sol.status == "solved" and sol.attempts \
                    and sol.attempts[-1] in ("warm", "cold"):
                entry = cache.get(key)
                if entry is not None:
                    y, z = np.array(entry[1].results.y), np.array(entry[1].results.z)
            meta = {"run": self.label, "step": int(step), "call": cur["call"], "key": key_name(key),
                    "n": int(p.H.shape[0]), "n_eq": int(p.A.shape[0]), "n_in": int(p.C.shape[0]),
                    "handplan_status": sol.status, "handplan_attempts": "+".join(sol.attempts),
                    "handplan_seconds": dt, "handplan_iterations": int(sol.iterations)}
            cur["call"] += 1
            rec.qps.append(RecordedQP(p, meta, None if sol.x is None else np.array(sol.x), y, z))
            return sol

        def force(roles, dirs):
            cur["dirs"] = dirs
            return orig_force(roles, dirs)

        def on_part(r):
            p = QPProblem(*(np.array(v, dtype=float) for v in r["qp"]))  # copies: the core may reuse its arrays
            kind = r["kind"]
            meta = {"run": self.label, "step": int(cur["step"]), "call": cur["call"],
                    "key": part_key(kind, r["roles"]), "roles": [int(v) for v in r["roles"]],
                    "n": int(p.H.shape[0]), "n_eq": int(p.A.shape[0]), "n_in": int(p.C.shape[0]),
                    "handplan_status": r["status"], "handplan_attempts": r["path"],
                    "handplan_seconds": float(r["seconds"]), "handplan_iterations": -1}
            if kind == "force":
                meta.update({"dirs": np.asarray(cur["dirs"], dtype=float).tolist(), "mu": float(split.sq.mu),
                             "facets_in": int(split.pyr_in[0].shape[1]) if split.pyr_in is not None else 0,
                             "facets_out": int(split.pyr_out[0].shape[1]) if split.pyr_out is not None else 0,
                             "n_bounds": int(split.Cf.shape[0])})
            cur["call"] += 1
            x = r["x"]
            rec.qps.append(RecordedQP(p, meta, None if x is None else np.array(x, dtype=float)))

        sq.prepare, selector.select, solver.solve = prepare, select, solve
        if split is not None:
            orig_force = split.force
            split.force = force
        t0 = time.perf_counter()
        try:
            rec.result = pl.run(steps=steps, on_stop="return")
        finally:
            del sq.prepare, selector.select, solver.solve
            if split is not None:
                del split.force
                split.on_part = None
        rec.wall = time.perf_counter() - t0
        if split is not None:
            rec.paths = {k: split.stats.get(k, 0) - stats0.get(k, 0) for k in split.stats}
        n = rec.result.n_steps
        # a step that failed has a state but no row in the plan
        rec.states, rec.best, rec.t_problem1 = rec.states[:n], rec.best[:n], rec.t_problem1[:n]
        rec.part_counts, rec.split_steps = rec.part_counts[:n], rec.split_steps[:n]
        return rec


# ----------------------------------------------------------------------------------------------------
def save_testset(path, qps: list[RecordedQP], info: dict | None = None) -> Path:
    """Write recorded QPs as one compressed ``.npz`` (format in the module docstring)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {}
    metas = []
    for i, r in enumerate(qps):
        for name, val in zip(FIELDS, r.qp):
            val = np.asarray(val, dtype=float)
            if name in MATRICES:
                flat = val.reshape(-1)
                mask = flat != 0
                arrays[f"{i}_{name}"] = flat[mask]
                arrays[f"{i}_{name}_nz"] = np.packbits(mask)
            else:
                arrays[f"{i}_{name}"] = val
        metas.append(r.meta)
    arrays["meta"] = np.array(json.dumps({"info": info or {}, "problems": metas}))
    np.savez_compressed(path, **arrays)
    return path


@dataclass
class TestProblem:
    """A problem of the test set."""

    name: str
    qp: QPProblem
    meta: dict


def problem_name(meta: dict) -> str:
    """``run/sSSScCC-KEY``: run, step, call within the step, mode assignment."""
    return f"{meta['run']}/s{meta['step']:03d}c{meta['call']:02d}-{meta['key']}"


def as_problems(qps: list[RecordedQP]) -> list[TestProblem]:
    """Recorded QPs as test-set problems (as :func:`load_testset` would return them)."""
    return [TestProblem(problem_name(r.meta), r.qp, r.meta) for r in qps]


def load_testset(path) -> tuple[list[TestProblem], dict]:
    """Read a file written by :func:`save_testset`: ``(problems, info)``."""
    path = Path(path)
    with np.load(path, allow_pickle=False) as d:
        meta = json.loads(str(d["meta"]))
        out = []
        for i, m in enumerate(meta["problems"]):
            shapes = {"H": (m["n"], m["n"]), "A": (m["n_eq"], m["n"]), "C": (m["n_in"], m["n"])}
            parts = []
            for name in FIELDS:
                if name in MATRICES:
                    M = np.zeros(shapes[name])
                    mask = np.unpackbits(d[f"{i}_{name}_nz"], count=M.size).astype(bool)
                    M.reshape(-1)[mask] = d[f"{i}_{name}"]
                    parts.append(M)
                else:
                    parts.append(np.array(d[f"{i}_{name}"], dtype=float))
            qp = QPProblem(*parts)
            out.append(TestProblem(problem_name(m), qp, m))
    return out, meta["info"]


def load_testsets(folder) -> list[TestProblem]:
    """Every test-set file of ``folder`` (sorted by name)."""
    out = []
    for f in sorted(Path(folder).glob("*.npz")):
        out += load_testset(f)[0]
    return out
