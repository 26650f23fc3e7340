"""handplan's benchmark suite: ``python -m benchmarks -o DIR [--quick]``.

It measures the claim that exact mode selection over small QPs is faster than, and at least as good as,
the paper's nonlinear program, in the way qpbenchmark measures QP solvers:

1. a baseline run (handplan, all contacts rolling: one assignment a step) that every time is also
   divided by;
2. handplan's real runs of the paper's task for every objective preset, recording the step states, the
   steps it chose, its times, the paths of its step core, and the part QPs (kinematic and force) of
   some steps (:mod:`benchmarks.record`); the same task in the rolling and pure-rolling modes;
3. a slow exact reference on sampled steps: every assignment, a dense scan of the slip directions
   (:mod:`benchmarks.reference`);
4. the paper's Problem I as an NLP on the same states, solved by SLSQP and IPOPT, warm-started
   (:mod:`benchmarks.nlp`, :mod:`benchmarks.steps`);
5. the time per step against the number of contacts, 2 to 5, for full enumeration and local search
   (:mod:`benchmarks.scaling`, hands of :mod:`benchmarks.hands`);
6. QP solvers on the recorded part QPs (:mod:`benchmarks.qpbench`, metrics of :mod:`benchmarks.metrics`);
7. CSV files, plots and a Markdown report (:mod:`benchmarks.report`).

The committed test set is ``benchmarks/data/`` (written by a full run with ``--save-data``; the one in the
repository holds joint step QPs recorded from the earlier core, which solved one joint QP per assignment;
a run's own ``testset/`` holds the split step's part QPs).
"""

__all__ = ["main"]


def main(argv=None) -> int:
    from .__main__ import main as _main

    return _main(argv)
