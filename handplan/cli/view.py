"""``handplan view``: a plan in a 3D view (meshcat), or as a self-contained HTML animation."""

from __future__ import annotations

import argparse

from handplan.cli.options import EXIT_OK, add_host_port, print_json


def cmd_view(args: argparse.Namespace) -> int:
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


def add_view_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``handplan view RESULT [--html FILE] ...`` to the subparsers."""
    v = sub.add_parser("view", help="3D view of a plan (meshcat)")
    v.add_argument("result", help="result file (.npz)")
    v.add_argument("--html", help="write a self-contained HTML animation instead of serving it")
    v.add_argument("--no-browser", action="store_true", help="print the URL, do not open a browser")
    v.add_argument("--frame", type=int, help="with --html: a still of state K instead of the animation")
    v.add_argument("--speed", type=float, default=1.0, help="playback speed (1 = real time)")
    v.add_argument("--no-loop", action="store_true", help="play the animation once")
    v.add_argument("--zmq-url", help="an already running meshcat server")
    add_host_port(v)
    v.set_defaults(func=cmd_view)
