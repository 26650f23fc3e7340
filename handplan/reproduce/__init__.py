r"""Reproduce the paper's section 6 and compare its claims with handplan's numbers.

:func:`reproduce` plans every case of the section with :func:`handplan.paper.paper_planner`, saves the
plans (``plans/<case>.npz``) and their figures (``figures/<case>/``, :mod:`handplan.plots`), runs a
short friction sweep, and writes ``report.md``: the figures in the paper's layout, the paper's claims
beside the measured numbers with a verdict each, and the choices the paper leaves open with the values
used. Every number in the report is computed here from the plans, so regenerating the report from
the same code gives the same text (solver wall times are left out for that reason).

Cases (:data:`CASES`); every run uses the paper's task (``docs/paper-task.md``) with a normal-force floor of
0 N unless said:

=================================== ====================== ============ ====================================
case                                objective              modes        paper
=================================== ====================== ============ ====================================
``min-force``                       min-force              general      Figs. 7-9 (forces), Fig. 6 (profile)
``pure-rolling``                    min-force              pure-rolling Figs. 10-12
``pure-rolling-min-joint-velocity`` min-joint-velocity     pure-rolling "unique whatever the objective"
``rolling-min-force``               min-force              rolling      (spin free, no slip: a reference)
``rolling-min-joint-velocity``      min-joint-velocity     rolling      (spin free, no slip: a reference)
``min-slip``                        min-slip               general      Figs. 13-15
``min-joint-velocity``              min-joint-velocity     general      Figs. 16-18
``min-joint-velocity-floor-0.01``   min-joint-velocity     general      Figs. 16-18 with a 0.01 N floor
``min-joint-acceleration``          min-joint-acceleration general      the text after Figs. 16-18
=================================== ====================== ============ ====================================

Friction sweep (:data:`SWEEP_MU`): ``min-joint-velocity``, general modes, floor 0 N, for each
:math:`\mu`.

Modules: :mod:`~handplan.reproduce.cases` (the cases and their runs), :mod:`~handplan.reproduce.claims`
(the measures and the paper's claims), :mod:`~handplan.reproduce.figures`, :mod:`~handplan.reproduce.report`
(``report.md`` and ``summary.json``) and :mod:`~handplan.reproduce.text` (numbers as the report writes them).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from handplan import paper
from handplan.exceptions import HandplanError
from handplan.folders import output_folder
from handplan.plots.common import _formats
from handplan.reproduce.cases import CASES, REFERENCE_CASES, SWEEP_MU, Case, run_cases, run_sweep
from handplan.reproduce.claims import (
    CONTRADICTED,
    DIFFER_TOL,
    JUMP_FACTOR,
    LOWER_RATIO,
    NOT_MEASURED,
    SIMILAR_RTOL,
    SUPPORTED,
    UNIQUE_TOL,
    claim_inertia,
    claim_objectives_differ,
    claim_similar,
    claim_sliding_lowers,
    claim_unique,
    claim_weight,
    first_slide_time,
    floor_of,
    force_cost,
    inertial_jumps,
    joint_velocity_cost,
    paper_claims,
    qdot_difference,
    sliding_normal_force,
)
from handplan.reproduce.figures import draw_figures
from handplan.reproduce.report import write_report, write_summary
from handplan.reproduce.text import QDOT_NOISE, SLIP_NOISE
from handplan.results import sliding_share


class ReproduceError(HandplanError):
    """The reproduction cannot run (bad argument, unwritable folder)."""


def reproduce(outdir: str | os.PathLike, steps: int | None = None,
              progress: Callable[[str, int, int], None] | None = None,
              formats: str | Sequence[str] = ("png", "svg"), verbose: bool = True,
              stages: Callable[[str, int, int, str], None] | None = None) -> Path:
    """Reproduce the paper's section 6 in ``outdir`` and write ``outdir/report.md``.

    Args:
        outdir: Output folder (created if needed): ``plans/`` (the ``.npz`` plans, ``plans/sweep/``
            the friction sweep), ``figures/`` (per case, ``comparison/``, ``friction_sweep``),
            ``summary.json`` (every number of the report) and ``report.md``.
        steps: Number of steps of every run (default the paper's 200, i.e. 1 s). A smaller number plans
            the first ``steps`` steps of the same profile (a shortened horizon): claims that need a
            phase beyond it are reported "not measured".
        progress: ``progress(case, done, total)`` after each planned step of each run (``case`` is the
            case key or ``"sweep mu=<mu>"``).
        formats: Figure formats (:data:`handplan.plots.SUPPORTED_FORMATS`).
        verbose: Print the key numbers.
        stages: ``stages(stage, k, n, label)``: ``("case", k, n, key)`` before the k-th of the n runs
            (k from 1), then ``("figures", k, n, what)`` after each of the n groups of figures.

    Returns:
        The path of ``report.md``.

    Raises:
        ReproduceError: Bad ``steps``, unwritable ``outdir``.
        handplan.plots.PlotError: Bad ``formats``.
    """
    steps = _check_steps(steps)
    formats = _formats(formats)
    root = _output_folder(outdir)
    say = print if verbose else (lambda *a, **k: None)
    stage = stages if stages is not None else (lambda *a: None)
    t_start = time.perf_counter()
    results = run_cases(root, steps, progress, stage, say)
    sweep = run_sweep(root, steps, results, progress, stage, say)
    written = draw_figures(results, sweep, root / "figures", formats, stage)
    claims = paper_claims(results, complete=steps >= paper.STEPS)
    report = write_report(root, steps, results, sweep, claims, formats)
    write_summary(root, steps, results, sweep, claims)
    say("[reproduce] claims:")
    for i, (claim, res) in enumerate(claims, 1):
        say(f"  {i}. {res['verdict'].upper()}: {claim}\n     {res['measure']}")
    say(f"[reproduce] {len(written)} figure files; report {report} ({time.perf_counter() - t_start:.0f} s)")
    return report


def _check_steps(steps: object) -> int:
    """``steps`` as an int (default the paper's); :class:`ReproduceError` unless a whole number >= 1."""
    if steps is None:
        steps = paper.STEPS
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ReproduceError(f"steps must be a whole number of steps >= 1, got {steps!r}")
    return int(steps)


def _output_folder(outdir: str | os.PathLike) -> Path:
    """``outdir`` with ``plans/sweep/`` and ``figures/`` in it (created); :class:`ReproduceError` if it cannot be."""
    return output_folder(outdir, ReproduceError, "reproduction", subfolders=("plans/sweep", "figures"))


__all__ = ["reproduce", "CASES", "SWEEP_MU", "Case", "ReproduceError", "claim_weight", "claim_inertia",
           "claim_unique", "claim_sliding_lowers", "claim_objectives_differ", "claim_similar", "inertial_jumps",
           "joint_velocity_cost", "force_cost", "sliding_share", "qdot_difference",
           # also importable from here, as before the split: the reference cases, the criteria and the verdicts
           "REFERENCE_CASES", "UNIQUE_TOL", "DIFFER_TOL", "SIMILAR_RTOL", "JUMP_FACTOR", "LOWER_RATIO", "QDOT_NOISE",
           "SLIP_NOISE", "SUPPORTED", "CONTRADICTED", "NOT_MEASURED", "first_slide_time", "sliding_normal_force",
           "floor_of"]
