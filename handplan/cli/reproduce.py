"""``handplan reproduce``: every case of the paper's section 6 and a report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from handplan.cli.options import EXIT_OK, print_json


def cmd_reproduce(args: argparse.Namespace) -> int:
    from handplan.progress import Bar
    from handplan.reproduce import reproduce

    show = not (args.quiet or args.json) and sys.stderr.isatty()
    bars = {"run": Bar(enabled=False)}

    def stages(stage: str, k: int, n: int, label: str) -> None:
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


def add_reproduce_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``handplan reproduce -o DIR [--steps N]`` to the subparsers."""
    rp = sub.add_parser("reproduce", help="run every case of the paper's section 6 and write a report")
    rp.add_argument("-o", "--output", required=True, help="folder for plans, figures and report.md")
    rp.add_argument("--steps", type=int, help="shorten the horizon (default: the whole motion)")
    rp.set_defaults(func=cmd_reproduce)
