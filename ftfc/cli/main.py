"""The ``ftfc`` command.

Every subcommand has ``--help``. A user error (bad scenario, impossible design, untrimmable
condition) prints one line ``ftfc: error: ...`` and exits with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ftfc.core.errors import FtfcError

__all__ = ["main", "build_parser"]


def _describe(summary: dict) -> str:
    f = summary.get("fault")
    what = "no fault" if f is None else f"{f['target']} {f['component']} {f['kind']}"
    parts = [f"{summary['scenario']} ({summary['mode']}, {what})"]
    if summary.get("diverged"):
        parts.append(f"DIVERGED: {summary.get('diverged_reason')}")
    if f is not None:
        det = summary.get("detected_time_s")
        parts.append("not detected" if det is None else
                     f"detected at {det:.3f} s (step {summary['detected_step']})")
        iso = summary.get("isolated")
        parts.append("not isolated" if iso is None else f"isolated {iso} at step {summary['isolated_step']}")
        if summary.get("accommodated_step") is not None:
            parts.append(f"accommodated at step {summary['accommodated_step']}")
    parts.append("FALSE ALARM" if summary.get("false_alarm") else "no false alarm")
    return "; ".join(parts)


def _cmd_run(args: argparse.Namespace) -> int:
    from ftfc.report.figures import write_run_folder as write_run
    from ftfc.experiment.runner import run_scenario
    from ftfc.experiment.scenarios import load_scenario

    scenarios = [load_scenario(p) for p in args.scenario]  # validate all before flying any
    out = Path(args.output)
    for sc in scenarios:
        folder = out if len(scenarios) == 1 else out / sc.name
        result = run_scenario(sc, twin=not args.no_twin, counterfactual=True)
        write_run(result, folder, figures=not args.no_figures)
        print(f"{_describe(result.summary)}\n  -> {folder}")
    return 0


def _cmd_design(args: argparse.Namespace) -> int:
    import numpy as np

    from ftfc.ftc.closed_loop import export_design
    from ftfc.experiment.build import build_design
    from ftfc.experiment.scenarios import load_scenario

    sc = load_scenario(args.scenario)
    design, info = build_design(sc)
    path = export_design(design, args.output)
    sig = design.signature
    print(f"{sc.name}: model {design.model.name}")
    print(f"controller poles [1/s]: {np.round(design.controller.closed_loop_poles, 4)}")
    for bank in (design.sensor_bank, design.actuator_bank):
        for j, o in enumerate(bank.observers, start=1):
            notes = "; ".join(o.info.notes) or "as requested"
            print(f"  {bank.kind}_{j} ({o.name}): poles {np.round(o.info.placed_poles.real, 4)} - {notes}")
    print("fault signature (1 = residual responds):")
    print(sig.as_frame().to_string())
    if info["not_isolable"]:
        print(f"NOT isolable pairs: {info['not_isolable']}")
    print(f"-> {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``ftfc`` command."""
    from ftfc import __version__

    p = argparse.ArgumentParser(
        prog="ftfc",
        description="Fault-tolerant flight control testbed: UIO banks detect and isolate sensor "
                    "and actuator faults, switching and gain redistribution accommodate them; "
                    "linear (the paper's model) or against the nonlinear JSBSim B747.")
    p.add_argument("--version", action="version", version=f"ftfc {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    r = sub.add_parser("run", help="fly scenario files and write time series, figures, summary",
                       description="Fly one or more scenarios (each with its fault-free twin) and "
                                   "write timeseries.csv, summary.json and the figures. One "
                                   "scenario goes into OUT, several into OUT/<scenario name>.")
    r.add_argument("scenario", nargs="+", help="scenario TOML file(s), e.g. scenarios/paper_sensor_fault.toml")
    r.add_argument("-o", "--output", required=True, help="output folder")
    r.add_argument("--no-twin", action="store_true", help="do not fly the fault-free twin")
    r.add_argument("--no-figures", action="store_true", help="write no PNG figures")
    r.set_defaults(func=_cmd_run)

    d = sub.add_parser("design", help="design the controller and both observer banks and export them",
                       description="Design a scenario's LQR and both UIO banks and export A, B, C, "
                                   "K_lqr and sensor_<j>_<M>, actuator_<i>_<M> (M in F, T, K, H; "
                                   "j, i from 1) to a .mat or .npz file.")
    d.add_argument("scenario", help="scenario TOML file")
    d.add_argument("-o", "--output", required=True, help="output file, .mat (MATLAB) or .npz")
    d.set_defaults(func=_cmd_design)

    from ftfc.cli import jsbsim as cli_jsbsim

    cli_jsbsim.register_trim(sub)
    cli_jsbsim.register_linearize(sub)
    import importlib
    import importlib.util

    modules = [importlib.import_module(f"ftfc.cli.{name}")
               for name in ("campaign", "report", "bench", "schedule")
               if importlib.util.find_spec(f"ftfc.cli.{name}") is not None]
    for module in modules:
        for name in sorted(dir(module)):
            if name.startswith("register_"):
                getattr(module, name)(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 user error, 130 interrupted)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except FtfcError as exc:
        msg = " ".join(str(exc).split())
        print(f"ftfc: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ftfc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
