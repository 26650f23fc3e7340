"""``python -m benchmarks.memory -o DIR [--steps 100000]``: the planner's memory against the data it saves.

Plans the paper's task with ``planner.modes = "rolling"`` and ``motion.repeat = true`` for ``--steps`` steps
(default 10^5, about 5 minutes on one core) in this process, as ``handplan run`` does, and samples the
process's resident memory (RSS, ``/proc/self/statm``) every ``--every`` steps from the planner's progress
callback. The bytes saved per step are read back from the written plan (one row of each of its arrays). The
growth per step is the least-squares slope of the RSS over the samples after the first tenth of the run
(the start-up: solver workspaces, lazy imports); the target is at most 1.2 times the bytes
saved per step. Also reported: the whole growth of the run (start-up included) and the peak (making and
saving the plan included), each over the plan's array bytes.

The repeated profile turns at ``--peak`` rad/s (default 0.002): at the paper's 1 rad/s, a rotation
repeated in the same direction rolls the contacts off the hemispherical fingertips in the second cycle
(``tests/test_planner.py::test_repeated_rotation_rolls_off_the_fingertips``); at 0.002 rad/s 10^5 steps
(500 s) turn the cylinder 0.75 rad and every step is planned.

Writes ``DIR/memory.json`` (the samples, the figures below, the environment) and ``DIR/memory.png``
(RSS growth and saved bytes against steps; growth / saved bytes against steps). Exit code 0 when the run
was measured (whatever the ratio), 2 on bad arguments. ``docs/memory.md`` shows a run.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The target: memory growth per step at most this times the bytes saved per step.
TARGET = 1.2


def _rss_reader():
    """A function giving this process's resident memory [bytes]."""
    page = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096
    try:
        with open("/proc/self/statm") as f:
            int(f.read().split()[1])
    except (OSError, ValueError, IndexError):
        try:
            import psutil
        except ImportError:
            return None
        proc = psutil.Process()
        return lambda: proc.memory_info().rss

    def rss():
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * page

    return rss


def _slope(xs, ys) -> float:
    """Least-squares slope of ``ys`` against ``xs``."""
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx if sxx else float("nan")


def _reset_peak() -> None:
    """Reset the process's peak resident size (Linux: ``/proc/self/clear_refs``, value 5)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def _peak_since_reset() -> int | None:
    """The peak resident size since :func:`_reset_peak` [bytes] (``VmHWM``), or ``None`` where unknown."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def measure(out_dir, steps: int = 100_000, every: int = 1000, peak: float = 0.002, progress=None) -> dict:
    """Plan, sample the RSS, write ``memory.json`` and ``memory.png`` in ``out_dir``; return the summary."""
    import numpy as np

    # the step core's fallbacks import these on first use (a first step's DAQP, a certificate's NNLS): load
    # them now, so that they count as start-up and not as the save's memory
    import qpsolvers  # noqa: F401
    import scipy.linalg  # noqa: F401
    import scipy.optimize  # noqa: F401

    from handplan.scenario import build_planner, load_scenario

    from .env import describe, limit_threads

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rss = _rss_reader()
    if rss is None:
        raise SystemExit("python -m benchmarks.memory: cannot read the resident memory here (no /proc/self/statm, "
                         "no psutil): pip install psutil")
    limit_threads(1)
    overrides = {"planner.modes": "rolling", "motion.repeat": True, "motion.peak": peak, "planner.steps": steps}
    resolved, _ = load_scenario(overrides=overrides)
    planner = build_planner(resolved)
    plan_path = out_dir / "memory-plan.npz"
    gc.collect()
    samples = [(0, rss())]
    t0 = time.perf_counter()

    def on_progress(done, total):
        if done % every == 0 or done == total:
            samples.append((done, rss()))
            if progress is not None:
                progress(done, total)
        if done == total:
            _reset_peak()  # the peak of the save alone (not of a start-up transient, e.g. a fresh venv's bytecode)

    result = planner.run(out=plan_path, on_stop="return", progress=on_progress)
    wall = time.perf_counter() - t0
    rss_after_save = rss()
    peak_rss = _peak_since_reset()
    if peak_rss is None:
        peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * (1 if sys.platform == "darwin" else 1024)
    n, stopped = result.n_steps, result.stopped
    del result
    with np.load(plan_path) as z:  # what the file holds, not what the planner says it saved
        row = int(sum(z[k][0].nbytes for k in z.files if k != "meta"))
    file_bytes = plan_path.stat().st_size
    plan_path.unlink()

    steps_s = [s for s, _ in samples]
    rss_s = [r for _, r in samples]
    tail = [(s, r) for s, r in samples if s >= n / 10]
    slope = _slope([s for s, _ in tail], [r for _, r in tail]) if len(tail) >= 2 else float("nan")
    data = n * row  # the arrays' bytes in the file
    save = max(peak_rss, rss_after_save) - rss_s[-1]  # making the plan from the recorded rows, and saving it
    summary = {
        "scenario": "the paper's task (handplan/scenario/data/paper.toml)", "overrides": overrides,
        "steps_requested": steps, "steps": n, "stopped": stopped, "wall_time_s": wall,
        "saved_bytes_per_step": row, "file_bytes": file_bytes,
        "rss_growth_bytes_per_step": slope, "ratio": slope / row,
        "overall_ratio": (rss_s[-1] - rss_s[0]) / data if data else None,
        "peak_ratio": (max(peak_rss, rss_after_save) - rss_s[0]) / data if data else None,
        "target_ratio": TARGET, "within_target": bool(slope / row <= TARGET),
        "rss_start_bytes": rss_s[0], "rss_end_of_run_bytes": rss_s[-1], "rss_after_save_bytes": rss_after_save,
        "peak_rss_bytes": peak_rss, "saved_array_bytes": data,
        "save_bytes": save, "save_ratio": save / data if data else None,
        "start_up_bytes": (samples[1][1] - rss_s[0]) if len(samples) > 1 else None,
        "fit": f"least-squares slope of the RSS over the samples from step {tail[0][0] if tail else '-'} on",
        "samples": {"step": steps_s, "rss_bytes": rss_s},
        "environment": describe(ROOT),
    }
    (out_dir / "memory.json").write_text(json.dumps(summary, indent=1) + "\n")
    _figure(summary, out_dir / "memory.png")
    return summary


def _figure(s: dict, path: Path) -> None:
    from matplotlib.figure import Figure

    steps = s["samples"]["step"]
    rss = s["samples"]["rss_bytes"]
    row = s["saved_bytes_per_step"]
    mb = 1e-6
    fig = Figure(figsize=(9, 6.5), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    top.plot(steps, [(r - rss[0]) * mb for r in rss], "-", label="resident memory (RSS) growth")
    top.plot(steps, [x * row * mb for x in steps], "--", label=f"bytes saved ({row} B per step)")
    top.plot(steps, [x * row * TARGET * mb for x in steps], ":", color="grey", label=f"{TARGET} x bytes saved")
    top.set_ylabel("MB since step 0")
    top.legend()
    top.grid(True, alpha=0.3)
    w = max(1, len(steps) // 10)  # the growth over windows of a tenth of the run
    pts = [((steps[i] + steps[i - w]) / 2, (rss[i] - rss[i - w]) / ((steps[i] - steps[i - w]) * row))
           for i in range(w, len(steps)) if steps[i - w] >= steps[-1] / 10]
    bottom.plot([p[0] for p in pts], [p[1] for p in pts], "-", label=f"over windows of {w} samples")
    bottom.axhline(s["ratio"], color="C0", ls="--", lw=1, label=f"fit: {s['ratio']:.3f}")
    bottom.axhline(TARGET, color="grey", ls=":", label=f"target {TARGET}")
    bottom.set_ylabel("RSS growth / saved bytes")
    bottom.set_xlabel("step")
    bottom.set_ylim(0, max(1.5, max((p[1] for p in pts), default=0) * 1.1))
    bottom.legend(fontsize=8, loc="lower right")
    bottom.grid(True, alpha=0.3)
    fig.suptitle(f"{s['steps']} rolling steps (motion.repeat): RSS grows {s['rss_growth_bytes_per_step']:.0f} B "
                 f"per step, {s['ratio']:.3f} x the {row} B saved per step")
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.memory", description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder")
    ap.add_argument("--steps", type=int, default=100_000, help="steps to plan (default 100000)")
    ap.add_argument("--every", type=int, default=1000, help="sample the RSS every N steps (default 1000)")
    ap.add_argument("--peak", type=float, default=0.002, help="peak rate of the repeated rotation [rad/s]")
    args = ap.parse_args(argv)
    if args.steps < 2 or args.every < 1 or args.every > args.steps:
        ap.error("--steps must be at least 2 and --every between 1 and --steps")
    from handplan.exceptions import HandplanError

    try:
        s = measure(args.out, args.steps, args.every, args.peak)
    except HandplanError as err:
        print(f"python -m benchmarks.memory: {err}", file=sys.stderr)
        return 2
    print(f"{s['steps']} steps in {s['wall_time_s']:.0f} s: RSS grows {s['rss_growth_bytes_per_step']:.0f} B per step, "
          f"{s['ratio']:.3f} x the {s['saved_bytes_per_step']} B saved per step (target <= {TARGET}); "
          f"peak RSS {s['peak_rss_bytes'] / 1e6:.0f} MB (making and saving the plan: {s['save_ratio']:.2f} x its "
          f"{s['saved_array_bytes'] / 1e6:.0f} MB); {Path(args.out) / 'memory.json'}, "
          f"{Path(args.out) / 'memory.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
