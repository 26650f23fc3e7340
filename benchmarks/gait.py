"""Finger gaiting's cost (issue 17), as ratios measured in one process: ``python -m benchmarks.gait``.

1. **A gait step against a normal step**: the Allegro example (``examples/allegro_sphere.toml``) with the
   index finger released by hand for ``--duration`` seconds; the median solve time of the steps with
   three contacts held and the released finger on its path, against the median of the steps with all
   four held, in the same plan (planned twice, the second run timed: the kernels warm).
2. **The look-ahead's share of a plan's time**: ``examples/allegro_sphere_turn.toml`` (``gait.mode =
   "auto"``) for ``--steps`` steps: the wall time of the steps planned again after a roll-back (and of
   the failing steps that caused them) plus the look-ahead's own bookkeeping, over the plan's wall time.
   The placements and transfer paths of the gaits kept are the gaits' cost, not the look-ahead's; the
   ones of rejected choices are counted in the look-ahead's share. Both are printed.

Targets (issue 17): a gait step no slower than a normal step (ratio <= 1); the look-ahead at most 20 % of
the plan's time.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def gait_step_ratio(duration: float = 0.3, steps: int = 120) -> dict:
    """Median step solve time with a finger released against the median with every finger held."""
    from handplan import Scenario
    from handplan.gait.schedule import GaitRequest, GaitSettings

    s = Scenario.load(ROOT / "examples" / "allegro_sphere.toml").with_overrides({"planner.steps": steps})
    result = None
    for _ in range(2):  # the second run is timed (kernels loaded, caches warm)
        p = s.build_planner()
        p.gait = GaitSettings(schedule=(GaitRequest(time=0.1, contact=0, duration=duration),))
        result = p.run()
    active = result.active.all(axis=1)
    t = result.solve_time
    normal, gait = float(np.median(t[active])), float(np.median(t[~active]))
    return {"steps": int(result.n_steps), "gait_steps": int((~active).sum()), "normal_step_median_s": normal,
            "gait_step_median_s": gait, "ratio": gait / normal}


def lookahead_share(steps: int = 400) -> dict:
    """The look-ahead's wall time over the plan's, on the turning example."""
    from handplan import Scenario

    s = Scenario.load(ROOT / "examples" / "allegro_sphere_turn.toml").with_overrides({"planner.steps": steps})
    s.build_planner().run(steps=20, on_stop="return")  # load the kernels before timing
    p = s.build_planner()
    t0 = time.perf_counter()
    r = p.run(on_stop="return")
    wall = time.perf_counter() - t0
    st = dict(p.gait_stats or {})
    look = st.get("wasted_time", 0.0) + st.get("lookahead_time", 0.0)
    kept = st.get("kept_release_time", 0.0)
    return {"steps_planned": int(r.n_steps), "steps_requested": steps, "gaits": len(r.gaits), "wall_s": wall,
            "lookahead_s": look, "lookahead_share": look / wall if wall > 0 else 0.0,
            "rolled_back_steps": st.get("rolled_back_steps", 0), "rollbacks": st.get("rollbacks", 0),
            "placement_and_transfer_s": kept, "placement_and_transfer_share": kept / wall if wall > 0 else 0.0,
            "stopped": None if r.stopped is None else r.stopped.get("message")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.gait", description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=400, help="steps of the turning example (default 400)")
    ap.add_argument("--duration", type=float, default=0.3, help="time the index finger is away in part 1 [s]")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    try:
        from .env import limit_threads

        limit_threads(1)
    except ImportError:  # pragma: no cover - run as a script
        pass
    one = gait_step_ratio(args.duration)
    print(f"gait step / normal step (median solve time): {one['ratio']:.3f} "
          f"({1e3 * one['gait_step_median_s']:.3f} ms / {1e3 * one['normal_step_median_s']:.3f} ms; "
          f"{one['gait_steps']} of {one['steps']} steps with a finger away) [target <= 1]")
    two = lookahead_share(args.steps)
    print(f"look-ahead share of the plan's time: {100 * two['lookahead_share']:.1f} % "
          f"({two['lookahead_s']:.2f} s of {two['wall_s']:.2f} s; {two['rollbacks']} roll-backs, "
          f"{two['rolled_back_steps']} steps planned again) [target <= 20 %]")
    print(f"placements and transfer paths of the gaits kept: {100 * two['placement_and_transfer_share']:.1f} % "
          f"({two['placement_and_transfer_s']:.2f} s; {two['gaits']} gaits in {two['steps_planned']} of "
          f"{two['steps_requested']} steps)" + (f"; stopped: {two['stopped']}" if two["stopped"] else ""))
    if args.json:
        Path(args.json).write_text(json.dumps({"gait_step": one, "lookahead": two}, indent=2), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
