"""The ``ftfc`` command.

Every subcommand has ``--help``. A user error (bad scenario, impossible design, untrimmable
condition, a bad option or output path) prints one line ``ftfc: error: ...`` and exits with
status 2, never a traceback; everything a command needs is checked before anything flies.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from ftfc.cli.types import positive_float, scenario_overrides
from ftfc.core.blas import one_blas_thread
from ftfc.core.errors import FtfcError, OutputError, ScenarioError

__all__ = ["main", "build_parser", "Parser"]


class Parser(argparse.ArgumentParser):
    """argparse, with its errors as one line ``ftfc: error: <command>: <what>`` (no usage
    line: ``--help`` has it), exit status 2."""

    def error(self, message: str):  # type: ignore[override]
        command = self.prog.partition(" ")[2]
        where = f"{command}: " if command else ""
        hint = f"ftfc {command} --help" if command else "ftfc --help"
        sys.stderr.write(f"ftfc: error: {where}{' '.join(message.split())} (see {hint})\n")
        sys.exit(2)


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


def _with_options(sc, overrides: dict):
    """The scenario with ``--set`` / ``--duration`` applied; their refusals say where they came
    from."""
    if not overrides:
        return sc
    try:
        return sc.with_overrides(overrides)
    except ScenarioError as exc:
        raise ScenarioError(f"{exc} (from --set or --duration)") from None


def _cmd_run(args: argparse.Namespace) -> int:
    from ftfc.experiment.outputs import check_folder, replace_run_folder, run_folder_state
    from ftfc.experiment.scenarios import check_flyable, load_scenario

    overrides = scenario_overrides(args.set, args.duration)
    # every scenario and the output folder checked before anything flies
    scenarios = [_with_options(load_scenario(p), overrides) for p in args.scenario]
    for sc in scenarios:
        check_flyable(sc)
    names = [sc.name for sc in scenarios]
    if len(scenarios) > 1 and len(set(names)) < len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise ScenarioError(f"two scenarios are named {twice!r} and would write one folder "
                            f"{Path(args.output) / twice}; give each its own name")
    out = Path(args.output)
    check_folder(out, "-o", create=False)
    state = run_folder_state(out) if out.is_dir() else "empty"
    if state == "other":
        raise OutputError(f"-o {out}: holds files ftfc run did not write; choose another folder "
                          "(--force replaces only a folder written by ftfc run)")
    if state == "run" and not args.force:
        raise OutputError(f"-o {out}: holds an earlier run; pass --force to replace the whole "
                          "folder, or choose another one")
    check_folder(out, "-o")
    # the flying code only now: a refused input loads (and compiles, and caches) nothing
    from ftfc.experiment.runner import run_scenario
    from ftfc.report.figures import write_run_folder as write_run

    cleared = state == "empty"
    for i, sc in enumerate(scenarios, start=1):
        folder = out if len(scenarios) == 1 else out / sc.name
        t0 = time.monotonic()
        if not args.no_progress:
            twin = " and its fault-free twin" if sc.faults and not args.no_twin else ""
            also = (", then the same fault not accommodated" if sc.faults
                    and sc.section("accommodation")["enabled"] else "")
            print(f"ftfc run: flying {sc.name} ({i}/{len(scenarios)}: {sc.mode}, "
                  f"{sc.n_steps * sc.dt_s:g} s of flight{twin}{also}) ...", file=sys.stderr,
                  flush=True)
        result = run_scenario(sc, twin=not args.no_twin, counterfactual=True)
        if not cleared:  # --force: the earlier run goes only once this one has flown
            replace_run_folder(out)
            cleared = True
        write_run(result, folder, figures=not args.no_figures)
        if not args.no_progress:
            print(f"ftfc run: {sc.name} flown and written in {time.monotonic() - t0:.1f} s",
                  file=sys.stderr, flush=True)
        print(f"{_describe(result.summary)}\n  -> {folder}")
    return 0


def _cmd_design(args: argparse.Namespace) -> int:
    import numpy as np

    from ftfc.experiment.outputs import check_file
    from ftfc.experiment.scenarios import check_flyable, load_scenario

    sc = load_scenario(args.scenario)
    check_flyable(sc)
    check_file(args.output, "-o", (".mat", ".npz"))
    from ftfc.experiment.build import build_design
    from ftfc.ftc.closed_loop import export_design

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

    p = Parser(
        prog="ftfc",
        description="Fault-tolerant flight control testbed: UIO banks detect and isolate sensor "
                    "and actuator faults, switching and gain redistribution accommodate them; "
                    "linear (the paper's model) or against the nonlinear JSBSim B747.")
    p.add_argument("--version", action="version", version=f"ftfc {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True, parser_class=Parser)

    r = sub.add_parser("run", help="fly scenario files and write time series, figures, summary",
                       description="Fly one or more scenarios (each with its fault-free twin) and "
                                   "write timeseries.csv, summary.json and the figures. One "
                                   "scenario goes into OUT, several into OUT/<scenario name>. "
                                   "OUT must be new or empty; --force replaces an earlier ftfc "
                                   "run there (the whole folder, once the new run has flown).")
    r.add_argument("scenario", nargs="+", help="scenario TOML file(s), e.g. scenarios/paper_sensor_fault.toml")
    r.add_argument("-o", "--output", required=True, help="output folder")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (dotted, TOML value) in every scenario, e.g. "
                        "--set flight.kcas=250 --set faults.0.magnitude_deg=3")
    r.add_argument("--duration", type=positive_float, default=None, metavar="S",
                   help="fly S seconds (simulation.duration_s) instead of the scenario's")
    r.add_argument("--force", action="store_true",
                   help="replace OUT if it holds an earlier ftfc run (every file in it goes); a "
                        "folder holding anything else is never replaced")
    r.add_argument("--no-twin", action="store_true", help="do not fly the fault-free twin")
    r.add_argument("--no-figures", action="store_true", help="write no PNG figures")
    r.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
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
               for name in ("campaign", "report", "bench", "schedule", "detectability")
               if importlib.util.find_spec(f"ftfc.cli.{name}") is not None]
    for module in modules:
        for name in sorted(dir(module)):
            if name.startswith("register_"):
                getattr(module, name)(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 user error, 130 interrupted)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) or a bad argument (2, said in one line)
        return int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else 2
    one_blas_thread()  # ftfc's matrices are small; OpenBLAS's threads would only spin
    try:
        return int(args.func(args) or 0)
    except FtfcError as exc:
        msg = " ".join(str(exc).split())
        print(f"ftfc: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ftfc: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # the machine, not the input: a full disk, a folder removed meanwhile
        print(f"ftfc: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
