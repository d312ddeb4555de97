"""``ftfc schedule SCENARIO``: what interpolating a scheduled design between its grid nodes can
break, at frozen conditions between them (:func:`ftfc.experiment.schedule.check_interpolation`).

User errors are :class:`ftfc.core.errors.FtfcError` subclasses; ``ftfc.cli.main.main`` prints
their one line and exits 2.
"""

from __future__ import annotations

import argparse
import json

from ftfc.cli.types import positive_int


def register_schedule(sub: argparse._SubParsersAction) -> None:
    """Add the ``schedule`` subcommand."""
    p = sub.add_parser("schedule", help="check a scheduled design between its grid nodes",
                       description="Trim and linearise the aircraft at conditions between the "
                                   "grid nodes of a scenario's [schedule] and report, with the "
                                   "constants the step interpolates there: the observers' and the "
                                   "closed loop's frozen-point spectral radius and the fault-free "
                                   "residual floor over threshold (noise-free linear flight of the "
                                   "scenario's manoeuvre). Worst case first.")
    p.add_argument("scenario", help="scenario TOML file with a [schedule] section")
    p.add_argument("--between", type=positive_int, default=1, metavar="N",
                   help="points inside each grid interval (default %(default)s)")
    p.add_argument("-o", "--output", metavar="FILE", help="also write the result as JSON")
    p.set_defaults(func=_cmd_schedule)


def _cmd_schedule(args: argparse.Namespace) -> int:
    from ftfc.experiment.outputs import check_file
    from ftfc.experiment.scenarios import check_flyable, load_scenario

    sc = load_scenario(args.scenario)
    check_flyable(sc)
    if args.output:  # before anything is trimmed
        check_file(args.output, "-o")
    from ftfc.experiment.schedule import check_interpolation

    r = check_interpolation(sc, between=args.between)
    w, at, nodes = r["worst_between_nodes"], r["worst_at"], r["worst_at_nodes"]
    print("between nodes (worst)                        value   at           at the nodes")
    for key, label in (("observer_spectral_radius", "observer spectral radius (< 1 stable)"),
                       ("closed_loop_spectral_radius", "closed-loop spectral radius (< 1 stable)"),
                       ("residual_floor_over_threshold", "fault-free residual floor / threshold")):
        h, v = at[key]
        print(f"{label:44s} {w[key]:6.3f}   {h:,.0f} ft / {v:.0f} kt   {nodes[key]:6.3f}")
    print(f"({len(r['points'])} conditions, grid {r['grid']['altitudes_ft']} ft x "
          f"{r['grid']['kcas']} kt)")
    if args.output:
        with open(args.output, "w") as fh:
            json.dump(r, fh, indent=2)
    return 0
