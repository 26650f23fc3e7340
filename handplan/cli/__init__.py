"""The ``handplan`` command.

Exit codes: 0 success, 2 bad input (scenario, model, file), 3 planning failure (the steps planned so far
are saved, ``meta.stopped`` says why), 130, 143, 129 stopped by SIGINT (Ctrl-C), SIGTERM, SIGHUP (the
steps planned so far are saved, ``meta.stopped.signal`` names the signal), 1 an internal error (a bug in
handplan: please report it with the output of ``--verbose``).
Errors are one line on stderr, never a traceback; ``--verbose`` adds the details (the traceback, the
``meta.stopped`` record, and Python's warnings, which are silenced otherwise).

Each subcommand is a module with its ``cmd_<name>`` and ``add_<name>_parser``: :mod:`~handplan.cli.run`,
:mod:`~handplan.cli.plot`, :mod:`~handplan.cli.reproduce`, :mod:`~handplan.cli.view`,
:mod:`~handplan.cli.simulate`, :mod:`handplan.sweep.command`; :mod:`~handplan.cli.options` holds what they share
(global options, exit codes, ``--json``, completion, ``bench``).
"""

from __future__ import annotations

import argparse
import logging
import sys
import traceback
import warnings
from collections.abc import Sequence
from typing import Any

from handplan import __version__
from handplan.cli.options import (
    EPILOG,
    EXIT_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_PLANNING,
    ArgumentParser,
    OutputError,
    UsageError,
    add_bench_parser,
    add_completion_parser,
    cmd_bench,
    global_options,
    print_json,
)
from handplan.cli.plot import add_plot_parser, cmd_plot
from handplan.cli.reproduce import add_reproduce_parser, cmd_reproduce
from handplan.cli.run import add_run_parser, cmd_run
from handplan.cli.simulate import add_simulate_parser, cmd_simulate
from handplan.cli.view import add_view_parser, cmd_view
from handplan.exceptions import HandplanError, PlanningError
from handplan.signals import describe, exit_code, signal_name, stop_signals

__all__ = ["EXIT_INPUT", "EXIT_INTERNAL", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_PLANNING", "OutputError", "build_parser",
           "cmd_bench", "cmd_plot", "cmd_reproduce", "cmd_run", "cmd_simulate", "cmd_view", "main"]


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="handplan", description="Quasistatic motion/force planning for "
                                "multifingered hands with rolling, sliding and spinning contacts.",
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
                                parents=[global_options(suppress=False)])
    p.add_argument("--version", action="version", version=f"handplan {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    shared = global_options(suppress=True)
    add_parser = sub.add_parser

    def add_with_conventions(name: str, **kw: Any) -> argparse.ArgumentParser:  # global options, exit codes
        kw.setdefault("parents", [shared])
        kw.setdefault("epilog", EPILOG)
        kw.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        return add_parser(name, **kw)

    sub.add_parser = add_with_conventions  # type: ignore[method-assign, assignment]  # conventions for all
    for add in (add_run_parser, add_plot_parser, add_reproduce_parser, add_view_parser, add_simulate_parser,
                add_bench_parser):
        add(sub)
    add_completion_parser(sub, [shared])
    from handplan.sweep import add_sweep_parser

    add_sweep_parser(sub)
    return p


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def main(argv: Sequence[str] | None = None) -> int:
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


def _main(argv: Sequence[str] | None = None) -> int:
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


def _dispatch(args: argparse.Namespace) -> int:
    def fail(message: object, code: int) -> int:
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
