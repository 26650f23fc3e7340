"""``handplan simulate``: a plan replayed in MuJoCo and measured against the plan."""

from __future__ import annotations

import argparse
import json

from handplan.cli.options import EXIT_OK, OutputError, print_json
from handplan.folders import output_folder


def cmd_simulate(args: argparse.Namespace) -> int:
    """``handplan simulate``: replay a plan in MuJoCo (:mod:`handplan.simulation`), print the measures."""
    from handplan.simulation import simulate

    overrides = {key: getattr(args, key) for key in ("mode", "timestep", "kp", "kd", "impratio", "hold", "drop_time")
                 if getattr(args, key) is not None}
    if args.solref is not None:
        overrides["solref"] = (args.solref, 1.0)
    out = None
    if args.output:
        out = output_folder(args.output, OutputError, "figures", label=f"-o {args.output}")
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


def add_simulate_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``handplan simulate RESULT [-o DIR] [--html FILE] ...`` to the subparsers."""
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
