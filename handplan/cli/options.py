"""The conventions every ``handplan`` subcommand shares: global options, exit codes, choices, ``--json``,
shell completion and ``bench`` outside a checkout (``docs/cli.md``)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import NoReturn

from handplan.exceptions import HandplanError

#: Exit codes of ``handplan`` (shown in ``--help`` and ``docs/cli.md``).
EXIT_CODES = (
    (0, "success (a sweep: every case has an outcome in the table)"),
    (1, "an internal error (a bug: please report it with the output of -v); a sweep: some jobs crashed"),
    (2, "bad input: scenario, model, file, option, or a missing extra (the message says what to install)"),
    (3, "planning stopped at a step (the steps planned before are saved; meta.stopped says why); a sweep: no "
        "live worker for --worker-timeout seconds (the finished cases are saved)"),
    (129, "stopped by SIGHUP"),
    (130, "interrupted (Ctrl-C, SIGINT); run saves the steps planned so far"),
    (143, "stopped by SIGTERM"),
)

EPILOG = "exit codes:\n" + "\n".join(f"  {code:<4} {text}" for code, text in EXIT_CODES) + (
    "\n\nglobal options (-v, -q, --json) go before or after the subcommand. docs/cli.md has more.")

#: The exit codes the subcommands return (:data:`EXIT_CODES`).
EXIT_OK, EXIT_INPUT, EXIT_PLANNING, EXIT_INTERRUPTED = 0, 2, 3, 130
EXIT_INTERNAL = 1

#: ``--modes`` choices (:data:`handplan.step.selection.MODE_SETS`).
MODE_CHOICES = ("general", "rolling", "pure-rolling")
#: ``--objective`` choices (:data:`handplan.step.objectives.PRESETS`).
OBJECTIVE_CHOICES = ("min-force", "min-slip", "min-joint-velocity", "min-joint-acceleration")
#: ``--solver`` choices: ProxSuite and DAQP (core), and the ``solvers`` extra's. Any other qpsolvers
#: solver: ``--set planner.solver=NAME``.
SOLVER_CHOICES = ("proxsuite", "daqp", "quadprog", "osqp", "clarabel", "piqp", "highs", "proxqp")


class UsageError(HandplanError):
    """A command line argparse rejects (an unknown option, a value not among the choices...)."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse, with its errors as one line (``handplan: ...``, exit 2) instead of the usage block."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


def global_options(suppress: bool) -> argparse.ArgumentParser:
    """A parent parser of ``-v``, ``-q`` and ``--json``. On subparsers (``suppress``), an option not
    given leaves the main parser's value alone, so they work before and after the subcommand."""
    p = ArgumentParser(add_help=False)
    d = {"default": argparse.SUPPRESS} if suppress else {"default": False}
    g = p.add_argument_group("global options")
    g.add_argument("-v", "--verbose", action="store_true", help="show the details of errors (traceback, warnings)",
                   **d)
    g.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no summary", **d)
    g.add_argument("--json", action="store_true", help="print a machine-readable summary (JSON) on stdout", **d)
    return p



class OutputError(HandplanError):
    """The result file cannot be written where ``-o`` says."""


def add_host_port(p: argparse.ArgumentParser) -> None:
    """``--host`` and ``--port`` of the meshcat view's web server (handplan.viewer.server)."""
    p.add_argument("--host", default="127.0.0.1", help="address the view's web server listens on (default "
                   "127.0.0.1: this machine only; another address, e.g. 0.0.0.0, shows the plan to others: a "
                   "warning is printed)")
    p.add_argument("--port", type=int, help="port of the view's web server (default: the first free one from 7000)")

def print_json(obj: object) -> None:
    """One JSON document on stdout (``--json``)."""
    sys.stdout.write(json.dumps(obj, sort_keys=True, default=str) + "\n")
    sys.stdout.flush()


# --- shell completion -------------------------------------------------------------------------------
def add_completion_parser(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    c = sub.add_parser("completion", parents=parents, help="print a shell completion script (bash, zsh, tcsh)",
                       description="Print a completion script for your shell, e.g. for bash: "
                       "handplan completion bash > ~/.local/share/bash-completion/completions/handplan",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("shell", choices=("bash", "zsh", "tcsh"), help="the shell")
    c.set_defaults(func=cmd_completion)


def cmd_completion(args: argparse.Namespace) -> int:
    import shtab

    from handplan.cli import build_parser

    sys.stdout.write(shtab.complete(build_parser(), shell=args.shell))
    return 0


# --- bench ------------------------------------------------------------------------------------------
class NoCheckoutError(HandplanError):
    """``handplan bench`` without a source checkout (the benchmark suite is not installed)."""


def find_checkout(start: Path | None = None) -> Path | None:
    """The root of a handplan source checkout holding ``benchmarks/``: the installed package's own (an
    editable install), else the current folder or one of its parents."""
    here = Path(__file__).resolve().parents[2]  # handplan/cli/options.py -> the checkout
    cands = [here] + [p for p in [Path(start or Path.cwd()).resolve(), *Path(start or Path.cwd()).resolve().parents]]
    for root in cands:
        if (root / "benchmarks" / "__main__.py").is_file() and (root / "pyproject.toml").is_file() \
                and 'name = "handplan"' in (root / "pyproject.toml").read_text(encoding="utf-8", errors="replace"):
            return root
    return None


def add_bench_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``handplan bench -o DIR [--quick]`` to the subparsers."""
    b = sub.add_parser("bench", help="benchmark suite (QP solvers, the paper's NLP, handplan's step)")
    b.add_argument("-o", "--output", required=True, help="folder for the CSV and the report")
    b.add_argument("--quick", action="store_true", help="a small test set")
    b.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    root = find_checkout()
    if root is None:
        raise NoCheckoutError("handplan bench runs the benchmark suite of a source checkout (benchmarks/ is not "
                              "installed with the package): in a checkout of handplan, pip install \".[bench]\" "
                              "then python -m benchmarks -o DIR")
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    from benchmarks.__main__ import main as bench_main  # noqa: WPS433

    return bench_main(["-o", args.output] + (["--quick"] if args.quick else []))
