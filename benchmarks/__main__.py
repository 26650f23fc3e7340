"""``python -m benchmarks -o DIR [--quick]``: run the benchmark suite and write its report in DIR.

Writes ``DIR/report.md`` (tables, plots, environment, verdict on issue 12's targets), the CSV files behind it,
``DIR/figures/*.png`` and the recorded test set ``DIR/testset/*.npz``. Exit code 0 when the suite ran
(whatever the targets say), 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import gc
import json
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"
PRESETS = ("min-force", "min-slip", "min-joint-velocity", "min-joint-acceleration")


@dataclass
class Config:
    """What a run does (``--quick`` shrinks it; tests shrink it further)."""

    steps: int = 200
    presets: tuple = PRESETS
    qp_steps: tuple = (20, 21, 100, 101, 170, 171)
    literal_forms_preset: str = "min-joint-velocity"
    literal_forms: tuple = ("paper", "split")
    literal_ipopt_max_iter: int = 200
    scaling_contacts: tuple = (2, 3, 4, 5)
    scaling_steps: int = 12
    scaling_qp_steps: tuple = (10,)
    scaling_qp_contacts: tuple = (4, 5)
    qp_solvers: tuple | None = None
    qp_max_problems: int | None = None
    baseline_steps: int = 200
    rolling_modes: tuple = ("rolling", "pure-rolling")
    reference_every: int = 10
    reference_scan: int = 72
    quick: bool = False
    extra: dict = field(default_factory=dict)


def quick_config() -> Config:
    return Config(steps=40, qp_steps=(0, 1, 30, 31), scaling_steps=4, scaling_qp_steps=(2, 3), baseline_steps=40,
                  reference_every=20, quick=True)


def _parse(argv):
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", required=True, help="output folder")
    ap.add_argument("--quick", action="store_true", help="a short run (40 steps a preset, 4 scaling steps)")
    ap.add_argument("--steps", type=int, help="steps of each preset's run")
    ap.add_argument("--presets", help="comma-separated objective presets")
    ap.add_argument("--qp-steps", help="comma-separated steps whose QPs are recorded")
    ap.add_argument("--scaling-contacts", help="comma-separated numbers of contacts (2-5)")
    ap.add_argument("--scaling-steps", type=int, help="steps of each scaling run")
    ap.add_argument("--qp-solvers", help="comma-separated qpsolvers backends (default: every open-source one)")
    ap.add_argument("--qp-max-problems", type=int, help="use at most this many test-set QPs (evenly spaced)")
    ap.add_argument("--no-literal-forms", action="store_true", help="skip the paper's literal NLP forms")
    ap.add_argument("--reference-every", type=int,
                    help="run the slow exact reference on every N-th step of each preset (0: not at all; default 10)")
    ap.add_argument("--reference-scan", type=int, help="slip-direction angles of the reference's scan (default 72)")
    ap.add_argument("--testset", help="also benchmark the QP solvers on this test-set folder (e.g. benchmarks/data)")
    ap.add_argument("--save-data", action="store_true", help="write the recorded test set to benchmarks/data/")
    ap.add_argument("--docs", help="also write the report to this Markdown file (figures to benchmarks/figures/)")
    return ap.parse_args(argv)


def _ints(text):
    return tuple(int(v) for v in text.split(",") if v.strip())


def main(argv=None) -> int:
    args = _parse(sys.argv[1:] if argv is None else argv)
    cfg = quick_config() if args.quick else Config()
    if args.steps:
        cfg.steps = args.steps
        cfg.baseline_steps = min(cfg.baseline_steps, max(args.steps, 1))
    if args.presets:
        cfg.presets = tuple(p.strip() for p in args.presets.split(",") if p.strip())
        unknown = [p for p in cfg.presets if p not in PRESETS]
        if unknown:
            print(f"unknown preset(s): {', '.join(unknown)}; choose from {', '.join(PRESETS)}", file=sys.stderr)
            return 2
    if args.qp_steps:
        cfg.qp_steps = _ints(args.qp_steps)
    if args.scaling_contacts:
        cfg.scaling_contacts = _ints(args.scaling_contacts)
        if any(k not in (2, 3, 4, 5) for k in cfg.scaling_contacts):
            print("--scaling-contacts takes numbers from 2 to 5", file=sys.stderr)
            return 2
    if args.scaling_steps:
        cfg.scaling_steps = args.scaling_steps
        cfg.scaling_qp_steps = tuple(s for s in cfg.scaling_qp_steps if s < args.scaling_steps) or (0,)
    if args.qp_solvers:
        cfg.qp_solvers = tuple(s.strip() for s in args.qp_solvers.split(",") if s.strip())
    if args.qp_max_problems:
        cfg.qp_max_problems = args.qp_max_problems
    if args.no_literal_forms:
        cfg.literal_forms = ()
    if args.reference_every is not None:
        if args.reference_every < 0:
            print("--reference-every takes a number >= 0", file=sys.stderr)
            return 2
        cfg.reference_every = args.reference_every
    if args.reference_scan is not None:
        if args.reference_scan < 4:
            print("--reference-scan takes a number >= 4", file=sys.stderr)
            return 2
        cfg.reference_scan = args.reference_scan
    if not any(st < cfg.steps for st in cfg.qp_steps):  # record something even on a short run
        cfg.qp_steps = tuple(range(min(2, cfg.steps)))
    if cfg.literal_forms_preset not in cfg.presets:
        cfg.literal_forms_preset = cfg.presets[0]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    run(cfg, out, testset=args.testset, save_data=args.save_data, docs=args.docs)
    return 0


def run(cfg: Config, out: Path, testset=None, save_data=False, docs=None) -> dict:
    from .env import describe, limit_threads, load_average

    limited = limit_threads(1)
    import numpy as np

    from handplan.paper import paper_planner

    from . import qpbench, report, scaling
    from . import reference as REF
    from . import steps as S
    from .record import RunRecorder, as_problems, load_testsets, save_testset

    t_start = time.perf_counter()
    cpu_start = time.process_time()
    logf = open(out / "log.txt", "w")

    def log(msg):
        print(msg, flush=True)
        logf.write(msg + "\n")
        logf.flush()

    env = describe(ROOT)
    env["blas_threads_limited"] = limited
    env["config"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()}
    log(f"handplan benchmarks -> {out} ({'quick' if cfg.quick else 'full'}); CPU {env['cpu'].get('Model name')}, "
        f"load {env['load_average']}")

    # 1. baseline
    def quiet_heap():
        # the benchmark's own records (every QP of the recorded steps, the runs so far) would make the
        # collector's full passes ~50 ms pauses inside a timed step: they are moved out of its reach before
        # each timed run (the collector stays on for what the run allocates), as timeit keeps it out of timings
        gc.collect()
        gc.freeze()

    def baseline():
        pl = paper_planner("min-joint-velocity", modes="rolling", steps=cfg.baseline_steps)
        quiet_heap()
        res = pl.run(on_stop="return")
        if res.n_steps == 0:
            log(f"  baseline STOPPED at step 0: {res.stopped['message'] if res.stopped else '?'}")
            return float("nan")
        return float(np.median(res.solve_time))

    base0 = baseline()
    log(f"baseline (all rolling, one assignment a step): median step {1e3 * base0:.3f} ms")

    # the step core's settings, as the planner builds it
    probe = paper_planner("min-joint-velocity", steps=1)
    sel = probe.selector
    from handplan.step.split import RELAXED_FACETS

    env["core"] = {"enumerate_max": sel.enumerate_max, "tie_tol": sel.tie_tol, "scan": sel.scan,
                   "newton_iterations": sel.newton_iterations, "facets": probe.step_qp.facets,
                   "relaxed_facets": max(probe.step_qp.facets, RELAXED_FACETS),
                   "solver": getattr(probe.step_qp.solver, "name", "?")}

    # warm-up: the general-mode kernels (the compiled direction search above all) are loaded from Numba's
    # on-disk cache by the first general step of a process, a one-time cost that is not a step's
    # (and 3 rolling steps: the force part's own kernel, which general steps now rarely reach)
    t0 = time.perf_counter()
    paper_planner("min-force", steps=3).run(on_stop="return")
    paper_planner("min-force", "rolling", steps=3).run(on_stop="return")
    log(f"warm-up (3 general and 3 rolling steps, loads the compiled kernels once a process): "
        f"{time.perf_counter() - t0:.2f} s")

    # 2. handplan's runs
    records, planners = {}, {}
    testset_dir = out / "testset"
    if testset_dir.exists():
        shutil.rmtree(testset_dir)
    for preset in cfg.presets:
        pl = paper_planner(preset, steps=cfg.steps)
        quiet_heap()
        rec = RunRecorder(pl, preset).run()
        if cfg.qp_steps:
            # the QP test set from a second, untimed run of the same preset up to its last recorded step: the
            # recording hook builds each part's solver-neutral QP and makes those steps take the Python search,
            # which is not the cost of a step, so the timed run above goes without it
            last = min(cfg.steps, max(cfg.qp_steps) + 1)
            rec.qps = RunRecorder(paper_planner(preset, steps=last), preset, qp_steps=cfg.qp_steps).run().qps
        records[preset], planners[preset] = rec, pl
        save_testset(testset_dir / f"{preset}.npz", rec.qps,
                     {"preset": preset, "contacts": 3, "steps": list(cfg.qp_steps)})
        stop = f"; STOPPED: {rec.result.stopped['message']}" if rec.result.stopped else ""
        log(f"handplan {preset}: {rec.n_steps} steps in {rec.wall:.1f} s, "
            f"median step {1e3 * np.median(rec.t_step):.2f} ms, "
            f"{len(rec.qps)} QPs recorded{stop}")

    # 2b. the rolling modes (one assignment a step), same task and presets
    mode_runs = []
    for preset in cfg.presets:
        for modes in cfg.rolling_modes:
            pl = paper_planner(preset, modes=modes, steps=cfg.steps)
            stats0 = dict(pl.selector.split.stats)
            quiet_heap()
            res = pl.run(on_stop="return")
            t = np.asarray(res.solve_time, dtype=float)
            mode_runs.append({"run": preset, "modes": modes, "steps": int(res.n_steps),
                              "median_time": float(np.median(t)) if len(t) else float("nan"),
                              "p90_time": float(np.percentile(t, 90)) if len(t) else float("nan"),
                              "max_time": float(np.max(t)) if len(t) else float("nan"),
                              "stopped": res.stopped["message"] if res.stopped else "",
                              "paths": {k: pl.selector.split.stats[k] - stats0.get(k, 0) for k in stats0}})
            stop = f"; STOPPED: {res.stopped['message'][:120]}" if res.stopped else ""
            log(f"handplan {preset} {modes}: {res.n_steps} steps, median step "
                f"{1e3 * mode_runs[-1]['median_time']:.3f} ms{stop}")

    # 2c. the slow exact reference on sampled steps
    reference_rows = []
    if cfg.reference_every:
        log(f"reference (every assignment, dense slip-direction scan) on every {cfg.reference_every}th step")
        for preset in cfg.presets:
            reference_rows += REF.compare_run(planners[preset], records[preset], every=cfg.reference_every,
                                              scan=cfg.reference_scan, log=log)
    reference_summary = REF.summary(reference_rows)

    # 3. the NLP on the same states
    step_rows = []
    for preset in cfg.presets:
        rec, pl = records[preset], planners[preset]
        nlps = S.build_nlps(pl, rec)
        step_rows += S.handplan_rows(rec, nlps)
        for method in ("slsqp", "ipopt"):
            quiet_heap()  # the same for the NLP's timings
            step_rows += S.nlp_rows(preset, nlps, method, "combined", log=log)
        if preset == cfg.literal_forms_preset:
            for form in cfg.literal_forms:
                for method in ("slsqp", "ipopt"):
                    quiet_heap()
                    step_rows += S.nlp_rows(preset, nlps, method, form, ipopt_max_iter=cfg.literal_ipopt_max_iter,
                                            log=log)
    S.compare(step_rows)
    step_summary = S.summary(step_rows)
    diagnosis = []
    for preset in cfg.presets:
        diagnosis += S.diagnose_worse(planners[preset], records[preset], step_rows)
    if diagnosis:
        for against in ("exact", "loose"):
            ds = [d for d in diagnosis if d["against"] == against]
            if ds:
                reach = sum(d["qp_reaches_nlp"] for d in ds)
                log(f"  handplan worse than the best NLP answer feasible to "
                    f"{S.EXACT_TOL if against == 'exact' else S.FEASIBILITY_TOL:g} on {len(ds)} steps; handplan's "
                    f"own QP at the NLP's modes and slip directions reaches the NLP's objective on {reach} of them")

    # 4. scaling
    scaling_rows = []
    for k in cfg.scaling_contacts:
        qp_steps = cfg.scaling_qp_steps if k in cfg.scaling_qp_contacts else None
        quiet_heap()
        rows, rec = scaling.scaling_run(k, cfg.scaling_steps, qp_steps=qp_steps, log=log)
        scaling_rows += rows
        if rec.qps:
            save_testset(testset_dir / f"contacts-{k}.npz", rec.qps,
                         {"preset": "min-joint-velocity", "contacts": k, "steps": list(qp_steps)})
            records[f"contacts-{k}"] = rec
    scaling_summary = scaling.summary(scaling_rows)

    # 5. QP solvers on the recorded step QPs
    recorded = [q for rec in records.values() for q in rec.qps]
    problems = as_problems(recorded)
    in_run = {p.name: (q.x, q.y, q.z, q.meta["handplan_seconds"], q.meta["handplan_status"])
              for p, q in zip(problems, recorded)}
    if cfg.qp_max_problems and len(problems) > cfg.qp_max_problems:
        idx = np.unique(np.linspace(0, len(problems) - 1, cfg.qp_max_problems).astype(int))
        problems = [problems[i] for i in idx]
    log(f"QP solvers on {len(problems)} recorded step QPs")
    qp = qpbench.run_qp_benchmark(problems, solvers=cfg.qp_solvers, in_run=in_run, log=log)
    qp_extra = None
    if testset:
        extra_problems = load_testsets(testset)
        log(f"QP solvers on the test set {testset} ({len(extra_problems)} QPs)")
        qp_extra = qpbench.run_qp_benchmark(extra_problems, solvers=cfg.qp_solvers, log=log)

    base1 = baseline()
    log(f"baseline again: median step {1e3 * base1:.3f} ms")
    env["load_average_end"] = load_average()
    env["baseline"] = {"start": base0, "end": base1}
    env["wall_seconds"] = time.perf_counter() - t_start
    env["cpu_share"] = (time.process_time() - cpu_start) / max(env["wall_seconds"], 1e-9)

    results = {"env": env, "config": cfg, "records": records, "step_rows": step_rows, "step_summary": step_summary,
               "diagnosis": diagnosis, "mode_runs": mode_runs, "reference_rows": reference_rows,
               "reference_summary": reference_summary,
               "scaling_rows": scaling_rows, "scaling_summary": scaling_summary, "qp": qp, "qp_extra": qp_extra,
               "baseline": base0}
    report.write_all(results, out, docs=docs)
    if save_data:
        DATA.mkdir(parents=True, exist_ok=True)
        for f in DATA.glob("*.npz"):
            f.unlink()
        for f in sorted(testset_dir.glob("*.npz")):
            shutil.copy(f, DATA / f.name)
        log(f"test set saved to {DATA}")
    log(f"done in {time.perf_counter() - t_start:.0f} s: {out / 'report.md'}")
    logf.close()
    with open(out / "environment.json", "w") as fh:
        json.dump(env, fh, indent=1, default=str)
    return results


if __name__ == "__main__":
    raise SystemExit(main())
