"""``handplan run``: plan a scenario, save the plan and print its summary."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from handplan.cli.options import (
    EXIT_INPUT,
    EXIT_OK,
    EXIT_PLANNING,
    MODE_CHOICES,
    OBJECTIVE_CHOICES,
    SOLVER_CHOICES,
    OutputError,
    add_host_port,
    print_json,
)
from handplan.signals import describe, exit_code, signal_name


def _result_path(out: Path) -> Path:
    """Where :func:`handplan.results.write_result` writes ``out`` (``.npz`` appended when missing)."""
    return out if out.suffix == ".npz" else out.with_name(out.name + ".npz")


def _check_output(out: Path) -> Path:
    """The result path, checked before planning: not a folder, in a folder that exists (or can be made) and
    can be written to."""
    path = _result_path(out)
    if out.is_dir() or path.is_dir():
        raise OutputError(f"-o {out}: is a folder; give a file name, e.g. -o {out / 'plan.npz'}")
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"-o {out}: cannot create the folder {parent}: {err.strerror or err}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"-o {out}: the folder {parent} is not writable")
    return path


if TYPE_CHECKING:
    from handplan.results import Result


def _summary(result: Result, wall: float) -> str:
    d = result.summary_dict()  # the plan's key numbers, computed once (handplan.results)
    N = d["steps"]
    lines = [f"planned {N} steps ({N * result.meta['dt']:.3g} s of motion) in {wall:.2f} s"]
    if N:
        used = ", ".join(f"{name} {100 * share:.1f}%" for name, share in d["mode_share"].items())
        lines.append(f"contact modes: {used} of contact-steps")
        lines.append(f"max |gap|: {d['max_abs_gap']:.3g} m; median step time: "
                     f"{1e3 * d['median_step_time']:.3g} ms; sum |qdot|^2 dt: "
                     f"{d['joint_velocity_cost']:.4g} rad^2/s")
    gaits = result.gait_summary(d)
    if gaits:
        lines.append(gaits)
    if result.stopped:  # the reason only: the message itself is the one line on stderr
        s = result.stopped
        lines.append(f"stopped at step {s['step']} of {result.meta.get('steps_requested', '?')} "
                     f"(t = {s['time']:.4g} s): {s['reason']}")
    if result.path is not None:
        lines.append(f"result: {result.path}")
    return "\n".join(lines)


def _stop_code(result: Result) -> int:
    """The exit code of a plan: 0 when complete; 2 (a bad input) when a hand-given gait schedule would drop
    the object (``meta.stopped.reason`` ``"gait-schedule"``: the scenario asked for it); else 3."""
    if not result.stopped:
        return EXIT_OK
    return EXIT_INPUT if result.stopped.get("reason") == "gait-schedule" else EXIT_PLANNING


def _overrides(args: argparse.Namespace) -> dict:
    from handplan.scenario import parse_value

    out = {}
    for item in args.set or []:
        if "=" not in item:
            from handplan.exceptions import ScenarioError

            raise ScenarioError(f"--set takes KEY=VALUE, got '{item}'", source="--set")
        k, v = item.split("=", 1)
        out[k.strip()] = parse_value(v.strip())
    if args.objective:
        out["planner.objective"] = args.objective
    if args.modes:
        out["planner.modes"] = args.modes
    if args.solver:
        out["planner.solver"] = args.solver
    if args.steps is not None:
        out["planner.steps"] = args.steps
    return out


def cmd_run(args: argparse.Namespace) -> int:
    from handplan.scenario import build_planner, load_scenario

    resolved, path = load_scenario(args.scenario, _overrides(args))
    planner = build_planner(resolved)
    out = Path(args.output) if args.output else Path.cwd() / f"{path.stem}.npz"
    _check_output(out)
    on_step = None
    live = None
    if args.view:
        from handplan.viewer import LiveView

        live = LiveView.for_planner(planner, open_browser=True, host=args.host, port=args.port)
        on_step = live.on_step
    from handplan.progress import Bar

    progress = Bar("planning", "step", enabled=not (args.quiet or args.json) and sys.stderr.isatty())
    t0 = time.perf_counter()
    try:
        with progress:
            result = planner.run(out=out, on_stop="return", progress=progress, on_step=on_step)
    except OSError as err:  # the result could not be written (the planning is lost: a full disk, a lost mount)
        raise OutputError(f"cannot write the result file {_result_path(out)}: {err.strerror or err}") from None
    except KeyboardInterrupt as err:  # Ctrl-C, SIGTERM, SIGHUP: the planner saved the finished steps
        r = getattr(err, "result", None)
        what = describe(signal_name(err))
        if r is not None and r.path is not None:
            sys.stderr.write(f"\nhandplan: {what}: the {r.n_steps} steps planned so far are saved in {r.path}\n")
        else:
            sys.stderr.write(f"\nhandplan: {what} before a step was saved\n")
        return exit_code(err)
    if args.json:
        print_json({**result.summary_dict(), "wall_time": time.perf_counter() - t0,
                    "exit_code": _stop_code(result)})
    elif not args.quiet:
        print(_summary(result, time.perf_counter() - t0))
    if live is not None:
        live.play(result)
        try:
            live.hold()
        except KeyboardInterrupt:
            pass
        live.close()
    if result.stopped:
        s = result.stopped
        msg = s["message"]
        if not msg.startswith(f"step {s['step']} "):
            msg = f"step {s['step']} (t = {s['time']:.4g} s): {msg}"
        sys.stderr.write(f"handplan: planning stopped: {msg}; the {result.n_steps} steps planned before are saved "
                         f"in {result.path}\n")
        if args.verbose:
            sys.stderr.write("meta.stopped = " + json.dumps(s, indent=2, sort_keys=True, default=str) + "\n")
        return _stop_code(result)
    return EXIT_OK


def add_run_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``handplan run [SCENARIO] [-o FILE] [--set KEY=VALUE] [--view] ...`` to the subparsers."""
    r = sub.add_parser("run", help="plan a scenario (default: the paper's task)")
    r.add_argument("scenario", nargs="?", help="scenario TOML file (default: the paper's task)")
    r.add_argument("-o", "--output", help="result file (.npz); default: <scenario>.npz here")
    r.add_argument("--objective", choices=OBJECTIVE_CHOICES, help="objective preset (default: the scenario's)")
    r.add_argument("--modes", choices=MODE_CHOICES, help="general (roll or slide), rolling (no slip), pure-rolling "
                   "(no slip, no spin)")
    r.add_argument("--solver", choices=SOLVER_CHOICES, help="QP solver (default proxsuite; quadprog, osqp, clarabel, "
                   "piqp, highs need the solvers extra; another qpsolvers solver: --set planner.solver=NAME)")
    r.add_argument("--steps", type=int, help="number of steps (default: the whole motion)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario field, e.g. "
                   "--set contact.mu=0.3 (repeatable)")
    r.add_argument("--view", action="store_true", help="show the plan in a meshcat view while planning")
    add_host_port(r)
    r.set_defaults(func=cmd_run)
