"""``handplan plot``: the figures of one or more plans."""

from __future__ import annotations

import argparse

from handplan.cli.options import EXIT_OK, print_json


def cmd_plot(args: argparse.Namespace) -> int:
    from handplan.plots import plot_results

    files = plot_results(args.results, args.output)
    if args.json:
        print_json({"figures": [str(f) for f in files], "exit_code": EXIT_OK})
    elif not args.quiet:
        print(f"wrote {len(files)} figure files to {args.output}")
    return EXIT_OK


def add_plot_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``handplan plot RESULT... -o DIR`` to the subparsers."""
    pl = sub.add_parser("plot", help="figures of one or more plans")
    pl.add_argument("results", nargs="+", help="result files (.npz)")
    pl.add_argument("-o", "--output", required=True, help="folder for the figures")
    pl.set_defaults(func=cmd_plot)
