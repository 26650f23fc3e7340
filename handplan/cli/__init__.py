"""The ``handplan`` command.

Exit codes: 0 success, 2 bad input (scenario, model, file), 3 planning failure (the steps planned so far
are saved, ``meta.stopped`` says why), 130, 143, 129 stopped by SIGINT (Ctrl-C), SIGTERM, SIGHUP (the
steps planned so far are saved, ``meta.stopped.signal`` names the signal), 1 an internal error (a bug in
handplan: please report it with the output of ``--verbose``).
Errors are one line on stderr, never a traceback; ``--verbose`` adds the details (the traceback, the
``meta.stopped`` record, and Python's warnings, which are silenced otherwise).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
import traceback
import warnings
from pathlib import Path

from handplan import __version__
from handplan.cli.options import (EPILOG, MODE_CHOICES, OBJECTIVE_CHOICES, SOLVER_CHOICES, ArgumentParser, UsageError,
                          add_completion_parser, cmd_bench, global_options, print_json)
from handplan.exceptions import HandplanError, PlanningError
from handplan.signals import describe, exit_code, signal_name, stop_signals

EXIT_OK, EXIT_INPUT, EXIT_PLANNING, EXIT_INTERRUPTED = 0, 2, 3, 130
EXIT_INTERNAL = 1


class OutputError(HandplanError):
    """The result file cannot be written where ``-o`` says."""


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


def _summary(result, wall: float) -> str:
    import numpy as np  # here, not at start-up: the command installs its signal handlers first

    names = result.mode_names
    N, k = result.n_steps, result.n_contacts
    lines = [f"planned {N} steps ({N * result.meta['dt']:.3g} s of motion) in {wall:.2f} s"]
    if N:
        counts = np.bincount(result.mode.reshape(-1), minlength=len(names))
        used = ", ".join(f"{names[i]} {100 * c / (N * k):.1f}%" for i, c in enumerate(counts) if c)
        lines.append(f"contact modes: {used} of contact-steps")
        lines.append(f"max |gap|: {np.abs(result.gap).max():.3g} m; median step time: "
                     f"{1e3 * np.median(result.solve_time):.3g} ms; sum |qdot|^2 dt: "
                     f"{float(np.sum(result.qdot ** 2) * result.meta['dt']):.4g} rad^2/s")
    if result.stopped:  # the reason only: the message itself is the one line on stderr
        s = result.stopped
        lines.append(f"stopped at step {s['step']} of {result.meta.get('steps_requested', '?')} "
                     f"(t = {s['time']:.4g} s): {s['reason']}")
    if result.path is not None:
        lines.append(f"result: {result.path}")
    return "\n".join(lines)


def _overrides(args) -> dict:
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


def cmd_run(args) -> int:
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
                    "exit_code": EXIT_PLANNING if result.stopped else EXIT_OK})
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
        return EXIT_PLANNING
    return EXIT_OK


def cmd_plot(args) -> int:
    from handplan.plots import plot_results

    files = plot_results(args.results, args.output)
    if args.json:
        print_json({"figures": [str(f) for f in files], "exit_code": EXIT_OK})
    elif not args.quiet:
        print(f"wrote {len(files)} figure files to {args.output}")
    return EXIT_OK


def cmd_reproduce(args) -> int:
    from handplan.reproduce import reproduce

    from handplan.progress import Bar

    show = not (args.quiet or args.json) and sys.stderr.isatty()
    bars = {"run": Bar(enabled=False)}

    def stages(stage, k, n, label):
        bars["run"].close()
        if stage == "case":
            bars["run"] = Bar(f"case {k}/{n} {label}", "step", enabled=show, leave=False)
        else:
            bars.setdefault("figures", Bar("figures", "group", enabled=show, total=n))(k, n, postfix=label)

    try:
        report = reproduce(args.output, steps=args.steps, verbose=not (args.quiet or args.json),
                           progress=lambda case, done, total: bars["run"](done, total), stages=stages)
    finally:
        for bar in bars.values():
            bar.close()
    if args.json:
        print_json({"report": str(report), "summary": str(Path(report).parent / "summary.json"), "exit_code": EXIT_OK})
    elif not args.quiet:
        print(f"report: {report}")
    return EXIT_OK


def cmd_view(args) -> int:
    from handplan import viewer
    if args.html:
        path = viewer.export_html(args.result, args.html, frame=args.frame, speed=args.speed, loop=not args.no_loop)
        if args.json:
            print_json({"html": str(path), "exit_code": EXIT_OK})
        elif not args.quiet:
            print(f"wrote {path}")
    else:
        viewer.view(args.result, open_browser=not args.no_browser, speed=args.speed, loop=not args.no_loop,
                    zmq_url=args.zmq_url, host=args.host, port=args.port)
    return EXIT_OK


def cmd_simulate(args) -> int:
    """``handplan simulate``: replay a plan in MuJoCo (:mod:`handplan.simulation`), print the measures."""
    from handplan.simulation import simulate

    overrides = {key: getattr(args, key) for key in ("mode", "timestep", "kp", "kd", "impratio", "hold", "drop_time")
                 if getattr(args, key) is not None}
    if args.solref is not None:
        overrides["solref"] = (args.solref, 1.0)
    out = None
    if args.output:
        out = Path(args.output)
        if out.exists() and not out.is_dir():
            raise OutputError(f"-o {out}: is a file; give a folder for the figures")
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise OutputError(f"-o {out}: cannot create the folder: {err.strerror or err}") from None
    sim = simulate(args.result, **overrides)
    summary = sim.summary_dict()
    files = []
    if out is not None:
        files = [str(f) for f in sim.plot(out)]
        files.append(str(sim.save(out / "simulation.npz")))
        (out / "summary.json").write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
        files.append(str(out / "summary.json"))
    if args.html:
        from handplan.viewer import export_replay_html

        files.append(str(export_replay_html(sim, args.html)))
    if args.json:
        print_json({**summary, "files": files, "exit_code": EXIT_OK})
    elif not args.quiet:
        print(sim.table())
        if out is not None:
            print(f"wrote the figures, simulation.npz and summary.json to {out}")
        if args.html:
            print(f"wrote {args.html}")
    return EXIT_OK


def _add_host_port(p: argparse.ArgumentParser) -> None:
    """``--host`` and ``--port`` of the meshcat view's web server (handplan.viewer.server)."""
    p.add_argument("--host", default="127.0.0.1", help="address the view's web server listens on (default "
                   "127.0.0.1: this machine only; another address, e.g. 0.0.0.0, shows the plan to others: a "
                   "warning is printed)")
    p.add_argument("--port", type=int, help="port of the view's web server (default: the first free one from 7000)")


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="handplan", description="Quasistatic motion/force planning for "
                                "multifingered hands with rolling, sliding and spinning contacts.",
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
                                parents=[global_options(suppress=False)])
    p.add_argument("--version", action="version", version=f"handplan {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    shared = global_options(suppress=True)
    add_parser = sub.add_parser

    def add_with_conventions(name, **kw):  # every subcommand: the global options, the exit codes
        kw.setdefault("parents", [shared])
        kw.setdefault("epilog", EPILOG)
        kw.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        return add_parser(name, **kw)

    sub.add_parser = add_with_conventions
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
    _add_host_port(r)
    r.set_defaults(func=cmd_run)
    pl = sub.add_parser("plot", help="figures of one or more plans")
    pl.add_argument("results", nargs="+", help="result files (.npz)")
    pl.add_argument("-o", "--output", required=True, help="folder for the figures")
    pl.set_defaults(func=cmd_plot)
    rp = sub.add_parser("reproduce", help="run every case of the paper's section 6 and write a report")
    rp.add_argument("-o", "--output", required=True, help="folder for plans, figures and report.md")
    rp.add_argument("--steps", type=int, help="shorten the horizon (default: the whole motion)")
    rp.set_defaults(func=cmd_reproduce)
    v = sub.add_parser("view", help="3D view of a plan (meshcat)")
    v.add_argument("result", help="result file (.npz)")
    v.add_argument("--html", help="write a self-contained HTML animation instead of serving it")
    v.add_argument("--no-browser", action="store_true", help="print the URL, do not open a browser")
    v.add_argument("--frame", type=int, help="with --html: a still of state K instead of the animation")
    v.add_argument("--speed", type=float, default=1.0, help="playback speed (1 = real time)")
    v.add_argument("--no-loop", action="store_true", help="play the animation once")
    v.add_argument("--zmq-url", help="an already running meshcat server")
    _add_host_port(v)
    v.set_defaults(func=cmd_view)
    sm = sub.add_parser("simulate", help="replay a plan in MuJoCo and measure it against the plan (the sim extra)")
    sm.add_argument("result", help="result file (.npz)")
    sm.add_argument("-o", "--output", help="folder for the figures, simulation.npz and summary.json")
    sm.add_argument("--html", help="write the plan and its replay side by side as a 3D animation (HTML)")
    sm.add_argument("--mode", choices=("feedforward", "position"), help="feedforward (default): servos on q(t) "
                    "plus the planned forces as joint torques J^T F; position: the servos alone")
    sm.add_argument("--timestep", type=float, help="MuJoCo's timestep [s] (default 2e-4)")
    sm.add_argument("--kp", type=float, help="servo stiffness [N m/rad] (default 30)")
    sm.add_argument("--kd", type=float, help="servo damping [N m s/rad] (default 1)")
    sm.add_argument("--solref", type=float, metavar="TIMECONST", help="contact time constant [s] (default 0.002; "
                    "MuJoCo's own is 0.02)")
    sm.add_argument("--impratio", type=float, help="MuJoCo's friction-to-normal impedance ratio (default 10; "
                    "MuJoCo's own is 1, whose soft friction creeps near the cone's edge)")
    sm.add_argument("--hold", type=float, help="time held at the initial configuration first [s] (default 0.2)")
    sm.add_argument("--drop-time", type=float, help="a contact lost this long drops the object [s] (default 0.05)")
    sm.set_defaults(func=cmd_simulate)
    b = sub.add_parser("bench", help="benchmark suite (QP solvers, the paper's NLP, handplan's step)")
    b.add_argument("-o", "--output", required=True, help="folder for the CSV and the report")
    b.add_argument("--quick", action="store_true", help="a small test set")
    b.set_defaults(func=cmd_bench)
    add_completion_parser(sub, [shared])
    from handplan.sweep import add_sweep_parser

    add_sweep_parser(sub)
    return p


def _one_line(text) -> str:
    return " ".join(str(text).split())


def main(argv=None) -> int:
    """Run the command; returns the exit code (see the module docstring).

    SIGINT, SIGTERM and SIGHUP stop any subcommand the same way (:mod:`handplan.signals`): one line on
    stderr, no traceback, exit code 130, 143 or 129; ``run`` saves the steps planned so far first.
    """
    with stop_signals():
        try:
            return _main(argv)
        except KeyboardInterrupt as err:  # before or after a subcommand's own handling (start-up, imports)
            sys.stderr.write(f"\nhandplan: {describe(signal_name(err))}\n")
            return exit_code(err)


def _main(argv=None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:  # a bare "handplan": the help, not an error
        parser.print_help()
        return EXIT_OK
    try:
        args = parser.parse_args(argv)
    except UsageError as err:  # one line, like every other error
        sys.stderr.write(f"handplan: {_one_line(err)}\n")
        if "--json" in argv:
            print_json({"error": _one_line(err), "exit_code": EXIT_INPUT})
        return EXIT_INPUT
    if not getattr(args, "quiet", False) and not getattr(args, "json", False) and sys.stderr.isatty():
        from handplan import progress

        progress.on_compile = lambda name: sys.stderr.write(
            "handplan: compiling the step core's kernels, once after an install (about 25 s; cached)\n")
    quiet = None
    if not args.verbose and not logging.getLogger().handlers:
        quiet = logging.NullHandler()  # libraries' unconfigured log records (yourdfpy...) would reach stderr
        logging.getLogger().addHandler(quiet)
    try:
        with warnings.catch_warnings():
            if not args.verbose:
                warnings.simplefilter("ignore")
            return _dispatch(args)
    finally:
        if quiet is not None:
            logging.getLogger().removeHandler(quiet)


def _dispatch(args) -> int:
    def fail(message, code):
        sys.stderr.write(f"handplan: {_one_line(message)}\n")
        if getattr(args, "json", False):
            print_json({"error": _one_line(message), "exit_code": code})
        if args.verbose:
            traceback.print_exc()
        return code

    try:
        return args.func(args)
    except PlanningError as err:  # raised outside the step loop, which saves and returns instead
        return fail(err, EXIT_PLANNING)
    except HandplanError as err:  # scenario, model, grasp, solver, result file, output path
        return fail(err, EXIT_INPUT)
    except KeyboardInterrupt as err:  # Ctrl-C, SIGTERM, SIGHUP (handplan.signals)
        sys.stderr.write(f"\nhandplan: {describe(signal_name(err))}\n")
        return exit_code(err)
    except ImportError as err:
        return fail(f"a module this command needs is missing ({err}); install handplan with every extra: "
                    "pip install \"handplan[all]\"", EXIT_INPUT)
    except OSError as err:  # a file that cannot be read or written
        where = f": {err.filename}" if getattr(err, "filename", None) else ""
        return fail(f"{err.strerror or err}{where}", EXIT_INPUT)
    except Exception as err:  # a bug
        return fail(f"internal error: {type(err).__name__}: {err} (a bug in handplan; run with --verbose for the "
                    "traceback and please report it)", EXIT_INTERNAL)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
