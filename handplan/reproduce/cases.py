"""The cases of the reproduction (:data:`CASES`, the friction sweep :data:`SWEEP_MU`) and their runs:
each plan saved as ``plans/<case>.npz`` (the sweep's in ``plans/sweep/``) and read back."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from handplan import paper
from handplan.reproduce.claims import joint_velocity_cost, qdot_difference
from handplan.reproduce.text import _fmt, _pct
from handplan.results import Result, sliding_share, sliding_share_per_contact

#: ``progress(case, done, total)`` after each planned step (:func:`handplan.reproduce.reproduce`).
Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class Case:
    """One planning case of the reproduction.

    Attributes:
        key: Name of its files (``plans/<key>.npz``, ``figures/<key>/``).
        objective: Objective preset (:mod:`handplan.step.objectives`).
        modes: ``"general"``, ``"rolling"`` or ``"pure-rolling"``.
        force_min: Normal-force floor [N].
        mu: Friction coefficient.
        paper: What it reproduces in the paper.
    """

    key: str
    objective: str
    modes: str
    force_min: float = 0.0
    mu: float = paper.MU
    paper: str = ""

    @property
    def label(self) -> str:
        """Name of the case in figure titles and tables."""
        floor = f", floor {self.force_min:g} N"
        mu = "" if self.mu == paper.MU else f", \u03bc = {self.mu:g}"
        return f"{self.objective}, {self.modes} modes{floor}{mu}"


#: The cases of the reproduction (the table in :mod:`handplan.reproduce`).
#:
#: :meta hide-value:
CASES = (
    Case("min-force", "min-force", "general", 0.0, paper="Figs. 7-9 (contact forces); Fig. 6"),
    Case("pure-rolling", "min-force", "pure-rolling", 0.0, paper="Figs. 10-12"),
    Case("pure-rolling-min-joint-velocity", "min-joint-velocity", "pure-rolling", 0.0,
         paper="pure rolling is unique whatever the objective"),
    Case("rolling-min-force", "min-force", "rolling", 0.0, paper="reference: rolling with free spin"),
    Case("rolling-min-joint-velocity", "min-joint-velocity", "rolling", 0.0,
         paper="reference: rolling with free spin"),
    Case("min-slip", "min-slip", "general", 0.0, paper="Figs. 13-15"),
    Case("min-joint-velocity", "min-joint-velocity", "general", 0.0, paper="Figs. 16-18"),
    Case("min-joint-velocity-floor-0.01", "min-joint-velocity", "general", 0.01,
         paper="Figs. 16-18 with a 0.01 N floor (docs/solver-notes.md: when sliding pays)"),
    Case("min-joint-acceleration", "min-joint-acceleration", "general", 0.0,
         paper="the min |q''| index mentioned after Figs. 16-18 (no figure)"),
)
#: Cases run as references for the claims: only their joint-velocity figures are drawn.
REFERENCE_CASES = ("pure-rolling-min-joint-velocity", "rolling-min-force", "rolling-min-joint-velocity")
#: Friction coefficients of the sweep (min-joint-velocity, general modes, floor 0 N).
SWEEP_MU = (0.2, 0.35, 0.5, 0.75, 1.0)

#: The cases compared with each other (``figures/comparison/``), those with steps.
COMPARED = ("min-force", "pure-rolling", "min-slip", "min-joint-velocity", "min-joint-velocity-floor-0.01",
            "min-joint-acceleration")


def compared(results: dict) -> list[str]:
    """The keys of :data:`COMPARED` whose plans have steps."""
    return [k for k in COMPARED if results[k].n_steps]


def _run_case(case: Case, steps: int, path: Path, progress: Progress | None) -> Result:
    planner = paper.paper_planner(case.objective, case.modes, force_min=case.force_min, mu=case.mu, steps=steps)
    cb = (lambda done, total: progress(case.key, done, total)) if progress is not None else None
    result = planner.run(steps=steps, out=None, on_stop="return", progress=cb)
    meta = dict(result.meta)
    meta["reproduce"] = {"case": case.key, "objective": case.objective, "modes": case.modes,
                         "force_min": case.force_min, "mu": case.mu}
    from handplan.results import read_result, write_result

    write_result(path, result.arrays, meta)
    return read_result(path)


def n_runs() -> int:
    """The number of runs: every case, then each friction coefficient of the sweep but the paper's."""
    return len(CASES) + sum(1 for mu in SWEEP_MU if mu != paper.MU)


def run_cases(root: Path, steps: int, progress: Progress | None, stage: Callable, say: Callable) -> dict[str, Result]:
    """Plan every case of :data:`CASES` into ``root/plans/``: ``{case key: Result}``."""
    results: dict[str, Result] = {}
    for k, case in enumerate(CASES, 1):
        stage("case", k, n_runs(), case.key)
        t0 = time.perf_counter()
        r = _run_case(case, steps, root / "plans" / f"{case.key}.npz", progress)
        results[case.key] = r
        stop = f", STOPPED at step {r.stopped['step']} ({r.stopped['reason']})" if r.stopped else ""
        say(f"[reproduce] {case.key}: {r.n_steps} steps in {time.perf_counter() - t0:.1f} s{stop}", flush=True)
    return results


def run_sweep(root: Path, steps: int, results: dict, progress: Progress | None, stage: Callable,
              say: Callable) -> list[dict]:
    """The friction sweep (:data:`SWEEP_MU`; the paper's coefficient reuses the ``min-joint-velocity``
    case): one dict of numbers per coefficient, its plan in ``root/plans/sweep/``."""
    sweep, sweep_results = [], []
    for mu in SWEEP_MU:
        if mu == paper.MU:
            r = results["min-joint-velocity"]  # the same run: reuse it
        else:
            case = Case(f"mu_{mu:g}", "min-joint-velocity", "general", 0.0, mu=mu)
            stage("case", len(CASES) + 1 + [m for m in SWEEP_MU if m != paper.MU].index(mu), n_runs(),
                  f"sweep mu={mu:g}")
            cb = (lambda c, d, t, mu=mu: progress(f"sweep mu={mu:g}", d, t)) if progress is not None else None
            r = _run_case(case, steps, root / "plans" / "sweep" / f"mu_{mu:g}.npz", cb)
        sweep_results.append(r)
        sweep.append({"mu": mu, "steps": r.n_steps, "stopped": r.stopped, "cost": joint_velocity_cost(r),
                      "sliding_share": sliding_share(r), "share_per_finger": sliding_share_per_contact(r).tolist(),
                      "fingers": r.finger_names,
                      "file": (root / "plans" / "sweep" / f"mu_{mu:g}.npz") if mu != paper.MU
                      else root / "plans" / "min-joint-velocity.npz"})
        say(f"[reproduce] sweep mu = {mu:g}: {r.n_steps} steps, sum |q'|^2 dt = {_fmt(sweep[-1]['cost'])}, "
            f"sliding {_pct(sweep[-1]['sliding_share'])}", flush=True)
    for s_, r in zip(sweep, sweep_results):
        s_["dqdot_vs_ref"] = qdot_difference(r, results["min-joint-velocity"])["max_abs"]
    return sweep
